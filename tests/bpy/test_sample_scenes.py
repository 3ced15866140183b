"""Every sample scene: the committed .blend is current, and the bake operator works on it.

The intrinsic (MSI) bakes need the engine parts of each shape type (meshes: core.mesh,
polygons: core.polygon, curves: core.curves, NURBS nets: core.grid); a missing part fails
here with the operator's message, it is not skipped.
"""

import bpy
import numpy as np
import pytest
from morph_helpers import REPO_ROOT, build_scene, key_positions, world_positions

SCENES = ("bending_bar", "plane_flip", "horse", "gourd_tyre", "bezier_pair", "nurbs_pair",
          "bending_arm_keys")
MESH_SCENES = ("bending_bar", "plane_flip", "horse", "gourd_tyre")


def _open(name):
    bpy.ops.wm.open_mainfile(filepath=str(REPO_ROOT / "sample_scenes" / f"{name}.blend"))
    return bpy.data.objects["Source"], bpy.data.objects["Target"]


def _curve_points(obj, key_block=None):
    """(k, 3, 3) Bezier points (handle_left, co, handle_right) in world space."""
    m = np.array(obj.matrix_world)
    if key_block is None:
        pts = obj.data.splines[0].bezier_points
    else:
        pts = key_block.data
    arr = np.array([[p.handle_left[:], p.co[:], p.handle_right[:]] for p in pts])
    return arr @ m[:3, :3].T + m[:3, 3]


def _local_to_world(obj, local):
    m = np.array(obj.matrix_world)
    return local @ m[:3, :3].T + m[:3, 3]


def _edge_lengths(points, edges):
    return np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)


def _edges(obj):
    flat = np.empty(len(obj.data.edges) * 2, dtype=np.int32)
    obj.data.edges.foreach_get("vertices", flat)
    return flat.reshape(-1, 2)


@pytest.mark.parametrize("name", SCENES)
def test_committed_scene_is_current_and_ready(empty_scene, name):
    built_source, built_target = build_scene(name)
    built = {}
    for obj in (built_source, built_target):
        if obj.type == "MESH":
            built[obj.name] = world_positions(obj)
        else:
            built[obj.name] = np.array([p.co[:] for sp in obj.data.splines
                                        for p in (sp.bezier_points if sp.type == "BEZIER"
                                                  else sp.points)])
    source, target = _open(name)
    assert bpy.context.view_layer.objects.active == target
    assert {o.name for o in bpy.context.selected_objects} == {"Source", "Target"}
    assert len(bpy.data.texts["README"].as_string()) > 80
    for obj in (source, target):
        if obj.type == "MESH":
            now = world_positions(obj)
        else:
            now = np.array([p.co[:] for sp in obj.data.splines
                            for p in (sp.bezier_points if sp.type == "BEZIER" else sp.points)])
        np.testing.assert_allclose(now, built[obj.name], atol=1e-6,
                                   err_msg=f"{name}.blend is stale: run make_scenes.py")


@pytest.mark.parametrize("name", MESH_SCENES)
def test_straight_line_bake_on_mesh_scene(empty_scene, name):
    source, target = _open(name)
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3) == {"FINISHED"}
    keys = source.data.shape_keys.key_blocks
    v0, v1 = world_positions(source), world_positions(target)
    np.testing.assert_allclose(_local_to_world(source, key_positions(keys["Morph 02"])),
                               (v0 + v1) / 2, atol=1e-5)


@pytest.mark.parametrize("name", MESH_SCENES)
def test_intrinsic_bake_on_mesh_scene_reproduces_keys_and_keeps_lengths(empty_scene, name):
    source, target = _open(name)
    result = bpy.ops.intrinsic_morph.bake(method="MSI", count=3)
    assert result == {"FINISHED"}
    keys = source.data.shape_keys.key_blocks
    v0, v1 = world_positions(source), world_positions(target)
    np.testing.assert_allclose(_local_to_world(source, key_positions(keys["Morph Target"])), v1,
                               atol=1e-4)
    # Half way, edges are closer to the keys' mean length than straight lines get them.
    edges = _edges(source)
    mid = _local_to_world(source, key_positions(keys["Morph 02"]))
    expected = (_edge_lengths(v0, edges) + _edge_lengths(v1, edges)) / 2

    def rms(points):
        return np.sqrt(np.mean(((_edge_lengths(points, edges) - expected) / expected) ** 2))

    msi_error, linear_error = rms(mid), rms((v0 + v1) / 2)
    assert msi_error < 0.75 * linear_error, (msi_error, linear_error)
    assert bpy.context.scene.intrinsic_morph.report


