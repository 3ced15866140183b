"""Benchmark: sampling surfaces on grids, beside a hand-written numpy torus.

Run from the repository root:

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_surfaces.py [--size N]

Prints a table (best of ``--repeat`` runs) and writes ``out/bench/surfaces.json``. Ratios are
against the baseline measured in the same run: the torus formula evaluated directly with
numpy on the same N x N grid (the least any sampler can cost).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from addon.core import surfaces as sf  # noqa: E402
from tests.bench.publish import publish  # noqa: E402
from tests.bench.timing import best_of  # noqa: E402


def baseline_torus(size):
    u = np.linspace(0, 2 * np.pi, size + 1)[:, None]
    v = np.linspace(0, 2 * np.pi, size + 1)[None, :]
    ring = 1.0 + 0.25 * np.cos(v)
    return np.stack(np.broadcast_arrays(ring * np.cos(u), ring * np.sin(u), 0.25 * np.sin(v)), -1)


def nurbs_net():
    rng = np.random.default_rng(0)
    x, y = np.meshgrid(np.linspace(-1, 1, 12), np.linspace(-1, 1, 10), indexing="ij")
    return np.stack([x, y, 0.2 * rng.normal(size=x.shape)], -1)


def cases(size):
    gourd = sf.gourd_profile()
    net = nurbs_net()
    return [
        ("torus", lambda: sf.sample_surface("torus", size, size)),
        ("torus arc_length", lambda: sf.sample_surface("torus", size, size, spacing="arc_length")),
        ("box", lambda: sf.sample_surface("box", size, size)),
        ("revolution (gourd)", lambda: sf.sample_surface("revolution", size, size, profile=gourd)),
        ("nurbs 12x10 order 4", lambda: sf.sample_surface("nurbs", size, size, points=net,
                                                          endpoint_u=True, endpoint_v=True)),
        ("shift + flip", lambda: sf.flip_grid(sf.shift_grid(grid, 5, 3), 1)),
    ]


def main():
    global grid
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256, help="grid intervals m = n")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    grid = sf.sample_surface("torus", args.size, args.size)
    base = best_of(lambda: baseline_torus(args.size), args.repeat)
    rows = [("numpy torus (baseline)", base)]
    for name, fn in cases(args.size):
        rows.append((name, best_of(fn, args.repeat)))
    print(f"grid {args.size + 1} x {args.size + 1} points, best of {args.repeat}")
    print(f"{'case':28s} {'seconds':>10s} {'x baseline':>11s}")
    for name, seconds in rows:
        print(f"{name:28s} {seconds:10.5f} {seconds / base:11.1f}")
    result = {"size": args.size, "repeat": args.repeat, "baseline": "numpy torus",
              "rows": [{"case": n, "seconds": s, "ratio": s / base} for n, s in rows]}
    publish("surfaces", f"Surfaces sampled on a {args.size + 1} x {args.size + 1} grid", result,
            [("case", "case", ""), ("seconds", "seconds", ".5f"), ("x baseline", "ratio", ".1f")],
            notes="Best of %d; the baseline is a hand-written numpy torus." % args.repeat)


if __name__ == "__main__":
    main()
