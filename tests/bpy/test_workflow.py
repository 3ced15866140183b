"""The artist's workflow in the panel: the Source/Target fields, warnings before the bake,
outputs that replace each other, hiding, the scene range, the report, tooltips.

(Undo, the pickers and the modal bake need a window: tests/blender/test_gui_operators.py.)
"""

import importlib
import threading
import time

import bpy
import numpy as np
import pytest
from morph_helpers import build_scene, fingerprint, read_report, world_positions

from addon.core import MeshBlender, MeshKeysBlender
from addon.core.errors import MorphError


def _module(extension, name):
    return importlib.import_module(f"{extension.module_name}.blender.{name}")


class Layout:
    """Stands in for bpy.types.UILayout; records props (with the row's active state),
    labels and operators."""

    def __init__(self, record, active=True):
        self.record, self.active, self.enabled = record, active, True
        self.use_property_split = self.use_property_decorate = False
        self.operator_context = "EXEC_DEFAULT"
        self.scale_y = 1.0
        self.alignment = "EXPAND"

    def __setattr__(self, name, value):
        object.__setattr__(self, name, value)

    def _child(self, *args, **kwargs):
        child = Layout(self.record, self.active)
        child.use_property_split = self.use_property_split  # inherited, as in Blender
        object.__setattr__(child, "_parent", self)
        return child

    row = column = box = split = grid_flow = _child

    def _active(self):
        layout, active = self, True
        while layout is not None:
            active = active and layout.active
            layout = getattr(layout, "_parent", None)
        return active

    def prop(self, holder, name, **kwargs):
        assert name in holder.bl_rna.properties, name
        self.record.setdefault("props", {})[name] = self._active()
        self.record.setdefault("sequence", []).append(("prop", name))
        self.record.setdefault("split", {})[name] = self.use_property_split

    def operator(self, idname, **kwargs):
        namespace, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, namespace), name), idname
        self.record.setdefault("operators", []).append(idname)
        return type("Props", (), {})()

    def label(self, text="", **kwargs):
        self.record.setdefault("labels", []).append(text)
        self.record.setdefault("sequence", []).append(("label", text))

    def separator(self, **kwargs):
        pass


class Context:
    """bpy.context with a sidebar region of a given width."""

    def __init__(self, width):
        object.__setattr__(self, "region", type("Region", (), {"width": width})())

    def __getattr__(self, name):
        return getattr(bpy.context, name)


def draw_panel(width=300):
    record = {"labels": [], "props": {}, "operators": []}
    fake = type("Panel", (), {"layout": Layout(record), "bl_idname": "x"})()
    bpy.types.VIEW3D_PT_intrinsic_morph.draw(fake, Context(width))
    return record


def select(objects, active):
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = active


def our_outputs(source):
    kinds = sorted({o.get("intrinsic_morph_kind") for o in bpy.data.objects} - {None})
    keys = source.data.shape_keys
    if keys is not None and keys.get("intrinsic_morph_keys"):
        kinds.append("KEYS")
    return kinds


# --------------------------------------------------------------------------- the pair

def test_fields_win_over_the_selection_and_swap_turns_the_morph_around(empty_scene):
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    select([source, target], source)  # the selection says Target -> Source
    settings.source, settings.target = source, target
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1) == {"FINISHED"}
    assert source.data.shape_keys is not None and target.data.shape_keys is None
    bpy.ops.intrinsic_morph.clear()
    assert bpy.ops.intrinsic_morph.pair(action="SWAP") == {"FINISHED"}
    assert (settings.source, settings.target) == (target, source)
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1) == {"FINISHED"}
    assert target.data.shape_keys is not None


def test_use_selection_fills_the_fields_and_one_field_alone_is_refused(empty_scene):
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    select([source, target], target)
    assert bpy.ops.intrinsic_morph.pair(action="SELECTION") == {"FINISHED"}
    assert (settings.source, settings.target) == (source, target)
    settings.target = None
    before = fingerprint()
    assert not bpy.ops.intrinsic_morph.bake.poll()
    with pytest.raises(RuntimeError, match="Set the Target field"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR")
    assert fingerprint() == before


def test_edit_mode_on_the_source_does_not_swap_the_pair(empty_scene):
    """Select source, shift-select target, Tab, click a vertex of the source (it becomes
    active), Tab back: the pair is still source -> target."""
    source, target = build_scene("bending_bar")
    select([source, target], target)
    bpy.context.view_layer.update()  # the handler sees the pair in Object Mode
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.context.view_layer.objects.active = source
    bpy.context.view_layer.update()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert bpy.context.active_object == source
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1) == {"FINISHED"}
    assert source.data.shape_keys is not None and target.data.shape_keys is None


