"""Bake outputs (shape keys, frames, point cache), re-bake and Clear, on the bending bar."""

import bpy
import numpy as np
import pytest
from morph_helpers import build_scene, fingerprint, key_positions, world_positions


def _linear_world(source, target, t):
    v0, v1 = world_positions(source), world_positions(target)
    return v0 + t * (v1 - v0)


def _evaluated_world(obj):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    flat = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", flat)
    evaluated.to_mesh_clear()
    m = np.array(obj.matrix_world)
    return flat.reshape(-1, 3).astype(float) @ m[:3, :3].T + m[:3, 3]


def _add_user_key(source):
    """A shape key of the user's own, with a value, a keyframe and a modifier next to it."""
    source.shape_key_add(name="Basis", from_mix=False)
    smile = source.shape_key_add(name="Smile", from_mix=False)
    co = key_positions(smile)
    co[:, 2] += 0.25
    smile.points.foreach_set("co", co.astype(np.float32).ravel())
    smile.value = 0.3
    smile.keyframe_insert("value", frame=7)
    source.modifiers.new("Bevel", "BEVEL")
    return smile


def test_shape_keys_play_the_morph_in_world_space(empty_scene):
    source, target = build_scene("bending_bar")
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3, frame_start=1, frame_end=9)
    # Frames 1, 3, 5, 7, 9 hold t = 0, 1/4, ..., 1; in between the keys mix linearly.
    for frame, t in ((1, 0.0), (3, 0.25), (4, 0.375), (9, 1.0)):
        empty_scene.frame_set(frame)
        np.testing.assert_allclose(_evaluated_world(source), _linear_world(source, target, t),
                                   atol=1e-5)


def test_rebake_is_reproducible_and_keeps_the_users_keys(empty_scene):
    source, target = build_scene("bending_bar")
    smile = _add_user_key(source)
    smile_co = key_positions(smile)
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=5)
    first = {k.name: key_positions(k) for k in source.data.shape_keys.key_blocks}
    after_first = fingerprint()
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=5)
    second = {k.name: key_positions(k) for k in source.data.shape_keys.key_blocks}
    assert list(first) == list(second)
    for name in first:
        np.testing.assert_array_equal(first[name], second[name])
    assert fingerprint() == after_first
    smile = source.data.shape_keys.key_blocks["Smile"]
    np.testing.assert_array_equal(key_positions(smile), smile_co)
    assert smile.value == pytest.approx(0.3)
    assert [m.name for m in source.modifiers] == ["Bevel"]
    # A re-bake with fewer in-betweens leaves no stale key of ours behind.
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2)
    names = [k.name for k in source.data.shape_keys.key_blocks]
    assert names == ["Basis", "Smile", "Morph 01", "Morph 02", "Morph Target"]
    # The user's key is still animated: its own F-curve survived both re-bakes.
    empty_scene.frame_set(7)
    assert smile.value == pytest.approx(0.3)


def test_clear_restores_the_scene(empty_scene):
    source, target = build_scene("bending_bar")
    _add_user_key(source)
    before = fingerprint()
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=4)
    assert fingerprint() != before
    bpy.ops.intrinsic_morph.clear()
    assert fingerprint() == before


def test_clear_removes_basis_we_created(empty_scene):
    source, target = build_scene("bending_bar")
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2)
    assert source.data.shape_keys is not None
    bpy.ops.intrinsic_morph.clear()
    assert source.data.shape_keys is None
    assert len(bpy.data.actions) == 0


def test_frames_output_one_object_per_frame_with_keyed_visibility(empty_scene):
    source, target = build_scene("bending_bar")
    before = fingerprint()
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3, frame_start=1, frame_end=9,
                                 output="FRAMES")
    collection = next(c for c in bpy.data.collections if c.get("intrinsic_morph_source"))
    frames = sorted(collection.objects, key=lambda o: o.name)
    assert len(frames) == 5
    for i, obj in enumerate(frames):
        np.testing.assert_allclose(world_positions(obj), _linear_world(source, target, i / 4),
                                   atol=1e-5)
        assert len(obj.data.materials) == 1  # the source's material came along
        assert obj.modifiers[:] == [] and obj.parent is None
    for frame in (1, 3, 4, 9):
        empty_scene.frame_set(frame)
        visible = [o.name for o in frames if not o.hide_viewport]
        rendered = [o.name for o in frames if not o.hide_render]
        expected = frames[min((frame - 1) // 2, 4)].name
        assert visible == [expected] and rendered == [expected]
    # Re-bake replaces our collection; Clear removes it; the scene is as it was.
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2, output="FRAMES")
    assert len([c for c in bpy.data.collections if c.get("intrinsic_morph_source")]) == 1
    source.select_set(True)
    bpy.context.view_layer.objects.active = source
    bpy.ops.intrinsic_morph.clear()
    bpy.context.view_layer.objects.active = target
    assert fingerprint() == before


def test_point_cache_drives_a_mesh_cache_copy(empty_scene, tmp_path):
    source, target = build_scene("bending_bar")
    path = tmp_path / "bar.pc2"
    bpy.ops.intrinsic_morph.bake(method="LINEAR", frame_start=1, frame_end=11, output="PC2",
                                 cache_path=str(path))
    assert path.is_file()
    copy = next(o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "CACHE")
    assert copy.modifiers[0].type == "MESH_CACHE"
    # Blender's own Mesh Cache modifier reads the file back: the independent check.
    for frame in (1, 4, 11):
        empty_scene.frame_set(frame)
        np.testing.assert_allclose(_evaluated_world(copy),
                                   _linear_world(source, target, (frame - 1) / 10), atol=1e-5)


def test_unwritable_point_cache_fails_and_changes_nothing(empty_scene, tmp_path):
    build_scene("bending_bar")
    before = fingerprint()
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR", output="PC2",
                                     cache_path=str(tmp_path / "missing" / "x.pc2"))
    assert fingerprint() == before


