"""The Morph sidebar panel and live preview, without a window.

Background Blender never draws panels, so the panel's ``draw`` is called with a recording
layout: every ``prop`` must name a real property of the holder, every ``operator`` a
registered operator.
"""

import bpy
import numpy as np
import pytest
from morph_helpers import build_scene, fingerprint, world_positions


class RecordingLayout:
    """Stands in for bpy.types.UILayout; records what the panel puts on it."""

    def __init__(self, record):
        self.record = record
        self.use_property_split = self.use_property_decorate = False
        self.operator_context = "EXEC_DEFAULT"
        self.active = self.enabled = True
        self.scale_y = 1.0

    def _child(self, *args, **kwargs):
        return RecordingLayout(self.record)

    row = column = box = split = grid_flow = _child

    def prop(self, holder, name, **kwargs):
        assert hasattr(holder, name) or name in holder.bl_rna.properties, name
        self.record.setdefault("props", []).append(name)

    def operator(self, idname, **kwargs):
        namespace, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, namespace), name), idname
        self.record.setdefault("operators", []).append(idname)
        holder = type("Props", (), {})()
        self.record.setdefault("operator_props", {})[idname] = holder.__dict__
        return holder

    def label(self, text="", **kwargs):
        self.record.setdefault("labels", []).append(text)

    def separator(self, **kwargs):
        pass

    def menu(self, idname, **kwargs):
        self.record.setdefault("menus", []).append(idname)


def _draw(panel_class):
    record = {}
    fake = type("FakePanel", (), {"layout": RecordingLayout(record),
                                  "bl_idname": panel_class.bl_idname})()
    panel_class.draw(fake, bpy.context)
    return record


def _panel_class():
    return bpy.types.VIEW3D_PT_intrinsic_morph


def test_panel_is_in_the_sidebar_morph_tab(extension):
    cls = _panel_class()
    assert (cls.bl_space_type, cls.bl_region_type, cls.bl_category) == ("VIEW_3D", "UI", "Morph")


def test_panel_shows_every_option_and_the_pair(empty_scene):
    build_scene("bending_bar")
    record = _draw(_panel_class())
    for name in ("method", "closure", "blend", "anchor", "anchor_vertex", "anchor_index",
                 "frame_start", "frame_end", "count", "output", "use_evaluated", "preview_t",
                 "source", "target", "keep_outputs"):
        assert name in record["props"], name
    assert "continuity" not in record["props"]  # only for Bezier curves
    assert {"intrinsic_morph.bake", "intrinsic_morph.clear",
            "intrinsic_morph.preview"} <= set(record["operators"])
    assert "From the selection: 'Source' to 'Target' (active)" in " ".join(record["labels"])
    # The Bake button carries the scene's settings to the operator.
    settings = empty_scene.intrinsic_morph
    assert record["operator_props"]["intrinsic_morph.bake"]["count"] == settings.count


def test_panel_explains_a_bad_selection_and_shows_the_report(empty_scene):
    source, target = build_scene("bending_bar")
    source.select_set(False)
    record = _draw(_panel_class())
    assert any("exactly two objects" in text for text in record["labels"])
    source.select_set(True)
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3)
    record = _draw(_panel_class())
    assert any(text.startswith("Edges off by") for text in record["labels"])


def test_cubic_bezier_parameters_shown_when_chosen(empty_scene):
    build_scene("bending_bar")
    empty_scene.intrinsic_morph.blend = "CUBIC_BEZIER"
    assert "bezier" in _draw(_panel_class())["props"]


def test_preview_follows_t_and_leaves_nothing(empty_scene):
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    settings.method = "LINEAR"
    before = fingerprint()
    assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
    preview = next(o for o in bpy.data.objects if "intrinsic_morph_preview" in o)
    v0, v1 = world_positions(source), world_positions(target)
    for t in (0.0, 0.3, 1.0):
        settings.preview_t = t  # the slider's update callback moves the copy
        np.testing.assert_allclose(world_positions(preview), v0 + t * (v1 - v0), atol=1e-5)
    assert settings.preview_active
    bpy.ops.intrinsic_morph.preview(action="STOP")
    assert not settings.preview_active
    settings.preview_t = 0.5  # restore the value fingerprint() does not look at anyway
    assert fingerprint() == before


def test_preview_refuses_a_bad_pair(empty_scene):
    source, target = build_scene("bending_bar")
    target.select_set(False)
    assert not bpy.ops.intrinsic_morph.preview.poll()


def test_preferences_defaults_reach_new_scene_settings(empty_scene, extension):
    prefs = bpy.context.preferences.addons[extension.module_name].preferences
    prefs.count, prefs.method, prefs.frame_end = 11, "LINEAR", 40
    try:
        # A file loaded after the preferences changed starts from them (load_post handler)...
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        settings = bpy.context.scene.intrinsic_morph
        assert (settings.count, settings.method, settings.frame_end) == (11, "LINEAR", 40)
        assert settings.defaults_loaded
        # ...and keeps its own settings afterwards; Load Morph Defaults brings them back.
        settings.count = 3
        bpy.ops.intrinsic_morph.load_defaults()
        assert settings.count == 11
    finally:
        prefs.count, prefs.method, prefs.frame_end = 5, "MSI", 25


