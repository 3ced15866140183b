"""Every bake option is reachable: drawn by the panel, a flag of the batch script, and passed
on to the core (the curve resampling options: count, spacing, start alignment, reversal,
output type)."""

import os
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from morph_helpers import fingerprint
from real_meshes import make_pair, select_pair, world

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "batch_bake.py"


class Recorder:
    """A stand-in UILayout that records the property names drawn on it."""

    def __init__(self, names):
        self.names = names
        self.use_property_split = self.use_property_decorate = False
        self.active = self.enabled = True
        self.scale_y = 1.0
        self.operator_context = "EXEC_DEFAULT"

    def _child(self, *args, **kwargs):
        return Recorder(self.names)

    row = column = box = split = grid_flow = _child

    def prop(self, holder, name, **kwargs):
        assert name in holder.bl_rna.properties, name
        self.names.add(name)

    def operator(self, idname, **kwargs):
        self.names.add(idname)
        return type("Props", (), {})()

    def label(self, **kwargs):
        pass

    def separator(self, **kwargs):
        pass


def drawn(extension, settings):
    names = set()
    panel = extension.module.blender.panel
    fake = type("FakePanel", (), {"layout": Recorder(names),
                                  "bl_idname": panel.VIEW3D_PT_intrinsic_morph.bl_idname})()
    panel.VIEW3D_PT_intrinsic_morph.draw(fake, bpy.context)
    return names


def poly_curve(name, points, cyclic=False, location=(0.0, 0.0, 0.0)):
    curve = bpy.data.curves.new(name, "CURVE")
    curve.dimensions = "3D"
    spline = curve.splines.new("POLY")
    spline.points.add(len(points) - 1)
    spline.points.foreach_set("co", np.column_stack([points, np.ones(len(points))]).ravel())
    spline.use_cyclic_u = cyclic
    obj = bpy.data.objects.new(name, curve)
    obj.location = location
    bpy.context.scene.collection.objects.link(obj)
    return obj


def test_panel_draws_every_bake_option(empty_scene, extension):
    """Union over a mesh pair and a Bezier curve pair (with the conditional options on)."""
    props = extension.module.blender.options
    settings = empty_scene.intrinsic_morph
    settings.blend, settings.output, settings.resample = "CUBIC_BEZIER", "PC2", 8
    make_pair("suzanne", "bend")
    names = drawn(extension, settings)
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    bpy.ops.curve.primitive_bezier_curve_add()
    source = bpy.context.active_object
    bpy.ops.curve.primitive_bezier_curve_add(location=(0, 2, 0))
    select_pair(source, bpy.context.active_object)
    names |= drawn(extension, settings)
    missing = set(props.BAKE_OPTION_NAMES) - names
    assert not missing, f"options the panel never shows: {sorted(missing)}"
    for op in ("intrinsic_morph.bake", "intrinsic_morph.clear", "intrinsic_morph.preview"):
        assert op in names
    assert "preview_t" in names