def test_the_pair_kept_through_edit_mode_goes_when_the_selection_changes(empty_scene):
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    select([source, target], target)
    bpy.context.view_layer.update()
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.object.mode_set(mode="OBJECT")
    assert (settings.source, settings.target) == (source, target)
    select([source, target], source)  # in Object Mode: the user turns the pair around
    bpy.context.view_layer.update()
    assert settings.source is None and settings.target is None
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1) == {"FINISHED"}
    assert target.data.shape_keys is not None


def test_pick_anchor_finds_the_vertex_drawn_nearest_the_click(extension):
    ops_pair = _module(extension, "ops_pair")
    rng = np.random.default_rng(3)
    world = rng.uniform(-1, 1, (50, 3))
    # A camera at z = 5 looking down -z: x, y scaled by 1 / depth (a perspective matrix).
    perspective = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, -1.0, 4.0],
                            [0, 0, -1.0, 5.0]])
    size, k = (400, 300), 17
    clip = np.c_[world, np.ones(50)] @ perspective.T
    pixel = (clip[:, :2] / clip[:, 3:] * 0.5 + 0.5) * size
    mouse = pixel[k] + (2.0, -1.0)
    assert ops_pair.nearest_vertex(world, perspective, size, mouse, 30) == int(
        np.argmin(np.linalg.norm(pixel - mouse, axis=1)))
    assert ops_pair.nearest_vertex(world, perspective, size, (-500, -500), 30) is None
    behind = world.copy()
    behind[:, 2] = 6.0  # all behind the camera
    assert ops_pair.nearest_vertex(behind, perspective, size, mouse, 1e9) is None


# --------------------------------------------------------------------------- warnings

def test_target_modifiers_are_named_before_and_after_the_bake(empty_scene, extension):
    source, target = build_scene("bending_bar")
    target.modifiers.new("Twist", "SIMPLE_DEFORM")
    text = " ".join(draw_panel()["labels"])
    assert "Twist" in text and "Use evaluated meshes" in text
    bake_job = _module(extension, "bake_job")
    options = _module(extension, "options").options_of(empty_scene.intrinsic_morph)
    options.update(method="LINEAR", count=1)
    _, warning = bake_job.bake(bpy.context, options)
    assert warning and "Target 'Target' has modifiers (Twist)" in warning
    empty_scene.intrinsic_morph.use_evaluated = True
    assert "Twist" not in " ".join(draw_panel()["labels"])


def test_source_modifiers_the_target_lacks_are_named_with_the_remedy_at_hand(empty_scene,
                                                                             extension):
    """A source modifier acts again on every baked shape key, the last one too: the morph
    would not end on the target as the viewport shows it."""
    source, target = build_scene("bending_bar")
    source.modifiers.new("Bend", "SIMPLE_DEFORM")
    record = draw_panel(600)
    text = " ".join(record["labels"])
    assert "Source 'Source' has modifiers (Bend)" in text, text
    assert "Use evaluated meshes with output Frames or Point cache" in text
    # Use evaluated meshes is offered in the warnings' box, above the options.
    sequence = record["sequence"]
    assert sequence.index(("prop", "use_evaluated")) < sequence.index(("prop", "method"))
    bake_job = _module(extension, "bake_job")
    options = _module(extension, "options").options_of(empty_scene.intrinsic_morph)
    options.update(method="LINEAR", count=1)
    _, warning = bake_job.bake(bpy.context, options)
    assert warning and "Source 'Source' has modifiers (Bend)" in warning
    # The same kind of modifier on both: the morph of the base meshes ends on the target.
    bpy.ops.intrinsic_morph.clear()
    target.modifiers.new("Bend", "SIMPLE_DEFORM")
    text = " ".join(draw_panel(600)["labels"])
    assert "Source 'Source' has modifiers" not in text and "Target 'Target'" in text
    empty_scene.intrinsic_morph.use_evaluated = True
    record = draw_panel(600)
    assert "modifiers" not in " ".join(record["labels"])
    assert record["sequence"].index(("prop", "use_evaluated")) > record["sequence"].index(
        ("prop", "method"))


def test_long_checkbox_labels_span_the_panel(empty_scene):
    """In the split layout's right half "Use evaluated meshes" was cut to "Use evaluated
    mes..." at the default sidebar width."""
    build_scene("bending_bar")
    empty_scene.intrinsic_morph.output = "FRAMES"
    record = draw_panel()
    assert record["split"]["method"] is True
    for name in ("use_evaluated", "keep_outputs", "hide_keys"):
        assert record["split"][name] is False, name


