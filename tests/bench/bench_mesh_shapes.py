"""Benchmark: MeshBlender preparation on awkward mesh shapes beside a square grid.

Run from the repository root (core venv):

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_mesh_shapes.py [--vertices 100000]

Shapes of about the same vertex count: a square grid (the baseline, same run), a long strip
(25000 x 4 at 1e5: every triangle a sliver below the marching root quality), a spiral ribbon
(a strip wound into a flat spiral) and a mesh of slivers only (a grid squashed 1000 times in
one direction). Preparation must stay near linear for every shape: the strip once took 82 s
(the anchor search scanned every triangle per ring). Per shape: preparation with the closure
off (marching plan) and on (the default), as a ratio to the grid's. Writes
out/bench/mesh_shapes.json.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from addon.core.mesh import MeshBlender  # noqa: E402
from tests.bench.publish import publish  # noqa: E402


def grid_mesh(nu, nv, sx=1.0, sy=1.0):
    u, v = np.meshgrid(np.linspace(0, sx, nu), np.linspace(0, sy, nv), indexing="ij")
    pts = np.c_[u.ravel(), v.ravel(), np.zeros(u.size)]
    idx = np.arange(u.size).reshape(u.shape)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    return pts, tris


def bend(pts, amount=1.0):
    """Key 1: the shape bent about the y axis (a smooth, non-rigid change)."""
    x = pts[:, 0] - pts[:, 0].mean()
    r = 1.0 / amount
    return np.c_[r * np.sin(x / r), pts[:, 1], r * (1 - np.cos(x / r))]


def shapes(n):
    side = int(round(np.sqrt(n)))
    yield "square grid", grid_mesh(side, side)
    yield "long strip", grid_mesh(n // 4, 4, sx=1.0, sy=1e-4)
    pts, tris = grid_mesh(n // 4, 4, sx=1.0, sy=0.02)
    angle = 40 * np.pi * pts[:, 0]
    radius = 0.2 + pts[:, 0] + pts[:, 1]
    yield "spiral ribbon", (np.c_[radius * np.cos(angle), radius * np.sin(angle),
                                  np.zeros(len(pts))], tris)
    yield "slivers only", grid_mesh(side, side, sx=1.0, sy=1e-3)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=100000)
    parser.add_argument("--out", default=str(REPO / "out" / "bench" / "mesh_shapes.json"))
    args = parser.parse_args()
    rows, base = [], {}
    print(f"{'shape':14s} {'verts':>8s} | {'closure off s':>13s} {'x grid':>7s} | "
          f"{'closure on s':>12s} {'x grid':>7s}")
    for name, (pts, tris) in shapes(args.vertices):
        k1 = bend(pts)
        row = {"shape": name, "vertices": int(len(pts)), "triangles": int(len(tris))}
        for closure in (False, True):
            t0 = time.perf_counter()
            MeshBlender(pts, k1, tris, closure=closure)
            row[f"prepare_closure_{closure}_s"] = time.perf_counter() - t0
        if not base:
            base = dict(row)
        ratios = [row[f"prepare_closure_{c}_s"] / base[f"prepare_closure_{c}_s"]
                  for c in (False, True)]
        row["ratio_to_grid"] = ratios
        rows.append(row)
        print(f"{name:14s} {len(pts):8d} | {row['prepare_closure_False_s']:13.2f} "
              f"{ratios[0]:7.2f} | {row['prepare_closure_True_s']:12.2f} {ratios[1]:7.2f}",
              flush=True)
    publish("mesh_shapes", "Mesh preparation on awkward shapes beside a square grid", {"rows": rows},
            [("shape", "shape", ""), ("vertices", "vertices", ""),
             ("closure off s", "prepare_closure_False_s", ".2f"),
             ("x grid", lambda r: r["ratio_to_grid"][0], ".2f"),
             ("closure on s", "prepare_closure_True_s", ".2f"),
             ("x grid ", lambda r: r["ratio_to_grid"][1], ".2f")],
            notes="One preparation of `MeshBlender` each; the baseline is the square grid of the "
                  "same run. Preparation must stay near linear for every shape.", json_path=args.out)


if __name__ == "__main__":
    main()
