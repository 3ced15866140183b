"""`blender -b` batch bake of the arm through four shape keys with the installed extension;
the written .blend is reopened in Blender, which plays it and dumps the evaluated Source at
each baked frame; the shapes are compared here with core.MeshKeysBlender (another Python
and numpy) on the keys Blender read."""

import json

import numpy as np
from tier3 import REPO_ROOT

from addon.core import MeshKeysBlender

SCENE = REPO_ROOT / "sample_scenes" / "bending_arm_keys.blend"
KEY_FRAMES = np.array([1.0, 9.0, 17.0, 25.0])

PROBE = """
import bpy, json, sys
import numpy as np
out = sys.argv[sys.argv.index("--") + 1]
scene = bpy.context.scene
source = bpy.data.objects["Source"]
keys = source.data.shape_keys
m = np.array(source.matrix_world)
def world(local):
    return (local @ m[:3, :3].T + m[:3, 3]).tolist()
def block_co(block):
    co = np.empty(len(block.points) * 3)
    block.points.foreach_get("co", co)
    return co.reshape(-1, 3)
users = [b for b in keys.key_blocks if b.name not in keys["intrinsic_morph_keys"]]
played = []
for frame in range(1, 26, 2):
    scene.frame_set(frame)
    evaluated = source.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    played.append(world(co.reshape(-1, 3)))
json.dump({"keys": [world(block_co(b)) for b in users],
           "muted": [b.mute for b in users[1:]],
           "faces": [list(p.vertices) for p in source.data.polygons],
           "played": played, "report": scene.intrinsic_morph.report}, open(out, "w"))
"""


def test_arm_bakes_through_its_four_shape_keys(blender, installed_user, tmp_path):
    baked = tmp_path / "arm_baked.blend"
    env = {"BLENDER_USER_RESOURCES": str(installed_user)}
    blender.run(["-b", SCENE, "--python-exit-code", "1", "--python",
                 REPO_ROOT / "scripts" / "batch_bake.py", "--", "--use-installed",
                 "--key-source", "SHAPE_KEYS", "--count", "3", "--output", baked], env=env)
    assert baked.is_file(), f"batch_bake.py wrote no {baked}"
    probe, report = tmp_path / "probe.py", tmp_path / "arm.json"
    probe.write_text(PROBE)
    blender.run(["-b", baked, "--python-exit-code", "1", "--python", probe, "--", report],
                env=env)
    result = json.loads(report.read_text())
    assert all(result["muted"]), "the user's keys still play under the morph"
    keys = [np.array(k) for k in result["keys"]]
    assert len(keys) == 4
    frames = np.arange(1, 26, 2, dtype=float)
    # frames 1, 3, ..., 25 are all baked frames (every 2: 3 in-betweens in 8 frames)
    expected = MeshKeysBlender(keys, result["faces"], times=(KEY_FRAMES - 1) / 24).at(
        (frames - 1) / 24)
    played = np.array(result["played"])
    size = float(np.linalg.norm(np.ptp(keys[0], axis=0)))
    assert np.abs(played - expected).max() / size < 1e-5
    for i, frame in enumerate(KEY_FRAMES):  # each key at its frame
        np.testing.assert_allclose(played[int(frame - 1) // 2], keys[i], atol=1e-4 * size)
    assert "Edges off by" in result["report"]
