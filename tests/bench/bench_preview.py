"""Benchmark of the live preview: one slider move on a ~10^4-vertex mesh, and a bake.

Run from the repository root with a bpy venv:

    ~/.cache/intrinsic-morph/venvs/bpy-5.0.1/bin/python tests/bench/bench_preview.py [--cells N]

The add-on is enabled from the source tree as an extension (as scripts/batch_bake.py does).
Scene: a grid plane of (N + 1)^2 vertices (N = 100: 10 201) and a copy rolled into a half
cylinder. Rows (best of ``--repeat``; one slider move each unless noted):

- ``write floor``: one foreach_set of the positions + mesh.update (the fast path alone);
- ``preview straight`` (the baseline, same run: the straight line evaluated and written with
  foreach_set, what a shape-key slider costs) / ``preview MSI``: ``update_preview``
  (evaluate .at(t) + write);
- ``preview start MSI``: starting the preview (reading, preparing the MeshBlender once);
- ``bake MSI 24 frames``: the bake operator, shape keys output.

Prints a table and writes out/bench/preview.json (and its docs/benchmarks.md section) with the
ratios against the straight-line preview.
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="im_bench_"))
sys.path[:0] = [str(ROOT), str(ROOT / "scripts")]

import batch_bake  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402

from tests.bench.publish import publish  # noqa: E402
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
    (source, target), flat, rolled = build(args.cells)
    n = len(source.data.vertices)
    settings = bpy.context.scene.intrinsic_morph
    rows = {}

    mesh = source.data
    positions = (0.5 * (flat + rolled)).astype(np.float32)
    rows["write floor"] = best_of(lambda: (mesh.attributes["position"].data.foreach_set(
        "vector", positions.ravel()), mesh.update()), args.repeat)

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

    base = rows["preview straight"]
    print(f"live preview, {n} vertices (best of {args.repeat})")
    print(f"{'row':24s} {'seconds':>10s} {'x straight line':>16s}")
    for name, seconds in rows.items():
        print(f"{name:24s} {seconds:10.4f} {seconds / base:16.1f}")
    table = [{"row": k, "seconds": v, "ratio": v / base} for k, v in rows.items()]
    publish("preview", f"Live preview and bake in the bpy module, {n} vertices",
            {"vertices": n, "bpy": bpy.app.version_string, "rows": table},
            [("row", "row", ""), ("seconds", "seconds", ".4f"), ("x straight-line preview", "ratio", ".1f")],
            notes=f"bpy {bpy.app.version_string}, best of {args.repeat}; the baseline is the "
                  "straight-line preview of the same mesh (evaluate and write with foreach_set).")


if __name__ == "__main__":
    main()
