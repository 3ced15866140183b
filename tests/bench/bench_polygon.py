"""Benchmark: encode + one in-between of MSI polylines, beside the straight line.

Run from the repository root:

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_polygon.py [--sizes ...]

For each size n it times, best of ``--repeat`` runs: ``encode`` (both keys),
``inbetween`` (``PolylineBlender.at``: interpolation, reconstruction and placement of one
in-between from the two codes, the per-frame cost once the keys are encoded),
``blend_polyline`` (the facade: encode both
keys + one in-between), the same for a closed polygon (with closure correction) and in 2-D,
and the straight-line blend ``(1 - t) p0 + t p1`` of the same arrays as the baseline. Prints
a table and writes ``out/bench/polygon.json``. Target: 10^6 points under 1 s per in-between.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from addon.core import polygon as pg  # noqa: E402
from addon.core import polyline_code as plc  # noqa: E402
from tests.bench.publish import publish  # noqa: E402
from tests.bench.timing import best_of  # noqa: E402


def keys(n, dim, rng):
    """Two random-walk polylines of n points (smooth-ish, like sampled curves)."""
    steps = rng.normal(size=(n, dim)) * 0.2 + 1.0
    p0 = np.cumsum(steps, axis=0)
    p1 = p0 + np.cumsum(rng.normal(size=(n, dim)) * 0.05, axis=0)
    return p0, p1


def ring_keys(n, rng):
    """Two wobbly closed rings of n points (a closed polygon pair that closes cleanly)."""
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    base = np.stack([np.cos(u), np.sin(u), 0.1 * np.sin(3 * u)], 1) * 100.0
    p1 = base * (1 + 0.2 * np.cos(2 * u))[:, None] + [0.0, 0.0, 5.0]
    return base + 1e-4 * rng.normal(size=base.shape), p1



def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", default=str(ROOT / "out" / "bench" / "polygon.json"))
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for n in args.sizes:
        p0, p1 = keys(n, 3, rng)
        q0, q1 = keys(n, 2, rng)
        r0, r1 = ring_keys(n, rng)
        linear = best_of(lambda: 0.7 * p0 + 0.3 * p1, args.repeat)
        blender = pg.PolylineBlender(p0, p1)
        row = {
            "points": n,
            "linear_s": linear,
            "encode_both_s": best_of(lambda: (plc.encode_polyline(p0), plc.encode_polyline(p1)),
                                     args.repeat),
            "inbetween_s": best_of(lambda: blender.at(0.3), args.repeat),
            "blend_polyline_s": best_of(lambda: pg.blend_polyline(p0, p1, 0.3), args.repeat),
            "blend_closed_s": best_of(lambda: pg.blend_polyline(r0, r1, 0.3, closed=True,
                                                                anchor="fit"), args.repeat),
            "blend_2d_s": best_of(lambda: pg.blend_polyline(q0, q1, 0.3), args.repeat),
        }
        row["ratio_inbetween_vs_linear"] = row["inbetween_s"] / row["linear_s"]
        row["ratio_blend_vs_linear"] = row["blend_polyline_s"] / row["linear_s"]
        rows.append(row)
        print(f"n={n} done", file=sys.stderr)

    cols = ["points", "linear_s", "encode_both_s", "inbetween_s", "blend_polyline_s",
            "blend_closed_s", "blend_2d_s", "ratio_inbetween_vs_linear", "ratio_blend_vs_linear"]
    print(" | ".join(f"{c.replace('ratio_', ''):>16}" for c in cols))
    for row in rows:
        print(" | ".join(f"{row[c]:>16.4g}" if isinstance(row[c], float) else f"{row[c]:>16}"
                         for c in cols))
    target = [r for r in rows if r["points"] == 1_000_000]
    verdict = None
    if target:
        verdict = target[0]["inbetween_s"] < 1.0
        print(f"10^6 points: one in-between {target[0]['inbetween_s']:.3f} s "
              f"(target < 1 s: {'met' if verdict else 'NOT met'}); encode both keys + one "
              f"in-between {target[0]['blend_polyline_s']:.3f} s")
    publish("polygon", "Polylines (MSI): encode and one in-between",
            {"rows": rows, "target_1e6_inbetween_under_1s": verdict},
            [("points", "points", ""), ("straight line s", "linear_s", ".2g"),
             ("encode both keys s", "encode_both_s", ".3f"), ("one in-between s", "inbetween_s", ".3f"),
             ("x straight line", "ratio_inbetween_vs_linear", ".0f"),
             ("blend_polyline s", "blend_polyline_s", ".3f"), ("closed + closure s", "blend_closed_s", ".3f"),
             ("planar s", "blend_2d_s", ".3f")],
            notes=f"Best of {args.repeat}. Target: one in-between of 10^6 points under 1 s.",
            json_path=args.out)


if __name__ == "__main__":
    main()
