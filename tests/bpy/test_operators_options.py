"""Every bake option reaches the engine: checked against independent computations."""

import bpy
import numpy as np
import pytest
from morph_helpers import build_scene, key_positions, world_positions


def _world_keys(source):
    m = np.array(source.matrix_world)
    blocks = source.data.shape_keys.key_blocks
    return {b.name: key_positions(b) @ m[:3, :3].T + m[:3, 3] for b in blocks}


def _smoothstep(t):
    return t * t * (3 - 2 * t)


def test_blend_function_shapes_the_straight_line_timing(empty_scene):
    source, target = build_scene("bending_bar")
    v0, v1 = world_positions(source), world_positions(target)
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3, blend="SMOOTHSTEP")
    keys = _world_keys(source)
    for i, name in enumerate(["Morph 01", "Morph 02", "Morph 03"], start=1):
        f = _smoothstep(i / 4)
        np.testing.assert_allclose(keys[name], v0 + f * (v1 - v0), atol=1e-5)


def test_cubic_bezier_parameters_equal_the_named_curve(empty_scene):
    source, target = build_scene("bending_bar")
    bpy.ops.intrinsic_morph.bake(method="MSI", count=3, blend="EASE_IN_OUT")
    named = _world_keys(source)
    bpy.ops.intrinsic_morph.bake(method="MSI", count=3, blend="CUBIC_BEZIER",
                                 bezier=(0.42, 0.0, 0.58, 1.0))
    custom = _world_keys(source)
    for name in named:
        np.testing.assert_allclose(custom[name], named[name], atol=1e-6)
    bpy.ops.intrinsic_morph.bake(method="MSI", count=3, blend="CUBIC_BEZIER",
                                 bezier=(0.1, 0.9, 0.2, 1.0))
    assert np.abs(_world_keys(source)["Morph 01"] - named["Morph 01"]).max() > 1e-3


@pytest.mark.parametrize("anchor, key", [("SOURCE", 0), ("TARGET", 1)])
def test_anchor_vertex_stays_where_the_anchor_mode_says(empty_scene, anchor, key):
    source, target = build_scene("bending_bar")
    anchor_index = 42
    fixed = (world_positions(source), world_positions(target))[key][anchor_index]
    bpy.ops.intrinsic_morph.bake(method="MSI", count=3, anchor=anchor, anchor_index=anchor_index)
    for name, points in _world_keys(source).items():
        if name.startswith("Morph") and name != "Morph Target":
            np.testing.assert_allclose(points[anchor_index], fixed, atol=1e-4, err_msg=name)


def test_interpolated_anchor_moves_on_the_straight_line(empty_scene):
    source, target = build_scene("bending_bar")
    v0, v1 = world_positions(source), world_positions(target)
    bpy.ops.intrinsic_morph.bake(method="MSI", count=1, anchor="INTERPOLATE", anchor_index=7)
    mid = _world_keys(source)["Morph 01"]
    np.testing.assert_allclose(mid[7], (v0[7] + v1[7]) / 2, atol=1e-4)


def test_closure_option_changes_the_intrinsic_result(empty_scene):
    source, target = build_scene("gourd_tyre")
    bpy.ops.intrinsic_morph.bake(method="MSI", count=1, closure=True)
    closed = _world_keys(source)["Morph 01"]
    bpy.ops.intrinsic_morph.bake(method="MSI", count=1, closure=False)
    plain = _world_keys(source)["Morph 01"]
    assert np.abs(closed - plain).max() > 1e-3


def test_frame_range_and_count_place_the_keyframes(empty_scene):
    source, target = build_scene("bending_bar")
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=4, frame_start=10, frame_end=35)
    keys = source.data.shape_keys.key_blocks
    for frame, name in ((15, "Morph 01"), (25, "Morph 03"), (35, "Morph Target")):
        empty_scene.frame_set(frame)
        assert keys[name].value == pytest.approx(1.0), (frame, name)
        assert sum(k.value for k in keys if k.name != "Basis") == pytest.approx(1.0)
    empty_scene.frame_set(5)  # before the range: the source shape
    assert all(k.value == pytest.approx(0.0) for k in keys if k.name != "Basis")


def _poly_curve(name, points, location=(0.0, 0.0, 0.0)):
    curve = bpy.data.curves.new(name, "CURVE")
    curve.dimensions = "3D"
    spline = curve.splines.new("POLY")
    spline.points.add(len(points) - 1)
    for point, co in zip(spline.points, points):
        point.co = (*co, 1.0)
    obj = bpy.data.objects.new(name, curve)
    obj.location = location
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _curve_pair_of_different_counts():
    a = np.linspace(0, np.pi, 5)
    b = np.linspace(0, np.pi, 8)
    source = _poly_curve("Source", np.column_stack([np.cos(a), np.sin(a), 0 * a]))
    target = _poly_curve("Target", np.column_stack([b - 1.5, 0.3 * np.sin(3 * b), 0 * b]),
                         (3.0, 0.0, 0.0))
    bpy.context.view_layer.update()
    source.select_set(True)
    target.select_set(True)
    bpy.context.view_layer.objects.active = target
    return source, target


def test_curves_of_different_counts_need_resampling(empty_scene):
    _curve_pair_of_different_counts()
    with pytest.raises(RuntimeError, match="point counts differ"):
        bpy.ops.intrinsic_morph.bake(method="MSI", output="FRAMES")


@pytest.mark.parametrize("kind", ["POLY", "BEZIER"])
def test_resampled_curves_bake_to_frames(empty_scene, kind):
    source, target = _curve_pair_of_different_counts()
    with pytest.raises(RuntimeError, match="shape keys cannot hold them"):
        bpy.ops.intrinsic_morph.bake(method="MSI", resample=12, resample_output=kind)
    assert bpy.ops.intrinsic_morph.bake(method="MSI", count=2, output="FRAMES", resample=12,
                                        resample_output=kind) == {"FINISHED"}
    frames = sorted((o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"),
                    key=lambda o: o.name)
    assert len(frames) == 4
    for obj in frames:
        spline = obj.data.splines[0]
        assert spline.type == kind
        points = spline.bezier_points if kind == "BEZIER" else spline.points
        assert len(points) == 12
    # The last frame lies on the target curve: its end points are the target's.
    m = np.array(frames[-1].matrix_world)
    last = frames[-1].data.splines[0]
    ends = [(last.bezier_points if kind == "BEZIER" else last.points)[i].co[:3] for i in (0, -1)]
    mt = np.array(target.matrix_world)
    wanted = [target.data.splines[0].points[i].co[:3] for i in (0, -1)]
    np.testing.assert_allclose(np.array(ends) @ m[:3, :3].T + m[:3, 3],
                               np.array(wanted) @ mt[:3, :3].T + mt[:3, 3], atol=1e-4)
