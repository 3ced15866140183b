"""scripts/batch_bake.py under the bpy module (``python batch_bake.py scene.blend ...``).

Each run is a fresh interpreter (the script opens the file, enables the add-on from the
source tree as an extension, bakes, writes). The written .blend is reopened here and
checked; the infrastructure tier runs the same script under real ``blender -b``.
"""

import os
import re
import subprocess
import sys

import bpy
import numpy as np
import pytest
from morph_helpers import REPO_ROOT, build_scene, key_positions, world_positions

SCRIPT = REPO_ROOT / "scripts" / "batch_bake.py"
BAR = REPO_ROOT / "sample_scenes" / "bending_bar.blend"


def _run(tmp_path, *args):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=300)


def _error_line(result):
    lines = [line for line in result.stderr.splitlines() if line.startswith("batch_bake:")]
    assert len(lines) == 1, result.stderr
    return lines[0]


def test_help_exits_zero(tmp_path):
    result = _run(tmp_path, "--help")
    assert result.returncode == 0
    for flag in ("--source", "--target", "--output", "--contact-sheet", "--method",
                 "--closure", "--blend", "--bezier", "--anchor", "--anchor-index",
                 "--frame-start", "--frame-end", "--count", "--bake-output", "--continuity",
                 "--resample", "--use-evaluated"):
        assert flag in result.stdout, flag


def test_bake_writes_blend_and_contact_sheet(empty_scene, tmp_path):
    out, sheet = tmp_path / "baked.blend", tmp_path / "sheet.png"
    result = _run(tmp_path, BAR, "--method", "LINEAR", "--count", "3", "--frame-start", "1",
                  "--frame-end", "9", "--output", out, "--contact-sheet", sheet,
                  "--sheet-size", "80", "60")
    assert result.returncode == 0, result.stderr
    assert "baked Source -> Target" in result.stdout
    # The .blend reopens with the baked keys and their animation intact.
    bpy.ops.wm.open_mainfile(filepath=str(out))
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    keys = source.data.shape_keys
    assert [k.name for k in keys.key_blocks] == ["Basis", "Morph 01", "Morph 02", "Morph 03",
                                                 "Morph Target"]
    assert list(keys["intrinsic_morph_keys"]) == ["Morph 01", "Morph 02", "Morph 03",
                                                  "Morph Target"]
    m = np.array(source.matrix_world)
    final = key_positions(keys.key_blocks["Morph Target"]) @ m[:3, :3].T + m[:3, 3]
    np.testing.assert_allclose(final, world_positions(target), atol=1e-5)
    bpy.context.scene.frame_set(5)
    assert keys.key_blocks["Morph 02"].value == pytest.approx(1.0)
    # The contact sheet: 5 tiles of 80 x 60 in a grid, not blank.
    image = bpy.data.images.load(str(sheet))
    width, height = image.size
    assert width % 80 == 0 and height % 60 == 0 and (width // 80) * (height // 60) >= 5
    pixels = np.empty(width * height * 4, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    rgb = pixels.reshape(-1, 4)[:, :3]
    assert rgb.std() > 0.05  # shaded objects on a plain background


def test_frames_output_and_every_option_pass_through(empty_scene, tmp_path):
    out = tmp_path / "frames.blend"
    result = _run(tmp_path, BAR, "--method", "LINEAR", "--bake-output", "FRAMES", "--count",
                  "2", "--bezier", "0.3", "0.0", "0.7", "1.0", "--no-closure", "--anchor",
                  "SOURCE", "--anchor-index", "4", "--output", out)
    assert result.returncode == 0, result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    frames = [o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"]
    assert len(frames) == 4


@pytest.mark.parametrize("args, reason", [
    (("--source", "Nope"), r"object\(s\) not found in .*'Nope'"),
    (("--target", "Source"), "same object"),
    (("--output", "/nonexistent-dir/x.blend"), "folder /nonexistent-dir does not exist"),
    (("--count", "2", "--frame-start", "5", "--frame-end", "5"), "Frame range is empty"),
])
def test_failures_give_one_line_and_nonzero_status(tmp_path, args, reason):
    result = _run(tmp_path, BAR, "--method", "LINEAR", *args)
    assert result.returncode != 0
    assert re.search(reason, _error_line(result)), result.stderr


def test_mismatched_topology_fails(empty_scene, tmp_path):
    import bmesh

    build_scene("bending_bar")
    target = bpy.data.objects["Target"]
    bm = bmesh.new()
    bm.from_mesh(target.data)
    bm.verts.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.verts[0]], context="VERTS")
    bm.to_mesh(target.data)
    bm.free()
    scene = tmp_path / "mismatch.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene), copy=True)
    result = _run(tmp_path, scene, "--method", "LINEAR")
    assert result.returncode == 1
    assert "Different vertex counts: source 'Source' has 100, target 'Target' has 99" in \
        _error_line(result)


def test_missing_scene_file(tmp_path):
    result = _run(tmp_path, tmp_path / "nope.blend")
    assert result.returncode == 1
    assert "scene file not found" in _error_line(result)


def test_main_job_writes_the_baked_scene_and_contact_sheet(empty_scene, tmp_path):
    env = dict(os.environ, MAIN_JOB_OUT=str(tmp_path), BLENDER_USER_RESOURCES=str(tmp_path / "u"),
               MAIN_JOB_PYTHON=sys.executable)  # this tier's bpy writes a file it can read
    env.pop("BLENDER", None)  # the bpy-module path of the script
    result = subprocess.run(["bash", str(REPO_ROOT / "scripts" / "main_job.sh")], env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "bending_bar_baked.blend"))
    keys = bpy.data.objects["Source"].data.shape_keys
    assert len(keys["intrinsic_morph_keys"]) == 8  # 7 in-betweens + the target
    assert (tmp_path / "bending_bar_contact.png").stat().st_size > 1000
