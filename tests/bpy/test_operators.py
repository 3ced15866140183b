"""The bake and clear operators on the bending bar (straight line and intrinsic)."""

import bpy
import numpy as np
import pytest

from morph_helpers import build_scene, fingerprint, key_positions, world_positions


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
