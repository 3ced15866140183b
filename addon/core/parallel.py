"""A few independent numpy tasks at once, on threads.

numpy releases the GIL inside its loops (ufuncs, ``take``, sorts), so two large
independent tasks, such as the intrinsic sets of the two keys of a mesh, run side by side
on two cores. Small tasks run inline: a thread costs more than they do. The results do
not depend on the number of threads (each task is computed exactly as it would be alone).

``INTRINSIC_MORPH_THREADS=1`` in the environment turns threads off (for profiling, or a
host that wants the core single-threaded).
"""

import os
from concurrent.futures import ThreadPoolExecutor

__all__ = ["MIN_PARALLEL_SIZE", "thread_count", "map_tasks", "Background"]

#: Tasks on fewer elements than this (vertices, triangles) run inline.
MIN_PARALLEL_SIZE = 100_000

#: At most this many threads (the tasks here come in twos: two keys).
MAX_THREADS = 2


def thread_count():
    """Threads to use: ``INTRINSIC_MORPH_THREADS`` if set, else min(MAX_THREADS, CPUs)."""
    env = os.environ.get("INTRINSIC_MORPH_THREADS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            return 1
    return max(1, min(MAX_THREADS, os.cpu_count() or 1))


def map_tasks(fn, items, size):
    """``[fn(item) for item in items]``, on threads when ``size`` (the elements each task
    handles) reaches ``MIN_PARALLEL_SIZE``. Exceptions propagate as from the plain loop."""
    items = list(items)
    threads = min(thread_count(), len(items))
    if threads < 2 or size < MIN_PARALLEL_SIZE:
        return [fn(item) for item in items]
    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(fn, items))


class Background:
    """``fn(*args)`` started on a thread now (inline when small or single-threaded); take
    its value with ``result()``. The thread is always joined: by ``result()``, or by
    ``close()`` if the caller fails before it needs the value (use as a context manager)."""

    def __init__(self, size, fn, *args):
        self._pool = self._future = self._value = None
        if thread_count() < 2 or size < MIN_PARALLEL_SIZE:
            self._value = fn(*args)
        else:
            self._pool = ThreadPoolExecutor(max_workers=1)
            self._future = self._pool.submit(fn, *args)

    def result(self):
        """The task's value (re-raises its exception)."""
        if self._future is not None:
            future, self._future = self._future, None
            try:
                self._value = future.result()
            finally:
                self.close()
        return self._value

    def close(self):
        """Wait for the thread and release it (idempotent)."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.shutdown(wait=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
