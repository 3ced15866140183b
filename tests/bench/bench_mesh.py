"""Benchmark of mesh marching: encode and one in-between, beside the straight line.

Run from the repository root (core venv):

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_mesh.py [--sizes 1e4 1e5 1e6]

Meshes: square grids of about 10^4, 10^5 and 10^6 vertices (fan-triangulated quads), the
second key bent by 270 degrees into a cylinder-like roll. Columns (best of ``--repeat``):

* ``plan``: the traversal (topology + parent choice from both keys);
* ``codes``: the intrinsic sets of both keys under a given plan (``marching.encode`` x 2);
* ``encode``: ``MeshBlender`` construction (triangulation, plan, both intrinsic sets), closure off;
  ``other thr``: the same with the other thread setting of ``core.parallel`` (2 threads when
  the default is 1, as on machines with fewer than 4 CPUs, else 1);
  ``1st call``: the first construction at this size, timed once (fresh memory pages: what a
  first bake in a new process pays; the other columns are best of ``--repeat``);
* ``at``: one in-between ``.at(0.5)`` (interpolate, decode by levels, anchor placement),
  best of 20 up to 2e5 vertices (best of 5 above);
* ``linear``: the straight-line in-between, the baseline; ``ratio`` = at / linear;
* ``peak MB``: tracemalloc peak of encode and of one in-between.

Writes ``out/bench/mesh.json``. Targets: encode of 10^6 vertices < 3 s; one in-between of
10^5 vertices < 30 ms.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from addon.core import MeshBlender, marching, parallel  # noqa: E402
from addon.core.topology import triangulate  # noqa: E402
from tests.bench.publish import publish  # noqa: E402
from tests.bench.timing import best_of_with_result  # noqa: E402


def bent_grid(n_vertices, angle=1.5 * np.pi):
    side = max(2, int(round(np.sqrt(n_vertices))))
    i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    length = 4.0
    v0 = np.stack([i.ravel() / (side - 1), j.ravel() * length / (side - 1), np.zeros(i.size)], 1)
    a = (i[:-1, :-1] * side + j[:-1, :-1]).ravel()
    quads = np.stack([a, a + 1, a + side + 1, a + side], 1)
    radius = length / angle
    th = v0[:, 1] / radius
    v1 = v0.copy()
    v1[:, 1] = radius * np.sin(th)
    v1[:, 2] = radius * (1.0 - np.cos(th))
    return v0, v1, quads


@contextlib.contextmanager
def threads_set(count):
    """``core.parallel`` with ``count`` threads (INTRINSIC_MORPH_THREADS) inside the block."""
    old = os.environ.get("INTRINSIC_MORPH_THREADS")
    os.environ["INTRINSIC_MORPH_THREADS"] = str(count)
    try:
        yield
    finally:
        if old is None:
            del os.environ["INTRINSIC_MORPH_THREADS"]
        else:
            os.environ["INTRINSIC_MORPH_THREADS"] = old


def peak_mb(fn):
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5, 1e6])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    rows = []
    other_threads = 2 if parallel.thread_count() == 1 else 1
    for size in args.sizes:
        v0, v1, quads = bent_grid(int(size))
        n = len(v0)
        repeat = max(1, args.repeat)
        tris, _ = triangulate(quads, n)
        t_first, _ = best_of_with_result(lambda: MeshBlender(v0, v1, quads, closure=False), 1)
        t_plan, plan = best_of_with_result(lambda: marching.plan_mesh(n, tris, keys=(v0, v1)), repeat)
        t_codes, _ = best_of_with_result(
            lambda: (marching.encode(plan, v0), marching.encode(plan, v1)), repeat)
        t_enc, mb = best_of_with_result(lambda: MeshBlender(v0, v1, quads, closure=False), repeat)
        with threads_set(other_threads):
            t_enc1, _ = best_of_with_result(lambda: MeshBlender(v0, v1, quads, closure=False), repeat)
        mb.at(0.5)  # warm the workspace buffers, as a preview does after its first frame
        # many cheap samples: the VM's noise comes in bursts longer than a few calls
        at_repeat = max(repeat, 20 if n <= 2e5 else 5)
        t_at, _ = best_of_with_result(lambda: mb.at(0.5), at_repeat)
        lin = MeshBlender(v0, v1, quads, method="linear", closure=False)
        t_lin, _ = best_of_with_result(lambda: lin.at(0.5), at_repeat)
        mem_enc = peak_mb(lambda: MeshBlender(v0, v1, quads, closure=False))
        mem_at = peak_mb(lambda: mb.at(0.5))
        rows.append({
            "vertices": n, "triangles": int(len(tris)), "levels": int(mb.plan.n_levels),
            "plan_s": t_plan, "codes_s": t_codes, "encode_s": t_enc, "encode_other_threads_s": t_enc1,
            "other_threads": other_threads,
            "encode_first_call_s": t_first,
            "threads": parallel.thread_count(), "at_s": t_at, "linear_s": t_lin,
            "at_over_linear": t_at / t_lin, "peak_encode_mb": mem_enc, "peak_at_mb": mem_at,
        })
    header = (f"{'vertices':>9} {'levels':>6} {'plan s':>8} {'codes s':>8} {'encode s':>9} "
              f"{f'{other_threads} thr':>8} {'1st call':>8} {'at ms':>8} {'linear ms':>9} "
              f"{'ratio':>7} {'peak enc MB':>11} "
              f"{'peak at MB':>10}")
    print(header)
    for r in rows:
        print(f"{r['vertices']:>9} {r['levels']:>6} {r['plan_s']:>8.3f} {r['codes_s']:>8.3f} "
              f"{r['encode_s']:>9.3f} {r['encode_other_threads_s']:>8.3f} {r['encode_first_call_s']:>8.3f} "
              f"{r['at_s'] * 1e3:>8.1f} "
              f"{r['linear_s'] * 1e3:>9.2f} {r['at_over_linear']:>7.0f} "
              f"{r['peak_encode_mb']:>11.0f} {r['peak_at_mb']:>10.0f}")
    targets = {"encode_1e6_s": 3.0, "at_1e5_ms": 30.0}
    print(f"threads: {parallel.thread_count()} by default on {os.cpu_count()} CPUs (core.parallel); "
          f"'{other_threads} thr': INTRINSIC_MORPH_THREADS={other_threads}")
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    print(f"load average (1, 5, 15 min): {load}  (the machine is shared: compare ratios)")
    publish("mesh", "Meshes by marching (closure off): encode and one in-between of a bent grid",
            {"rows": rows, "targets": targets},
            [("vertices", "vertices", ""), ("levels", "levels", ""), ("plan s", "plan_s", ".3f"),
             ("encode s", "encode_s", ".3f"), ("first call s", "encode_first_call_s", ".3f"),
             ("one in-between ms", lambda r: r["at_s"] * 1e3, ".1f"),
             ("straight line ms", lambda r: r["linear_s"] * 1e3, ".2f"),
             ("x straight line", "at_over_linear", ".0f"),
             ("peak MB encode", "peak_encode_mb", ".0f"), ("peak MB in-between", "peak_at_mb", ".0f")],
            notes=f"Best of {args.repeat} (in-betweens: of more calls). Targets: encode of 10^6 "
                  "vertices under 3 s, one in-between of 10^5 under 30 ms.")


if __name__ == "__main__":
    main()
