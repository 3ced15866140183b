"""Curve bakes through K keys: the shape keys of a Bezier curve and a list of poly curves
equal ``core.SplineKeysBlender`` on the same world-space points (read here)."""

import bpy
import numpy as np
import pytest
from morph_helpers import fingerprint

from addon.core import SplineKeysBlender
from addon.core.curves import Spline


def _world(obj, points):
    m = np.array(obj.matrix_world)
    return points @ m[:3, :3].T + m[:3, 3]


def _bezier_rows(obj, data):
    """(k, 3, 3) world (handle_left, co, handle_right) of bezier points or key points."""
    return np.stack([_world(obj, np.array([p.handle_left[:], p.co[:], p.handle_right[:]]))
                     for p in data])


def _bezier_with_keys(scene):
    bpy.ops.curve.primitive_bezier_curve_add(location=(0.5, 0.0, 0.0))
    obj = bpy.context.active_object
    obj.data.dimensions = "3D"
    basis = obj.shape_key_add(name="Basis", from_mix=False)
    for i, lift in enumerate((0.6, -0.4, 1.1), start=1):
        block = obj.shape_key_add(name=f"Lift {i}", from_mix=False)
        for j, point in enumerate(block.data):
            shift = np.array([0.0, 0.2 * i * (j + 1), lift * (j + 0.5)])
            for attr in ("co", "handle_left", "handle_right"):
                setattr(point, attr, np.array(getattr(point, attr)[:]) + shift)
        block.relative_key = basis
    scene.intrinsic_morph.key_source = "SHAPE_KEYS"
    keys = [[Spline(kind="BEZIER", points=_bezier_rows(obj, b.data))]
            for b in obj.data.shape_keys.key_blocks]
    return obj, keys


def test_bezier_shape_keys_bake_to_shape_keys_as_the_core_blends(empty_scene):
    obj, keys = _bezier_with_keys(empty_scene)
    assert bpy.ops.intrinsic_morph.bake(key_source="SHAPE_KEYS", count=1, frame_start=1,
                                        frame_end=13, continuity="G1") == {"FINISHED"}
    # four keys spread over 1..13 (no keyframes): 1, 5, 9, 13, one in-between a segment
    times = np.array([0, 2, 4, 6, 8, 10, 12]) / 12
    expected = SplineKeysBlender(keys, times=np.array([0, 4, 8, 12]) / 12,
                                 continuity="G1").at(times)
    shape_keys = obj.data.shape_keys
    ours = list(shape_keys["intrinsic_morph_keys"])
    assert len(ours) == 6
    for name, frame in zip(ours, expected[1:]):
        np.testing.assert_allclose(_bezier_rows(obj, shape_keys.key_blocks[name].data),
                                   frame[0].points, atol=1e-5)
    np.testing.assert_allclose(expected[2][0].points, keys[1][0].points, atol=1e-9)
    assert all(shape_keys.key_blocks[f"Lift {i}"].mute for i in (1, 2, 3))
    assert empty_scene.intrinsic_morph.report.startswith("1 spline, none resampled.")


def _poly_waves(scene, counts, bows):
    """Poly curves of ``counts`` points bowed by ``bows``, in the Object list at 1, 4, 10."""
    objects = []
    for i, (count, bow) in enumerate(zip(counts, bows)):
        curve = bpy.data.curves.new(f"Wave {i}", "CURVE")
        curve.dimensions = "3D"
        spline = curve.splines.new("POLY")
        x = np.linspace(0, 3, count)
        pts = np.column_stack([x, np.zeros(count), bow * np.sin(x), np.ones(count)])
        spline.points.add(count - 1)
        spline.points.foreach_set("co", pts.ravel())
        obj = bpy.data.objects.new(f"Wave {i}", curve)
        obj.location = (0.0, 2.0 * i, 0.0)
        scene.collection.objects.link(obj)
        objects.append(obj)
    bpy.context.view_layer.update()
    settings = scene.intrinsic_morph
    settings.key_source = "OBJECTS"
    for obj, frame in zip(objects, (1, 4, 10)):
        item = settings.keys.add()
        item.object, item.frame = obj, frame
    keys = [[Spline(kind="POLY", points=_world(o, np.array([p.co[:3] for p in
                                                            o.data.splines[0].points])))]
            for o in objects]
    return objects, keys


def _baked_poly_points():
    """World points of the first spline of every baked frame object, in frame order."""
    baked = sorted((o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"),
                   key=lambda o: o.name)
    return [_world(o, np.array([p.co[:3] for p in o.data.splines[0].points])) for o in baked]


def test_poly_curve_list_bakes_frames_as_the_core_blends(empty_scene):
    _, keys = _poly_waves(empty_scene, (8, 8, 8), (0.0, 0.8, -0.5))
    assert bpy.ops.intrinsic_morph.bake(key_source="OBJECTS", count=2, output="FRAMES",
                                        hide_keys=False, interpolation="LINEAR") == {"FINISHED"}
    frames = np.array([1, 2, 3, 4, 6, 8, 10], dtype=float)
    expected = SplineKeysBlender(keys, times=np.array([0, 3, 9]) / 9,
                                 interpolation="linear").at((frames - 1) / 9)
    baked = _baked_poly_points()
    assert len(baked) == len(frames)
    for points, frame in zip(baked, expected):
        np.testing.assert_allclose(points, frame[0].points, atol=1e-5)


def test_curve_keys_of_different_point_counts_resample_as_the_core_does(empty_scene):
    _, keys = _poly_waves(empty_scene, (8, 13, 5), (0.8, 0.2, -0.4))
    assert bpy.ops.intrinsic_morph.bake(key_source="OBJECTS", count=2, output="FRAMES",
                                        hide_keys=False, resample=11) == {"FINISHED"}
    frames = np.array([1, 2, 3, 4, 6, 8, 10], dtype=float)
    expected = SplineKeysBlender(keys, times=np.array([0, 3, 9]) / 9,
                                 resample={"count": 11}).at((frames - 1) / 9)
    baked = _baked_poly_points()
    assert len(baked) == len(frames)
    for points, frame in zip(baked, expected):
        assert len(points) == 11
        np.testing.assert_allclose(points, frame[0].points, atol=1e-5)
    # shape keys cannot hold 11 points on an 8-point source: refused, nothing written
    before = fingerprint()
    with pytest.raises(RuntimeError, match="shape keys cannot hold them"):
        bpy.ops.intrinsic_morph.bake(key_source="OBJECTS", output="SHAPE_KEYS", resample=11)
    assert fingerprint() == before


def test_curve_keys_of_different_point_counts_are_refused_by_name(empty_scene):
    bpy.ops.curve.primitive_bezier_curve_add()
    a = bpy.context.active_object
    bpy.ops.curve.primitive_bezier_circle_add(location=(0, 3, 0))
    b = bpy.context.active_object
    bpy.ops.curve.primitive_bezier_curve_add(location=(0, 6, 0))
    c = bpy.context.active_object
    settings = empty_scene.intrinsic_morph
    settings.key_source = "OBJECTS"
    for obj, frame in zip((a, c, b), (1, 10, 20)):
        item = settings.keys.add()
        item.object, item.frame = obj, frame
    before = fingerprint()
    with pytest.raises(RuntimeError, match=f"Keys '{a.name}' and '{b.name}'"):
        bpy.ops.intrinsic_morph.bake(key_source="OBJECTS", output="FRAMES")
    assert fingerprint() == before
