"""The bake and clear operators (``intrinsic_morph.bake``, ``intrinsic_morph.clear``).

``execute()`` (scripts, ``blender -b``, F3 with Redo) runs the plain ``bake_job.bake()``:
prepare, compute, write, with a printed line per frame in the background. ``invoke()`` in
the GUI is a modal operator: it only says "Reading meshes" (panel and status bar), so the
redraw that follows the click shows it; its first timer tick reads and checks the scene
(bpy data, a tenth of a second at 10^5 vertices; a small pair is read in invoke itself,
READ_IN_INVOKE_VERTICES), then a worker thread prepares the engine
and computes the frames (the core touches no Blender data and numpy releases the GIL in its
array operations) while the modal loop on the main thread only shows the progress,
throttled by time, and answers Esc at any moment, reading and preparation included (the
worker's result is then dropped). It writes once every frame is computed, so a
cancelled or failed bake writes nothing.

The options an operator ran with go back to the panel's settings, so the sidebar, the redo
panel (F9) and the next Bake agree.
"""

import threading
import time

import bpy
from bpy.props import BoolProperty

from . import options, outputs, properties
from .bake_job import (
    BAKE_ERRORS,
    bake,
    error_message,
    poll_problem,
    prepare_job,
    print_progress,
    selection_problem,
    source_and_target,
    write_job,
)
from .options import options_of
from .options_ui import draw_options
from .outputs.tagging import source_name_of

# The modal bake computes on a worker thread (USE_WORKER) and looks at it every
# POLL_INTERVAL to POLL_INTERVAL_MAX seconds: often near the expected end (so the result is
# written soon after the last frame) and while a bake is young, seldom otherwise, because
# each look runs Python on the main thread and so takes the GIL from the worker: under a
# loaded CPU every handoff can cost the worker a time slice. Esc does not wait for a look
# (the modal handler gets the key at once). The
# progress (status bar and an open sidebar) is shown at most every PROGRESS_INTERVAL
# seconds, and less often where a redraw is dear: each update redraws the window, which
# costs milliseconds on a GPU but a tenth of a second or more of CPU under a software GL
# (on its own render threads), CPU the worker then lacks. The cost of the last update is
# measured (``_ProgressPacing``) and the updates are spaced so that they cost at most
# PROGRESS_SHARE of what the worker computes meanwhile (but come at least every
# PROGRESS_MAX_INTERVAL seconds).
# With USE_WORKER off the frames are computed on the main thread instead, in timer ticks of
# TICK_BUDGET seconds (at least one frame a tick); bench_gui_bake.py measures both.
USE_WORKER = True
TICK_BUDGET = 0.15
POLL_INTERVAL = 0.05
POLL_INTERVAL_MAX = 0.25
POLL_SHARE = 0.25  # the next look comes after at most this share of the expected time left
PROGRESS_INTERVAL = 1.0
PROGRESS_SHARE = 0.1
PROGRESS_MAX_INTERVAL = 5.0
STATUS_INTERVAL = PROGRESS_INTERVAL  # the main-thread mode's progress interval
# A mesh pair of at most this many vertices each (their base meshes: Use evaluated meshes
# off) is read and checked in invoke itself, in milliseconds: the redraw that would say
# "Reading meshes" first costs a tenth of a second or more under a software GL, a tenth of a
# one-second bake, for a read nobody would see. Bigger pairs, evaluated meshes (modifiers
# can make a small mesh big) and keys sources are read at the first timer tick.
READ_IN_INVOKE_VERTICES = 5000

# Progress of the running modal bake, for the panel: {"done", "total", "left", "phase"}.
progress_state = {}
# Its phases, in order ("phase" of progress_state).
PHASE_READING = "Reading meshes"
PHASE_PREPARING = "Preparing the morph"
PHASE_COMPUTING = "Computing"


# --------------------------------------------------------------------------- operators

def _bake_properties():
    props = options.bake_option_props()
    props["use_modal"] = BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})
    return props


def remember_options(op, context):
    """Copy an operator's options to the scene's settings (only those that differ: each
    set runs the settings' update, which restarts a running preview)."""
    settings = getattr(context.scene, "intrinsic_morph", None)
    if settings is None:
        return
    for name in options.BAKE_OPTION_NAMES:
        value = getattr(op, name)
        value = tuple(value) if name == "bezier" else value
        current = getattr(settings, name)
        if (tuple(current) if name == "bezier" else current) != value:
            setattr(settings, name, value)


