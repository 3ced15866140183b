"""Blender side of bench_gui_bake.py: run inside a real Blender window (not -b).

``blender --python tests/bench/gui_bake_session.py -- RESULT.json CELLS,COUNT [...]``
enables the add-on from the source tree, then from timers, for each grid size: the blocking
bake (EXEC), and the modal bake (INVOKE, as the Bake button runs it) in each mode (worker
thread; main thread in ticks of a time budget), REPEAT rounds interleaved, each started once
the window has stopped redrawing, while a 0.1 s timer of this script records when it gets
to run (the longest gap is the longest time the window did not answer). Per bake: the time
to the output written, the process's CPU (and per thread, by name), the worker's own CPU and
the redraws of each editor. Writes RESULT.json and quits.
"""

import os
import sys
import threading
import time

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path[:0] = [os.path.join(ROOT, "scripts"), os.path.join(ROOT, "tests", "blender")]
import batch_bake  # noqa: E402
from gui_timers import rolled_grid_pair, run_steps, save_json, thread_cpu, ui_context  # noqa: E402

ARGS = sys.argv[sys.argv.index("--") + 1:]
RESULT = ARGS[0]
CASES = [tuple(int(x) for x in a.split(",")) for a in ARGS[1:]]
# (name, USE_WORKER, TICK_BUDGET, POLL_INTERVAL or None for the shipped one); "tick 0" is
# one frame a tick (the first modal bake)
MODES = (("tick 0.15", False, 0.15, None), ("worker", True, 0.15, None),
         ("tick 0", False, 0.0, None))
if os.environ.get("INTRINSIC_MORPH_BENCH_QUIET"):  # diagnosis: no status text, no redraws
    MODES = MODES + (("worker quiet", True, 0.15, None), ("tick 0.15 quiet", False, 0.15, None))
for _poll in os.environ.get("INTRINSIC_MORPH_BENCH_POLLS", "").split(","):
    if _poll:  # diagnosis: the worker polled at another interval
        MODES = MODES + ((f"worker poll {_poll}", True, 0.15, float(_poll)),)
# The session's own timer (the longest gap's clock) runs Python on the main thread, which
# takes the GIL from the worker: as rarely as the gaps need measuring.
HEARTBEAT_S = float(os.environ.get("INTRINSIC_MORPH_BENCH_HEARTBEAT", "0.1"))
# Diagnosis of what the worker waits for besides the CPU: the session's own heartbeat at
# another period (INTRINSIC_MORPH_BENCH_HEARTBEATS=1.0,...: fewer main-thread wake-ups), the
# interpreter's switch interval (INTRINSIC_MORPH_BENCH_SWITCH=0.05,...: how long a thread
# that wants the GIL waits before it asks the holder to drop it).
VARIANT = {}  # mode name -> {"heartbeat": s, "switch": s}
for _beat in os.environ.get("INTRINSIC_MORPH_BENCH_HEARTBEATS", "").split(","):
    if _beat:
        MODES = MODES + ((f"worker heartbeat {_beat}", True, 0.15, None),)
        VARIANT[MODES[-1][0]] = {"heartbeat": float(_beat)}
for _switch in os.environ.get("INTRINSIC_MORPH_BENCH_SWITCH", "").split(","):
    if _switch:
        MODES = MODES + ((f"worker switch {_switch}", True, 0.15, None),)
        VARIANT[MODES[-1][0]] = {"switch": float(_switch)}
if os.environ.get("INTRINSIC_MORPH_BENCH_READ_AT_TICK"):  # the read after the first redraw
    MODES = MODES + (("worker read at tick", True, 0.15, None),)  # whatever the mesh's size
    VARIANT[MODES[-1][0]] = {"read_at_tick": True}
    # ... and the progress shown however soon the result comes (the bake of before)
    MODES = MODES + (("worker read at tick all updates", True, 0.15, None),)
    VARIANT[MODES[-1][0]] = {"read_at_tick": True, "every_update": True}
if os.environ.get("INTRINSIC_MORPH_BENCH_MODES"):  # e.g. "worker" to measure only that one
    _wanted = os.environ["INTRINSIC_MORPH_BENCH_MODES"].split(",")
    MODES = tuple(m for m in MODES if m[0] in _wanted)
REPEAT = int(os.environ.get("INTRINSIC_MORPH_BENCH_REPEAT", "2"))
result = {"version": bpy.app.version_string, "rows": []}


def options(count):
    return dict(count=count, frame_start=1, frame_end=count + 2, output="SHAPE_KEYS",
                method="MSI")


def clear():
    with ui_context():
        bpy.ops.intrinsic_morph.clear()


