"""The modal bake's progress pacing (``ops_bake._ProgressPacing``): an update's cost is the
CPU the process spends besides the worker until the next poll, and the next update waits
until the worker has computed that cost / PROGRESS_SHARE in CPU seconds, or until
PROGRESS_MAX_INTERVAL wall seconds have passed.

The modal loop itself needs a window (tier 3); the pacing is plain Python driven here with
a real worker thread whose CPU use the test controls.
"""

import importlib
import threading
import time

import pytest


@pytest.fixture
def ops_bake(extension):
    return importlib.import_module(extension.module_name + ".blender.ops_bake")


class Burner(threading.Thread):
    """A worker stand-in that spends CPU only when asked to."""

    def __init__(self):
        super().__init__(daemon=True)
        self.burn, self.stop = threading.Event(), threading.Event()

    def run(self):
        while not self.stop.is_set():
            if self.burn.wait(0.01):
                sum(range(20000))  # CPU on this thread only


# The time a long bake still needs (an update is never left out for the result coming soon).
LONG = 60.0


def spend_cpu_here(seconds):
    """Spend ``seconds`` of CPU on the calling thread (the main thread's redraw stand-in)."""
    start = time.thread_time()
    while time.thread_time() - start < seconds:
        sum(range(20000))


def thread_cpu(thread):
    return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))


@pytest.mark.skipif(not hasattr(time, "pthread_getcpuclockid"),
                    reason="no per-thread CPU clock on this platform (the pacing then "
                           "spaces updates in wall time)")
def test_updates_wait_for_the_worker_to_compute_what_the_last_update_cost(ops_bake,
                                                                         monkeypatch):
    monkeypatch.setattr(ops_bake, "PROGRESS_SHARE", 0.5)
    worker = Burner()
    worker.start()
    try:
        start = time.perf_counter()
        pacing = ops_bake._ProgressPacing(worker, start)
        spend_cpu_here(0.1)  # what the update (the invoke's status text) cost
        pacing.polled(0.0)
        # an idle worker: the wall clock alone (below the cap) does not make it due
        later = start + ops_bake.PROGRESS_INTERVAL + 0.5
        assert later < start + ops_bake.PROGRESS_MAX_INTERVAL
        assert not pacing.due(later, LONG)
        # the worker computes: due once it spent 0.1 / 0.5 = 0.2 CPU seconds, not before
        mark = thread_cpu(worker)
        deadline = time.perf_counter() + 120
        worker.burn.set()
        while thread_cpu(worker) - mark < 0.1 and time.perf_counter() < deadline:
            time.sleep(0.002)
        worker.burn.clear()
        time.sleep(0.05)
        assert thread_cpu(worker) - mark < 0.19  # (the burner stops within milliseconds)
        assert not pacing.due(later, LONG)
        worker.burn.set()
        while not pacing.due(later, LONG) and time.perf_counter() < deadline:
            time.sleep(0.002)
        worker.burn.clear()
        assert pacing.due(later, LONG), "the worker's CPU never made the update due"
        assert thread_cpu(worker) - mark >= 0.19
        # never later than the cap, whatever the worker did
        pacing.shown(later)
        assert not pacing.due(later + ops_bake.PROGRESS_INTERVAL / 2, LONG)
        assert pacing.due(later + ops_bake.PROGRESS_MAX_INTERVAL, LONG)
    finally:
        worker.stop.set()
        worker.join(5)


def test_without_a_thread_clock_updates_are_spaced_by_how_late_the_poll_came(ops_bake,
                                                                            monkeypatch):
    monkeypatch.setattr(ops_bake, "_thread_cpu_clock", lambda thread: None)
    pacing = ops_bake._ProgressPacing(threading.current_thread(), 100.0)
    pacing.polled(0.3)  # the redraw held the loop 0.3 s: updates every 0.3 / share s
    spacing = 0.3 / ops_bake.PROGRESS_SHARE
    assert ops_bake.PROGRESS_INTERVAL < spacing < ops_bake.PROGRESS_MAX_INTERVAL
    assert not pacing.due(100.0 + spacing - 0.01, LONG)
    assert pacing.due(100.0 + spacing + 0.01, LONG)


def test_an_update_the_result_follows_within_the_interval_is_left_out(ops_bake, monkeypatch):
    """Near a bake's end its progress is not redrawn (the result comes first), unless the
    last update is PROGRESS_MAX_INTERVAL old."""
    monkeypatch.setattr(ops_bake, "_thread_cpu_clock", lambda thread: None)
    pacing = ops_bake._ProgressPacing(threading.current_thread(), 100.0)
    pacing.polled(0.0)
    later = 100.0 + 1.5 * ops_bake.PROGRESS_INTERVAL
    assert pacing.due(later, LONG)
    assert pacing.due(later, 1.01 * ops_bake.PROGRESS_INTERVAL)
    assert not pacing.due(later, 0.99 * ops_bake.PROGRESS_INTERVAL)
    assert pacing.due(100.0 + ops_bake.PROGRESS_MAX_INTERVAL, 0.1)
