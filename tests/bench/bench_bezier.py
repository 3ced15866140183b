"""Benchmark: blend + balance a 10^5-point Bezier spline, beside the straight line.

Run from the repository root:

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_bezier.py [--points N]

Prints a table (best of ``--repeat`` runs, one time value per call) and writes
``out/bench/bezier.json``; ratios are against the plain straight-line blend measured in the
same run. The target is blend + balance under 0.5 s for 10^5 points with the default
method, MSI: ``blend_bezier_spline(s0, s1, t, continuity="G2")`` (the straight line + G2
is printed beside it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from addon.core import bezier as bz  # noqa: E402
from addon.core import spline_keys  # noqa: E402
from tests.bench.publish import publish  # noqa: E402
from tests.bench.timing import best_of_with_result  # noqa: E402
from tests.shapes import g2_bezier_spline  # noqa: E402


def helix_g2(rng, k, turns=50.0):
    """A G2 spline along a noisy helix: T polygon, inner handles at r < s, co by the G2 rule."""
    a = np.linspace(0, 2 * np.pi * turns, k)
    t = np.stack([3 * np.cos(a), 3 * np.sin(a), a / (2 * np.pi)], 1) + 0.05 * rng.normal(size=(k, 3))
    r, s = rng.uniform(0.2, 0.4, k), rng.uniform(0.6, 0.8, k)
    return g2_bezier_spline(t, r, s, cyclic=False)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", default=str(ROOT / "out" / "bench" / "bezier.json"))
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    s0, s1 = helix_g2(rng, args.points), helix_g2(rng, args.points)
    t = 0.37
    cases = [
        ("straight line, plain", dict(method="linear", continuity=None)),
        ("straight line + G1", dict(method="linear", continuity="G1")),
        ("straight line + G2", dict(method="linear", continuity="G2")),
        ("MSI, plain", dict(method="msi", continuity=None)),
        ("MSI + G2", dict(method="msi", continuity="G2")),
    ]
    rows = []
    for name, kw in cases:
        seconds, out = best_of_with_result(
            lambda kw=kw: spline_keys.blend_bezier_spline(s0, s1, t, **kw), args.repeat)
        angle, curv = bz.joint_continuity(out)
        rows.append({"case": name, **kw, "seconds": seconds, "max_angle": float(np.nanmax(angle)),
                     "max_curvature_rel": float(np.nanmax(curv))})
    base = rows[0]["seconds"]
    print(f"Bezier blend, {args.points} points (3x that many control points), t = {t}")
    print(f"{'case':24s} {'seconds':>9s} {'x line':>8s} {'max angle':>10s} {'max dk rel':>10s}")
    for row in rows:
        row["ratio_to_straight_line"] = row["seconds"] / base
        print(f"{row['case']:24s} {row['seconds']:9.4f} {row['ratio_to_straight_line']:8.1f} "
              f"{row['max_angle']:10.2e} {row['max_curvature_rel']:10.2e}")
    target = next(r for r in rows if r["case"] == "MSI + G2")["seconds"]
    line = next(r for r in rows if r["case"] == "straight line + G2")["seconds"]
    print(f"target: blend + balance < 0.5 s -> {'met' if target < 0.5 else 'MISSED'} "
          f"({target:.3f} s MSI + G2, the default method; straight line + G2 {line:.3f} s)")
    publish("bezier", f"Bezier splines: blend and balance {args.points} points",
            {"points": args.points, "t": t, "repeat": args.repeat,
             "baseline": "straight line, plain", "target_case": "MSI + G2",
             "target_met": target < 0.5, "rows": rows},
            [("case", "case", ""), ("seconds", "seconds", ".4f"),
             ("x straight line", "ratio_to_straight_line", ".1f"),
             ("max joint angle (rad)", "max_angle", ".1e"),
             ("max curvature difference", "max_curvature_rel", ".1e")],
            notes=f"Best of {args.repeat}, one call of `blend_bezier_spline` at t = {t}. Target: "
                  "MSI + G2 (the default) under 0.5 s.", json_path=args.out)


if __name__ == "__main__":
    main()
