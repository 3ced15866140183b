"""Bad selections give a clear message and leave the scene exactly as it was."""

import bpy
import numpy as np
import pytest
from morph_helpers import build_scene, fingerprint, key_positions


def _refused(match, **options):
    """Run the bake expecting a refusal; return nothing, assert the scene is unchanged."""
    before = fingerprint()
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.intrinsic_morph.bake(method="LINEAR", **options)
    assert fingerprint() == before


def _select(objects, active):
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = active


def _mesh(name, vertices, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(vertices).tolist(), [], np.asarray(faces).tolist())
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def test_one_object(empty_scene):
    source, target = build_scene("bending_bar")
    _select([target], target)
    assert not bpy.ops.intrinsic_morph.bake.poll()
    _refused("exactly two objects.*1 selected")


def test_three_objects(empty_scene):
    source, target = build_scene("bending_bar")
    third = _mesh("Third", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1, 2)])
    _select([source, target, third], target)
    _refused("exactly two objects.*3 selected")


def test_no_active_object(empty_scene):
    source, target = build_scene("bending_bar")
    _select([source, target], None)
    _refused("active")


def test_mesh_and_curve(empty_scene):
    source, target = build_scene("bending_bar")
    curve = bpy.data.curves.new("Curve", "CURVE")
    curve.splines.new("POLY").points.add(3)
    obj = bpy.data.objects.new("Curve", curve)
    bpy.context.scene.collection.objects.link(obj)
    _select([obj, target], target)
    _refused("curve and target 'Target' is a mesh")


def test_different_vertex_counts(empty_scene):
    source, target = build_scene("bending_bar")
    mesh_script = __import__("morph_helpers")._make_scenes()
    other = _mesh("Short", mesh_script.bar_vertices(segments=10), mesh_script.bar_faces(10))
    _select([source, other], other)
    _refused("Different vertex counts: source 'Source' has 100, target 'Short' has 44")


def test_same_counts_different_faces(empty_scene):
    source, target = build_scene("bending_bar")
    mesh_script = __import__("morph_helpers")._make_scenes()
    v, faces = mesh_script.bar_vertices(), mesh_script.bar_faces()
    permutation = np.random.default_rng(1).permutation(len(v))  # same shape, renumbered
    inverse = np.argsort(permutation)
    shuffled = _mesh("Shuffled", v[permutation], inverse[faces])
    _select([source, shuffled], shuffled)
    _refused("Same counts but different faces: face 0 of source 'Source'")


def test_absolute_shape_keys_on_source(empty_scene):
    source, target = build_scene("bending_bar")
    source.shape_key_add(name="Basis")
    source.shape_key_add(name="Pose")
    source.data.shape_keys.use_relative = False
    _refused("absolute shape keys")


def test_relative_shape_keys_on_source_are_kept(empty_scene):
    source, target = build_scene("bending_bar")
    source.shape_key_add(name="Basis")
    pose = source.shape_key_add(name="Pose")
    co = key_positions(pose)
    co[:, 1] -= 0.5
    pose.points.foreach_set("co", co.astype(np.float32).ravel())
    pose.value = 1.0  # the user's key is on: the bake must still start from the Basis
    basis = key_positions(source.data.shape_keys.key_blocks["Basis"])
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1) == {"FINISHED"}
    keys = source.data.shape_keys.key_blocks
    np.testing.assert_array_equal(key_positions(keys["Pose"]), co.astype(np.float32))
    assert keys["Pose"].value == 1.0
    # Morph 01 is half way from the Basis (not from the posed mix) to the target.
    target_local = key_positions(keys["Morph Target"])
    np.testing.assert_allclose(key_positions(keys["Morph 01"]), (basis + target_local) / 2,
                               atol=1e-5)


def test_edit_mode_is_refused_by_poll(empty_scene):
    source, target = build_scene("bending_bar")
    bpy.ops.object.mode_set(mode="EDIT")
    assert not bpy.ops.intrinsic_morph.bake.poll()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert bpy.ops.intrinsic_morph.bake.poll()


def test_empty_frame_range(empty_scene):
    build_scene("bending_bar")
    _refused("Frame range is empty", frame_start=10, frame_end=10)


def test_anchor_out_of_range(empty_scene):
    build_scene("bending_bar")
    _refused("Anchor vertex 500 does not exist", anchor_index=500)


def test_target_with_shape_keys_is_read_from_its_basis(empty_scene):
    source, target = build_scene("bending_bar")
    from morph_helpers import world_positions

    base = world_positions(target)
    target.shape_key_add(name="Basis")
    pose = target.shape_key_add(name="Pose")
    co = key_positions(pose)
    co[:, 0] += 1.0
    pose.points.foreach_set("co", co.astype(np.float32).ravel())
    pose.value = 1.0
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1)
    m = np.array(source.matrix_world)
    final = key_positions(source.data.shape_keys.key_blocks["Morph Target"])
    np.testing.assert_allclose(final @ m[:3, :3].T + m[:3, 3], base, atol=1e-5)
    assert target.data.shape_keys.key_blocks["Pose"].value == 1.0