def timed_worker_runs(ops_bake):
    """Wrap the bake worker's run() to record its own CPU (``time.thread_time``) and wall
    time, and when its engine was ready, on the worker object (``.timing``)."""
    worker_class = ops_bake._Worker
    if hasattr(worker_class, "_untimed_run"):
        return
    worker_class._untimed_run = worker_class.run

    def run(self):
        cpu, wall = time.thread_time(), time.perf_counter()
        sched = own_schedule()
        try:
            worker_class._untimed_run(self)
        finally:
            ready = self.computing_since
            wall_s, cpu_s = time.perf_counter() - wall, time.thread_time() - cpu
            after = own_schedule()
            self.timing = {"cpu_s": cpu_s, "ended_at": time.perf_counter(), "wall_s": wall_s,
                           "prepare_wall_s": None if ready is None else ready - wall}
            if sched and after:
                queued = after["queued_s"] - sched["queued_s"]
                self.timing.update(
                    queued_s=queued, asleep_s=wall_s - cpu_s - queued,
                    voluntary_switches=after["voluntary"] - sched["voluntary"],
                    forced_switches=after["forced"] - sched["forced"])

    worker_class.run = run


def own_schedule():
    """The calling thread's time waiting for a CPU on the run queue and its context
    switches (Linux /proc; None elsewhere). A thread's wall time is its CPU time, its time
    queued for a CPU (the machine's load) and its time asleep: waiting for the GIL (or a
    lock) is sleep, so asleep = wall - CPU - queued tells GIL waits from CPU contention."""
    tid = threading.get_native_id()
    try:
        with open(f"/proc/self/task/{tid}/schedstat") as stream:
            _, queued_ns, _ = stream.read().split()
        with open(f"/proc/self/task/{tid}/status") as stream:
            status = dict(line.split(":", 1) for line in stream if ":" in line)
    except (OSError, ValueError):
        return None
    return {"queued_s": int(queued_ns) / 1e9,
            "voluntary": int(status["voluntary_ctxt_switches"]),
            "forced": int(status["nonvoluntary_ctxt_switches"])}


def thread_cpu_since(before):
    after = thread_cpu()
    spent = {name: round(after[name] - before.get(name, 0.0), 3) for name in after}
    return {name: s for name, s in spent.items() if s > 0}


draws = []  # (time, space) of every redraw of a space of the window


# (space type, region type) of the window's redraws that are recorded; the viewport's main
# region is named by its space alone
DRAWN_REGIONS = (("SpaceView3D", "WINDOW"), ("SpaceView3D", "UI"), ("SpaceView3D", "HEADER"),
                 ("SpaceStatusBar", "HEADER"), ("SpaceTopBar", "HEADER"),
                 ("SpaceProperties", "WINDOW"), ("SpaceOutliner", "WINDOW"),
                 ("SpaceDopeSheetEditor", "WINDOW"))


def count_draws():
    """Record when each region of the window redraws (a POST_PIXEL draw handler per space
    and region type; the sidebar and the status bar are where the bake's progress shows):
    which redraws a bake causes, and when."""
    for space_name, region in DRAWN_REGIONS:
        space = getattr(bpy.types, space_name, None)
        if space is None:  # (not every Blender has every space type)
            continue
        name = space_name if region == "WINDOW" else f"{space_name} {region}"
        try:
            space.draw_handler_add(lambda name=name: draws.append((time.perf_counter(), name)),
                                   (), region, "POST_PIXEL")
        except (TypeError, ValueError):  # a region type this space has not
            continue
    # the status bar has no space type of its own: its header's draw is wrapped (Blender
    # looks a draw method up on the class at each draw)
    header = bpy.types.STATUSBAR_HT_header
    drawn = header.draw

    def draw(self, context):
        draws.append((time.perf_counter(), "status bar"))
        drawn(self, context)

    header.draw = draw


def show_sidebars():
    """Open the 3D viewport's sidebar, where the Bake button is (the bake redraws it with its
    progress; closed, it costs nothing)."""
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.spaces.active.show_region_ui = True


def draws_between(start, end):
    return [(round(t - start, 3), name) for t, name in draws if start <= t <= end]


SETTLE_S = 2.0  # no redraw for this long: the viewport has finished redrawing


def settled():
    """Wait (a generator of the session) until the window has stopped redrawing. The
    viewport's anti-aliasing draws several samples after any change, each a full redraw
    (about a second under a software GL): a bake started before they end shares the CPU
    with them in the modal case, and a blocking bake only postpones them."""
    begun = time.perf_counter()
    while time.perf_counter() - begun < 60:
        last = max((t for t, _ in draws), default=begun)
        if time.perf_counter() - max(last, begun) >= SETTLE_S:
            return
        yield 0.1