def _ui_text_px(text):
    """Pixels of ``text`` in the UI's widget font at scale 1 (blf works without a window)."""
    import blf

    blf.size(0, bpy.context.preferences.ui_styles[0].widget.points)
    return blf.dimensions(0, text)[0]


# What a label in a box of the sidebar does not get of the region's width at UI scale 1,
# read off a screenshot of Blender 4.3 (text from 47 px, cut at 46 px before the edge):
# tests/blender/test_gui_operators.py checks the drawn lines themselves.
SIDEBAR_LABEL_MARGIN_PX = 93


def test_messages_wrap_to_the_sidebar_width(empty_scene, extension):
    source, target = build_scene("bending_bar")
    select([target], target)
    problem = _module(extension, "bake_job").selection_problem(bpy.context)
    for width in (200, 300, 600):
        labels = draw_panel(width)["labels"]
        lines = [line for line in labels if line and line in problem]
        assert " ".join(lines) == problem, (width, labels)
        # in the UI font, no line of more than one word runs past the label's room
        for line in lines:
            assert " " not in line or _ui_text_px(line) + SIDEBAR_LABEL_MARGIN_PX <= width, (
                width, line)
        if width == 200:
            assert len(lines) >= 4


def test_wrapped_messages_keep_hyphenated_words_whole(empty_scene):
    """"In-betweens" was cut after "In-" (textwrap breaks on hyphens)."""
    build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    settings.frame_start, settings.frame_end, settings.count = 1, 10, 100
    for width in (240, 291, 330, 400):
        labels = draw_panel(width)["labels"]
        assert not any(line.endswith("-") for line in labels), (width, labels)
        assert "In-betweens 8" in " ".join(labels)


def test_vertex_count_mismatch_greys_out_bake_and_preview(empty_scene):
    source, target = build_scene("bending_bar")
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(target.data)
    bm.verts.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.verts[0]], context="VERTS")
    bm.to_mesh(target.data)
    bm.free()
    n0, n1 = len(source.data.vertices), len(target.data.vertices)
    assert not bpy.ops.intrinsic_morph.bake.poll()
    assert not bpy.ops.intrinsic_morph.preview.poll()
    text = " ".join(draw_panel()["labels"])
    assert f"source 'Source' has {n0}, target 'Target' has {n1}" in text
    empty_scene.intrinsic_morph.use_evaluated = True  # modifiers may make the counts agree
    assert bpy.ops.intrinsic_morph.bake.poll()


def test_a_call_for_evaluated_meshes_is_not_refused_by_the_poll_for_the_base_counts(
        empty_scene):
    """The poll reads the panel's Use evaluated; a call that asks for the evaluated meshes
    of a target whose Weld modifier makes the counts agree is the operator's to judge."""
    source, target = build_scene("bending_bar")
    n = len(target.data.vertices)
    target.data.vertices.add(1)  # a loose duplicate of vertex 0, welded away again
    target.data.vertices[n].co = target.data.vertices[0].co
    target.data.update()
    target.modifiers.new("Weld", "WELD")
    assert not empty_scene.intrinsic_morph.use_evaluated
    assert bpy.ops.intrinsic_morph.bake.poll()
    before = fingerprint()
    with pytest.raises(RuntimeError, match="Different vertex counts"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR")
    assert fingerprint() == before
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1, output="FRAMES",
                                        use_evaluated=True, hide_keys=False) == {"FINISHED"}


def test_other_outputs_and_fractional_frames_are_announced(empty_scene):
    build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    settings.frame_start, settings.frame_end, settings.count = 1, 10, 100
    text = " ".join(draw_panel()["labels"])
    assert "100 in-betweens over 9 frames put keys between whole frames" in text
    assert "In-betweens 8 puts each on a frame" in text
    settings.count = 2  # 3 steps over 9 frames: whole frames
    assert "between whole frames" not in " ".join(draw_panel()["labels"])
    bpy.ops.intrinsic_morph.bake(method="LINEAR")
    text = " ".join(draw_panel()["labels"])
    assert "already has Morph output (shape keys)" in text and "replaces it" in text


# --------------------------------------------------------------------------- outputs

def test_a_new_bake_replaces_outputs_of_every_kind(empty_scene, tmp_path):
    source, target = build_scene("bending_bar")
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2)
    assert our_outputs(source) == ["KEYS"]
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2, output="FRAMES")
    assert our_outputs(source) == ["FRAME"]
    assert source.data.shape_keys is None  # the Basis we made went with our keys
    bpy.ops.intrinsic_morph.bake(method="LINEAR", output="PC2",
                                 cache_path=str(tmp_path / "c.pc2"))
    assert our_outputs(source) == ["CACHE"]
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2, output="FRAMES", keep_outputs=True)
    assert our_outputs(source) == ["CACHE", "FRAME"]


