"""Run inside Blender on a baked .blend: describe the Source's shape keys as JSON.

    blender -b baked.blend --python inspect_baked.py -- OUT.json [SOURCE TARGET]

For every key block after the basis it records, measured in the Source's local space:
``t_fit``, the t of the straight-line in-between (1-t) basis + t target closest to the key,
``line_residual``, the distance of the key from that straight-line shape (relative to the
size of the motion), and ``edge_change``, the largest relative change of an edge length
from the basis. The same edge measure of the straight-line midpoint is in ``linear_mid``.
``world`` holds the positions themselves in world space (``basis``, ``target``, one list per
key in ``keys`` order) and the faces, for a comparison with the engine outside Blender.
"""

import json
import sys

import bpy
import numpy as np

args = sys.argv[sys.argv.index("--") + 1:]
out_path = args[0]
source_name, target_name = (args[1], args[2]) if len(args) > 2 else ("Source", "Target")


def coords(points):
    co = np.empty(len(points) * 3)
    points.foreach_get("co", co)
    return co.reshape(-1, 3)


def edge_lengths(points, edges):
    return np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)


source, target = bpy.data.objects[source_name], bpy.data.objects[target_name]
mesh = source.data
edges = np.empty(len(mesh.edges) * 2, dtype=np.int64)
mesh.edges.foreach_get("vertices", edges)
edges = edges.reshape(-1, 2)
keys = mesh.shape_keys
result = {"source": source.name, "keys": [], "has_keys": keys is not None,
          "animated": bool(keys and keys.animation_data and keys.animation_data.action)}
if keys is not None:
    basis = coords(keys.reference_key.data)
    to_source = np.array(source.matrix_world.inverted() @ target.matrix_world)
    goal = coords(target.data.vertices) @ to_source[:3, :3].T + to_source[:3, 3]
    motion = goal - basis
    size = np.linalg.norm(motion)
    base_len = edge_lengths(basis, edges)
    for block in keys.key_blocks:
        if block == keys.reference_key:
            continue
        points = coords(block.data)
        t = float(np.sum((points - basis) * motion) / size**2)
        line = basis + t * motion
        result["keys"].append({
            "name": block.name,
            "t_fit": t,
            "line_residual": float(np.linalg.norm(points - line) / size),
            "edge_change": float(np.max(np.abs(edge_lengths(points, edges) / base_len - 1))),
        })
    to_world = np.array(source.matrix_world)
    world = lambda p: (p @ to_world[:3, :3].T + to_world[:3, 3]).tolist()  # noqa: E731
    result["world"] = {
        "basis": world(basis), "target": world(goal),
        "keys": [world(coords(b.data)) for b in keys.key_blocks if b != keys.reference_key],
        "faces": [list(p.vertices) for p in mesh.polygons]}
    mid = basis + 0.5 * motion
    result["linear_mid"] = float(np.max(np.abs(edge_lengths(mid, edges) / base_len - 1)))
    result["target_edge_change"] = float(np.max(np.abs(edge_lengths(goal, edges) / base_len - 1)))
with open(out_path, "w") as stream:
    json.dump(result, stream, indent=1)
