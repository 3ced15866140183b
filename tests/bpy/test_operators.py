"""The bake and clear operators on the bending bar (straight line and intrinsic)."""

import bpy
import numpy as np
import pytest
from morph_helpers import build_scene, fingerprint, key_positions, make_active_vertex, world_positions


def test_linear_bake_writes_keyed_shape_keys(empty_scene):
    source, target = build_scene("bending_bar")
    result = bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3, frame_start=1, frame_end=21,
                                          output="SHAPE_KEYS")
    assert result == {"FINISHED"}
    keys = source.data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "Morph 01", "Morph 02", "Morph 03", "Morph Target"]
    v0, v1 = world_positions(source), world_positions(target)
    inverse = np.linalg.inv(np.array(source.matrix_world))
    for i, name in enumerate(["Morph 01", "Morph 02", "Morph 03", "Morph Target"], start=1):
        t = i / 4
        expected = (v0 + t * (v1 - v0)) @ inverse[:3, :3].T + inverse[:3, 3]
        np.testing.assert_allclose(key_positions(keys[name]), expected, atol=1e-5)
    # The keyed values play the morph: at frame 11 (t = 0.5) only "Morph 02" is on.
    empty_scene.frame_set(11)
    values = {k.name: k.value for k in keys}
    assert values["Morph 02"] == pytest.approx(1.0)
    assert values["Morph 01"] == pytest.approx(0.0) and values["Morph 03"] == pytest.approx(0.0)
    empty_scene.frame_set(21)
    assert keys["Morph Target"].value == pytest.approx(1.0)


def test_one_object_selected_is_refused_and_scene_unchanged(empty_scene):
    source, target = build_scene("bending_bar")
    source.select_set(False)
    before = fingerprint()
    assert not bpy.ops.intrinsic_morph.bake.poll()
    with pytest.raises(RuntimeError, match="two objects"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR")
    assert fingerprint() == before


def test_active_vertex_of_edit_mode_is_the_anchor(empty_scene, extension):
    source, target = build_scene("bending_bar")
    make_active_vertex(source, 37)
    bake_mesh = extension.module.blender.bake_mesh
    assert bake_mesh.anchor_vertex_index(source, {"anchor_vertex": "ACTIVE", "anchor_index": 3}) == 37
    assert bake_mesh.anchor_vertex_index(source, {"anchor_vertex": "INDEX", "anchor_index": 3}) == 3


def test_evaluated_meshes_bake_the_modified_shape(empty_scene):
    source, target = build_scene("bending_bar")
    modifier = source.modifiers.new("Cast", "CAST")  # keeps the vertex count
    modifier.factor = 0.5
    bpy.context.view_layer.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = source.evaluated_get(depsgraph).to_mesh()
    flat = np.empty(len(evaluated.vertices) * 3, dtype=np.float32)
    evaluated.vertices.foreach_get("co", flat)
    source.evaluated_get(depsgraph).to_mesh_clear()
    modified = flat.reshape(-1, 3).astype(float)
    assert np.abs(modified - world_positions(source)).max() > 0.01
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1, output="FRAMES", use_evaluated=True)
    frames = sorted((o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"),
                    key=lambda o: o.name)
    np.testing.assert_allclose(world_positions(frames[0]), modified, atol=1e-5)
    # Off (the default): the base mesh, modifiers not applied.
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=1, output="FRAMES")
    frames = sorted((o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"),
                    key=lambda o: o.name)
    np.testing.assert_allclose(world_positions(frames[0]), world_positions(source), atol=1e-5)
    assert [m.name for m in source.modifiers] == ["Cast"]


def test_evaluated_subdivision_cannot_go_to_shape_keys(empty_scene):
    source, target = build_scene("bending_bar")
    source.modifiers.new("Subdivision", "SUBSURF")
    target.modifiers.new("Subdivision", "SUBSURF")
    before = fingerprint()
    with pytest.raises(RuntimeError, match="would act again on the baked keys"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR", use_evaluated=True)
    assert fingerprint() == before
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", use_evaluated=True,
                                        output="FRAMES") == {"FINISHED"}


def test_background_bake_prints_a_line_per_frame(empty_scene, capfd):
    build_scene("bending_bar")
    assert bpy.app.background
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3)
    out = capfd.readouterr().out
    assert [line for line in out.splitlines() if line.startswith("intrinsic_morph: frame")] == [
        f"intrinsic_morph: frame {i}/5" for i in range(1, 6)]


def test_a_cancelled_job_writes_nothing(empty_scene, extension):
    # The modal path steps the same job between timer events and drops it on Esc: compute
    # a few frames of a job, abandon it, and the scene is as it was.
    build_scene("bending_bar")
    bake_job = extension.module.blender.bake_job
    settings = empty_scene.intrinsic_morph
    settings.count = 9
    before = fingerprint()
    options = extension.module.blender.options.options_of(settings)
    job = bake_job.prepare_job(bpy.context, options)
    steps = job.steps()
    assert [next(steps) for _ in range(3)] == [0, 1, 2]
    steps.close()
    assert job.positions is None
    assert fingerprint() == before


def test_active_vertex_anchor_without_an_active_vertex_is_refused(empty_scene):
    build_scene("bending_bar")
    before = fingerprint()
    with pytest.raises(RuntimeError, match="has no active vertex"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR", anchor_vertex="ACTIVE")
    assert fingerprint() == before


def test_evaluated_rebake_ignores_our_own_keys(empty_scene):
    source, target = build_scene("bending_bar")
    target.modifiers.new("Cast", "CAST").factor = 0.3  # (on the source: refused for keys)
    empty_scene.frame_set(13)  # half way: our keys would be on if they were not muted
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3, use_evaluated=True)
    first = [key_positions(k) for k in source.data.shape_keys.key_blocks]
    empty_scene.frame_set(13)
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3, use_evaluated=True)
    second = [key_positions(k) for k in source.data.shape_keys.key_blocks]
    for a, b in zip(first, second):
        np.testing.assert_allclose(a, b, atol=1e-6)