def test_batch_script_has_a_flag_for_every_bake_option(extension, tmp_path):
    props = extension.module.blender.options
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    result = subprocess.run([sys.executable, str(SCRIPT), "--help"], capture_output=True,
                            text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    flag_of = {"output": "--bake-output", "resample_align": "--resample-align",
               "resample_reverse": "--resample-reverse"}
    for name in props.BAKE_OPTION_NAMES:
        flag = flag_of.get(name, "--" + name.replace("_", "-"))
        assert flag in result.stdout, (name, flag)
    assert "--no-resample-align" in result.stdout and "--no-resample-reverse" in result.stdout


def test_resample_options_reach_the_core(extension):
    import importlib

    options_module = importlib.import_module(extension.module_name + ".blender.options")
    options = {"resample": 9, "resample_output": "BEZIER", "resample_spacing": "PARAMETER",
               "resample_align": False, "resample_reverse": False}
    assert options_module.resample_options(options) == {
        "count": 9, "output": "BEZIER", "spacing": "parameter", "align": False,
        "allow_reverse": False}
    assert options_module.resample_options(dict(options, resample=0)) is None


def _uneven_pair():
    a = np.array([0.0, 0.05, 0.1, 0.15, 0.2, 1.6, np.pi])  # dense at one end
    b = np.linspace(0, np.pi, 9)
    source = poly_curve("Source", np.column_stack([np.cos(a), np.sin(a), 0 * a]))
    target = poly_curve("Target", np.column_stack([b - 1.5, 0.3 * np.sin(b), 0 * b]),
                        location=(3.0, 0.0, 0.0))
    select_pair(source, target)
    return source, target


def _frame_points(index):
    obj = next(o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"
               and o.name.endswith(f"{index:03d}"))
    co = np.array([p.co[:3] for p in obj.data.splines[0].points])
    return world(obj, co)


def test_resample_spacing_arc_length_versus_parameter(empty_scene):
    """Arc length: the resampled source has (nearly) equal chords; parameter spacing keeps the
    source's uneven distribution (independent check: chord lengths of frame 0)."""
    _uneven_pair()
    spread = {}
    for spacing in ("ARC_LENGTH", "PARAMETER"):
        assert bpy.ops.intrinsic_morph.bake(output="FRAMES", count=1, resample=13,
                                            resample_spacing=spacing) == {"FINISHED"}
        chords = np.linalg.norm(np.diff(_frame_points(0), axis=0), axis=1)
        spread[spacing] = chords.max() / chords.min()
    assert spread["ARC_LENGTH"] < 1.25  # chords cut the corner a little
    assert spread["PARAMETER"] > 2 * spread["ARC_LENGTH"]


def test_resample_align_of_cyclic_splines(empty_scene):
    """A ring whose target's points start a third of the way round: with alignment the
    resampled target starts at the point nearest the source's start (angle 0), without it
    at its own first point (angle 120 degrees)."""
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    b = np.linspace(0, 2 * np.pi, 15, endpoint=False) + 2 * np.pi / 3
    def ring(t):
        return np.column_stack([np.cos(t), np.sin(t), 0 * t])
    source = poly_curve("Source", ring(a), cyclic=True)
    target = poly_curve("Target", ring(b), cyclic=True)
    select_pair(source, target)
    start_angle = {}
    for align in (True, False):
        assert bpy.ops.intrinsic_morph.bake(output="FRAMES", count=1, resample=15,
                                            resample_align=align) == {"FINISHED"}
        last = _frame_points(2)
        start_angle[align] = np.degrees(np.arctan2(last[0, 1], last[0, 0])) % 360
    assert min(start_angle[True], 360 - start_angle[True]) < 1.0
    assert start_angle[False] == pytest.approx(120.0, abs=1.0)


def test_bad_option_combinations_leave_the_scene_unchanged(empty_scene, tmp_path):
    source, target = make_pair("cube", "lattice")
    before = fingerprint()
    cases = [
        (dict(frame_start=10, frame_end=10), "Frame range is empty"),
        (dict(anchor_index=99), "Anchor vertex 99 does not exist"),
        (dict(anchor_vertex="ACTIVE"), "no active vertex"),
        (dict(output="PC2", cache_path="//x.pc2"), "Save the .blend first"),
        (dict(output="PC2", cache_path=str(tmp_path / "no" / "dir" / "x.pc2")), "does not exist"),
    ]
    for options, message in cases:
        with pytest.raises(RuntimeError, match=message):
            bpy.ops.intrinsic_morph.bake(**options)
        assert fingerprint() == before, options


def test_preview_on_a_ten_thousand_vertex_mesh(empty_scene):
    """A 100 x 100 grid bent by Simple Deform: the preview shows the source at t = 0, the
    target at t = 1, an in-between between them, and leaves nothing when stopped."""
    from real_meshes import deformed_copy, local_positions

    bpy.ops.mesh.primitive_grid_add(x_subdivisions=99, y_subdivisions=99, size=4)
    source = bpy.context.active_object
    source.name = "Source"
    assert len(source.data.vertices) == 10_000
    target = deformed_copy(source, "bend")
    select_pair(source, target)
    settings = empty_scene.intrinsic_morph
    before = fingerprint()
    assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
    preview = next(o for o in bpy.data.objects if "intrinsic_morph_preview" in o)
    shown = {}
    for t in (0.0, 0.5, 1.0):
        settings.preview_t = t
        shown[t] = world(preview, local_positions(preview.data))
    v0, v1 = world(source, local_positions(source.data)), world(target, local_positions(target.data))
    np.testing.assert_allclose(shown[0.0], v0, atol=1e-4)
    np.testing.assert_allclose(shown[1.0], v1, atol=1e-4)
    assert np.isfinite(shown[0.5]).all()
    assert np.abs(shown[0.5] - v0).max() > 0.1 and np.abs(shown[0.5] - v1).max() > 0.1
    bpy.ops.intrinsic_morph.preview(action="STOP")
    settings.preview_t = 0.5
    assert fingerprint() == before


def test_batch_flags_offer_the_operator_choices_and_defaults(extension):
    """Each enum flag of the batch script offers exactly the operator's items, and every flag's
    default is the operator's default (the script keeps its lists literal for --help)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("batch_bake_under_test", SCRIPT)
    batch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(batch)
    parser = batch.parser()
    options = batch.operator_options(parser.parse_args(["scene.blend"]))  # every flag default
    rna = bpy.ops.intrinsic_morph.bake.get_rna_type().properties
    actions = {a.dest: a for a in parser._actions}
    dest_of = {"output": "bake_output"}
    for name, value in options.items():
        prop = rna[name]
        action = actions[dest_of.get(name, name)]
        if prop.type == "ENUM":
            assert set(action.choices) == {i.identifier for i in prop.enum_items}, name
        if name != "cache_path":
            default = tuple(prop.default_array) if getattr(prop, "is_array", False) else prop.default
            assert value == default, (name, value, default)


def test_every_preference_default_reaches_the_scene_and_the_bake(empty_scene, extension):
    """Each add-on preference is a default of the bake option of the same name: changed in
    the preferences, it is what a new scene's panel starts from (and so what Bake uses)."""
    props = extension.module.blender.options
    prefs = bpy.context.preferences.addons[extension.module_name].preferences
    changed = {"method": "LINEAR", "closure": False, "blend": "EASE_IN", "anchor": "FIT",
               "frame_start": 3, "frame_end": 30, "count": 7, "output": "FRAMES",
               "continuity": "G2", "resample_spacing": "PARAMETER", "use_evaluated": True}
    assert set(changed) == set(props.PREFERENCE_OPTIONS)
    rna = bpy.ops.intrinsic_morph.bake.get_rna_type().properties
    original = {name: getattr(prefs, name) for name in changed}
    for name in changed:
        assert original[name] == rna[name].default, name  # preferences start at the defaults
    try:
        for name, value in changed.items():
            setattr(prefs, name, value)
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        settings = bpy.context.scene.intrinsic_morph
        assert {name: getattr(settings, name) for name in changed} == changed
    finally:
        for name, value in original.items():
            setattr(prefs, name, value)


def test_curve_frames_of_a_sheared_source_sit_on_the_source(empty_scene):
    """A poly curve rotated under a non-uniformly scaled parent (shear in its world matrix):
    frame 0 lies on the source and the last frame on the target, in world space."""
    a = np.linspace(0, np.pi, 7)
    source = poly_curve("Source", np.column_stack([np.cos(a), np.sin(a), 0 * a]))
    target = poly_curve("Target", np.column_stack([a - 1.5, 0.3 * np.sin(a), 0 * a]),
                        location=(0, 3, 0))
    parent = bpy.data.objects.new("Rig", None)
    bpy.context.scene.collection.objects.link(parent)
    parent.scale, parent.rotation_euler = (1.0, 0.4, 1.0), (0.3, 0.0, 0.0)
    source.parent, source.rotation_euler = parent, (0.0, 0.0, 0.7)
    bpy.context.view_layer.update()
    select_pair(source, target)
    assert bpy.ops.intrinsic_morph.bake(output="FRAMES", count=2) == {"FINISHED"}
    def points(o):
        return world(o, np.array([p.co[:3] for p in o.data.splines[0].points]))
    frames = sorted((o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"),
                    key=lambda o: o.name)
    def basis(o):
        return np.array([p.co[:3] for p in o.data.splines[0].points]) @ \
            np.array(o.matrix_basis)[:3, :3].T + np.array(o.matrix_basis)[:3, 3]
    np.testing.assert_allclose(basis(frames[0]), points(source), atol=2e-5)
    np.testing.assert_allclose(basis(frames[-1]), points(target), atol=2e-5)


def test_a_file_saved_during_the_preview_reopens_without_the_preview_copy(empty_scene, tmp_path):
    source, target = make_pair("cone", "bend")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "before.blend"))
    assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
    path = tmp_path / "with_preview.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.intrinsic_morph.preview(action="STOP")
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "before.blend"))
    before = fingerprint()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert not any("intrinsic_morph_preview" in o for o in bpy.data.objects)
    assert not bpy.context.scene.intrinsic_morph.preview_active
    after = fingerprint()
    assert after["objects"] == before["objects"] and after["meshes"] == before["meshes"]