@pytest.mark.parametrize("output", ["FRAMES", "PC2"])
def test_frames_and_point_cache_hide_source_and_target_until_clear_or_a_shape_key_bake(
        empty_scene, tmp_path, output):
    source, target = build_scene("bending_bar")
    extra = {"cache_path": str(tmp_path / "c.pc2")} if output == "PC2" else {"count": 2}
    before = fingerprint()
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", output=output,
                                        **extra) == {"FINISHED"}
    assert source.hide_get() and target.hide_get()
    assert source.hide_render and target.hide_render
    made = [o for o in bpy.data.objects if o.get("intrinsic_morph_kind")]
    assert made and all(not o.hide_get() for o in made)  # what plays is what shows
    # hidden objects cannot stay selected: the fields keep the pair, so a re-bake works
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1) == {"FINISHED"}
    assert not source.hide_get() and not target.hide_get() and not source.hide_render
    bpy.ops.intrinsic_morph.bake(method="LINEAR", output=output, **extra)
    bpy.ops.intrinsic_morph.clear()
    assert fingerprint() == before
    bpy.ops.intrinsic_morph.bake(method="LINEAR", output=output, hide_keys=False, **extra)
    assert not source.hide_get() and not target.hide_get()


def test_set_scene_range_and_point_cache_greys_out_in_betweens(empty_scene):
    build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    settings.frame_start, settings.frame_end = 7, 31
    assert bpy.ops.intrinsic_morph.set_scene_range() == {"FINISHED"}
    assert (empty_scene.frame_start, empty_scene.frame_end) == (7, 31)
    assert draw_panel()["props"]["count"] is True
    settings.output = "PC2"
    assert draw_panel()["props"]["count"] is False


def test_redo_options_reach_the_sidebar(empty_scene):
    build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    assert settings.count != 11
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=11, frame_end=37)
    assert (settings.count, settings.method, settings.frame_end) == (11, "LINEAR", 37)


# --------------------------------------------------------------------------- report

def test_report_names_method_range_and_worst_frame_and_jumps_there(empty_scene):
    build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    bpy.ops.intrinsic_morph.bake(method="MSI", count=3, frame_start=1, frame_end=9)
    assert settings.report_title.startswith("'Source', Intrinsic (MSI), frames 1-9, worst at "
                                            "frame ")
    worst = float(settings.report_title.rsplit(" ", 1)[1])
    assert worst in (3.0, 5.0, 7.0) and settings.report_frame == worst
    assert "intrinsic_morph.jump_to_worst" in draw_panel()["operators"]
    assert bpy.ops.intrinsic_morph.jump_to_worst() == {"FINISHED"}
    assert empty_scene.frame_current == int(worst)


@pytest.mark.parametrize("name", ["plane_flip", "gourd_tyre"])
def test_volume_reads_as_not_applicable_on_an_open_mesh(empty_scene, name):
    source, _ = build_scene(name)
    bpy.ops.intrinsic_morph.bake(method="MSI", count=1)
    volume = read_report(empty_scene.intrinsic_morph.report)["volume"]
    edges = np.array([e.vertices[:] for e in source.data.edges])
    faces_per_edge = {}
    for p in source.data.polygons:
        for key in p.edge_keys:
            faces_per_edge[key] = faces_per_edge.get(key, 0) + 1
    is_open = any(n == 1 for n in faces_per_edge.values()) and len(edges)
    if is_open:
        assert volume is None, empty_scene.intrinsic_morph.report
    else:
        assert volume is not None, empty_scene.intrinsic_morph.report


@pytest.mark.parametrize("stale_by", ["clear", "method", "failed bake"])
def test_report_goes_when_it_no_longer_describes_the_scene(empty_scene, stale_by):
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1)
    assert settings.report and settings.report_title
    if stale_by == "clear":
        bpy.ops.intrinsic_morph.clear()
    elif stale_by == "method":
        settings.method = "MSI"
    else:
        with pytest.raises(RuntimeError):
            bpy.ops.intrinsic_morph.bake(frame_start=5, frame_end=5)
    assert not settings.report and not settings.report_title
    assert not bpy.ops.intrinsic_morph.jump_to_worst.poll()


# --------------------------------------------------------------------------- preview

