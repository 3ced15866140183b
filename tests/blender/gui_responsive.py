"""GUI scenarios of tier 3 about responsiveness, run inside a real Blender window under X.

``blender --python gui_responsive.py -- SCENARIO RESULT.json CELLS`` (gui_responsive.sh)
builds a (CELLS + 1)^2 grid and a copy rolled into a half cylinder, runs one scenario from
timers, records what it sees in RESULT.json and quits; the assertions are made in
tests/blender/test_gui_responsive.py. A 20 ms timer of this script records when it gets to
run: the longest wait is the longest time the window did not answer (reported, not
asserted: timing belongs to the benchmarks).

Scenarios: ``esc_prepare`` (the Bake button, then Esc sent by xdotool while the worker still
prepares the engine), ``preview`` (Live Preview on the big mesh: start, a drag of slider
steps, the exact in-between once the slider rests, compared with core.MeshBlender).
"""

import hashlib
import os
import subprocess
import sys
import threading
import time

import bpy
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gui_timers import (  # noqa: E402
    rolled_grid_pair,
    run_steps,
    save_json,
    thread_cpu,
    ui_context,
    view3d,
)

SCENARIO, RESULT, CELLS = sys.argv[sys.argv.index("--") + 1:][:3]
CELLS = int(CELLS)
PACKAGE = "bl_ext.user_default.intrinsic_morph"
result = {"scenario": SCENARIO, "version": bpy.app.version_string, "steps": []}
beats = []  # times the 20 ms heartbeat timer ran


def world(obj):
    flat = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", flat)
    m = np.array(obj.matrix_world)
    return flat.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def scene_state():
    """Objects, their data, shape keys, visibility and positions: what a bake may change."""
    out = {}
    for obj in bpy.data.objects:
        entry = {"data": obj.data.name if obj.data else None, "hidden": obj.hide_get(),
                 "props": sorted(obj.keys())}
        if obj.type == "MESH":
            flat = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
            obj.data.vertices.foreach_get("co", flat)
            entry["positions"] = hashlib.sha1(flat.tobytes()).hexdigest()
            entry["keys"] = (None if obj.data.shape_keys is None
                             else [k.name for k in obj.data.shape_keys.key_blocks])
        out[obj.name] = entry
    return {"objects": out, "meshes": sorted(m.name for m in bpy.data.meshes)}


def record(name, **extra):
    result["steps"].append(dict(extra, name=name, state=scene_state()))
    save_json(result, RESULT)



def modal_running():
    ops = getattr(bpy.context.window_manager.windows[0], "modal_operators", None)
    return None if ops is None else [op.bl_idname for op in ops]


def bake_workers():
    return [t for t in threading.enumerate() if t.name == "intrinsic_morph bake"]


