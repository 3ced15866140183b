"""scripts/batch_bake.py through K keys: --key-source SHAPE_KEYS / OBJECTS, --keys,
--key-frames, --interpolation, --cyclic. Each run is a fresh interpreter; the written .blend
is reopened here and compared with core.MeshKeysBlender on the keys read here."""

import os
import subprocess
import sys

import bpy
import numpy as np
import pytest
from morph_helpers import REPO_ROOT, build_scene, key_positions, world_positions
from real_meshes import baked_world_shapes

from addon.core import MeshKeysBlender

SCRIPT = REPO_ROOT / "scripts" / "batch_bake.py"
ARM = REPO_ROOT / "sample_scenes" / "bending_arm_keys.blend"


def _run(tmp_path, *args):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=300)


def _world(obj, local):
    m = np.array(obj.matrix_world)
    return local @ m[:3, :3].T + m[:3, 3]


def _baked_shape_keys(result, out):
    """(Source, its keys in world space, its baked frames) of a shape-key batch run that
    wrote ``out``."""
    assert result.returncode == 0, result.stderr
    assert "baked the shape keys of Source" in result.stdout
    bpy.ops.wm.open_mainfile(filepath=str(out))
    source = bpy.data.objects["Source"]
    keys = [_world(source, key_positions(b)) for b in source.data.shape_keys.key_blocks]
    return source, keys, baked_world_shapes(source, "FRAMES", bpy.context.scene)


def test_shape_keys_cyclic_linear_from_the_batch_script(empty_scene, tmp_path):
    out = tmp_path / "arm.blend"
    result = _run(tmp_path, ARM, "--key-source", "SHAPE_KEYS", "--interpolation", "LINEAR",
                  "--cyclic", "--frame-end", "33", "--count", "1", "--bake-output", "FRAMES",
                  "--output", out)
    source, keys, baked = _baked_shape_keys(result, out)
    # keyed at 1, 9, 17, 25 and back to the first at 33; one in-between a segment
    frames = np.arange(1, 34, 4, dtype=float)
    expected = MeshKeysBlender(keys, [list(p.vertices) for p in source.data.polygons],
                               times=(np.array([1, 9, 17, 25]) - 1) / 32,
                               interpolation="linear", cyclic=True).at((frames - 1) / 32)
    np.testing.assert_allclose(baked, expected, atol=2e-5)
    np.testing.assert_allclose(baked[-1], keys[0], atol=2e-5)


def test_object_list_from_the_batch_script(empty_scene, tmp_path):
    source, target = build_scene("bending_bar")
    middle = source.copy()
    middle.data = source.data.copy()
    middle.name = "Middle"
    flat = np.empty(len(middle.data.vertices) * 3, dtype=np.float32)
    middle.data.vertices.foreach_get("co", flat)
    co = flat.reshape(-1, 3)
    co[:, 2] += 0.25 * co[:, 0] ** 2  # a bow between straight and bent
    middle.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    middle.location = (0.0, 5.0, 0.0)
    empty_scene.collection.objects.link(middle)
    scene = tmp_path / "three.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene), copy=True)
    out = tmp_path / "baked.blend"
    result = _run(tmp_path, scene, "--key-source", "OBJECTS", "--keys", "Source", "Middle",
                  "Target", "--key-frames", "1", "7", "25", "--count", "2",
                  "--interpolation", "BSPLINE", "--bake-output", "FRAMES", "--no-hide-keys",
                  "--output", out)
    assert result.returncode == 0, result.stderr
    assert "baked Source -> Middle -> Target" in result.stdout
    bpy.ops.wm.open_mainfile(filepath=str(out))
    objects = [bpy.data.objects[n] for n in ("Source", "Middle", "Target")]
    keys = [world_positions(o) for o in objects]
    settings = bpy.context.scene.intrinsic_morph
    assert [(k.object.name, k.frame) for k in settings.keys] == \
        [("Source", 1), ("Middle", 7), ("Target", 25)]
    frames = np.array([1, 3, 5, 7, 13, 19, 25], dtype=float)
    expected = MeshKeysBlender(keys, [list(p.vertices) for p in objects[0].data.polygons],
                               times=np.array([0, 6, 24]) / 24,
                               interpolation="bspline").at((frames - 1) / 24)
    np.testing.assert_allclose(baked_world_shapes(objects[0], "FRAMES", bpy.context.scene),
                               expected, atol=2e-5)


@pytest.mark.parametrize("args, reason", [
    (("--key-source", "OBJECTS", "--keys", "Source"), "at least two objects"),
    (("--key-source", "OBJECTS", "--keys", "Source", "Nope"), "'Nope'"),
    (("--key-source", "OBJECTS", "--keys", "Source", "Target", "--key-frames", "1"),
     "one frame per key"),
    (("--key-source", "SHAPE_KEYS", "--source", "Target"), "'Target' has no shape keys"),
])
def test_key_flags_fail_with_one_line(tmp_path, args, reason):
    result = _run(tmp_path, ARM, *args)
    assert result.returncode != 0
    lines = [line for line in result.stderr.splitlines() if line.startswith("batch_bake:")]
    assert len(lines) == 1 and reason in lines[0], result.stderr


def test_named_objects_win_over_the_panel_fields_saved_in_the_scene(empty_scene, tmp_path):
    """--source / --target name what is baked even when the .blend's panel fields point
    elsewhere (the fields would otherwise win over the selection the script makes)."""
    source, target = build_scene("bending_bar")
    settings = empty_scene.intrinsic_morph
    settings.source, settings.target = target, source  # the reverse pair, saved
    scene = tmp_path / "fields.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene), copy=True)
    out = tmp_path / "baked.blend"
    result = _run(tmp_path, scene, "--source", "Source", "--target", "Target", "--count", "1",
                  "--method", "LINEAR", "--bake-output", "FRAMES", "--no-hide-keys",
                  "--output", out)
    assert result.returncode == 0, result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    baked = baked_world_shapes(source, "FRAMES", bpy.context.scene)
    ends = (world_positions(source), world_positions(target))
    np.testing.assert_allclose(baked[1], (ends[0] + ends[1]) / 2, atol=2e-5)
    np.testing.assert_allclose(baked[0], ends[0], atol=2e-5)
    settings = bpy.context.scene.intrinsic_morph
    assert (settings.source, settings.target) == (source, target)


def test_shape_key_object_named_wins_over_the_panel_field(empty_scene, tmp_path):
    build_scene("bending_arm_keys")
    empty_scene.intrinsic_morph.source = bpy.data.objects["Target"]  # no shape keys
    scene = tmp_path / "field.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene), copy=True)
    out = tmp_path / "baked.blend"
    result = _run(tmp_path, scene, "--key-source", "SHAPE_KEYS", "--source", "Source",
                  "--count", "1", "--bake-output", "FRAMES", "--no-hide-keys", "--output", out)
    source, keys, baked = _baked_shape_keys(result, out)
    np.testing.assert_allclose(baked[0], keys[0], atol=2e-5)
    np.testing.assert_allclose(baked[-1], keys[-1], atol=2e-5)

