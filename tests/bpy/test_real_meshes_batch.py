"""The batch script on a .blend a user could have made: Suzanne and a copy posed by an
armature (applied), the source rotated and scaled, with a Subdivision modifier, a material
and a shape key of the user's. The written .blend must reopen with the bake intact and the
user's data as it was."""

import os
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from real_meshes import baked_world_shapes, local_positions, make_pair, world

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "batch_bake.py"


@pytest.fixture
def monkey_blend(empty_scene, tmp_path):
    source, target = make_pair("suzanne", "armature")
    source.name, target.name = "Monkey", "MonkeyPosed"
    source.data.materials.append(bpy.data.materials.new("Skin"))
    source.modifiers.new("Subdivision", "SUBSURF").levels = 1
    source.shape_key_add(name="Basis")
    source.shape_key_add(name="Blink").value = 0.3
    source.rotation_euler, source.scale = (0.0, 0.0, 0.5), (1.0, 1.5, 1.0)
    bpy.context.view_layer.update()
    path = tmp_path / "monkey.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    v0 = world(source, local_positions(source.data))
    v1 = world(target, local_positions(target.data))
    return path, v0, v1


def _run(tmp_path, *args):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=300)


@pytest.mark.parametrize("output", ["SHAPE_KEYS", "FRAMES", "PC2"])
def test_batch_bake_of_a_posed_suzanne_reopens_intact(monkey_blend, tmp_path, output):
    path, v0, v1 = monkey_blend
    out = tmp_path / f"baked_{output}.blend"
    args = [path, "--source", "Monkey", "--target", "MonkeyPosed", "--count", "3",
            "--frame-start", "1", "--frame-end", "9", "--bake-output", output, "--output", out]
    if output == "PC2":
        args += ["--cache-path", tmp_path / "monkey.pc2"]
    result = _run(tmp_path, *args)
    assert result.returncode == 0, result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    source = bpy.data.objects["Monkey"]
    keys = source.data.shape_keys.key_blocks
    assert keys["Blink"].value == pytest.approx(0.3)
    assert [m.type for m in source.modifiers] == ["SUBSURF"]
    assert [m.name for m in source.data.materials] == ["Skin"]
    shapes = baked_world_shapes(source, output, None)
    assert np.isfinite(shapes).all()
    np.testing.assert_allclose(shapes[0], v0, atol=2e-5)
    np.testing.assert_allclose(shapes[-1], v1, atol=2e-5)


def test_batch_refuses_a_missing_object_in_one_line(monkey_blend, tmp_path):
    path, _, _ = monkey_blend
    result = _run(tmp_path, path, "--source", "Monkey", "--target", "Nope",
                  "--output", tmp_path / "x.blend")
    assert result.returncode != 0
    lines = [line for line in result.stderr.splitlines() if line.startswith("batch_bake:")]
    assert len(lines) == 1 and "Nope" in lines[0], result.stderr
    assert not (tmp_path / "x.blend").exists()
