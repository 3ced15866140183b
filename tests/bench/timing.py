"""Timing helpers shared by the benchmark scripts (not a test module)."""

import time
import tracemalloc


def best_of_with_result(fn, repeat):
    """(shortest wall time of ``repeat`` calls of ``fn()`` in seconds, the last result).

    The minimum, not the mean: on a shared, noisy machine it is the figure least
    disturbed by other load.
    """
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def best_of(fn, repeat):
    """The shortest wall time of ``repeat`` calls of ``fn()``, in seconds."""
    return best_of_with_result(fn, repeat)[0]


def peak_memory(fn):
    """The tracemalloc peak (bytes) of the allocations made while ``fn()`` runs (what it
    was handed, allocated before, does not count)."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