def test_operators_are_in_the_object_menu_for_f3_search(extension):
    record = {}
    fake = type("FakeMenu", (), {"layout": RecordingLayout(record)})()
    bpy.types.VIEW3D_MT_intrinsic_morph.draw(fake, bpy.context)
    assert record["operators"] == ["intrinsic_morph.bake", "intrinsic_morph.clear",
                                   "intrinsic_morph.preview", "intrinsic_morph.load_defaults"]
    assert any(getattr(f, "__name__", "") == "_object_menu"
               for f in bpy.types.VIEW3D_MT_object._dyn_ui_initialize())
    for name in ("bake", "clear", "preview"):
        options = getattr(bpy.types, f"INTRINSIC_MORPH_OT_{name}").bl_options
        assert "REGISTER" in options and ("UNDO" in options or name == "preview")


def test_curve_preview_shows_the_blend_and_leaves_nothing(empty_scene):
    build_scene("bezier_pair")
    settings = empty_scene.intrinsic_morph
    settings.method = "LINEAR"
    settings.continuity = "NONE"  # the points as they are: the straight line between them
    before = fingerprint()
    assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
    preview = next(o for o in bpy.data.objects if "intrinsic_morph_preview" in o)
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]

    def world_co(obj):
        m = np.array(obj.matrix_world)
        co = np.array([p.co[:] for p in obj.data.splines[0].bezier_points])
        return co @ m[:3, :3].T + m[:3, 3]

    settings.preview_t = 0.25
    np.testing.assert_allclose(world_co(preview),
                               0.75 * world_co(source) + 0.25 * world_co(target), atol=1e-5)
    bpy.ops.intrinsic_morph.preview(action="STOP")
    settings.preview_t = 0.5
    assert fingerprint() == before


def test_curve_options_replace_the_mesh_ones_for_bezier_curves(empty_scene):
    build_scene("bezier_pair")
    props = _draw(_panel_class())["props"]
    assert "continuity" in props and "resample" in props
    assert "anchor" not in props and "use_evaluated" not in props


def test_preview_of_a_source_with_shape_keys_leaves_no_orphan_key(empty_scene):
    source, target = build_scene("bending_bar")
    source.shape_key_add(name="Basis")
    source.shape_key_add(name="Mine").value = 0.2
    empty_scene.intrinsic_morph.method = "LINEAR"
    before = fingerprint()
    bpy.ops.intrinsic_morph.preview(action="START")
    empty_scene.intrinsic_morph.preview_t = 0.7
    bpy.ops.intrinsic_morph.preview(action="STOP")
    empty_scene.intrinsic_morph.preview_t = 0.5
    assert fingerprint() == before


def test_preview_follows_option_changes(empty_scene):
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    settings.method = "LINEAR"
    settings.preview_t = 0.5
    bpy.ops.intrinsic_morph.preview(action="START")
    def preview():
        return next(o for o in bpy.data.objects if "intrinsic_morph_preview" in o)
    straight = world_positions(preview())
    settings.method = "MSI"  # the preview is prepared again with the new method
    intrinsic = world_positions(preview())
    assert np.abs(intrinsic - straight).max() > 0.1
    settings.blend = "SMOOTHSTEP"  # f(0.5) = 0.5 for smoothstep: same shape half way
    np.testing.assert_allclose(world_positions(preview()), intrinsic, atol=1e-4)
    bpy.ops.intrinsic_morph.preview(action="STOP")
    assert not any("intrinsic_morph_preview" in o for o in bpy.data.objects)


@pytest.mark.parametrize("name", ["horse", "gourd_tyre", "nurbs_pair", "plane_flip"])
def test_preview_on_sample_scenes_reaches_the_target_and_leaves_nothing(empty_scene, name):
    source, target = build_scene(name)
    settings = empty_scene.intrinsic_morph
    before = fingerprint()
    assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
    preview = next(o for o in bpy.data.objects if "intrinsic_morph_preview" in o)
    settings.preview_t = 1.0
    if source.type == "MESH":  # at t = 1 the preview is the target (MSI reproduces keys)
        np.testing.assert_allclose(world_positions(preview), world_positions(target), atol=1e-4)
    else:
        m0, m1 = np.array(preview.matrix_world), np.array(target.matrix_world)
        co0 = np.array([p.co[:3] for p in preview.data.splines[0].points])
        co1 = np.array([p.co[:3] for p in target.data.splines[0].points])
        np.testing.assert_allclose(co0 @ m0[:3, :3].T + m0[:3, 3], co1 @ m1[:3, :3].T + m1[:3, 3],
                                   atol=1e-4)
    settings.preview_t = 0.5
    bpy.ops.intrinsic_morph.preview(action="STOP")
    assert fingerprint() == before
