"""Benchmark of the live preview: one slider move on a ~10^4-vertex mesh, and a bake.

Run from the repository root with a bpy venv:

    ~/.cache/intrinsic-morph/venvs/bpy-5.0.1/bin/python tests/bench/bench_preview.py [--cells N]

The add-on is enabled from the source tree as an extension (as scripts/batch_bake.py does).
Scene: a grid plane of (N + 1)^2 vertices (N = 100: 10 201) and a copy rolled into a half
cylinder. Rows (best of ``--repeat``; one slider move each unless noted):

- ``write floor``: one foreach_set of the positions + mesh.update (the fast path alone);
- ``write per vertex``: the same positions written vertex by vertex (the baseline, same run:
  what a naive preview would pay before computing anything);
- ``preview straight`` / ``preview MSI``: ``update_preview`` (evaluate .at(t) + write);
- ``preview start MSI``: starting the preview (reading, preparing the MeshBlender once);
- ``bake MSI 24 frames``: the bake operator, shape keys output.

Prints a table and writes out/bench/preview.json with the ratios against the per-vertex write.
"""

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="im_bench_"))
sys.path[:0] = [str(ROOT), str(ROOT / "scripts")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import batch_bake  # noqa: E402
from tests.bench.timing import best_of  # noqa: E402



def build(cells):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    s = np.linspace(-1.0, 1.0, cells + 1)
    x, y = np.meshgrid(s, s, indexing="ij")
    flat = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    angle = flat[:, 0] * np.pi / 2
    rolled = np.stack([np.sin(angle) * 2 / np.pi, flat[:, 1], 1 - np.cos(angle)], axis=1)
    i, j = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
    a = (i * (cells + 1) + j).ravel()
    quads = np.stack([a, a + cells + 1, a + cells + 2, a + 1], axis=1)
    objects = []
    for name, v in (("Source", flat), ("Target", rolled)):
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata(v.tolist(), [], quads.tolist())
        obj = bpy.data.objects.new(name, mesh)
        bpy.context.scene.collection.objects.link(obj)
        obj.select_set(True)
        objects.append(obj)
    bpy.context.view_layer.objects.active = objects[1]
    return objects, flat, rolled


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--cells", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    cleanup = batch_bake.enable_extension(False)
    preview = sys.modules[f"bl_ext.{batch_bake.REPO_MODULE}.intrinsic_morph.blender.ops_preview"]
    (source, target), flat, rolled = build(args.cells)
    n = len(source.data.vertices)
    settings = bpy.context.scene.intrinsic_morph
    rows = {}

    mesh = source.data
    positions = (0.5 * (flat + rolled)).astype(np.float32)
    rows["write floor"] = best_of(lambda: (mesh.attributes["position"].data.foreach_set(
        "vector", positions.ravel()), mesh.update()), args.repeat)

    def per_vertex():
        for v, co in zip(mesh.vertices, positions.tolist()):
            v.co = co
        mesh.update()

    rows["write per vertex"] = best_of(per_vertex, max(1, args.repeat // 2))

    for method in ("LINEAR", "MSI"):
        settings.method = method
        start = time.perf_counter()
        bpy.ops.intrinsic_morph.preview(action="START")
        if method == "MSI":
            rows["preview start MSI"] = time.perf_counter() - start
        values = iter(np.linspace(0.05, 0.95, 64))

        def move():
            settings.preview_t = float(next(values))

        rows[f"preview {'straight' if method == 'LINEAR' else 'MSI'}"] = best_of(move, args.repeat)
        bpy.ops.intrinsic_morph.preview(action="STOP")

    print("baking 24 frames (one progress line per frame follows)", flush=True)
    rows["bake MSI 24 frames"] = best_of(
        lambda: bpy.ops.intrinsic_morph.bake(method="MSI", count=22, frame_start=1,
                                             frame_end=24), 1)
    cleanup()

    base = rows["write per vertex"]
    print(f"live preview, {n} vertices (best of {args.repeat})")
    print(f"{'row':24s} {'seconds':>10s} {'x per-vertex write':>20s}")
    for name, seconds in rows.items():
        print(f"{name:24s} {seconds:10.4f} {seconds / base:20.3f}")
    out = ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    result = {"vertices": n, "bpy": bpy.app.version_string,
              "seconds": rows, "ratio_to_per_vertex_write": {k: v / base for k, v in rows.items()}}
    (out / "preview.json").write_text(json.dumps(result, indent=2))
    print(f"wrote {out / 'preview.json'}")


if __name__ == "__main__":
    main()
