"""A few independent numpy tasks at once, on threads.

numpy releases the GIL inside its loops (ufuncs, ``take``, sorts), so two large
independent tasks, such as the intrinsic sets of the two keys of a mesh, run side by side
on two cores. Small tasks run inline: a thread costs more than they do. The results do
not depend on the number of threads (each task is computed exactly as it would be alone).

Threads are used on machines with at least ``MIN_CPUS`` CPUs: on a 2-CPU machine the
second thread competes with everything else (Blender's own threads, other jobs) for the
same memory bandwidth, and measured no faster (the 10^6-vertex mesh encode: 1.9-2.4 s with
two threads, 1.9-2.1 s with one, on this project's 2-CPU CI machine).
``INTRINSIC_MORPH_THREADS`` in the environment overrides: 1 turns threads off, 2 turns them
on whatever the CPU count.
"""

import os
from concurrent.futures import ThreadPoolExecutor

__all__ = ["MIN_PARALLEL_SIZE", "thread_count", "map_tasks", "Background"]

#: Tasks on fewer elements than this (vertices, triangles) run inline.
MIN_PARALLEL_SIZE = 100_000

#: At most this many threads (the tasks here come in twos: two keys).
MAX_THREADS = 2

#: Threads by default only with this many CPUs (see the module docstring).
MIN_CPUS = 4


def thread_count():
    """Threads to use: ``INTRINSIC_MORPH_THREADS`` if set, else MAX_THREADS on machines with
    at least MIN_CPUS CPUs, else 1."""
    env = os.environ.get("INTRINSIC_MORPH_THREADS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            return 1
    return MAX_THREADS if (os.cpu_count() or 1) >= MIN_CPUS else 1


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