def test_preview_hides_the_source_draws_no_wire_and_gives_it_back(empty_scene):
    source, target = build_scene("bending_bar")
    empty_scene.intrinsic_morph.method = "LINEAR"
    before = fingerprint()
    bpy.ops.intrinsic_morph.preview(action="START")
    preview = next(o for o in bpy.data.objects if "intrinsic_morph_preview" in o)
    assert not preview.show_wire
    assert source.hide_get() and not target.hide_get()
    empty_scene.intrinsic_morph.preview_t = 0.25  # the pair is kept although unselected
    np.testing.assert_allclose(world_positions(preview), 0.75 * world_positions(source)
                               + 0.25 * world_positions(target), atol=1e-5)
    bpy.ops.intrinsic_morph.preview(action="STOP")
    assert not source.hide_get() and source.select_get()
    empty_scene.intrinsic_morph.preview_t = 0.5
    assert fingerprint() == before


def test_undo_that_brings_back_a_stopped_preview_drops_it(empty_scene, extension):
    """What an undo restores after Stop Preview: the copy and "preview on", but no engine."""
    ops_preview = _module(extension, "ops_preview")
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    settings.method = "LINEAR"
    before = fingerprint()
    bpy.ops.intrinsic_morph.preview(action="START")
    ops_preview._sync_after_undo()  # a running preview survives an undo
    assert settings.preview_active and ops_preview.preview_object(empty_scene) is not None
    copy = ops_preview.preview_object(empty_scene)
    data, name = copy.data.copy(), copy.name
    source_hidden = dict(source["intrinsic_morph_preview_hid"])
    bpy.ops.intrinsic_morph.preview(action="STOP")
    # the undo step's state comes back (as memfile undo does)
    ghost = bpy.data.objects.new(name, data)
    ghost["intrinsic_morph_preview"] = "Source"
    empty_scene.collection.objects.link(ghost)
    settings.preview_active = True
    source["intrinsic_morph_preview_hid"] = source_hidden
    source.hide_set(True)
    ops_preview._sync_after_undo()
    assert not settings.preview_active
    assert not any("intrinsic_morph_preview" in o for o in bpy.data.objects)
    settings.preview_t = 0.5
    assert fingerprint() == before


def _gated_worker(extension, engine, known):
    """A PreviewWorker whose engine build waits for the returned gate (so the test sees the
    time before the engine exists)."""
    preview_worker = _module(extension, "preview_worker")
    gate = threading.Event()

    def build():
        assert gate.wait(60)
        return engine

    return preview_worker.PreviewWorker(build, known), gate, preview_worker


def test_preview_worker_answers_at_once_then_exactly_then_between_exact_shapes(empty_scene,
                                                                                extension):
    source, target = build_scene("bending_bar")
    v0, v1 = world_positions(source), world_positions(target)
    faces = [list(p.vertices) for p in source.data.polygons]
    engine = MeshBlender(v0, v1, faces)
    reference = MeshBlender(v0, v1, faces)  # an independent engine for the expected shapes
    worker, gate, module = _gated_worker(extension, engine, {0.0: v0, 1.0: v1})
    try:
        shown, exact = worker.shape(0.3)  # before the engine exists: the keys' straight blend
        assert not exact and not worker.ready
        np.testing.assert_allclose(shown, 0.7 * v0 + 0.3 * v1, atol=1e-12)
        worker.request(0.3)
        gate.set()
        assert worker.wait_exact(0.3, timeout=60)
        shown, exact = worker.shape(0.3)
        assert exact
        np.testing.assert_allclose(shown, reference.at(0.3), atol=1e-9)
        deadline = time.monotonic() + 120  # the resting slider: the fill times get solved
        while not set(module.FILL_TIMES) <= set(worker.known_times()):
            assert time.monotonic() < deadline and worker.error is None, worker.known_times()
            time.sleep(0.05)
        shown, exact = worker.shape(0.33)  # between the exact 0.3 and 0.375
        u = (0.33 - 0.3) / (0.375 - 0.3)
        assert not exact
        np.testing.assert_allclose(shown, (1 - u) * reference.at(0.3) + u * reference.at(0.375),
                                   atol=1e-9)
    finally:
        gate.set()
        worker.stop()
    worker.join(60)
    assert not worker.alive


def _spin():
    """One step of a slow solve: a Python call, where a superseded solve can end."""
    time.sleep(0.001)


class _HeldEngine:
    """An engine whose solves at the times ``held`` run until ``release`` is set; any other
    t is solved at once. Records the solves started and finished."""

    def __init__(self, *held):
        self.held, self.release = held, threading.Event()
        self.started, self.finished = [], []

    def at(self, t):
        self.started.append(t)
        while t in self.held and not self.release.is_set():
            _spin()
        self.finished.append(t)
        return np.full((4, 3), t)


