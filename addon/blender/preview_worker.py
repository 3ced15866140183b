"""The live preview's background engine: exact in-betweens computed off the main thread.

Preparing the engine of a big mesh and each of its closure solves take seconds, far too long
for a slider. ``PreviewWorker`` prepares the engine and solves on a worker thread (the core
touches no Blender data and numpy releases the GIL in its array operations), while the
slider reads ``shape(t)`` at once: the exact in-between when it has been computed, otherwise
a per-vertex linear interpolation between the two nearest exact in-betweens known (at the
start only the keys, so the first drag shows the straight line). The last requested t is
solved first; when nothing is asked for, a few evenly spaced times are filled in, so later
drags interpolate between close exact shapes. A fill waits while the preview shows an
approximate shape (the main thread says what it shows, ``shown``) and for FILL_DELAY after
the last request or exact shape shown: once the slider rests, the solve of its t, the main
thread's write of it and the viewport's redraws of the new shape get the CPU without a fill
beside them, and the fills come after.

A solve that a newer request makes useless is abandoned at once instead of finishing (a
solve at 1e5 vertices takes seconds, and the slider's resting value would wait for it): the
worker thread runs under a trace function that raises ``_Superseded`` at the next Python
call once its solve is no longer wanted. The trace costs one call of a tiny function per
Python call of the core, next to nothing beside numpy's work on big arrays. A superseded fill
time goes back to the front of the fill list.

No bpy here: the preview operator writes what ``shape`` returns and polls ``exact_ready``
from a timer.
"""

import bisect
import sys
import threading
import time

import numpy as np

# Times solved in the background while the slider rests, in this order (coarse to fine),
# so that an interpolated drag is never far from exact shapes on both sides.
FILL_TIMES = (0.5, 0.25, 0.75, 0.125, 0.375, 0.625, 0.875)
# Exact in-betweens kept besides the keys and FILL_TIMES (the slider's last requests).
KEEP_REQUESTED = 16
# Seconds a fill waits after the slider's last request and after an exact shape is shown:
# a new shape is redrawn several times (anti-aliasing samples), each a full redraw that takes
# a tenth of a second or more of CPU at 10^5 vertices under a software GL.
FILL_DELAY = 1.0


class _Superseded(BaseException):
    """Raised inside the worker's solve when its result is no longer wanted. A
    BaseException, so that no ``except Exception`` of the engine takes it for a failure."""