def press_escape():
    window, area, _ = view3d()
    x = window.x + area.x + area.width // 2
    y = window.y + window.height - (area.y + area.height // 2)
    subprocess.run(["xdotool", "mousemove", str(x), str(y), "key", "Escape"],
                   check=True, timeout=10)


def longest_wait(since, until):
    times = [since] + [b for b in beats if since <= b <= until] + [until]
    return float(np.diff(times).max())


view_draws = []  # when the 3D viewport redrew


def settled(quiet_s=2.0, at_most_s=90.0):
    """Wait (a scenario's generator) until the viewport has stopped redrawing, as it has when
    a user clicks: after a change it draws several anti-aliasing samples, each a full redraw
    (seconds at 10^5 vertices under a software GL), and events wait for a redraw in flight."""
    begun = time.perf_counter()
    while time.perf_counter() - begun < at_most_s:
        last = max(view_draws[-1] if view_draws else begun, begun)
        if time.perf_counter() - last >= quiet_s:
            return time.perf_counter() - begun
        yield 0.1
    return time.perf_counter() - begun


def bake_endings(ops_bake):
    """Record when the modal bake ends (its ``_finish``): the end itself, not when this
    script's next timer gets to see it (that waits for the redraws the end causes)."""
    ended = []
    operator = ops_bake.INTRINSIC_MORPH_OT_bake
    finish = operator._finish

    def recorded(self, context):
        ended.append(time.perf_counter())
        return finish(self, context)

    operator._finish = recorded
    return ended


def scenario_esc_prepare():
    (source, _), _ = rolled_grid_pair(CELLS)
    bpy.types.SpaceView3D.draw_handler_add(lambda: view_draws.append(time.perf_counter()), (),
                                           "WINDOW", "POST_PIXEL")
    yield 0.5
    with ui_context():  # what one full redraw of this window costs (Esc waits for a redraw)
        begun = time.perf_counter()
        bpy.ops.wm.redraw_timer(type="DRAW_WIN_SWAP", iterations=1)
        redraw_s = time.perf_counter() - begun
    settle_s = yield from settled()
    record("before", vertices=len(source.data.vertices), window_redraw_s=redraw_s,
           settle_s=settle_s)
    ops_bake = sys.modules[PACKAGE + ".blender.ops_bake"]
    endings = bake_endings(ops_bake)
    started = time.perf_counter()
    with ui_context():
        returned = sorted(bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT", count=10,
                                                       output="SHAPE_KEYS"))
    invoked = time.perf_counter()
    record("invoke", returned=returned, invoke_s=invoked - started,
           progress=dict(ops_bake.progress_state), workers=len(bake_workers()))
    while not bake_workers() and time.perf_counter() - invoked < 60:  # the read, a tick on
        yield 0.02
    workers = bake_workers()
    record("preparing", progress=dict(ops_bake.progress_state), workers=len(workers),
           read_s=time.perf_counter() - invoked)
    yield 0.3
    worker = workers[0] if workers else None
    preparing = worker is not None and worker.is_alive() and worker.job.blender is None
    press_escape()
    pressed = time.perf_counter()
    while "INTRINSIC_MORPH_OT_bake" in (modal_running() or []) and \
            time.perf_counter() - pressed < 60:
        yield 0.02
    ended = time.perf_counter()
    # Whether the worker was still preparing when the modal bake had already ended.
    still_preparing = worker is not None and worker.is_alive() and worker.job.blender is None
    record("after esc", modal=modal_running(), preparing_at_esc=preparing,
           still_preparing_after=still_preparing,
           esc_to_end_s=(endings[0] - pressed) if endings else None,
           esc_to_seen_s=ended - pressed,
           draws_after_esc=sum(pressed <= t <= ended for t in view_draws),
           progress=dict(ops_bake.progress_state))
    while worker is not None and worker.is_alive() and time.perf_counter() - ended < 120:
        yield 0.2
    yield 0.5  # a write after the worker ended would show now
    record("worker ended", alive=worker is not None and worker.is_alive(),
           modal=modal_running(), longest_wait_s=longest_wait(started, time.perf_counter()))


def traced_preview(ops_preview, events):
    """Record in ``events`` ((seconds, what, detail) tuples) what the live preview does: the
    worker's requests, the solves it starts and stores (with the worker thread's CPU), the
    main thread's writes (with their duration): where the time from the slider's rest to the
    exact shape goes."""
    worker_class = ops_preview.PreviewWorker
    next_time, store, request = (worker_class._next_time, worker_class._store,
                                 worker_class.request)

    def cpu():
        return round(time.thread_time(), 3)

    def traced_next_time(self):
        t = next_time(self)
        events.append((time.perf_counter(), "solve", t, cpu()))
        return t

    def traced_store(self, t, positions):
        events.append((time.perf_counter(), "stored", t, cpu()))
        return store(self, t, positions)

    def traced_request(self, t):
        events.append((time.perf_counter(), "request", float(t), None))
        return request(self, t)

    worker_class._next_time, worker_class._store = traced_next_time, traced_store
    worker_class.request = traced_request
    write = ops_preview._write

    def traced_write(obj, entry, world):
        begun = time.perf_counter()
        write(obj, entry, world)
        events.append((begun, "write", round(time.perf_counter() - begun, 3), None))

    ops_preview._write = traced_write