def _wait_for(condition, timeout=30):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_a_newer_request_ends_the_solve_it_makes_useless(extension):
    """The slider moves to 0.4 and rests at 0.3 while a solve of 0.5 (a fill time) runs:
    each solve a newer value makes useless ends at once, 0.3 is solved, and 0.5 is solved
    again later. Without it the resting slider waits for the useless solves to finish
    (seconds each at 1e5 vertices)."""
    preview_worker = _module(extension, "preview_worker")
    engine = _HeldEngine(0.5, 0.4)
    worker = preview_worker.PreviewWorker(lambda: engine, {0.0: np.zeros((4, 3)),
                                                           1.0: np.ones((4, 3))},
                                          fill_times=(0.5,))
    try:
        _wait_for(lambda: engine.started == [0.5])  # the fill's solve is running
        worker.request(0.4)  # the slider moves on: that solve ends...
        _wait_for(lambda: engine.started == [0.5, 0.4])
        assert worker.wait_exact(0.3, timeout=30)  # ...and so does the next one
        assert engine.finished == [0.3] and worker.abandoned == 2
        shown, exact = worker.shape(0.3)
        assert exact
        np.testing.assert_array_equal(shown, np.full((4, 3), 0.3))
        engine.release.set()
        _wait_for(lambda: 0.5 in worker.known_times())  # the fill time comes back
        assert engine.started == [0.5, 0.4, 0.3, 0.5] and engine.finished == [0.3, 0.5]
    finally:
        engine.release.set()
        worker.stop()
    worker.join(60)
    assert not worker.alive and worker.error is None


def test_fills_wait_until_the_rested_slider_shows_its_exact_in_between(extension,
                                                                     monkeypatch):
    """The slider rests at 0.3 with an interpolated shape shown: its solve runs, then no fill
    competes with the main thread's write of it, nor for FILL_DELAY after the exact 0.3 is
    shown (its redraws); then the fills go on."""
    preview_worker = _module(extension, "preview_worker")
    monkeypatch.setattr(preview_worker, "FILL_DELAY", 0.6)
    engine = _HeldEngine()
    gate = threading.Event()

    def build():
        assert gate.wait(60)
        return engine

    worker = preview_worker.PreviewWorker(build, {0.0: np.zeros((4, 3)),
                                                  1.0: np.ones((4, 3))}, fill_times=(0.5,))
    try:
        worker.shown(False)  # the slider's step wrote the interpolation at 0.3...
        worker.request(0.3)  # ...and asked for the exact one
        gate.set()
        assert worker.wait_exact(0.3, timeout=30)
        time.sleep(0.5)  # time enough for the fill to start if it did not wait
        assert engine.started == [0.3], engine.started
        worker.shown(True)  # the timer wrote the exact 0.3
        shown_at = time.monotonic()
        time.sleep(0.3)  # its redraws
        assert engine.started == [0.3], engine.started
        _wait_for(lambda: 0.5 in worker.known_times())
        assert engine.started == [0.3, 0.5] and time.monotonic() - shown_at >= 0.6
    finally:
        worker.stop()
    worker.join(60)
    assert not worker.alive and worker.error is None


def test_stopping_the_preview_ends_the_running_solve(extension):
    preview_worker = _module(extension, "preview_worker")
    engine = _HeldEngine(0.5)
    worker = preview_worker.PreviewWorker(lambda: engine, {0.0: np.zeros((4, 3)),
                                                           1.0: np.ones((4, 3))},
                                          fill_times=(0.5,))
    try:
        _wait_for(lambda: engine.started == [0.5])
        worker.stop()
        worker.join(30)
        assert not worker.alive and engine.finished == [] and worker.error is None
    finally:
        engine.release.set()


def test_preview_worker_hands_a_failed_engine_to_the_main_thread(extension):
    preview_worker = _module(extension, "preview_worker")

    def build():
        raise MorphError("the engine cannot be built")

    worker = preview_worker.PreviewWorker(build, {0.0: np.zeros((3, 3)), 1.0: np.ones((3, 3))})
    assert not worker.wait_exact(0.5, timeout=60)
    assert isinstance(worker.error, MorphError)
    worker.join(60)
    assert not worker.alive