def on_return(module, name, record):
    """Wrap ``module.name`` so that ``record(begun)`` runs when a call of it returns or
    raises (``begun``: its perf_counter at the call)."""
    inner = getattr(module, name)

    def timed(*args, **kwargs):
        begun = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            record(begun)

    setattr(module, name, timed)


written = []  # when each modal bake's write ended: (wall, process CPU, main thread CPU)


def timed_writes(ops_bake):
    """Record when the modal bake's write ends, and the CPU spent by then: the bake's time
    and CPU are from the click to its output written, as the blocking bake's. The redraw of
    the result comes after both; the session's timer sees a modal bake's output only after
    that redraw (a full window under a software GL, tenths of a CPU second), which the
    blocking bake's figures do not hold either."""
    on_return(ops_bake, "write_job", lambda begun: written.append(
        (time.perf_counter(), time.process_time(), time.thread_time(),
         time.perf_counter() - begun)))


reads = []  # how long each modal bake's read and check (its first timer tick) held the window


def timed_reads(ops_bake):
    """Record how long the modal bake's read and check of the meshes takes: it runs on the
    main thread at the bake's first timer tick, after the redraw that shows the click."""
    on_return(ops_bake, "prepare_job", lambda begun: reads.append(time.perf_counter() - begun))


def bake_workers():
    return [t for t in threading.enumerate() if t.name == "intrinsic_morph bake"]


def window_redraw(iterations=3):
    """(wall s, process CPU s) of one full redraw of the window (every region, swapped),
    the mean of ``iterations``: what the window costs Blender to draw here."""
    with ui_context():
        started, cpu = time.perf_counter(), time.process_time()
        bpy.ops.wm.redraw_timer(type="DRAW_WIN_SWAP", iterations=iterations)
        return ((time.perf_counter() - started) / iterations,
                (time.process_time() - cpu) / iterations)


