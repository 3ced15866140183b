"""Blender side of bench_gui_bake.py: run inside a real Blender window (not -b).

``blender --python tests/bench/gui_bake_session.py -- RESULT.json CELLS,COUNT [...]``
enables the add-on from the source tree, then from timers, for each grid size: the blocking
bake (EXEC), and the modal bake (INVOKE, as the Bake button runs it) in each mode (worker
thread; main thread in ticks of a time budget), REPEAT rounds interleaved, while a 20 ms
timer of this script records when it gets to run (the longest gap is the longest time the
window did not answer). Writes RESULT.json and quits.
"""

import os
import sys
import time

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path[:0] = [os.path.join(ROOT, "scripts"), os.path.join(ROOT, "tests", "blender")]
import batch_bake  # noqa: E402
from gui_timers import rolled_grid_pair, run_steps, save_json, ui_context  # noqa: E402

ARGS = sys.argv[sys.argv.index("--") + 1:]
RESULT = ARGS[0]
CASES = [tuple(int(x) for x in a.split(",")) for a in ARGS[1:]]
# (name, USE_WORKER, TICK_BUDGET); "tick 0" is one frame a tick (the first modal bake)
MODES = (("tick 0.15", False, 0.15), ("worker", True, 0.15), ("tick 0", False, 0.0))
if os.environ.get("INTRINSIC_MORPH_BENCH_QUIET"):  # diagnosis: no status text, no redraws
    MODES = MODES + (("worker quiet", True, 0.15), ("tick 0.15 quiet", False, 0.15))
REPEAT = int(os.environ.get("INTRINSIC_MORPH_BENCH_REPEAT", "2"))
result = {"version": bpy.app.version_string, "rows": []}


def options(count):
    return dict(count=count, frame_start=1, frame_end=count + 2, output="SHAPE_KEYS",
                method="MSI")


def clear():
    with ui_context():
        bpy.ops.intrinsic_morph.clear()


def session():
    ops_bake = sys.modules[f"bl_ext.{batch_bake.REPO_MODULE}.intrinsic_morph.blender.ops_bake"]
    for cells, count in CASES:
        (source, target), _ = rolled_grid_pair(cells)
        yield 0.5
        row = {"vertices": len(source.data.vertices), "frames": count + 2, "repeat": REPEAT}
        with ui_context():  # what one full redraw of the window costs here
            started = time.perf_counter()
            bpy.ops.wm.redraw_timer(type="DRAW_WIN_SWAP", iterations=3)
            row["window_redraw_s"] = (time.perf_counter() - started) / 3
        times = {"blocking": []}
        gaps_of = {}
        for _ in range(REPEAT):
            with ui_context():
                started = time.perf_counter()
                bpy.ops.intrinsic_morph.bake("EXEC_DEFAULT", **options(count))
                times["blocking"].append(time.perf_counter() - started)
            clear()
            yield 0.5
            for name, worker, budget in MODES:
                ops_bake.USE_WORKER, ops_bake.TICK_BUDGET = worker, budget
                op_class = ops_bake.INTRINSIC_MORPH_OT_bake
                if name.endswith("quiet"):
                    op_class._status = lambda self, context, text: None
                elif "_status" in vars(op_class) and not hasattr(op_class, "_loud"):
                    op_class._loud = op_class._status
                if not name.endswith("quiet") and hasattr(op_class, "_loud"):
                    op_class._status = op_class._loud
                ticks = []
                with ui_context():
                    started = time.perf_counter()
                    bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT", **options(count))
                trace, last = [], None
                while source.data.shape_keys is None and time.perf_counter() - started < 900:
                    ticks.append(time.perf_counter())
                    state = (ops_bake.progress_state.get("phase"),
                             ops_bake.progress_state.get("done"))
                    if state != last:
                        trace.append((round(ticks[-1] - started, 3), *state))
                        last = state
                    yield 0.02
                row.setdefault("trace", {}).setdefault(name, trace)
                done = time.perf_counter()
                times.setdefault(name, []).append(done - started)
                gaps_of.setdefault(name, []).append(
                    float(np.diff([started] + ticks + [done]).max()))
                clear()
                yield 0.5
        row["times_s"] = times
        row["max_gap_s"] = gaps_of
        result["rows"].append(row)
        save()


def save():
    save_json(result, RESULT)


def start():
    bpy.context.preferences.use_preferences_save = False  # the temp repo must not stay
    batch_bake.enable_extension(False)
    return session()


run_steps(start, result, RESULT)
