"""`blender -b` batch bake of the bending bar with the installed extension; the written
.blend is reopened in Blender and its shape keys are measured (inspect_baked.py)."""

import json
from pathlib import Path

import numpy as np
import pytest
from tier3 import REPO_ROOT

from addon.core.mesh import MeshBlender

SCENE = REPO_ROOT / "sample_scenes" / "bending_bar.blend"
INSPECT = Path(__file__).with_name("inspect_baked.py")
COUNT = 5


def bake_and_inspect(blender, user, tmp_path, *options):
    baked = tmp_path / "baked.blend"
    env = {"BLENDER_USER_RESOURCES": str(user)}
    blender.run(["-b", SCENE, "--python-exit-code", "1", "--python",
                 REPO_ROOT / "scripts" / "batch_bake.py", "--", "--use-installed",
                 "--output", baked, "--count", COUNT, *options], env=env)
    assert baked.is_file(), f"batch_bake.py wrote no {baked}"
    report = tmp_path / "baked.json"
    blender.run(["-b", baked, "--python-exit-code", "1", "--python", INSPECT, "--", report],
                env=env)
    return json.loads(report.read_text())


def in_betweens(result):
    assert result["has_keys"], "the baked Source has no shape keys"
    assert result["animated"], "the baked shape keys have no animation"
    keys = sorted(result["keys"], key=lambda k: k["t_fit"])
    inner = [k for k in keys if 1e-6 < k["t_fit"] < 1 - 1e-6]
    assert len(inner) >= COUNT, f"expected {COUNT} in-betweens, got {[k['name'] for k in keys]}"
    return inner


def image_stats(blender, path, tmp_path):
    """Size and pixel spread of an image, read by Blender itself (no PIL in the venv)."""
    report = tmp_path / "image.json"
    probe = ("import bpy, json, numpy as np\n"
             f"img = bpy.data.images.load({str(path)!r})\n"
             "px = np.empty(len(img.pixels), dtype=np.float32)\n"
             "img.pixels.foreach_get(px)\n"
             "rgb = px.reshape(-1, img.channels)[:, :3]\n"
             f"json.dump({{'size': list(img.size), 'std': float(rgb.std())}}, open({str(report)!r}, 'w'))\n")
    blender.run(["-b", "--factory-startup", "--python-exit-code", "1", "--python-expr", probe])
    return json.loads(report.read_text())


def test_contact_sheet_is_rendered_headless(blender, installed_user, tmp_path):
    sheet = tmp_path / "sheet.png"
    bake_and_inspect(blender, installed_user, tmp_path, "--contact-sheet", sheet)
    assert sheet.is_file(), "batch_bake.py wrote no contact sheet"
    stats = image_stats(blender, sheet, tmp_path)
    assert min(stats["size"]) > 0 and stats["std"] > 0.02, stats  # not one flat colour


def test_straight_line_bake_writes_the_linear_in_betweens(blender, installed_user, tmp_path):
    result = bake_and_inspect(blender, installed_user, tmp_path, "--method", "LINEAR")
    inner = in_betweens(result)
    ts = [k["t_fit"] for k in inner]
    assert ts == sorted(ts) and len(set(round(t, 6) for t in ts)) == len(ts)
    for key in inner:
        assert key["line_residual"] < 1e-5, key  # exactly on the straight line


@pytest.mark.parametrize("closure", [True, False])
def test_intrinsic_bake_is_not_a_straight_line(blender, installed_user, tmp_path, closure):
    result = bake_and_inspect(blender, installed_user, tmp_path, "--method", "MSI",
                              "--closure" if closure else "--no-closure")
    inner = in_betweens(result)
    # Bending 180 degrees: straight lines collapse the middle (all edges near zero length).
    assert result["linear_mid"] > 0.5, result
    for key in inner:
        assert key["line_residual"] > 0.05, f"{key['name']} is a straight-line in-between"
    # the baked keys are the engine's in-betweens on the same world-space keys, computed
    # here outside Blender (another Python and numpy; float32 storage: 3e-8 of the size)
    world = result["world"]
    v0, v1 = np.array(world["basis"]), np.array(world["target"])
    baked = {k["name"]: np.array(p) for k, p in zip(result["keys"], world["keys"])}
    times = np.linspace(0.0, 1.0, COUNT + 2)[1:-1]
    expected = MeshBlender(v0, v1, world["faces"], closure=closure).at(times)
    size = float(np.linalg.norm(np.ptp(v0, axis=0)))
    for key, shape in zip(inner, expected):
        error = np.abs(baked[key["name"]] - shape).max() / size
        assert error < 1e-6, f"{key['name']} differs from the engine by {error:.1e} of the size"
    if closure:
        # MSI with closure interpolates every edge length, so no edge of an in-between
        # changes much more than the keys differ. (Without closure only the marching tree's
        # edges are interpolated; the others may drift: no bound is claimed for them.)
        bound = result["target_edge_change"] + 0.05
        for key in inner:
            assert key["edge_change"] < bound, (key, bound)
