"""Curve objects through Blender: read splines, bake curve shape keys, read them back."""

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from addon.blender import io_curve
from addon.core import MorphError, bezier_continuity_report, blend_splines, resample
from addon.core import bezier as bz
from tests.shapes import g2_bezier_spline

TIMES = np.linspace(0.0, 1.0, 9)[1:-1]


def random_g2(rng, k, cyclic):
    """A random G2 Bezier spline (T polygon, inner handles at r < s, co by the G2 split).

    T is a noisy circle: tame key pairs, whose MSI in-betweens close (errata 6).
    """
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    t = 3 * np.stack([np.cos(a), np.sin(a), 0 * a], 1) + 0.1 * rng.normal(size=(k, 3))
    r, s = rng.uniform(0.2, 0.4, k), rng.uniform(0.6, 0.8, k)
    # Built as a cyclic spline even for open use: the end handles are left as they fall.
    return g2_bezier_spline(t, r, s, cyclic=True)


def handle_type_value(name):
    return bpy.types.BezierSplinePoint.bl_rna.properties["handle_left_type"].enum_items[name].value


def bezier_object(name, splines, cyclic, matrix):
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions = "3D"
    inv = np.linalg.inv(np.array(matrix))
    for spl in splines:
        sp = cu.splines.new("BEZIER")
        sp.bezier_points.add(len(spl) - 1)
        sp.use_cyclic_u = cyclic
        local = spl @ inv[:3, :3].T + inv[:3, 3]
        for attr, i in (("handle_left", 0), ("co", 1), ("handle_right", 2)):
            sp.bezier_points.foreach_set(attr, local[:, i].astype(np.float32).ravel())
        aligned = handle_type_value("ALIGNED")
        sp.bezier_points.foreach_set("handle_left_type", np.full(len(spl), aligned, np.int32))
        sp.bezier_points.foreach_set("handle_right_type", np.full(len(spl), aligned, np.int32))
        sp.bezier_points.foreach_set("radius", np.linspace(0.5, 2.0, len(spl)).astype(np.float32))
    ob = bpy.data.objects.new(name, cu)
    ob.matrix_world = matrix
    bpy.context.scene.collection.objects.link(ob)
    return ob


def world(rng):
    angles = rng.uniform(-1, 1, 3)
    return (Matrix.Translation(rng.normal(size=3)) @ Matrix.Rotation(angles[0], 4, "X")
            @ Matrix.Rotation(angles[1], 4, "Z") @ Matrix.Diagonal((1.5, 1.5, 1.5, 1.0)))


@pytest.mark.parametrize("method", ["linear", "msi"])
def test_bezier_round_trip_keeps_g2(empty_scene, method):
    rng = np.random.default_rng(0)
    keys = [[random_g2(rng, 7, True), random_g2(rng, 5, True)] for _ in range(2)]
    src = bezier_object("Source", keys[0], True, world(rng))
    dst = bezier_object("Target", keys[1], True, world(rng))
    s0, s1 = io_curve.read_splines(src), io_curve.read_splines(dst)
    for read, made in zip(s0, keys[0]):
        np.testing.assert_allclose(read.points, made, atol=1e-5)  # world space, float32
    io_curve.check_compatible(s0, s1)
    frames, report = blend_splines(s0, s1, TIMES, method=method, continuity="G2")
    assert report["G2"] == 12 and report["none"] == 0
    plain, _ = blend_splines(s0, s1, TIMES, method=method)

    info = io_curve.write_curve_shape_keys(src, frames, [f"t{t:.3f}" for t in TIMES])
    assert info["free_handles"] == 2 * 12  # ALIGNED -> FREE, both sides of every point
    assert all(bp.handle_left_type == "FREE" for sp in src.data.splines for bp in sp.bezier_points)
    blocks = src.data.shape_keys.key_blocks
    assert [kb.name for kb in blocks] == ["Basis"] + info["keys"]
    for kb, frame, flat in zip(blocks[1:], frames, plain):
        back = io_curve.read_splines(src, key_block=kb)
        for spl, want, bad in zip(back, frame, flat):
            np.testing.assert_allclose(spl.points, want.points, atol=1e-4)
            np.testing.assert_allclose(spl.radius, want.radius, atol=1e-6)
            rep = bezier_continuity_report(spl.points, cyclic=True)
            assert rep["max_angle"] < 1e-4 and rep["max_curvature_rel"] < 1e-3
            angle, curv = bz.joint_continuity(bad.points, cyclic=True)
            assert np.nanmax(curv) > 1e-2  # the unbalanced blend is not G2
    # Blender itself shows our in-between: its tessellation of the curve with one key at
    # value 1 is the Bezier curve of that frame (handles kept, not recomputed).
    src.data.resolution_u = 6
    mid = len(frames) // 2
    for i, kb in enumerate(blocks[1:]):
        kb.value = 1.0 if i == mid else 0.0
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = src.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    shown = np.array([v.co[:] for v in mesh.vertices]) @ np.array(src.matrix_world)[:3, :3].T \
        + np.array(src.matrix_world)[:3, 3]
    evaluated.to_mesh_clear()
    want = np.concatenate([resample.sample_bezier(s.points, 6 * s.count, spacing="parameter",
                                                  cyclic=True) for s in frames[mid]])
    np.testing.assert_allclose(shown, want, atol=1e-4)
    # The basis key still holds the source shape.
    np.testing.assert_allclose(io_curve.read_splines(src, key_block=blocks[0])[0].points,
                               s0[0].points, atol=1e-5)