@pytest.mark.parametrize("continuity", ["G1", "G2"])
def test_bezier_pair_with_balancing_keeps_joints_smooth(empty_scene, continuity):
    source, target = _open("bezier_pair")
    assert bpy.ops.intrinsic_morph.bake(method="MSI", count=3, continuity=continuity) == {"FINISHED"}
    keys = source.data.shape_keys.key_blocks
    np.testing.assert_allclose(_curve_points(source, keys["Morph Target"]),
                               _curve_points(target), atol=1e-4)
    mid = _curve_points(source, keys["Morph 02"])
    for joint in (1, 2):  # both inner joints are at least G1 in both keys
        left = mid[joint, 1] - mid[joint, 0]
        right = mid[joint, 2] - mid[joint, 1]
        cosine = left @ right / (np.linalg.norm(left) * np.linalg.norm(right))
        assert cosine == pytest.approx(1.0, abs=1e-5), (continuity, joint)
    expected = ("Joints: 1 with smooth curvature (G2), 1 with smooth tangents (G1)"
                if continuity == "G2" else
                "Joints: 0 with smooth curvature (G2), 2 with smooth tangents (G1)")
    assert expected in bpy.context.scene.intrinsic_morph.report
    if continuity == "G2":  # joint 2 is G2 in both keys: equal curvature vectors half way
        left, right = _side_curvatures(mid, 2)
        assert np.linalg.norm(left - right) < 1e-3 * np.linalg.norm(left), (left, right)


def _side_curvatures(points, k):
    """Curvature vectors at Bezier point k from the segment before and the one after it."""
    pm2, pm1, p0, p1, p2 = points[k - 1, 2], points[k, 0], points[k, 1], points[k, 2], \
        points[k + 1, 0]

    def curvature(d1, d2):
        t = d1 / np.linalg.norm(d1)
        return (d2 - (d2 @ t) * t) / (d1 @ d1)

    return (curvature(3 * (p0 - pm1), 6 * (p0 - 2 * pm1 + pm2)),
            curvature(3 * (p1 - p0), 6 * (p2 - 2 * p1 + p0)))


def test_bezier_pair_keys_have_the_joints_the_note_says(empty_scene):
    source, target = _open("bezier_pair")
    for obj, g2_joints in ((source, (1, 2)), (target, (2,))):
        points = _curve_points(obj)
        for joint in (1, 2):
            left, right = _side_curvatures(points, joint)
            matched = np.linalg.norm(left - right) < 1e-4 * np.linalg.norm(left)
            assert matched == (joint in g2_joints), (obj.name, joint)


def test_bezier_pair_frames_output(empty_scene):
    source, target = _open("bezier_pair")
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2, output="FRAMES") == {"FINISHED"}
    frames = sorted((o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"),
                    key=lambda o: o.name)
    assert len(frames) == 4 and all(o.type == "CURVE" for o in frames)
    np.testing.assert_allclose(_curve_points(frames[-1]), _curve_points(target), atol=1e-5)
    np.testing.assert_allclose(_curve_points(frames[0]), _curve_points(source), atol=1e-5)


def test_nurbs_pair_bakes_both_ways(empty_scene):
    source, target = _open("nurbs_pair")
    for method in ("LINEAR", "MSI"):
        assert bpy.ops.intrinsic_morph.bake(method=method, count=3) == {"FINISHED"}
        keys = source.data.shape_keys.key_blocks
        final = np.array([p.co[:] for p in keys["Morph Target"].data])
        wanted = np.array([p.co[:3] for p in target.data.splines[0].points])
        np.testing.assert_allclose(_local_to_world(source, final),
                                   _local_to_world(target, wanted), atol=1e-4)


def test_curve_bakes_of_both_kinds_clear_to_the_original(empty_scene):
    from morph_helpers import fingerprint

    source, target = _open("bezier_pair")
    for point in source.data.splines[0].bezier_points[1:3]:  # the user's own handle types
        point.handle_left_type = point.handle_right_type = "ALIGNED"
    before = fingerprint()
    bpy.ops.intrinsic_morph.bake(method="MSI", count=2, continuity="G2")
    bpy.ops.intrinsic_morph.bake(method="MSI", count=2, output="FRAMES")
    frames = [o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"]
    # The frames must not inherit the source's (now baked) keys: those would drive them.
    assert len(frames) == 4 and all(o.data.shape_keys is None for o in frames)
    bpy.ops.intrinsic_morph.clear()
    after = fingerprint()
    # Baking curve keys sets the source's Bezier handles to Free (so Blender keeps ours);
    # Clear puts the user's handle types back: everything is as it was.
    assert after == before