def test_relative_cache_path_needs_a_saved_file(empty_scene, tmp_path):
    build_scene("bending_bar")
    before = fingerprint()
    with pytest.raises(RuntimeError, match="Save the .blend first"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR", output="PC2", cache_path="//bar.pc2")
    assert fingerprint() == before
    with pytest.raises(RuntimeError, match="Save the .blend first"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR", output="PC2")  # the default: "//..."
    assert fingerprint() == before
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", output="PC2",
                                        cache_path="//bar.pc2") == {"FINISHED"}
    assert (tmp_path / "bar.pc2").is_file()
    # Empty path (the default): next to the .blend, named after the source.
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", output="PC2") == {"FINISHED"}
    assert (tmp_path / "Source_morph.pc2").is_file()


def test_kept_outputs_of_different_kinds_coexist_and_clear_removes_all(empty_scene, tmp_path):
    source, target = build_scene("bending_bar")
    before = fingerprint()
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2)
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2, output="FRAMES", keep_outputs=True)
    bpy.ops.intrinsic_morph.bake(method="LINEAR", output="PC2", keep_outputs=True,
                                 cache_path=str(tmp_path / "c.pc2"))
    kinds = {o.get("intrinsic_morph_kind") for o in bpy.data.objects} - {None}
    assert kinds == {"FRAME", "CACHE"} and source.data.shape_keys is not None
    bpy.ops.intrinsic_morph.clear()
    assert fingerprint() == before


def test_point_cache_copy_keeps_the_users_modifiers_after_the_cache(empty_scene, tmp_path):
    source, target = build_scene("bending_bar")
    source.modifiers.new("Bevel", "BEVEL").width = 0.02
    bpy.ops.intrinsic_morph.bake(method="LINEAR", frame_start=5, frame_end=15, output="PC2",
                                 cache_path=str(tmp_path / "bar.pc2"))
    copy = next(o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "CACHE")
    assert [m.type for m in copy.modifiers] == ["MESH_CACHE", "BEVEL"]
    assert [m.type for m in source.modifiers] == ["BEVEL"]
    assert copy.data.materials[0] == source.data.materials[0]
    # At the first frame of the range the copy is the source, bevel included: Blender's own
    # evaluation of both must agree (and the frame offset of the cache must be right).
    for frame in (5, 3):
        empty_scene.frame_set(frame)
        np.testing.assert_allclose(_evaluated_world(copy), _evaluated_world(source), atol=1e-5)
    empty_scene.frame_set(15)
    source.modifiers["Bevel"].show_viewport = False
    copy.modifiers["Bevel"].show_viewport = False
    np.testing.assert_allclose(_evaluated_world(copy), world_positions(target), atol=1e-5)


def _fail_on_call(monkeypatch, owner, name, n):
    """Make owner.name raise ValueError on its n-th call (a write that breaks half way)."""
    original = getattr(owner, name)
    calls = {"n": 0}

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == n:
            raise ValueError("simulated failure while writing")
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, failing)


@pytest.mark.parametrize("output", ["SHAPE_KEYS", "FRAMES"])
def test_a_write_failing_half_way_leaves_the_previous_bake(empty_scene, extension, monkeypatch,
                                                           output):
    source, target = build_scene("bending_bar")
    _add_user_key(source)
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3, output=output)
    before = fingerprint()
    blender = extension.module.blender
    if output == "SHAPE_KEYS":
        _fail_on_call(monkeypatch, blender.io_mesh, "set_shape_key_positions", 3)
    else:
        _fail_on_call(monkeypatch, blender.outputs.frames, "_frame_data", 3)
    with pytest.raises(RuntimeError, match="simulated failure"):
        bpy.ops.intrinsic_morph.bake(method="LINEAR", count=5, output=output)
    assert fingerprint() == before
    monkeypatch.undo()
    assert bpy.ops.intrinsic_morph.bake(method="LINEAR", count=5, output=output) == {"FINISHED"}