def _redraw_panels(context):
    """Redraw the sidebars that are open (the panel shows the progress). A sidebar overlaps
    the viewport, so its redraw redraws the 3D view under it too: a hidden one is left
    alone."""
    for window in context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                for region in area.regions:
                    if region.type == "UI" and region.width > 1:
                        region.tag_redraw()


def _thread_cpu_clock(thread):
    """A clock of a running thread's CPU time (``time.clock_gettime``), or None where the
    platform has none (Windows, macOS)."""
    try:
        return time.pthread_getcpuclockid(thread.ident)
    except (AttributeError, OSError):
        return None


class _ProgressPacing:
    """When the modal bake may show its progress again, from what the last update cost.

    With a CPU clock of the worker, an update's cost is the CPU the process spent besides
    the worker from the update to the next poll (the main thread's redraw and a software
    GL's render threads), and the next update waits until the worker has computed
    cost / PROGRESS_SHARE CPU seconds: on a loaded machine the wall clock stretches, the
    CPU an update takes does not. Without such a clock the cost is how late the poll after
    an update came, and the spacing is in wall time."""

    def __init__(self, worker, now):
        self._clock = _thread_cpu_clock(worker)
        self._last_cpu = 0.0
        self.shown_at = now
        self._cost = 0.0
        self._mark = self._measure()  # _prepare()'s status text is drawn before a poll
        self._measuring = True

    def _worker_cpu(self):
        if self._clock is not None:
            try:
                self._last_cpu = time.clock_gettime(self._clock)
            except OSError:  # the worker has just ended: its clock went with it
                pass
        return self._last_cpu

    def _measure(self):
        return time.process_time(), self._worker_cpu()

    def polled(self, late):
        """Called at each poll (``late``: seconds after its due time) before ``due``."""
        if not self._measuring:
            return
        self._measuring = False
        if self._clock is None:
            self._cost = late
            return
        process, worker = self._measure()
        self._cost = max((process - self._mark[0]) - (worker - self._mark[1]), 0.0)

    def due(self, now, left):
        """Whether to show the progress now; ``left``: the seconds the bake is expected to
        need still (an update the result would follow within PROGRESS_INTERVAL is left
        out: its redraw would only take CPU from the last frames)."""
        waited = now - self.shown_at
        if waited < PROGRESS_INTERVAL:
            return False
        if waited >= PROGRESS_MAX_INTERVAL:
            return True
        if left < PROGRESS_INTERVAL:
            return False
        if self._clock is None:
            return waited >= self._cost / PROGRESS_SHARE
        return self._worker_cpu() - self._mark[1] >= self._cost / PROGRESS_SHARE

    def shown(self, now):
        self.shown_at, self._mark, self._measuring = now, self._measure(), True


class _Worker(threading.Thread):
    """Runs a job's steps (engine preparation included) off the main thread."""

    def __init__(self, job):
        super().__init__(daemon=True, name="intrinsic_morph bake")
        self.job, self.done, self.error = job, 0, None
        self.computing_since = None  # when the engine was ready (for the time left)
        self.cancel = threading.Event()

    def run(self):
        try:
            build = getattr(self.job, "build_engine", None)  # curve jobs have none
            if build is not None:
                build()
            self.computing_since = time.perf_counter()
            if self.cancel.is_set():  # Esc while the engine was being prepared
                return
            for i in self.job.steps():
                self.done = i + 1
                if self.cancel.is_set():
                    return
        except Exception as err:  # handed to the main thread, which reports or re-raises
            self.error = err