def test_mixed_poly_and_nurbs_round_trip(empty_scene):
    rng = np.random.default_rng(1)
    cu = bpy.data.curves.new("Mixed", "CURVE")
    cu.dimensions = "3D"
    poly = cu.splines.new("POLY")
    poly.points.add(5)
    nurbs = cu.splines.new("NURBS")
    nurbs.points.add(6)
    nurbs.order_u = 3
    bez = cu.splines.new("BEZIER")
    bez.bezier_points.add(2)
    for sp in (poly, nurbs):
        co = np.concatenate([rng.normal(size=(len(sp.points), 3)),
                             rng.uniform(0.5, 2, (len(sp.points), 1))], axis=1)
        sp.points.foreach_set("co", co.astype(np.float32).ravel())
        sp.points.foreach_set("tilt", rng.normal(size=len(sp.points)).astype(np.float32))
    bez.bezier_points.foreach_set("co", rng.normal(size=9).astype(np.float32))
    ob = bpy.data.objects.new("Mixed", cu)
    bpy.context.scene.collection.objects.link(ob)
    s0 = io_curve.read_splines(ob)
    assert [s.kind for s in s0] == ["POLY", "NURBS", "BEZIER"]
    assert s0[1].order_u == 3 and s0[1].weights is not None and s0[0].weights is None
    s1 = [io_curve.Spline(s.kind, s.points * 1.3 + 0.2, weights=s.weights, radius=s.radius_or_default() * 2,
                          tilt=s.tilt_or_default() + 0.5, cyclic=s.cyclic, order_u=s.order_u,
                          resolution=s.resolution, flags=s.flags) for s in s0]
    frames, _ = blend_splines(s0, s1, [0.25, 0.5])
    info = io_curve.write_curve_shape_keys(ob, frames, ["a", "b"])
    assert info["weights_not_keyed"] == 0
    for kb, frame in zip(ob.data.shape_keys.key_blocks[1:], frames):
        for back, want in zip(io_curve.read_splines(ob, key_block=kb), frame):
            np.testing.assert_allclose(back.points, want.points, atol=1e-5)
            np.testing.assert_allclose(back.radius, want.radius, atol=1e-6)
            np.testing.assert_allclose(back.tilt, want.tilt, atol=1e-6)


def test_per_frame_curve_data(empty_scene):
    rng = np.random.default_rng(2)
    src = bezier_object("Source", [random_g2(rng, 6, False)], False, Matrix.Identity(4))
    splines = io_curve.read_splines(src)
    for template in (None, src.data):
        cu = io_curve.new_curve_data("Frame", splines, template=template)
        ob = bpy.data.objects.new("Frame", cu)
        bpy.context.scene.collection.objects.link(ob)
        back = io_curve.read_splines(ob)
        np.testing.assert_allclose(back[0].points, splines[0].points, atol=1e-6)
        assert back[0].cyclic is False
        assert all(bp.handle_left_type == "FREE" for bp in cu.splines[0].bezier_points)