def scenario_preview():
    (source, target), quads = rolled_grid_pair(CELLS)
    bpy.types.SpaceView3D.draw_handler_add(lambda: view_draws.append(time.perf_counter()), (),
                                           "WINDOW", "POST_PIXEL")
    events = []
    yield 0.5
    settings = bpy.context.scene.intrinsic_morph
    ops_preview = sys.modules[PACKAGE + ".blender.ops_preview"]
    traced_preview(ops_preview, events)
    core = sys.modules.get(PACKAGE + ".core") or __import__(PACKAGE + ".core",
                                                              fromlist=["MeshBlender"])
    v0, v1 = world(source), world(target)
    settings.preview_t = 0.5
    record("before", vertices=len(v0), method=settings.method)
    started = time.perf_counter()
    with ui_context():
        returned = sorted(bpy.ops.intrinsic_morph.preview("EXEC_DEFAULT", True, action="START"))
    start_s = time.perf_counter() - started
    record("started", returned=returned, start_s=start_s,
           status=ops_preview.preview_status(bpy.context.scene))
    steps = []
    drag_started = time.perf_counter()
    for t in np.linspace(0.1, 0.9, 17):
        begun = time.perf_counter()
        settings.preview_t = float(t)  # as the slider sets it: the property's update runs
        took = time.perf_counter() - begun
        shown = world(ops_preview.preview_object(bpy.context.scene))
        steps.append({"t": float(settings.preview_t), "step_s": took,
                      "status": ops_preview.preview_status(bpy.context.scene),
                      "from_source": float(np.abs(shown - v0).max()),
                      "from_target": float(np.abs(shown - v1).max())})
        yield 0.05
    rested = time.perf_counter()
    cpu_at_rest = thread_cpu()
    while ops_preview.preview_status(bpy.context.scene) != "exact" and \
            time.perf_counter() - rested < 300:
        yield 0.05
    exact_after_s = time.perf_counter() - rested
    cpu_after = thread_cpu()
    result["rest_cpu_s"] = {name: round(cpu_after[name] - cpu_at_rest.get(name, 0.0), 2)
                            for name in cpu_after if cpu_after[name] > cpu_at_rest.get(name, 0)}
    result["trace"] = [(round(when - rested, 3), what, detail, cpu)
                       for when, what, detail, cpu in events if when >= drag_started]
    result["view_draws_after_rest"] = [round(t - rested, 3) for t in view_draws if t >= rested]
    # The exact shape's arrival: the worker stored the rested t, then the main thread wrote
    # it (the scenario itself sees the status only after the redraw that follows).
    final_t = float(settings.preview_t)
    stored = next((when for when, what, detail, _ in events
                   if what == "stored" and detail == final_t and when >= rested), None)
    written = next((when for when, what, _, _ in events
                    if what == "write" and stored is not None and when >= stored), None)
    result["exact_stored_after_s"] = None if stored is None else stored - rested
    result["exact_written_after_s"] = None if written is None else written - rested
    result["view_draws_in_drag"] = [round(t - rested, 3) for t in view_draws
                                    if drag_started <= t < rested]
    shown = world(ops_preview.preview_object(bpy.context.scene))
    faces = quads.tolist()
    expected = core.MeshBlender(v0, v1, faces).at(float(settings.preview_t))
    result["drag"] = steps
    record("rested", status=ops_preview.preview_status(bpy.context.scene),
           exact_after_s=exact_after_s, t=float(settings.preview_t),
           max_error=float(np.abs(shown - expected).max()),
           scale=float(np.abs(expected).max()),
           longest_wait_s=longest_wait(drag_started, rested))
    with ui_context():
        returned = sorted(bpy.ops.intrinsic_morph.preview("EXEC_DEFAULT", True, action="STOP"))
    yield 0.3
    record("stopped", returned=returned)


SCENARIOS = {"esc_prepare": scenario_esc_prepare, "preview": scenario_preview}


def heartbeat():
    beats.append(time.perf_counter())
    return 0.02


def start():
    bpy.app.timers.register(heartbeat)
    return SCENARIOS[SCENARIO]()


run_steps(start, result, RESULT)
