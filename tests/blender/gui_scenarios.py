"""GUI scenarios of tier 3, run inside a real Blender window under X (not -b).

``blender [scene.blend] --python gui_scenarios.py -- SCENARIO RESULT.json`` runs one scenario
from timers once the window is up, as a user's clicks would (operators with the 3D view's
context, undo pushed as a button push does), records what it sees in RESULT.json and quits.
The test (tests/blender/test_gui_operators.py) reads the JSON and makes the assertions.

Scenarios: ``undo`` (bake, undo, redo; clear, undo, redo), ``modal`` (an INVOKE bake cancelled
with Esc sent by xdotool, then one run to the end), ``preview`` (toggle, set t, compare with
core.blend_mesh, stop), ``report`` (bake, show the Morph tab, report the panel's position
for a screenshot; the caller takes it and ends Blender), ``undo_preview`` (preview, t, stop,
bake, undo; screenshots), ``edit_pair`` (Tab on the pair, the source made active as a click
does, Tab back, bake), ``pick`` (the anchor picker: a real click by xdotool on a vertex of the
source; screenshots), ``keys``
(the panel drawn with the Shape keys and Object list sources; a bake through shape keys,
undone and redone), ``panel_states`` (warnings wrapped at the sidebar's width, measured in
the UI font, and the progress of a modal bake in the panel, both screenshot), ``redo`` (F9
after the Bake button: In-betweens changed in the redo panel by Ctrl+C / Ctrl+V over its
field, then the sidebar and the next bake), ``eyedropper`` (E over the Target field, a click
on a third object in the viewport; the selection is left alone), ``first_feedback`` (the Bake
button and Live Preview: what the panel draws before the meshes are read, screenshots; Esc
while the preview's engine is prepared), ``cancel`` (Blender ending our running modals: a
file loaded, File > New, while the Bake button's bake computes and while Live Preview starts,
each after a save mid-way, then the same two in a second window that is closed).
"""

import hashlib
import os
import subprocess
import sys
import time
import traceback

import bpy
import numpy as np
from mathutils import Vector

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gui_timers import run_steps, save_json, ui_context, view3d  # noqa: E402

SCENARIO, RESULT = sys.argv[sys.argv.index("--") + 1:][:2]
PACKAGE = "bl_ext.user_default.intrinsic_morph"
result = {"scenario": SCENARIO, "version": bpy.app.version_string, "steps": []}


def save():
    save_json(result, RESULT)


def positions_digest(mesh):
    flat = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", flat)
    return hashlib.sha1(flat.tobytes()).hexdigest()


def scene_state():
    """What undo must restore: objects, meshes, shape keys (names, values, positions),
    their animation, modifiers, materials, custom properties."""
    objects = {}
    for obj in bpy.data.objects:
        entry = {"type": obj.type, "data": obj.data.name if obj.data else None,
                 "modifiers": [m.name for m in obj.modifiers],
                 "materials": [s.material.name if s.material else None
                               for s in obj.material_slots],
                 "props": sorted(obj.keys())}
        if obj.type == "MESH":
            mesh = obj.data
            entry["positions"] = positions_digest(mesh)
            keys = mesh.shape_keys
            entry["keys"] = None if keys is None else [
                [k.name, round(k.value, 6), hashlib.sha1(
                    np.array([p.co[:] for p in k.data], dtype=np.float32).tobytes()).hexdigest()]
                for k in keys.key_blocks]
            action = keys.animation_data.action if keys and keys.animation_data else None
            entry["key_fcurves"] = None if action is None else sorted(
                f.data_path for f in action.fcurves)
            entry["key_props"] = None if keys is None else sorted(keys.keys())
        objects[obj.name] = entry
    return {"objects": objects, "meshes": sorted(m.name for m in bpy.data.meshes),
            "collections": sorted(c.name for c in bpy.data.collections)}


def record(name, **extra):
    result["steps"].append(dict(extra, name=name, state=scene_state()))
    save()


def select_pair(source, target):
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in (source, target))
    bpy.context.view_layer.objects.active = target


def push_undo(message):
    with ui_context():
        bpy.ops.ed.undo_push(message=message)


def run_op(op, *args, **kwargs):
    """An operator as a button runs it: the 3D view's context, undo pushed (undo=True)."""
    with ui_context():
        return sorted(op("EXEC_DEFAULT", True, *args, **kwargs))


def scenario_undo():
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    # The user's own data, which undo and redo must keep: a material and a modifier.
    material = bpy.data.materials.new("User material")
    source.data.materials.append(material)
    source.modifiers.new("User bevel", "BEVEL")
    source["user_note"] = "mine"
    select_pair(source, target)
    push_undo("user edits")
    yield 0.2
    record("before")
    record("bake", returned=run_op(bpy.ops.intrinsic_morph.bake, count=3,
                                   frame_start=1, frame_end=9, output="SHAPE_KEYS"))
    yield from undo_then_redo("bake")
    select_pair(bpy.data.objects["Source"], bpy.data.objects["Target"])
    record("clear", returned=run_op(bpy.ops.intrinsic_morph.clear))
    yield from undo_then_redo("clear")


def undo_then_redo(label):
    """Undo, record "<label> undone", redo, record "<label> redone" (a timer step apart)."""
    yield 0.2
    for op, state in ((bpy.ops.ed.undo, "undone"), (bpy.ops.ed.redo, "redone")):
        with ui_context():
            op()
        yield 0.2
        record(f"{label} {state}")


def make_grid_pair(cells):
    """A (cells+1)^2 grid and a copy rolled into a half cylinder: big enough to take seconds."""
    bpy.ops.object.select_all(action="DESELECT")
    with ui_context():
        bpy.ops.mesh.primitive_grid_add(x_subdivisions=cells, y_subdivisions=cells, size=4)
    source = bpy.context.active_object
    source.name = "Source"
    target = source.copy()
    target.data = source.data.copy()
    target.name = "Target"
    bpy.context.scene.collection.objects.link(target)
    flat = np.empty(len(source.data.vertices) * 3)
    source.data.vertices.foreach_get("co", flat)
    co = flat.reshape(-1, 3)
    angle = (co[:, 0] + 2.0) / 4.0 * np.pi
    radius = 4.0 / np.pi
    rolled = np.column_stack((radius * np.sin(angle), co[:, 1], radius * (1 - np.cos(angle))))
    target.data.vertices.foreach_set("co", rolled.ravel())
    target.data.update()
    target.location.x = 6.0
    select_pair(source, target)
    return source, target