def test_rebake_keeps_names_when_a_user_key_has_one_of_ours(empty_scene):
    source, target = build_scene("bending_bar")
    source.shape_key_add(name="Basis")
    source.shape_key_add(name="Morph 02")  # the user's own, same name as one of ours
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3)
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3)
    keys = source.data.shape_keys
    ours = list(keys["intrinsic_morph_keys"])
    assert "Morph 02" not in ours and len(ours) == 4
    assert [k.name for k in keys.key_blocks][:2] == ["Basis", "Morph 02"]
    assert key_positions(keys.key_blocks["Morph 02"]).tolist() == \
        key_positions(keys.key_blocks["Basis"]).tolist()  # the user's key is untouched


def _ours():
    """Objects and collections a bake made (tagged with a kind)."""
    return ([o for o in bpy.data.objects if o.get("intrinsic_morph_kind")]
            + [c for c in bpy.data.collections if c.get("intrinsic_morph_kind")])


def _clear_from(source, only=False):
    """Clear with ``source`` active and selected (``only``: the only selected object)."""
    for obj in bpy.context.selected_objects if only else ():
        obj.select_set(False)
    source.select_set(True)
    bpy.context.view_layer.objects.active = source
    bpy.ops.intrinsic_morph.clear()


@pytest.mark.parametrize("output, made", [("FRAMES", 4 + 1), ("PC2", 1)])
def test_outputs_follow_a_renamed_source(empty_scene, tmp_path, output, made):
    """Renaming the source after a bake must not orphan the outputs: a re-bake replaces
    them (not a second set) and Clear removes them; the scene is then as before the bake
    (the source's id tag is gone too)."""
    source, target = build_scene("bending_bar")
    start = fingerprint()
    options = dict(method="LINEAR", count=2, output=output, cache_path=str(tmp_path / "bar.pc2"))
    bpy.ops.intrinsic_morph.bake(**options)
    assert len(_ours()) == made
    original = source.name
    source.name = "Renamed bar"
    bpy.ops.intrinsic_morph.bake(**options)
    ours = _ours()
    assert len(ours) == made  # the first bake's outputs were replaced
    assert all(o["intrinsic_morph_source_id"] == source["intrinsic_morph_id"] for o in ours)
    assert all(o["intrinsic_morph_source"] == "Renamed bar" for o in ours)
    _clear_from(source)
    assert _ours() == []
    source.name = original
    bpy.context.view_layer.objects.active = target
    assert fingerprint() == start


def test_a_duplicated_source_does_not_take_the_originals_outputs(empty_scene):
    """Shift+D copies the source's id: baking or clearing the copy must leave the original's
    frames alone, and the original keeps replacing its own."""
    source, target = build_scene("bending_bar")
    # hide_keys off: the pair stays visible, so the selection below can name it
    bake = dict(method="LINEAR", count=2, output="FRAMES", hide_keys=False)
    bpy.ops.intrinsic_morph.bake(**bake)
    first = {o.name for o in _ours()}
    copy = source.copy()
    empty_scene.collection.objects.link(copy)
    assert copy["intrinsic_morph_id"] == source["intrinsic_morph_id"]
    _clear_from(copy, only=True)  # the copy has no outputs of its own
    assert {o.name for o in _ours()} == first
    for obj in bpy.data.objects:
        obj.select_set(obj in (copy, target))
    bpy.context.view_layer.objects.active = target  # source, then the target (active)
    assert bpy.ops.intrinsic_morph.bake(**bake) == {"FINISHED"}
    assert copy["intrinsic_morph_id"] != source["intrinsic_morph_id"]
    mine = [o for o in _ours() if o.get("intrinsic_morph_source_id") == copy["intrinsic_morph_id"]]
    assert len(mine) == 5 and len(_ours()) == 10  # the original's frames are still there
    for obj in bpy.data.objects:
        obj.select_set(obj in (source, target))
    bpy.context.view_layer.objects.active = target
    assert bpy.ops.intrinsic_morph.bake(**bake) == {"FINISHED"}
    assert len(_ours()) == 10  # the original replaced its own set only
    _clear_from(source, only=True)
    assert {o.name for o in _ours()} == {o.name for o in mine}


def test_outputs_of_older_bakes_are_found_by_name(empty_scene):
    """Bakes made before the source id existed carry only the source's name."""
    source, target = build_scene("bending_bar")
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2, output="FRAMES")
    for id_data in _ours():
        del id_data["intrinsic_morph_source_id"]
    del source["intrinsic_morph_id"]
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2, output="FRAMES")
    assert len(_ours()) == 5  # replaced, found by name
    for id_data in _ours():
        del id_data["intrinsic_morph_source_id"]
    _clear_from(source)
    assert _ours() == []


def test_source_id_survives_save_and_reload(empty_scene, tmp_path):
    source, target = build_scene("bending_bar")
    bpy.ops.intrinsic_morph.bake(method="LINEAR", count=2, output="FRAMES")
    path, name = tmp_path / "baked.blend", source.name
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    source = bpy.data.objects[name]
    source.name = "Renamed after reload"
    _clear_from(source)
    assert _ours() == []
    assert "intrinsic_morph_id" not in source