def test_surface_read_and_template_copy(empty_scene):
    bpy.ops.surface.primitive_nurbs_surface_torus_add()
    ob = bpy.context.active_object
    (spl,) = io_curve.read_splines(ob)
    assert spl.grid == (8, 8) and spl.cyclic and spl.cyclic_v and spl.count == 64
    moved = io_curve.Spline(**{**spl.__dict__, "points": spl.points * 0.5})
    cu = io_curve.new_curve_data("Half", [moved], template=ob.data, world_matrix=ob.matrix_world)
    assert cu.splines[0].point_count_u == 8
    back = io_curve.read_splines(bpy.data.objects.new("Half", cu), world=False)
    inverse = np.linalg.inv(np.array(ob.matrix_world))
    np.testing.assert_allclose(back[0].points, np.asarray(moved.points) @ inverse[:3, :3].T
                               + inverse[:3, 3], atol=1e-5)


def test_errors_leave_the_object_untouched(empty_scene):
    rng = np.random.default_rng(3)
    src = bezier_object("Source", [random_g2(rng, 6, True)], True, Matrix.Identity(4))
    dst = bezier_object("Target", [random_g2(rng, 7, True)], True, Matrix.Identity(4))
    s0, s1 = io_curve.read_splines(src), io_curve.read_splines(dst)
    with pytest.raises(MorphError, match="spline 0: point counts differ"):
        io_curve.check_compatible(s0, s1)
    with pytest.raises(MorphError, match="numbers of splines"):
        io_curve.check_compatible(s0, s0 + s0)
    frames, report = blend_splines(s0, s1, [0.5], resample={"count": 40, "output": "BEZIER"})
    assert report["splines"][0]["resampled"] and frames[0][0].count == 40
    # A resampled frame fits no key's structure: it becomes a new curve (per-frame output).
    cu = io_curve.new_curve_data("Resampled", frames[0])
    back = io_curve.read_splines(bpy.data.objects.new("Resampled", cu))
    assert back[0].kind == "BEZIER" and back[0].count == 40 and back[0].cyclic
    np.testing.assert_allclose(back[0].points, frames[0][0].points, atol=1e-5)
    with pytest.raises(MorphError, match="frame 0"):
        io_curve.write_curve_shape_keys(src, frames, ["x"])
    assert src.data.shape_keys is None
    assert all(bp.handle_left_type == "ALIGNED" for bp in src.data.splines[0].bezier_points)
    bpy.ops.mesh.primitive_cube_add()
    with pytest.raises(MorphError, match="not a curve"):
        io_curve.read_splines(bpy.context.active_object)


def test_surface_shape_keys_round_trip(empty_scene):
    bpy.ops.surface.primitive_nurbs_surface_torus_add()
    src = bpy.context.active_object
    dst = src.copy()
    dst.data = src.data.copy()
    dst.matrix_world = Matrix.Translation((2, 0, 1)) @ Matrix.Rotation(1.0, 4, "X") @ \
        Matrix.Rotation(0.3, 4, "Y")
    bpy.context.scene.collection.objects.link(dst)
    s0, s1 = io_curve.read_splines(src), io_curve.read_splines(dst)
    frames, _ = blend_splines(s0, s1, [0.5])
    io_curve.write_curve_shape_keys(src, frames, ["half"])
    (back,) = io_curve.read_splines(src, key_block=src.data.shape_keys.key_blocks["half"])
    np.testing.assert_allclose(back.points, frames[0][0].points, atol=1e-5)
    assert back.grid == (8, 8)
    # A turned copy: the MSI in-between keeps the control net's edges (seams included).
    from addon.core.curves import surface_faces

    quads = surface_faces(8, 8, True, True)
    edges = np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]]])
    lengths = [np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1) for p in (s0[0].points, back.points)]
    np.testing.assert_allclose(lengths[1], lengths[0], rtol=1e-5)