def session():
    ops_bake = sys.modules[f"bl_ext.{batch_bake.REPO_MODULE}.intrinsic_morph.blender.ops_bake"]
    timed_worker_runs(ops_bake)
    shipped_poll = ops_bake.POLL_INTERVAL, ops_bake.POLL_INTERVAL_MAX
    shipped_read = ops_bake.READ_IN_INVOKE_VERTICES
    shipped_due = ops_bake._ProgressPacing.due
    timed_writes(ops_bake)
    timed_reads(ops_bake)
    for obj in list(bpy.data.objects):  # the baseline: a redraw of the empty window
        bpy.data.objects.remove(obj)
    yield 0.5
    empty_redraw = window_redraw()
    for cells, count in CASES:
        (source, target), _ = rolled_grid_pair(cells)
        yield 0.5
        row = {"vertices": len(source.data.vertices), "frames": count + 2, "repeat": REPEAT}
        row["window_redraw_s"], row["window_redraw_cpu_s"] = window_redraw()
        times = {"blocking": []}
        gaps_of = {}
        cpu_of = {"blocking": []}  # CPU seconds of the whole process and of its main thread
        seen_cpu_of = {}  # a modal bake's process CPU until the session saw its output
        main_blocks_of = {}  # how long a modal bake's invoke and its write held the window
        main_cpu_of = {"blocking": []}
        workers_of = {}
        threads_of = {}
        draws_of = {}
        during_of = {}  # redraws from the click to the output written (before the result's)
        for _ in range(REPEAT):
            yield from settled()
            with ui_context():
                threads = thread_cpu()
                started, cpu, main_cpu = time.perf_counter(), time.process_time(), \
                    time.thread_time()
                sched = own_schedule()
                bpy.ops.intrinsic_morph.bake("EXEC_DEFAULT", **options(count))
                after, wall_s = own_schedule(), time.perf_counter() - started
                if sched and after:  # the main thread computes: its share as a worker's
                    queued = after["queued_s"] - sched["queued_s"]
                    main_s = time.thread_time() - main_cpu
                    workers_of.setdefault("blocking", []).append(
                        {"cpu_s": main_s, "wall_s": wall_s, "queued_s": queued,
                         "asleep_s": wall_s - main_s - queued,
                         "voluntary_switches": after["voluntary"] - sched["voluntary"],
                         "forced_switches": after["forced"] - sched["forced"]})
                threads_of.setdefault("blocking", []).append(thread_cpu_since(threads))
                times["blocking"].append(time.perf_counter() - started)
                cpu_of["blocking"].append(time.process_time() - cpu)
                main_cpu_of["blocking"].append(time.thread_time() - main_cpu)
            yield 0.5  # the redraws the blocking bake causes come after it returned
            draws_of.setdefault("blocking", []).append(draws_between(started, time.perf_counter()))
            clear()
            yield 0.5
            for name, worker, budget, poll in MODES:
                ops_bake.USE_WORKER, ops_bake.TICK_BUDGET = worker, budget
                # a fixed interval (the shipped bake's before it adapted) or the shipped range
                ops_bake.POLL_INTERVAL, ops_bake.POLL_INTERVAL_MAX = \
                    shipped_poll if poll is None else (poll, poll)
                op_class = ops_bake.INTRINSIC_MORPH_OT_bake
                if name.endswith("quiet"):
                    op_class._status = lambda self, context, text: None
                elif "_status" in vars(op_class) and not hasattr(op_class, "_loud"):
                    op_class._loud = op_class._status
                if not name.endswith("quiet") and hasattr(op_class, "_loud"):
                    op_class._status = op_class._loud
                ticks = []
                variant = VARIANT.get(name, {})
                ops_bake.READ_IN_INVOKE_VERTICES = -1 if variant.get("read_at_tick") \
                    else shipped_read
                pacing = ops_bake._ProgressPacing
                pacing.due = (lambda self, now, left: shipped_due(self, now, float("inf"))) \
                    if variant.get("every_update") else shipped_due
                heartbeat = variant.get("heartbeat", HEARTBEAT_S)
                yield from settled()
                switch = sys.getswitchinterval()
                sys.setswitchinterval(variant.get("switch", switch))
                threads = thread_cpu()
                with ui_context():
                    started, cpu, main_cpu = time.perf_counter(), time.process_time(), \
                        time.thread_time()
                    bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT", **options(count))
                    invoked_s = time.perf_counter() - started
                reads.clear()
                workers = bake_workers()  # (started at the first tick, after the read)
                trace, last = [], None
                while source.data.shape_keys is None and time.perf_counter() - started < 900:
                    workers = workers or bake_workers()
                    ticks.append(time.perf_counter())
                    state = (ops_bake.progress_state.get("phase"),
                             ops_bake.progress_state.get("done"))
                    if state != last:
                        trace.append((round(ticks[-1] - started, 3), *state))
                        last = state
                    yield heartbeat
                sys.setswitchinterval(switch)
                row.setdefault("trace", {}).setdefault(name, trace)
                done = time.perf_counter()
                written_at, written_cpu, written_main_cpu, write_s = written[-1]
                main_blocks_of.setdefault(name, []).append(
                    {"invoke_s": round(invoked_s, 3),
                     "read_s": round(reads[0], 3) if reads else None,
                     "write_s": round(write_s, 3)})
                times.setdefault(name, []).append(written_at - started)
                cpu_of.setdefault(name, []).append(written_cpu - cpu)
                main_cpu_of.setdefault(name, []).append(written_main_cpu - main_cpu)
                seen_cpu_of.setdefault(name, []).append(time.process_time() - cpu)
                threads_of.setdefault(name, []).append(thread_cpu_since(threads))
                yield 0.5
                draws_of.setdefault(name, []).append(draws_between(started, time.perf_counter()))
                during_of.setdefault(name, []).append(len(draws_between(started, written_at)))
                if workers:
                    workers[0].join(5)
                    timing = dict(getattr(workers[0], "timing", {}))
                    if "ended_at" in timing:
                        timing["ended_after_s"] = timing.pop("ended_at") - started
                    workers_of.setdefault(name, []).append(timing)
                gaps_of.setdefault(name, []).append(
                    float(np.diff([started] + ticks + [done]).max()))
                clear()
                yield 0.5
        row["times_s"] = times
        row["max_gap_s"] = gaps_of
        row["cpu_s"], row["main_cpu_s"], row["worker"] = cpu_of, main_cpu_of, workers_of
        row["seen_cpu_s"], row["main_blocks"] = seen_cpu_of, main_blocks_of
        row["empty_redraw_s"], row["empty_redraw_cpu_s"] = empty_redraw
        row["thread_cpu_s"], row["draws"] = threads_of, draws_of
        row["draws_during"] = during_of
        result["rows"].append(row)
        save()


def save():
    save_json(result, RESULT)


def start():
    bpy.context.preferences.use_preferences_save = False  # the temp repo must not stay
    batch_bake.enable_extension(False)
    count_draws()
    if os.environ.get("INTRINSIC_MORPH_BENCH_SIDEBAR"):
        show_sidebars()
    return session()


run_steps(start, result, RESULT)