def test_msi_preview_starts_without_the_engine_and_shows_the_exact_in_between(
        empty_scene, extension, monkeypatch):
    ops_preview = _module(extension, "ops_preview")
    source, target = build_scene("bending_bar")
    v0, v1 = world_positions(source), world_positions(target)
    faces = [list(p.vertices) for p in source.data.polygons]
    settings = empty_scene.intrinsic_morph
    assert settings.method == "MSI"
    before = fingerprint()
    monkeypatch.setattr(ops_preview, "WAIT_IN_BACKGROUND", False)  # as the GUI's slider
    assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
    worker = ops_preview._cache[empty_scene.name]["worker"]
    assert worker is not None  # the engine is prepared off the main thread
    settings.preview_t = 0.3
    assert ops_preview.preview_status(empty_scene) in {"preparing", "approximate", "exact"}
    assert ops_preview.wait_preview(empty_scene, timeout=60)  # what the GUI's timer writes
    assert ops_preview.preview_status(empty_scene) == "exact"
    engine = MeshBlender(v0, v1, faces)
    shown = world_positions(ops_preview.preview_object(empty_scene))
    expected = engine.at(float(settings.preview_t))
    np.testing.assert_allclose(shown, expected, atol=1e-5 * np.abs(expected).max())
    # A script in background mode (no timer) gets the exact in-between at once.
    monkeypatch.setattr(ops_preview, "WAIT_IN_BACKGROUND", True)
    settings.preview_t = 0.65
    assert ops_preview.preview_status(empty_scene) == "exact"
    shown = world_positions(ops_preview.preview_object(empty_scene))
    expected = engine.at(float(settings.preview_t))
    np.testing.assert_allclose(shown, expected, atol=1e-5 * np.abs(expected).max())
    bpy.ops.intrinsic_morph.preview(action="STOP")
    worker.join(60)
    assert not worker.alive
    settings.preview_t = 0.5
    assert fingerprint() == before


def test_preview_of_shape_keys_follows_the_k_key_engine(empty_scene, extension):
    ops_preview = _module(extension, "ops_preview")
    source, _ = build_scene("bending_arm_keys")
    settings = empty_scene.intrinsic_morph
    settings.key_source = "SHAPE_KEYS"
    blocks = source.data.shape_keys.key_blocks
    m = np.array(source.matrix_world)
    keys = []
    for block in blocks:
        local = np.array([p.co[:] for p in block.data], dtype=np.float64)
        keys.append(local @ m[:3, :3].T + m[:3, 3])
    faces = [list(p.vertices) for p in source.data.polygons]
    before = fingerprint()
    assert bpy.ops.intrinsic_morph.preview.poll()
    assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
    assert source.hide_get()
    frames = np.array([1.0, 9.0, 17.0, 25.0])  # where the scene keys them
    engine = MeshKeysBlender(keys, faces, times=(frames - 1) / 24, interpolation="smooth")
    for t in (0.2, 0.6):
        settings.preview_t = t
        assert ops_preview.wait_preview(empty_scene, timeout=120)
        expected = engine.at(float(settings.preview_t))
        shown = world_positions(ops_preview.preview_object(empty_scene))
        np.testing.assert_allclose(shown, expected, atol=1e-5 * np.abs(expected).max())
    bpy.ops.intrinsic_morph.preview(action="STOP")
    settings.preview_t = 0.5
    assert fingerprint() == before


# --------------------------------------------------------------------------- options

def test_every_option_and_choice_explains_itself(extension):
    options = _module(extension, "options")
    props = options.bake_option_props()
    for name, deferred in props.items():
        keywords = deferred.keywords
        assert keywords.get("description"), name
        for item in keywords.get("items", ()):
            assert item[2] and item[2] != item[1], (name, item)
    anchor = dict((k, d) for k, _, d in options.ANCHOR_VERTEX)["INDEX"]
    assert anchor != "The vertex with the given index"


def test_bezier_curves_default_to_g1_and_resample_rows_need_resample(empty_scene):
    build_scene("bezier_pair")
    settings = empty_scene.intrinsic_morph
    assert settings.continuity == "G1"
    props = draw_panel()["props"]
    assert "resample" in props and "resample_spacing" not in props
    settings.resample = 8
    props = draw_panel()["props"]
    assert {"resample_spacing", "resample_align", "resample_reverse", "resample_output"} <= set(
        props)


def test_preferences_say_how_to_use_it(extension):
    record = {}
    prefs = bpy.context.preferences.addons[extension.module_name].preferences
    fake = type("Prefs", (), {"layout": Layout(record)})()
    for name in prefs.bl_rna.properties.keys():
        if name != "rna_type" and name != "bl_idname":
            setattr(fake, name, getattr(prefs, name))
    fake.bl_rna = prefs.bl_rna
    type(prefs).draw(fake, bpy.context)
    assert any("Sidebar" in text for text in record["labels"])
    assert "intrinsic_morph.open_guide" in record["operators"]