def modal_running():
    window = bpy.context.window_manager.windows[0]
    ops = getattr(window, "modal_operators", None)
    return None if ops is None else [op.bl_idname for op in ops]


def screenshot(path):
    subprocess.run(["import", "-window", "root", "-depth", "8", path], check=True, timeout=30)


def status_bar(ppm):
    """The bottom 26 rows of an 8-bit P6 screenshot (the status bar) as floats."""
    data = open(ppm, "rb").read()
    magic, width, height, _maxval, pixels = data.split(maxsplit=4)
    assert magic == b"P6", ppm
    image = np.frombuffer(pixels, np.uint8, int(width) * int(height) * 3)
    return image.reshape(int(height), int(width), 3)[-26:].astype(np.float64)


def start_modal(count):
    with ui_context():
        return sorted(bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT", count=count,
                                                   frame_start=1, frame_end=count + 1,
                                                   output="SHAPE_KEYS"))


def scenario_modal():
    out_dir = os.path.dirname(RESULT)
    count = 60  # in-betweens: a few seconds of computing on a 61 x 61 grid
    make_grid_pair(60)
    push_undo("pair made")
    yield 0.5
    screenshot(os.path.join(out_dir, "before.ppm"))
    record("before", vertices=len(bpy.data.objects["Source"].data.vertices))
    started = time.perf_counter()
    ops_bake = sys.modules[PACKAGE + ".blender.ops_bake"]
    record("invoke", returned=start_modal(count),
           phase_after_invoke=ops_bake.progress_state.get("phase"),
           read_in_invoke_vertices=ops_bake.READ_IN_INVOKE_VERTICES)
    # Wait (a loaded machine may be slow to draw) until the status bar shows the progress.
    status_before = status_bar(os.path.join(out_dir, "before.ppm"))
    for tries in range(40):  # noqa: B007 (read after the loop)
        yield 0.25
        screenshot(os.path.join(out_dir, "running.ppm"))
        if np.abs(status_bar(os.path.join(out_dir, "running.ppm")) - status_before).mean() > 1:
            break
    record("running", modal=modal_running(), tries=tries + 1,
           progress=dict(ops_bake.progress_state))
    window, area, _ = view3d()
    x = window.x + area.x + area.width // 2
    y = window.y + window.height - (area.y + area.height // 2)
    subprocess.run(["xdotool", "mousemove", str(x), str(y), "key", "Escape"],
                   check=True, timeout=10)
    esc_after = time.perf_counter() - started
    yield 0.5
    record("after esc", modal=modal_running(), esc_after=esc_after)
    # Wait as long as a full bake needs (until it has written, or ended without writing),
    # so a bake that ignored Esc would show by now; on a loaded machine that takes longer
    # than on a quiet one, so no fixed time, only the scenario's own limit.
    started = time.perf_counter()
    record("invoke again", returned=start_modal(count))
    while bpy.data.objects["Source"].data.shape_keys is None:
        running = modal_running()  # (None: this Blender cannot tell; wait for the keys)
        if running is not None and "INTRINSIC_MORPH_OT_bake" not in running:
            break  # ended without writing: the assertions below say so
        if time.perf_counter() - started > 120:
            break
        yield 0.1
    finished_after = time.perf_counter() - started
    yield 0.3
    record("completed", modal=modal_running(), finished_after=finished_after,
           report=bpy.context.scene.intrinsic_morph.report)


def preview_objects():
    return sorted(o.name for o in bpy.data.objects if "intrinsic_morph_preview" in o)


def scenario_preview():
    import importlib

    core = importlib.import_module(PACKAGE + ".core")
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    select_pair(source, target)
    settings = bpy.context.scene.intrinsic_morph
    options = {k: getattr(settings, k) for k in
               ("method", "closure", "blend", "anchor", "anchor_vertex", "anchor_index",
                "use_evaluated")}
    yield 0.2
    record("before", options=options, start_t=settings.preview_t)
    record("toggle on", returned=run_op(bpy.ops.intrinsic_morph.preview, action="TOGGLE"),
           preview=preview_objects(), active=settings.preview_active)
    yield 0.2

    def world(obj):
        co = np.array([v.co[:] for v in obj.data.vertices], dtype=np.float64)
        m = np.array(obj.matrix_world)
        return co @ m[:3, :3].T + m[:3, 3]

    faces = [list(p.vertices) for p in source.data.polygons]
    v0, v1 = world(source), world(target)
    # The closure solve warm-starts from the previous t (solver tolerance): an engine asked
    # for the same t's in the same order as the slider must give the very same positions.
    replay = core.MeshBlender(v0, v1, faces, method="msi", closure=True, blend="linear",
                              anchor="interpolate", anchor_index=0)
    replay.at(settings.preview_t)
    checks = []
    for t in (0.3, 0.75, 0.0, 1.0):
        settings.preview_t = t  # as the slider sets it: the property's update runs
        yield 0.1
        ops_preview = sys.modules[PACKAGE + ".blender.ops_preview"]
        waited = time.perf_counter()  # the exact in-between comes from the preview's worker
        while ops_preview.preview_status(bpy.context.scene) != "exact" and \
                time.perf_counter() - waited < 30:
            yield 0.1
        shown = world(bpy.data.objects[preview_objects()[0]])
        expected = core.blend_mesh(v0, v1, faces, t, method="msi", closure=True,
                                   blend="linear", anchor="interpolate", anchor_index=0)
        checks.append({"t": t, "max_error": float(np.abs(shown - expected).max()),
                       "replay_error": float(np.abs(shown - replay.at(t)).max()),
                       "scale": float(np.abs(expected).max()),
                       "moved_from_source": float(np.abs(shown - v0).max())})
    result["checks"] = checks
    record("toggled t")
    record("toggle off", returned=run_op(bpy.ops.intrinsic_morph.preview, action="TOGGLE"),
           preview=preview_objects(), active=settings.preview_active)


def scenario_report():
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    select_pair(source, target)
    # gui_startup.py's timer opens the Morph tab and writes INTRINSIC_MORPH_GUI_READY.
    ready = os.environ["INTRINSIC_MORPH_GUI_READY"]
    while not os.path.isfile(ready) and not os.path.isfile(ready + ".failed"):
        yield 0.2
    result["ready"] = os.path.isfile(ready)
    yield 1.0
    screenshot(os.path.join(os.path.dirname(RESULT), "before.ppm"))  # the panel, no report
    record("bake", returned=run_op(bpy.ops.intrinsic_morph.bake, output="SHAPE_KEYS"),
           report=bpy.context.scene.intrinsic_morph.report)
    yield 1.0  # a redraw with the report
    # The panel is taller than the window: scroll the sidebar to its end, where the report
    # is, as a user's mouse wheel does.
    window, area, _ = view3d()
    sidebar = next(r for r in area.regions if r.type == "UI")
    x = window.x + sidebar.x + sidebar.width // 2
    y = window.y + window.height - (sidebar.y + sidebar.height // 2)
    subprocess.run(["xdotool", "mousemove", str(x), str(y), "click", "--repeat", "15",
                    "--delay", "50", "5"], check=True, timeout=30)
    yield 1.5
    result["finished"] = True
    save()
    return  # the caller takes the screenshot and ends Blender


def viewport_xywh():
    """The 3D viewport's drawing left of its sidebar, in screen pixels from the top left
    ([x, y, width, height]: the sidebar overlaps the main region)."""
    window, area, region = view3d()
    sidebar = next((r for r in area.regions if r.type == "UI" and r.width > 1), None)
    width = region.width if sidebar is None else sidebar.x - region.x
    top = window.y + window.height - (region.y + region.height)
    return [window.x + region.x, top, width, region.height]


def scenario_undo_preview():
    """Preview, drag t, stop, bake, undo; screenshots before the preview, while it shows,
    and after the undo (kept: the viewport and the panel as the undo leaves them)."""
    out_dir = os.path.dirname(RESULT)
    result["ready"] = yield from wait_for_morph_tab()
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    select_pair(source, target)
    settings = bpy.context.scene.intrinsic_morph
    settings.method = "LINEAR"
    push_undo("user setup")
    # the pointer off the tab strip, over the viewport's empty lower left
    viewport = viewport_xywh()
    subprocess.run(["xdotool", "mousemove", str(viewport[0] + 60),
                    str(viewport[1] + viewport[3] - 60)], check=True, timeout=10)
    yield 1.0
    screenshot(os.path.join(out_dir, "before_preview.ppm"))
    record("before", preview=preview_objects(), active=settings.preview_active,
           viewport_xywh=viewport)
    record("preview on", returned=run_op(bpy.ops.intrinsic_morph.preview, action="START"),
           preview=preview_objects(), active=settings.preview_active)
    yield 0.2
    settings.preview_t = 0.3
    push_undo("Preview t")  # what dragging the slider pushes
    yield 1.0
    screenshot(os.path.join(out_dir, "preview_on.ppm"))
    record("preview off", returned=run_op(bpy.ops.intrinsic_morph.preview, action="STOP"),
           preview=preview_objects(), active=settings.preview_active)
    yield 0.2
    record("bake", returned=run_op(bpy.ops.intrinsic_morph.bake, count=2, output="SHAPE_KEYS"))
    yield 0.2
    with ui_context():
        bpy.ops.ed.undo()
    yield 0.3
    settings = bpy.context.scene.intrinsic_morph
    record("bake undone", preview=preview_objects(), active=settings.preview_active,
           hidden={o.name: o.hide_get() for o in bpy.context.view_layer.objects})
    redraw_all()
    yield 1.0
    screenshot_png(out_dir, "undo_after_stop_preview")


def baked_on():
    return sorted(o.name for o in bpy.data.objects
                  if o.type == "MESH" and o.data.shape_keys is not None)


def scenario_edit_pair():
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    select_pair(source, target)
    push_undo("selected")
    yield 0.3
    with ui_context():
        bpy.ops.object.editmode_toggle()
    yield 0.3
    bpy.context.view_layer.objects.active = bpy.data.objects["Source"]  # as a click on it
    yield 0.3
    with ui_context():
        bpy.ops.object.editmode_toggle()
    yield 0.3
    record("back in object mode", active=bpy.context.view_layer.objects.active.name,
           mode=bpy.context.mode)
    record("bake", returned=run_op(bpy.ops.intrinsic_morph.bake, count=1, method="LINEAR",
                                   output="SHAPE_KEYS"), baked_on=baked_on())


def scenario_pick():
    """The anchor picker clicked on a vertex of the source (xdotool), the sidebar open on
    the Morph tab; screenshots before, while it waits for the click, and after (kept)."""
    out_dir = os.path.dirname(RESULT)
    result["ready"] = yield from wait_for_morph_tab()
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    select_pair(source, target)
    window, area, region = view3d()
    with ui_context():
        bpy.ops.view3d.view_all()
    yield 1.0
    viewport = viewport_xywh()
    rv3d = area.spaces.active.region_3d
    m = np.array(source.matrix_world)
    co = np.array([v.co[:] for v in source.data.vertices]) @ m[:3, :3].T + m[:3, 3]
    clip = np.c_[co, np.ones(len(co))] @ np.array(rv3d.perspective_matrix).T
    pixel = (clip[:, :2] / clip[:, 3:] * 0.5 + 0.5) * (region.width, region.height)
    # a vertex well apart from the others on screen, away from the region's edges
    gaps = np.linalg.norm(pixel[:, None] - pixel[None], axis=2) + np.eye(len(pixel)) * 1e9
    # (left of the sidebar, which is drawn over the region)
    inside = ((pixel > 40) & (pixel < np.array([viewport[2], region.height]) - 40)).all(1)
    score = np.where(inside, gaps.min(axis=1), -1)
    k = int(np.argmax(score))
    x = window.x + region.x + int(pixel[k, 0])
    y = window.y + window.height - (region.y + int(pixel[k, 1]))
    settings = bpy.context.scene.intrinsic_morph
    settings.anchor_index = 1 if k == 0 else 0  # so the field shows the pick
    # the pointer off the tab strip (no hover highlight in the screenshots)
    subprocess.run(["xdotool", "mousemove", str(x), str(y)], check=True, timeout=10)
    redraw_all()
    yield 1.0
    screenshot(os.path.join(out_dir, "before_pick.ppm"))
    with ui_context():
        returned = sorted(bpy.ops.intrinsic_morph.pick_anchor("INVOKE_DEFAULT"))
    yield 0.3
    subprocess.run(["xdotool", "mousemove", str(x + 1), str(y)], check=True, timeout=10)
    subprocess.run(["xdotool", "mousemove", str(x), str(y)], check=True, timeout=10)
    yield 1.0
    screenshot(os.path.join(out_dir, "picking.ppm"))  # the status bar says what to do
    subprocess.run(["xdotool", "click", "1"], check=True, timeout=10)
    yield 0.5
    settings = bpy.context.scene.intrinsic_morph
    record("picked", returned=returned, vertex=k, gap=float(score[k]),
           anchor_vertex=settings.anchor_vertex, anchor_index=settings.anchor_index,
           active=bpy.context.view_layer.objects.active.name, mode=bpy.context.mode,
           selected=sorted(o.name for o in bpy.context.selected_objects),
           viewport_xywh=viewport, clicked_xy=[x, y],
           ui_scale=bpy.context.preferences.system.ui_scale)
    redraw_all()
    yield 1.0
    screenshot_png(out_dir, "anchor_picker")


def scenario_keys():
    """The panel with the Shape keys and Object list sources drawn in the sidebar (draw
    errors recorded), then a bake through the arm's shape keys as a button runs it, undone
    and redone."""
    ready = os.environ["INTRINSIC_MORPH_GUI_READY"]
    while not os.path.isfile(ready) and not os.path.isfile(ready + ".failed"):
        yield 0.2
    result["ready"] = os.path.isfile(ready)
    cls = bpy.types.VIEW3D_PT_intrinsic_morph
    original = cls.draw
    result["draws"], result["draw_errors"] = {}, []

    def draw(self, context):
        source = context.scene.intrinsic_morph.key_source
        try:
            original(self, context)
        except Exception:
            result["draw_errors"].append(traceback.format_exc())
            raise
        result["draws"][source] = result["draws"].get(source, 0) + 1

    cls.draw = draw
    settings = bpy.context.scene.intrinsic_morph
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    for kind in ("OBJECTS", "SHAPE_KEYS"):
        settings.key_source = kind
        if kind == "OBJECTS":
            select_pair(source, target)
            with ui_context():
                bpy.ops.intrinsic_morph.keys(action="ADD")
        for window in bpy.context.window_manager.windows:
            for area in window.screen.areas:
                area.tag_redraw()
        yield 1.0
    result["list"] = [[k.object.name, k.frame] for k in settings.keys]
    rows = []
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            for region in area.regions:
                if region.type == "UI" and area.type == "VIEW_3D":
                    rows.append(region.active_panel_category)
    result["categories"] = rows
    push_undo("before the keys bake")
    yield 0.2
    record("before")
    record("bake", returned=run_op(bpy.ops.intrinsic_morph.bake, key_source="SHAPE_KEYS",
                                   count=1, output="SHAPE_KEYS"),
           report=bpy.context.scene.intrinsic_morph.report)
    yield from undo_then_redo("bake")


def wait_for_morph_tab():
    """Until gui_startup.py's timer has opened the Morph tab (a generator); whether it did."""
    ready = os.environ["INTRINSIC_MORPH_GUI_READY"]
    while not os.path.isfile(ready) and not os.path.isfile(ready + ".failed"):
        yield 0.2
    return os.path.isfile(ready)


def redraw_all():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            area.tag_redraw()


def ui_text_width(text):
    """The pixel width of ``text`` in the UI's widget font at the UI scale (blf, the font
    the labels are drawn with)."""
    import blf

    scale = bpy.context.preferences.system.ui_scale
    points = bpy.context.preferences.ui_styles[0].widget.points
    blf.size(0, points * scale)
    return blf.dimensions(0, text)[0]


def screenshot_png(out_dir, name):
    """An X screenshot as ``name``.ppm (for the test) and ``name``.png (to keep)."""
    ppm = os.path.join(out_dir, name + ".ppm")
    screenshot(ppm)
    subprocess.run(["convert", ppm, os.path.join(out_dir, name + ".png")], check=True,
                   timeout=60)


def scenario_panel_states():
    """The Morph panel at the default sidebar width with warnings (a modifier on the
    target, keys between whole frames, an earlier output): every wrapped line measured in
    the UI font; then the progress of a running modal bake in the panel, and Esc."""
    out_dir = os.path.dirname(RESULT)
    result["ready"] = yield from wait_for_morph_tab()
    panel_module = sys.modules[PACKAGE + ".blender.panel"]
    ops_bake = sys.modules[PACKAGE + ".blender.ops_bake"]
    wrapped, progress_draws = [], []
    draw_wrapped = panel_module.draw_wrapped

    def recording(layout, context, text, icon="NONE"):
        lines = panel_module.wrap(text, context.region.width,
                                  context.preferences.system.ui_scale)
        wrapped.append({"text": text, "lines": lines, "icon": icon,
                        "region_width": context.region.width})
        return draw_wrapped(layout, context, text, icon)

    panel_module.draw_wrapped = recording
    cls = bpy.types.VIEW3D_PT_intrinsic_morph
    draw = cls.draw

    def draw_recording_progress(self, context):
        draw(self, context)
        if ops_bake.progress_state:
            progress_draws.append(dict(ops_bake.progress_state))

    cls.draw = draw_recording_progress
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    select_pair(source, target)
    settings = bpy.context.scene.intrinsic_morph
    run_op(bpy.ops.intrinsic_morph.bake, method="LINEAR", count=1, output="SHAPE_KEYS")
    target.modifiers.new("Twist", "SIMPLE_DEFORM")
    settings.frame_start, settings.frame_end, settings.count = 1, 10, 100
    settings.output = "FRAMES"  # its Hide Source and Target checkbox shows
    wrapped.clear()
    redraw_all()
    yield 1.5
    _, _, sidebar = next((w, a, r) for w in bpy.context.window_manager.windows
                         for a in w.screen.areas if a.type == "VIEW_3D"
                         for r in a.regions if r.type == "UI")
    drawn = {}
    for call in wrapped:  # the last draw's calls, one per text
        drawn[call["text"]] = dict(call, widths=[ui_text_width(x) for x in call["lines"]])
    checkboxes = {name: ui_text_width(settings.bl_rna.properties[name].name)
                  for name in ("use_evaluated", "hide_keys", "keep_outputs")}
    screenshot_png(out_dir, "panel_warnings")
    record("warnings", wrapped=list(drawn.values()), checkboxes=checkboxes,
           sidebar_width=sidebar.width, ui_scale=bpy.context.preferences.system.ui_scale,
           warnings=sys.modules[PACKAGE + ".blender.bake_job"].pair_warnings(
               bpy.context, source, target,
               sys.modules[PACKAGE + ".blender.options"].options_of(settings)))
    # A bake that takes seconds: its progress in the panel.
    target.modifiers.clear()
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    settings.frame_start, settings.frame_end, settings.count = 1, 121, 119
    settings.output, settings.method = "SHAPE_KEYS", "MSI"
    make_grid_pair(60)
    with ui_context():
        bpy.ops.view3d.view_all()
    yield 1.0
    screenshot(os.path.join(out_dir, "before_bake.ppm"))
    record("before bake")
    with ui_context():
        returned = sorted(bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT"))
    begun = time.perf_counter()
    while not any(d.get("phase") == "Computing" and d.get("done") for d in progress_draws) \
            and time.perf_counter() - begun < 60 and ops_bake.progress_state:
        yield 0.1
    yield 0.3
    screenshot_png(out_dir, "bake_progress")
    drawn_progress = list(progress_draws)
    window, area, _ = view3d()
    x = window.x + area.x + area.width // 2
    y = window.y + window.height - (area.y + area.height // 2)
    subprocess.run(["xdotool", "mousemove", str(x), str(y), "key", "Escape"],
                   check=True, timeout=10)
    yield 0.5
    record("progress", returned=returned, progress_draws=drawn_progress,
           modal=modal_running(), vertices=len(bpy.data.objects["Source"].data.vertices))
    cls.draw, panel_module.draw_wrapped = draw, draw_wrapped


def clipboard_under(x, y):
    """Copy the value of the button under screen point (x, y) with Ctrl+C, as a user can
    (a generator: the copy needs an event loop turn); the clipboard's text after it."""
    bpy.context.window_manager.clipboard = "\x01nothing copied"
    subprocess.run(["xdotool", "mousemove", str(x), str(y), "key", "ctrl+c"], check=True,
                   timeout=10)
    yield 0.15
    return bpy.context.window_manager.clipboard


def find_button(x, top, bottom, value, step=8):
    """The screen y of the first button between rows ``top`` and ``bottom`` of column ``x``
    whose value Ctrl+C copies as ``value`` (a generator), or None: where a user's pointer
    has to be to edit that field (Blender tells no script where it drew a button)."""
    for y in range(int(top), int(bottom), step):
        copied = yield from clipboard_under(x, y)
        if copied == value:
            return y
    return None


def changed_box(a, b, within):
    """[x, y, w, h] (screen pixels) of the pixels that differ between screenshots ``a`` and
    ``b`` inside ``within`` ([x, y, w, h]), or None."""
    x0, y0, w, h = within
    diff = np.abs(crop_image(a, within).astype(int) - crop_image(b, within).astype(int))
    mask = diff.max(axis=2) > 24
    if not mask.any():
        return None
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return [x0 + int(cols[0]), y0 + int(rows[0]), int(cols[-1] - cols[0] + 1),
            int(rows[-1] - rows[0] + 1)]


def read_ppm(path):
    data = open(path, "rb").read()
    magic, width, height, _maxval, pixels = data.split(maxsplit=4)
    assert magic == b"P6", path
    return np.frombuffer(pixels, np.uint8, int(width) * int(height) * 3).reshape(
        int(height), int(width), 3)


def crop_image(image, xywh):
    x, y, w, h = xywh
    return image[max(y, 0):y + h, max(x, 0):x + w]


def key_names(obj):
    keys = obj.data.shape_keys
    return [] if keys is None else [k.name for k in keys.key_blocks]


def scenario_redo():
    """The redo panel (F9) after a bake from the Bake button: In-betweens changed there by a
    user's keys (the field found by Ctrl+C, the new value pasted with Ctrl+V), then the
    sidebar's field and the next bake."""
    out_dir = os.path.dirname(RESULT)
    result["ready"] = yield from wait_for_morph_tab()
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    select_pair(source, target)
    settings = bpy.context.scene.intrinsic_morph
    settings.method, settings.count = "LINEAR", 3  # a quick bake; 3 is no other field's value
    push_undo("user setup")
    with ui_context():  # the Bake button: INVOKE (modal) with the panel's options
        returned = sorted(bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT", True))
    ops_bake = sys.modules[PACKAGE + ".blender.ops_bake"]
    begun = time.perf_counter()
    while ops_bake.progress_state and time.perf_counter() - begun < 60:
        yield 0.1
    yield 0.5
    record("baked", returned=returned, keys=key_names(source), count=settings.count)
    viewport = viewport_xywh()
    x, y = viewport[0] + viewport[2] // 3, viewport[1] + 60
    subprocess.run(["xdotool", "mousemove", str(x), str(y)], check=True, timeout=10)
    redraw_all()
    yield 1.0
    screenshot(os.path.join(out_dir, "before_f9.ppm"))
    subprocess.run(["xdotool", "mousemove", str(x), str(y), "key", "F9"], check=True,
                   timeout=10)
    popup, begun = None, time.perf_counter()
    while time.perf_counter() - begun < 30:  # a loaded software GL may take seconds to draw it
        yield 1.0
        screenshot(os.path.join(out_dir, "f9.ppm"))
        drawn = changed_box(read_ppm(os.path.join(out_dir, "before_f9.ppm")),
                            read_ppm(os.path.join(out_dir, "f9.ppm")), viewport)
        if drawn is not None and drawn == popup:  # drawn whole: the same twice
            break
        popup = drawn
    record("f9", popup=popup)
    if popup is None:
        return
    # the values sit in the right part of a split row (label left, field right)
    column = popup[0] + int(0.75 * popup[2])
    row = yield from find_button(column, popup[1] + 4, popup[1] + popup[3] - 4, "3")
    record("field found", column=column, row=row, keys=key_names(source))
    if row is None:
        return
    bpy.context.window_manager.clipboard = "11"
    subprocess.run(["xdotool", "mousemove", str(column), str(row), "key", "ctrl+v"],
                   check=True, timeout=10)
    yield 1.5  # the redo: undo the bake, bake again with In-betweens 11
    redraw_all()
    yield 1.0
    screenshot_png(out_dir, "redo_panel")
    source = bpy.data.objects["Source"]  # (undo gives new Python objects)
    settings = bpy.context.scene.intrinsic_morph
    record("redone", keys=key_names(source), count=settings.count,
           last_operator=[op.bl_idname for op in bpy.context.window_manager.operators][-1:])
    subprocess.run(["xdotool", "key", "Escape"], check=True, timeout=10)  # the popup closes
    yield 0.5
    with ui_context():
        bpy.ops.intrinsic_morph.clear()
        returned = sorted(bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT", True))
    begun = time.perf_counter()
    while ops_bake.progress_state and time.perf_counter() - begun < 60:
        yield 0.1
    yield 0.5
    source = bpy.data.objects["Source"]
    record("next bake", returned=returned, keys=key_names(source),
           count=bpy.context.scene.intrinsic_morph.count)


def object_pixel(obj):
    """Screen pixel (x, y from the top left) of an object's bounding box centre in the 3D
    viewport."""
    window, area, region = view3d()
    rv3d = area.spaces.active.region_3d
    corners = np.array([obj.matrix_world @ Vector(c) for c in obj.bound_box])
    centre = np.append(corners.mean(axis=0), 1.0)
    clip = np.array(rv3d.perspective_matrix) @ centre
    px = (clip[:2] / clip[3] * 0.5 + 0.5) * (region.width, region.height)
    return (window.x + region.x + int(px[0]),
            window.y + window.height - (region.y + int(px[1])))


def scenario_eyedropper():
    """The Target field's eyedropper (E over the field, then a click on an object in the
    viewport), with Source and Target selected and a third object to pick."""
    out_dir = os.path.dirname(RESULT)
    result["ready"] = yield from wait_for_morph_tab()
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    other = target.copy()
    other.data = target.data.copy()
    other.name = "Other"
    other.location = target.location + Vector((0.0, 0.0, 2.5))
    bpy.context.scene.collection.objects.link(other)
    select_pair(source, target)
    settings = bpy.context.scene.intrinsic_morph
    settings.source, settings.target = source, target
    push_undo("user setup")
    with ui_context():
        bpy.ops.view3d.view_all()
    yield 1.0
    window, area, _ = view3d()
    sidebar = next(r for r in area.regions if r.type == "UI")
    top = window.y + window.height - (sidebar.y + sidebar.height)
    column = window.x + sidebar.x + int(0.7 * sidebar.width)
    row = yield from find_button(column, top + 10, top + 300, "Target")
    aim = object_pixel(other)
    record("field found", column=column, row=row, aim=aim, viewport_xywh=viewport_xywh())
    if row is None:
        return
    subprocess.run(["xdotool", "mousemove", str(aim[0]), str(aim[1])], check=True, timeout=10)
    redraw_all()
    yield 1.0
    screenshot(os.path.join(out_dir, "before_eyedropper.ppm"))
    subprocess.run(["xdotool", "mousemove", str(column), str(row), "key", "e"], check=True,
                   timeout=10)
    yield 0.5
    subprocess.run(["xdotool", "mousemove", str(aim[0]), str(aim[1])], check=True, timeout=10)
    yield 0.5
    subprocess.run(["xdotool", "click", "1"], check=True, timeout=10)
    yield 0.5
    settings = bpy.context.scene.intrinsic_morph
    layer = bpy.context.view_layer
    record("picked", source=getattr(settings.source, "name", None),
           target=getattr(settings.target, "name", None),
           active=layer.objects.active.name if layer.objects.active else None,
           selected=sorted(o.name for o in bpy.context.selected_objects),
           mode=bpy.context.mode)
    redraw_all()
    yield 1.0
    screenshot_png(out_dir, "eyedropper")


def panel_fields():
    """The panel's settings a preview's start may change, and what is hidden."""
    settings = bpy.context.scene.intrinsic_morph
    return {"source": getattr(settings.source, "name", None),
            "target": getattr(settings.target, "name", None),
            "report": settings.report, "active": settings.preview_active,
            "hidden": sorted(o.name for o in bpy.context.view_layer.objects if o.hide_get())}


def hold_preview_engines(ops_preview, gate, workers):
    """Live Preview's engine preparations wait for ``gate`` (a threading.Event) from now on,
    each new worker appended to ``workers``; returns the worker class to put back."""
    worker_class = ops_preview.PreviewWorker

    class HeldWorker(worker_class):
        def __init__(self, build, known, *args, **kwargs):
            def held():
                gate.wait(120)
                return build()
            super().__init__(held, known, *args, **kwargs)
            workers.append(self)

    ops_preview.PreviewWorker = HeldWorker
    return worker_class


def scenario_first_feedback():
    """The Bake button, then Live Preview, on a 101 x 101 grid with the Morph tab open: what
    the panel draws after each click, and a screenshot taken when the meshes are about to be
    read (the screen then shows the last redraw before the read); then Esc while the
    preview's engine is prepared (held by this script until the Esc has been handled, so the
    Esc comes during the preparation however fast the machine)."""
    import threading

    out_dir = os.path.dirname(RESULT)
    result["ready"] = yield from wait_for_morph_tab()
    make_grid_pair(100)
    settings = bpy.context.scene.intrinsic_morph
    settings.count, settings.frame_start, settings.frame_end = 3, 1, 5
    with ui_context():
        bpy.ops.view3d.view_all()
    viewport = viewport_xywh()  # the pointer over the viewport's empty lower left
    subprocess.run(["xdotool", "mousemove", str(viewport[0] + 60),
                    str(viewport[1] + viewport[3] - 60)], check=True, timeout=10)
    ops_bake = sys.modules[PACKAGE + ".blender.ops_bake"]
    ops_preview = sys.modules[PACKAGE + ".blender.ops_preview"]
    cls = bpy.types.VIEW3D_PT_intrinsic_morph
    draw = cls.draw
    draws = []  # [seconds, the bake's phase, the preview start's phase] per panel draw

    def recording_draw(self, context):
        draw(self, context)
        starting = ops_preview.starting.get(context.scene.name)
        draws.append([time.perf_counter(), ops_bake.progress_state.get("phase"),
                      starting["phase"] if starting else None])

    cls.draw = recording_draw
    reads = []  # when each read began and ended, and the panel draws before it

    def read_after_screenshot(real, name):
        def read(*args, **kwargs):
            reads.append({"what": name, "begun": time.perf_counter(), "draws": len(draws)})
            screenshot_png(out_dir, name)
            out = real(*args, **kwargs)
            reads[-1]["ended"] = time.perf_counter()
            return out
        return read

    prepare_job, start_preview = ops_bake.prepare_job, ops_preview.start_preview
    ops_bake.prepare_job = read_after_screenshot(prepare_job, "bake_first_redraw")
    ops_preview.start_preview = read_after_screenshot(start_preview, "preview_first_redraw")
    redraw_all()
    yield 1.5
    screenshot(os.path.join(out_dir, "before.ppm"))
    record("before bake", fields=panel_fields())
    with ui_context():
        clicked = time.perf_counter()
        returned = sorted(bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT", True))
        invoked = time.perf_counter()
    begun = time.perf_counter()
    while (not reads or ops_bake.progress_state) and time.perf_counter() - begun < 120:
        yield 0.1
    yield 0.5
    record("bake", returned=returned, clicked=clicked, invoked=invoked, reads=list(reads),
           draws=[d for d in draws if d[0] >= clicked], keys=key_names(bpy.data.objects["Source"]))

    # Live Preview: its engine's preparation waits for the gate, opened after the Esc.
    gate, workers = threading.Event(), []
    worker_class = hold_preview_engines(ops_preview, gate, workers)
    reads.clear()
    yield 1.0
    record("before preview", fields=panel_fields(), preview=preview_objects())
    with ui_context():
        clicked = time.perf_counter()
        returned = sorted(bpy.ops.intrinsic_morph.preview("INVOKE_DEFAULT", True,
                                                          action="START"))
        invoked = time.perf_counter()
    begun = time.perf_counter()
    while not (reads and "ended" in reads[0] and draws and draws[-1][0] > reads[0]["ended"]) \
            and \
            time.perf_counter() - begun < 60:
        yield 0.1
    yield 1.0
    screenshot_png(out_dir, "preview_preparing")
    record("preview preparing", returned=returned, clicked=clicked, invoked=invoked,
           reads=list(reads), draws=[d for d in draws if d[0] >= clicked],
           fields=panel_fields(), preview=preview_objects(), modal=modal_running(),
           workers=len(workers), building=bool(workers) and not workers[0].ready)
    window, area, _ = view3d()
    subprocess.run(["xdotool", "mousemove", str(viewport[0] + 60),
                    str(viewport[1] + viewport[3] - 60), "key", "Escape"],
                   check=True, timeout=10)
    pressed = time.perf_counter()
    while "INTRINSIC_MORPH_OT_preview" in (modal_running() or []) and \
            time.perf_counter() - pressed < 60:
        yield 0.05
    yield 0.3
    record("preview esc", fields=panel_fields(), preview=preview_objects(),
           modal=modal_running(), starting=sorted(ops_preview.starting),
           building=bool(workers) and not workers[0].ready)
    gate.set()
    while workers and workers[0].alive and time.perf_counter() - pressed < 120:
        yield 0.1
    yield 0.5  # a write after the worker ended would show now
    record("preview worker ended", fields=panel_fields(), preview=preview_objects(),
           alive=bool(workers) and workers[0].alive)
    ops_preview.PreviewWorker = worker_class
    ops_bake.prepare_job, ops_preview.start_preview = prepare_job, start_preview
    cls.draw = draw


class TimerSpy(bpy.types.Operator):
    """A modal operator of the scenario that counts the TIMER events of its window: a modal
    handler added later sees an event before the older ones do, so it sees every window
    timer's events, and a modal operator that ended without removing its timer leaves them
    coming."""

    bl_idname = "wm.intrinsic_morph_test_timer_spy"
    bl_label = "Timer spy (test)"
    seen = {"timer": 0, "spy": 0}  # "spy": which spy counts now (an older one ends)

    def invoke(self, context, event):
        TimerSpy.seen.update(timer=0, spy=TimerSpy.seen["spy"] + 1)
        self.spy = TimerSpy.seen["spy"]
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if self.spy != TimerSpy.seen["spy"]:
            return {"CANCELLED", "PASS_THROUGH"}
        if event.type == "TIMER":
            TimerSpy.seen["timer"] += 1
        return {"PASS_THROUGH"}


def timer_events_over(seconds):
    """TIMER events the first window gets in the next ``seconds`` (a generator), counted by
    a new TimerSpy (a file load ends it with every other modal operator)."""
    with ui_context():
        bpy.ops.wm.intrinsic_morph_test_timer_spy("INVOKE_DEFAULT")
    yield seconds
    seen = TimerSpy.seen["timer"]
    TimerSpy.seen["spy"] += 1  # the spy ends at its next event
    return seen


def threads_named(name):
    import threading

    return [t for t in threading.enumerate() if t.name == name]


def view3d_context(window):
    """A context override of the 3D viewport of ``window``."""
    area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return bpy.context.temp_override(window=window, area=area, region=region)


def new_window():
    """A second main window (Window > New Main Window), as a user opens one."""
    before = list(bpy.context.window_manager.windows)
    with ui_context():
        bpy.ops.wm.window_new_main()
    return next(w for w in bpy.context.window_manager.windows if w not in before)


def close_window(window):
    with bpy.context.temp_override(window=window):
        bpy.ops.wm.window_close()


def scenario_cancel():
    """Blender ends a running modal of ours (``cancel()``): a file loaded while the Bake
    button's bake computes and while Live Preview's engine is being prepared (each after a
    save of the file mid-way), then the same two in a second window that is closed. The
    preview's engine preparation is held (as in first_feedback) until the cancel is over,
    so the cancel always comes while it is preparing."""
    import threading

    out_dir = os.path.dirname(RESULT)
    user_file = os.path.join(out_dir, "user.blend")
    bpy.utils.register_class(TimerSpy)
    ops_bake = sys.modules[PACKAGE + ".blender.ops_bake"]
    ops_preview = sys.modules[PACKAGE + ".blender.ops_preview"]
    cancels = []  # the operators whose cancel() Blender called, in order
    originals = {}

    def logging_cancel(real, name):
        # exactly (self, context): Blender passes as many arguments as the method declares
        def cancel(self, context):
            cancels.append(name)
            return real(self, context)
        return cancel

    for cls in (bpy.types.INTRINSIC_MORPH_OT_bake, bpy.types.INTRINSIC_MORPH_OT_preview):
        originals[cls] = cls.cancel
        cls.cancel = logging_cancel(cls.cancel, cls.__name__)
    gate, workers = threading.Event(), []
    worker_class = hold_preview_engines(ops_preview, gate, workers)
    count = 60  # in-betweens on a 61 x 61 grid, paced by the baker below
    baker_class = ops_bake._Worker

    class PacedBaker(baker_class):
        """The bake's worker, a tenth of a second a frame at least: the bake still
        computes when the file is loaded or the window closed, however fast the machine
        solves the grid's in-betweens (a bake that ended first would leave nothing to
        cancel)."""

        def run(self):
            steps = self.job.steps

            def paced():
                for i in steps():
                    time.sleep(0.1)
                    yield i
            self.job.steps = paced
            super().run()

    ops_bake._Worker = PacedBaker

    def bake_state(**extra):
        bakers = threads_named("intrinsic_morph bake")
        return dict(extra, modal=modal_running(), progress=dict(ops_bake.progress_state),
                    cancels=list(cancels), bakers=len(bakers),
                    done=[w.done for w in bakers], total=count + 2)

    def preview_state(**extra):
        return dict(extra, modal=modal_running(), starting=sorted(ops_preview.starting),
                    cached=sorted(ops_preview._cache), cancels=list(cancels),
                    preview=preview_objects(), fields=panel_fields(),
                    alive=[w.alive for w in workers],
                    polling=bpy.app.timers.is_registered(ops_preview._poll_workers))

    def start_bake(context):
        with context:
            return sorted(bpy.ops.intrinsic_morph.bake(
                "INVOKE_DEFAULT", count=count, frame_start=1, frame_end=count + 1,
                output="SHAPE_KEYS"))

    def until_computing():
        begun = time.perf_counter()
        while not (ops_bake.progress_state.get("phase") == "Computing"
                   and ops_bake.progress_state.get("done")) and \
                time.perf_counter() - begun < 60:
            yield 0.05

    def until_baker_ended(baker):
        begun = time.perf_counter()
        while baker.is_alive() and time.perf_counter() - begun < 120:
            yield 0.1

    def start_preview(context):
        with context:
            return sorted(bpy.ops.intrinsic_morph.preview("INVOKE_DEFAULT", action="START"))

    def until_preparing():
        begun = time.perf_counter()
        while (ops_preview.starting.get(bpy.context.scene.name, {}).get("phase")
               != ops_bake.PHASE_PREPARING) and time.perf_counter() - begun < 60:
            yield 0.05

    # (not under a context override: the load frees the area and region it names)
    def load_home():
        bpy.ops.wm.read_homefile()

    def open_user_file():
        bpy.ops.wm.open_mainfile(filepath=user_file)
        select_pair(bpy.data.objects["Source"], bpy.data.objects["Target"])

    # --- the Bake button's bake, then a file is loaded (File > New)
    make_grid_pair(60)
    window, _, _ = view3d()
    subprocess.run(["xdotool", "mousemove", str(window.x + 300), str(window.y + 500)],
                   check=True, timeout=10)  # over the viewport: no tooltip's timer
    with ui_context():
        bpy.ops.wm.save_as_mainfile(filepath=user_file)
    yield 0.5
    idle = yield from timer_events_over(1.0)
    record("bake before", idle_timer_events=idle)
    returned = start_bake(ui_context())
    yield from until_computing()
    running = yield from timer_events_over(0.5)  # the bake's own poll timer
    with ui_context():
        bpy.ops.wm.save_mainfile()  # the user saves while it computes
    bakers = threads_named("intrinsic_morph bake")
    record("bake running", **bake_state(returned=returned, timer_events=running))
    load_home()
    yield 0.5
    after = yield from timer_events_over(1.0)
    record("bake file loaded", **bake_state(timer_events=after))
    for baker in bakers:
        yield from until_baker_ended(baker)
    record("bake worker ended", **bake_state(), ended=[not b.is_alive() for b in bakers],
           final_done=[b.done for b in bakers])
    open_user_file()
    yield 0.5
    record("bake file reopened", **bake_state())

    # --- Live Preview's start (its engine being prepared), then a file is loaded
    push_undo("selected")
    yield 0.5
    record("preview before", **preview_state())
    returned = start_preview(ui_context())
    yield from until_preparing()
    running = yield from timer_events_over(0.5)  # the preview start's timer
    with ui_context():
        bpy.ops.wm.save_mainfile()  # the file now holds the preview copy, the source hidden
    record("preview preparing", **preview_state(returned=returned, timer_events=running,
                                                 building=bool(workers) and not workers[-1].ready))
    load_home()
    yield 0.5
    after = yield from timer_events_over(1.0)
    record("preview file loaded", **preview_state(timer_events=after))
    gate.set()
    begun = time.perf_counter()
    while any(w.alive for w in workers) and time.perf_counter() - begun < 120:
        yield 0.1
    yield 0.5
    record("preview worker ended", **preview_state())
    open_user_file()
    yield 0.5
    record("preview file reopened", **preview_state())

    # --- the same two in a second window, which the user closes
    gate.clear()
    push_undo("reopened")
    yield 0.5
    record("window bake before", **bake_state())
    second = new_window()
    yield 1.0
    returned = start_bake(view3d_context(second))
    yield from until_computing()
    bakers = threads_named("intrinsic_morph bake")
    record("window bake running", **bake_state(returned=returned, windows=len(
        bpy.context.window_manager.windows)))
    close_window(second)
    yield 0.5
    record("window bake closed", **bake_state(windows=len(bpy.context.window_manager.windows)))
    for baker in bakers:
        yield from until_baker_ended(baker)
    yield 0.5
    record("window bake worker ended", **bake_state(), ended=[not b.is_alive() for b in bakers],
           final_done=[b.done for b in bakers])

    record("window preview before", **preview_state())
    second = new_window()
    yield 1.0
    returned = start_preview(view3d_context(second))
    yield from until_preparing()
    record("window preview preparing", **preview_state(returned=returned))
    close_window(second)
    yield 0.5
    record("window preview closed", **preview_state())
    gate.set()  # the engine is prepared: the preview goes on in the first window
    begun = time.perf_counter()
    while ops_preview.preview_status(bpy.context.scene) != "exact" and \
            time.perf_counter() - begun < 120:
        yield 0.1
    record("window preview ready", **preview_state(
        status=ops_preview.preview_status(bpy.context.scene)))
    # the Live Preview button as a user clicks it: off, then on again, then off
    for label in ("toggle off", "toggle on", "toggle off again"):
        returned = run_op(bpy.ops.intrinsic_morph.preview, action="TOGGLE")
        yield 0.3
        record(f"window preview {label}", **preview_state(returned=returned))
    ops_preview.PreviewWorker = worker_class
    ops_bake._Worker = baker_class
    for cls, real in originals.items():
        cls.cancel = real


SCENARIOS = {"undo": scenario_undo, "modal": scenario_modal, "preview": scenario_preview,
             "report": scenario_report, "undo_preview": scenario_undo_preview,
             "edit_pair": scenario_edit_pair, "pick": scenario_pick, "keys": scenario_keys,
             "panel_states": scenario_panel_states, "redo": scenario_redo,
             "eyedropper": scenario_eyedropper, "first_feedback": scenario_first_feedback,
             "cancel": scenario_cancel}
# "report" stays open: the caller takes a screenshot of the panel and ends Blender
run_steps(SCENARIOS[SCENARIO], result, RESULT,
          quit_after=lambda result: SCENARIO != "report" or "error" in result,
          persistent=SCENARIO == "cancel")  # (it loads files)