class PreviewWorker:
    """Exact in-betweens of one engine, computed on a daemon thread.

    ``build(): () -> engine`` (called on the thread) returns an object with ``.at(t) ->
    (n, 3)``; ``known``: {t: (n, 3)} exact shapes given up front (the keys at their times).
    An exception of ``build`` or ``.at`` is kept in ``error`` and ends the thread.
    """

    def __init__(self, build, known, fill_times=FILL_TIMES):
        self._build = build
        self._lock = threading.Condition()
        self._exact = {float(t): np.asarray(p, dtype=np.float64) for t, p in known.items()}
        self._fixed = set(self._exact)  # never evicted
        self._requested = []  # order of requested times, for eviction
        self._fill_times = {float(t) for t in fill_times}
        self._fill = [float(t) for t in fill_times if float(t) not in self._exact]
        self._wanted = None
        # The preview shows an exact shape (``shown``); until the main thread says otherwise
        # (a worker without a preview), fills run whenever nothing is requested.
        self._shown_exact = True
        self._quiet_from = 0.0  # time.monotonic() from which a fill may start
        self._solving = None  # the time being solved (None while building or waiting)
        self._abandon = False  # the running solve is superseded: the trace ends it
        self._in_solve = False  # engine.at is running on the worker thread
        self.abandoned = 0  # solves ended early by a newer request (for the benchmarks)
        self._stopped = False
        self.ready = False  # the engine is built
        self.error = None
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name="intrinsic_morph preview")
        self._thread.start()

    # ----------------------------------------------------------------- main thread

    def request(self, t):
        """Ask for the exact in-between at t (the newest request replaces an older one)."""
        t = float(t)
        with self._lock:
            self._quiet_from = time.monotonic() + FILL_DELAY
            if t not in self._exact:
                self._wanted = t
                if self._solving is not None and self._solving != t:
                    self._abandon = True
                self._lock.notify()

    def shape(self, t):
        """(positions (n, 3), exact) at t: the exact in-between if computed, else the
        per-vertex interpolation between the nearest exact ones below and above t."""
        t = float(t)
        with self._lock:
            exact = self._exact.get(t)
            if exact is not None:
                return exact, True
            times = sorted(self._exact)
            i = bisect.bisect_left(times, t)
            below, above = times[max(i - 1, 0)], times[min(i, len(times) - 1)]
            a, b = self._exact[below], self._exact[above]
        if above == below:
            return a, False
        u = (t - below) / (above - below)
        return a + u * (b - a), False

    def shown(self, exact):
        """The main thread wrote a shape: ``exact`` or an interpolation (whose exact t it
        has requested). Fills wait until an exact one is shown."""
        with self._lock:
            self._shown_exact = bool(exact)
            if exact:
                self._quiet_from = time.monotonic() + FILL_DELAY
                self._lock.notify()

    def exact_ready(self, t):
        """Whether the exact in-between at t has been computed."""
        with self._lock:
            return float(t) in self._exact

    def known_times(self):
        with self._lock:
            return sorted(self._exact)

    def stop(self):
        """End the thread; a running solve ends at its next Python call (dropped)."""
        with self._lock:
            self._stopped = True
            self._abandon = True
            self._lock.notify()

    def join(self, timeout=None):
        self._thread.join(timeout)

    @property
    def alive(self):
        return self._thread.is_alive()

    def wait_exact(self, t, timeout=None):
        """Block until t is solved (or the thread failed or stopped); returns exact_ready(t).
        For scripts and tests in background mode, where no timer polls."""
        self.request(t)
        with self._lock:
            self._lock.wait_for(lambda: float(t) in self._exact or self.error is not None
                                or self._stopped, timeout)
            return float(t) in self._exact

    # ----------------------------------------------------------------- worker thread

    def _next_time(self):
        """The time to solve next (the newest request, else a fill time), or None to stop;
        marked as being solved."""
        with self._lock:
            self._solving, self._abandon = None, False
            while True:
                if self._stopped:
                    return None
                if self._wanted is not None:
                    t, self._wanted = self._wanted, None
                    if t not in self._exact:
                        if t not in self._requested:
                            self._requested.append(t)
                        self._solving = t
                        return t
                    continue
                while self._fill and self._fill[0] in self._exact:
                    self._fill.pop(0)
                quiet_in = self._quiet_from - time.monotonic()
                if self._fill and self._shown_exact and quiet_in <= 0:
                    self._solving = self._fill.pop(0)
                    return self._solving
                self._lock.wait(quiet_in if self._fill and self._shown_exact else None)

    def _superseded(self, t):
        """After a solve of t was abandoned: a fill time goes back to the front of the
        fill list (a request is dropped: a newer one replaced it)."""
        with self._lock:
            self.abandoned += 1
            if t in self._fill_times and t not in self._exact and t not in self._fill:
                self._fill.insert(0, t)

    def _trace(self, frame, event, arg):
        """The worker thread's trace function: called at each Python call (never per line:
        it returns None), it ends a superseded solve there."""
        if self._abandon and self._in_solve:
            raise _Superseded
        return None

    def _store(self, t, positions):
        with self._lock:
            if self._stopped:
                return
            self._exact[t] = positions
            if t in self._fill_times:
                self._fixed.add(t)
            evictable = [x for x in self._requested if x not in self._fixed]
            for old in evictable[:-KEEP_REQUESTED]:
                self._exact.pop(old, None)
                self._requested.remove(old)
            self._lock.notify_all()

    def _run(self):
        try:
            engine = self._build()
            self.ready = True
            sys.settrace(self._trace)  # this thread only
            while True:
                t = self._next_time()
                if t is None:
                    return
                self._in_solve = True  # (no Python call until engine.at's own)
                try:
                    shape = engine.at(t)
                except _Superseded:
                    self._in_solve = False
                    sys.settrace(self._trace)  # Python unsets a trace function that raised
                    self._superseded(t)
                    continue
                self._in_solve = False
                self._store(t, np.asarray(shape, dtype=np.float64).reshape(-1, 3))
        except Exception as err:  # handed to the main thread, which reports it
            with self._lock:
                self.error = err
                self._lock.notify_all()
        finally:
            sys.settrace(None)