def test_the_user_guide_ships_in_the_package_and_the_panel_opens_it(empty_scene, extension):
    """No website: the guide is a file of the installed package, opened by a file:// URL."""
    preferences = _module(extension, "preferences")
    guide = extension.package_dir / "guide.html"
    assert guide.is_file()
    assert preferences.GUIDE.resolve() == guide.resolve()
    assert preferences.guide_url() == guide.resolve().as_uri()
    text = guide.read_text(encoding="utf-8")
    for words in ("Bake Morph", "Live Preview", "Esc", "Use Selection", "Point cache"):
        assert words in text, words
    record = draw_panel()
    assert "intrinsic_morph.open_guide" in record["operators"]


def test_panel_says_each_phase_of_a_bake_and_of_a_preview_start(empty_scene, extension):
    """The progress row while the Bake button's modal bake runs: reading the meshes and
    preparing say so (not "frame 0 of N"), computing says frame n of N and the time left;
    a preview being started says it reads the meshes."""
    ops_bake, ops_preview = _module(extension, "ops_bake"), _module(extension, "ops_preview")
    build_scene("bending_bar")
    phases = [({"phase": ops_bake.PHASE_READING, "done": 0, "total": 0, "left": None},
               "Reading meshes... (Esc cancels)"),
              ({"phase": ops_bake.PHASE_PREPARING, "done": 0, "total": 7, "left": None},
               "Preparing the morph... (Esc cancels)"),
              ({"phase": ops_bake.PHASE_COMPUTING, "done": 3, "total": 7, "left": 12.0},
               "Frame 3 of 7, about 12 s left")]
    try:
        for state, text in phases:
            ops_bake.progress_state.clear()
            ops_bake.progress_state.update(state)
            assert text in draw_panel()["labels"], (state, draw_panel()["labels"])
        ops_bake.progress_state.clear()
        assert not any("Esc cancels" in x for x in draw_panel()["labels"])
        ops_preview.starting[empty_scene.name] = {"phase": ops_bake.PHASE_READING,
                                                  "cancel": False}
        assert "Reading meshes... (Esc cancels)" in draw_panel()["labels"]
    finally:
        ops_bake.progress_state.clear()
        ops_preview.starting.pop(empty_scene.name, None)


def test_panel_points_at_a_selection_that_differs_from_the_fields(empty_scene):
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    settings.source, settings.target = source, target
    assert not any("Use Selection to morph" in t for t in draw_panel()["labels"])
    other = source.copy()
    other.name = "Other"
    empty_scene.collection.objects.link(other)
    select([other, target], target)
    assert any("Use Selection to morph" in t for t in draw_panel(600)["labels"])
    bpy.ops.intrinsic_morph.pair(action="SELECTION")
    assert settings.source == other


def test_a_polygon_bake_reports_its_edges(empty_scene):
    """The horse (a faceless ring of edges, morphed as a polygon) gets edge figures in the
    report too: the worst in-between's edge deviations, measured here on the baked keys."""
    source, target = build_scene("horse")
    settings = empty_scene.intrinsic_morph
    count = 3
    assert bpy.ops.intrinsic_morph.bake(method="MSI", count=count, frame_start=1, frame_end=9,
                                        output="SHAPE_KEYS") == {"FINISHED"}
    said = read_report(settings.report)
    assert "edge_max" in said, settings.report
    assert not {"area", "volume", "folded"} & set(said), settings.report
    edges = np.array([e.vertices[:] for e in source.data.edges])
    key = source.data.shape_keys
    names = list(key["intrinsic_morph_keys"])
    m = np.array(source.matrix_world)

    def lengths(p):
        return np.linalg.norm(p[edges[:, 1]] - p[edges[:, 0]], axis=1)

    def world(block):
        flat = np.empty(len(block.data) * 3, dtype=np.float32)
        block.data.foreach_get("co", flat)
        return flat.reshape(-1, 3).astype(float) @ m[:3, :3].T + m[:3, 3]

    l0, l1 = lengths(world_positions(source)), lengths(world_positions(target))
    worst = []
    for i, name in enumerate(names[:count], start=1):  # the in-betweens, then the target
        f = i / (count + 1)
        target_len = (1 - f) * l0 + f * l1
        worst.append(np.max(np.abs(lengths(world(key.key_blocks[name])) - target_len) / target_len))
    edge_max, rounding = said["edge_max"]
    assert abs(edge_max - max(worst)) <= rounding, (settings.report, worst)