class INTRINSIC_MORPH_OT_bake(bpy.types.Operator):
    """Bake in-betweens of the two selected objects (the active one is the target), or
    through the keys of the panel's Keys source"""

    bl_idname = "intrinsic_morph.bake"
    bl_label = "Bake Morph"
    bl_options = {"REGISTER", "UNDO"}

    __annotations__ = _bake_properties()

    _timer = None
    _job = None
    _steps = None
    _worker = None

    @classmethod
    def poll(cls, context):
        problem = poll_problem(context)
        if problem:
            cls.poll_message_set(problem)
            return False
        return True

    def draw(self, context):
        draw_options(self.layout, self, context)

    def execute(self, context):
        settings = getattr(context.scene, "intrinsic_morph", None)
        if settings is not None and not self.properties.is_property_set("key_source"):
            # the keys are the scene's (its Object list, its Source), as the poll read them
            self.key_source = settings.key_source
        remember_options(self, context)
        wm = context.window_manager
        gui = not bpy.app.background and wm is not None
        if gui:  # a blocking run in the GUI (a script, Redo): the progress still shows
            wm.progress_begin(0, 1)

            def progress(i, total):
                wm.progress_update((i + 1) / total)
        else:
            progress = print_progress
        try:
            summary, warning = bake(context, options_of(self), progress)
        except BAKE_ERRORS as err:
            self._failed(context, err)
            return {"CANCELLED"}
        finally:
            if gui:
                wm.progress_end()
        self._report_done(summary, warning)
        return {"FINISHED"}

    def _report_done(self, summary, warning):
        self.report({"INFO"}, summary)
        if warning:
            self.report({"WARNING"}, warning)

    def _failed(self, context, err):
        """Report a failed bake; the panel's report no longer describes the scene."""
        settings = getattr(context.scene, "intrinsic_morph", None)
        if settings is not None and settings.report:
            properties.clear_report(settings)
        self.report({"ERROR"}, error_message(err))

    def invoke(self, context, event):
        settings = context.scene.intrinsic_morph
        for name in options.BAKE_OPTION_NAMES:
            if not self.properties.is_property_set(name):
                setattr(self, name, tuple(getattr(settings, name)) if name == "bezier"
                        else getattr(settings, name))
        if not self.use_modal or context.window_manager is None or context.window is None:
            return self.execute(context)
        problem = selection_problem(context, None, self.use_evaluated, self.key_source)
        if problem:
            self._failed(context, ValueError(problem))
            return {"CANCELLED"}
        self._job = self._steps = self._worker = None
        progress_state.clear()
        wm = context.window_manager
        wm.progress_begin(0, 1)
        if self._reads_at_once(context):
            if not self._prepared(context):
                return {"CANCELLED"}
        else:
            # The meshes are read at the first timer tick, not here: the window redraws
            # between this click and that tick, so the panel already says what the bake is
            # doing while it reads (a tenth of a second of CPU at 10^5 vertices, more under
            # load)
            progress_state.update(done=0, total=0, left=None, phase=PHASE_READING)
            self._status(context, "Morph: reading the meshes... (Esc to cancel)")
        self._timer_interval = POLL_INTERVAL if USE_WORKER else 0.001
        self._timer = wm.event_timer_add(self._timer_interval, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _reads_at_once(self, context):
        """Whether the pair is small enough to be read in invoke (READ_IN_INVOKE_VERTICES)."""
        if self.key_source != "PAIR" or self.use_evaluated:
            return False
        options = options_of(self)
        source, target = source_and_target(context, (options["source"], options["target"]))
        return all(o.type == "MESH" and len(o.data.vertices) <= READ_IN_INVOKE_VERTICES
                   for o in (source, target))

    def _time_left(self, now):
        """Seconds the worker is expected to need still: from the frames done so far; while
        it prepares, as long again as it has taken so far."""
        worker = self._worker
        since, done = worker.computing_since, worker.done
        if since is None or done == 0:
            return now - self._computing
        return (now - since) / done * (len(self._job.times) - done)

    def _poll_interval(self, now):
        """Seconds until the next look at the worker: a share of the time it is expected
        to need still, within POLL_INTERVAL..POLL_INTERVAL_MAX."""
        return min(max(POLL_SHARE * self._time_left(now), POLL_INTERVAL), POLL_INTERVAL_MAX)

    def _retime(self, context, interval):
        """Replace the poll timer when the wanted interval differs enough from its own."""
        if abs(interval - self._timer_interval) < 0.5 * POLL_INTERVAL:
            return
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        self._timer_interval = interval
        self._timer = wm.event_timer_add(interval, window=context.window)

    def _status(self, context, text):
        if context.workspace is not None:
            context.workspace.status_text_set(text)
        _redraw_panels(context)

    def _prepared(self, context):
        """``_prepare``, or on bad input the bake ended and the error reported: False."""
        try:
            self._prepare(context)
        except BAKE_ERRORS as err:
            self._finish(context)
            self._failed(context, err)
            return False
        return True

    def _prepare(self, context):
        """Read and check on the main thread (the first timer tick); the engine is prepared
        by the first step (on the worker thread)."""
        self._job = prepare_job(context, options_of(self), defer_engine=True)
        self._computing = self._shown = self._polled = time.perf_counter()
        progress_state.update(done=0, total=len(self._job.times), left=None,
                              phase=PHASE_PREPARING)
        self._status(context, "Morph: preparing the in-betweens... (Esc to cancel)")
        if USE_WORKER:
            self._worker = _Worker(self._job)
            self._worker.start()
            self._pacing = _ProgressPacing(self._worker, self._computing)
        else:
            self._steps = self._job.steps()

    def _show_progress(self, context, done):
        total = len(self._job.times)
        progress_state["done"] = done
        context.window_manager.progress_update(done / total)
        if done == 0:  # the status bar says so since the start: nothing to redraw
            return
        since = self._worker.computing_since if self._worker is not None else None
        spent = time.perf_counter() - (since or self._computing)
        left = spent / done * (total - done)
        progress_state.update(left=left, phase=PHASE_COMPUTING)
        self._status(context, f"Morph: frame {done} of {total} computed, about "
                              f"{left:.0f} s left (Esc to cancel)")

    def _compute_in_tick(self):
        """Main-thread mode: frames for up to TICK_BUDGET seconds (at least one)."""
        deadline = time.perf_counter() + TICK_BUDGET
        while True:
            done = next(self._steps) + 1
            if time.perf_counter() >= deadline:
                return done

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"}:
            if self._worker is not None:
                # it stops after the frame (or the preparation) it is computing; nothing
                # it computed is written
                self._worker.cancel.set()
            self._finish(context)
            self.report({"WARNING"}, "Morph bake cancelled: nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self._job is None:  # the first tick: read and check (invoke only said so)
            return {"RUNNING_MODAL"} if self._prepared(context) else {"CANCELLED"}
        try:
            now = time.perf_counter()
            if self._worker is not None:
                self._pacing.polled(max(now - self._polled - self._timer_interval, 0.0))
                self._polled = now
                if self._worker.is_alive():
                    if self._pacing.due(now, self._time_left(now)):
                        self._show_progress(context, self._worker.done)
                        self._pacing.shown(now)
                    self._retime(context, self._poll_interval(now))
                    return {"RUNNING_MODAL"}
                if self._worker.error is not None:
                    raise self._worker.error
            else:
                done = self._compute_in_tick()
                now = time.perf_counter()
                if now - self._shown >= STATUS_INTERVAL:
                    self._show_progress(context, done)
                    self._shown = now
                return {"RUNNING_MODAL"}
        except StopIteration:
            pass
        except BAKE_ERRORS as err:
            self._finish(context)
            self._failed(context, err)
            return {"CANCELLED"}
        except Exception:
            self._finish(context)  # a bug: leave the window usable, then show the traceback
            raise
        self._finish(context)
        # (not at the start: changed settings redraw every view, seconds under a software GL)
        remember_options(self, context)
        try:
            summary, warning = write_job(context, self._job)
        except BAKE_ERRORS as err:
            self._failed(context, err)
            return {"CANCELLED"}
        self._report_done(summary, warning)
        return {"FINISHED"}

    def cancel(self, context):
        """Blender ends the modal bake (a file is loaded, the window closes): as Esc, nothing
        is written."""
        if self._worker is not None:
            self._worker.cancel.set()
        self._finish(context)

    def _finish(self, context):
        progress_state.clear()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        _redraw_panels(context)


class INTRINSIC_MORPH_OT_clear(bpy.types.Operator):
    """Remove what Morph bakes made for the active object (our shape keys, frames, caches)"""

    bl_idname = "intrinsic_morph.clear"
    bl_label = "Clear Morph"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        settings = getattr(context.scene, "intrinsic_morph", None)
        if context.mode != "OBJECT":
            cls.poll_message_set("Leave edit mode to clear (Tab)")
            return False
        if obj is None and not (settings and settings.source):
            cls.poll_message_set("Select the source object of a bake")
            return False
        return True

    def execute(self, context):
        settings = getattr(context.scene, "intrinsic_morph", None)
        picked = [o for o in (context.active_object, *context.selected_objects) if o]
        if settings is not None and settings.source:
            picked.append(settings.source)
        names = {source_name_of(o) for o in picked}
        if settings is not None and settings.report:
            properties.clear_report(settings)
        removed = sum(outputs.clear(name) for name in sorted(names))
        if not removed:
            self.report({"INFO"}, "Nothing to clear: no Morph output on the selection")
        else:
            self.report({"INFO"}, f"Removed {removed} Morph output(s)")
        return {"FINISHED"}


classes = (INTRINSIC_MORPH_OT_bake, INTRINSIC_MORPH_OT_clear)
