"""A probe of the threads numpy's BLAS runs besides Python's own (not a test module).

OpenBLAS, given a product with enough work (a 2-D matmul or dot of a long array), wakes its
worker threads, which then spin for tens of milliseconds before they sleep again. Those
threads are not Python's: they are the tasks of /proc/self/task that ``threading`` does not
know. A sleeping thread accumulates no CPU time and no context switches, so "did a call
wake them" has an exact answer, whatever the machine's load: their CPU time (Linux's
per-thread CPU clock) or their voluntary context switches (each wake ends in one, when the
thread goes back to sleep) changed across it.
"""

import os
import threading
import time

TASKS = "/proc/self/task"


def available():
    """Whether this system shows threads' CPU clocks and states (Linux)."""
    return os.path.isdir(TASKS)


def foreign_threads():
    """Native ids of this process's threads that Python did not start (BLAS workers)."""
    python = {t.native_id for t in threading.enumerate()}
    return [tid for tid in map(int, os.listdir(TASKS)) if tid not in python]


def _thread_clock(tid):
    # Linux's clock id of thread tid's CPU time (MAKE_THREAD_CPUCLOCK(tid, CPUCLOCK_SCHED))
    return ((~tid) << 3) | 6


def _status(tid):
    """(state letter, voluntary context switches) of thread tid, or None once it ended."""
    try:
        with open(f"{TASKS}/{tid}/stat") as fh:
            state = fh.read().rsplit(")", 1)[1].split()[0]
        with open(f"{TASKS}/{tid}/status") as fh:
            switches = next(int(line.split()[1]) for line in fh
                            if line.startswith("voluntary_ctxt_switches"))
        return state, switches
    except (OSError, StopIteration):
        return None


def snapshot(tids):
    """{tid: (CPU ns, voluntary switches, state)} of the threads still alive."""
    out = {}
    for tid in tids:
        status = _status(tid)
        try:
            cpu = time.clock_gettime_ns(_thread_clock(tid))
        except OSError:
            continue
        if status is not None:
            out[tid] = (cpu, status[1], status[0])
    return out


def settle(tids, timeout=20.0):
    """Wait until none of the threads runs (each asleep, its CPU time unchanged over a few
    milliseconds): the spin after a wake ends by the clock, a tenth of a second or so.
    Returns the last snapshot."""
    deadline = time.monotonic() + timeout
    last = snapshot(tids)
    while True:
        time.sleep(0.005)
        now = snapshot(tids)
        quiet = all(state != "R" for _, _, state in now.values())
        if quiet and {t: v[:2] for t, v in now.items()} == {t: v[:2] for t, v in last.items()}:
            return now
        if time.monotonic() > deadline:
            return now
        last = now


def foreign_work(fn):
    """Run ``fn()`` between two settled snapshots of the foreign threads: (its result, the
    CPU seconds and the wakes (voluntary switches) of those threads across it)."""
    tids = foreign_threads()
    before = settle(tids)
    result = fn()
    after = settle(tids)
    common = before.keys() & after.keys()
    cpu = sum(after[t][0] - before[t][0] for t in common) * 1e-9
    wakes = sum(after[t][1] - before[t][1] for t in common)
    return result, cpu, wakes
