"""Benchmark of the mesh closure: one in-between, a 24-frame bake, memory against size.

Run from the repository root (core venv):

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_mesh_closure.py [--quick]

Meshes: cylinders bent by 150 degrees with smooth skinning-like weights, from 2.5e3 to 1e5
vertices. Per size: the straight-line blend (the baseline, same run), plain marching
(closure=False), marching + closure (closure=True, the default), the closure solve alone and
its CG iterations, a 24-frame bake reusing the prepared system, the quality of the
in-between, and the tracemalloc peak of preparing and solving. Targets: one
in-between under 100 ms at 1e4 vertices and under 1 s at 1e5. Writes out/bench/mesh_closure.json.
"""

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from addon.core.mesh import MeshBlender  # noqa: E402
from addon.core.mesh_closure import MeshClosure  # noqa: E402
from addon.core.quality import quality_report  # noqa: E402
from tests.bench.publish import publish  # noqa: E402
from tests.bench.timing import peak_memory  # noqa: E402
from tests.shapes import cylinder_grid, quads_to_triangles  # noqa: E402


def bent_cylinder(n_around, n_along, angle_deg=150.0, radius=0.3, height=4.0):
    v0, quads = cylinder_grid(n_around, n_along, radius, height)
    tris = quads_to_triangles(quads)
    w = 1.0 / (1.0 + np.exp(-(v0[:, 2] - height / 2) / (height / 12)))
    th = np.radians(angle_deg) * w
    y, zc = v0[:, 1], v0[:, 2] - height / 2
    v1 = np.c_[v0[:, 0], np.cos(th) * y - np.sin(th) * zc,
               np.sin(th) * y + np.cos(th) * zc + height / 2]
    return v0, v1, tris


CPU = {}  # best process (CPU) time per label: the machine is shared, wall time varies


def best_time(fn, repeat, label=None):
    """Best wall time of ``repeat`` runs (seconds) and the last result; the best CPU time
    goes to CPU[label] (less sensitive to other processes on a loaded machine)."""
    best, best_cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    if label:
        CPU[label] = best_cpu
    return best, out


SIZES = {  # name: (around, along) -> vertices
    "2.5e3": (50, 50),
    "1e4": (100, 100),
    "4e4": (200, 200),
    "1e5": (250, 400),
}


def run(sizes, repeat):
    rows = []
    for name, (nu, nv) in sizes.items():
        v0, v1, tris = bent_cylinder(nu, nv)
        n = v0.shape[0]
        t_linear, _ = best_time(lambda: 0.5 * v0 + 0.5 * v1, max(repeat, 5))
        t_prep_march, marcher = best_time(lambda: MeshBlender(v0, v1, tris, closure=False), 1)
        t_march, marched = best_time(lambda: marcher.at(0.5), repeat)
        t_prep, blender = best_time(lambda: MeshBlender(v0, v1, tris, closure=True), 1)
        closure = blender._closure

        def cold_solve():
            closure._prev = None  # no bake warm start: a single in-between
            return closure.solve(0.5, initial=marched)

        t_solve, solved = best_time(cold_solve, repeat, "closure")
        report = dict(closure.last_report)

        def one_inbetween():
            closure._prev = None
            return blender.at(0.5)

        t_one, shape = best_time(one_inbetween, repeat, "inbetween")
        closure._prev = None
        times = np.linspace(0.0, 1.0, 24)
        t0, c0 = time.perf_counter(), time.process_time()
        iters = []
        for t in times:  # a bake: frame after frame, each warm-started by the previous one
            blender.at(float(t))
            iters.append(closure.last_report["frames"]["iterations"]
                         + closure.last_report["positions"]["iterations"])
        t_bake, c_bake = time.perf_counter() - t0, time.process_time() - c0
        q = quality_report(shape, v0, v1, tris, 0.5)
        q_march = quality_report(marched, v0, v1, tris, 0.5)
        mem = peak_memory(lambda: MeshClosure(v0, v1, tris).solve(0.5, initial=marched))
        rows.append({
            "size": name, "vertices": n, "triangles": int(tris.shape[0]),
            "linear_ms": 1e3 * t_linear,
            "marching_ms": 1e3 * t_march,
            "inbetween_ms": 1e3 * t_one,
            "inbetween_cpu_ms": 1e3 * CPU["inbetween"],
            "closure_solve_cpu_ms": 1e3 * CPU["closure"],
            "bake24_cpu_ms_per_frame": 1e3 * c_bake / 24,
            "closure_solve_ms": 1e3 * t_solve,
            "ratio_vs_linear": t_one / t_linear,
            "prepare_marching_s": t_prep_march,
            "prepare_closure_s": t_prep - t_prep_march,
            "frame_cg_iterations": report["frames"]["iterations"],
            "position_cg_iterations": report["positions"]["iterations"],
            "bake24_s": t_bake, "bake24_ms_per_frame": 1e3 * t_bake / 24,
            "bake24_cg_iterations_mean": float(np.mean(iters)),
            "edge_rms": q["edge_rms"], "edge_max": q["edge_max"],
            "marching_edge_rms": q_march["edge_rms"], "marching_edge_max": q_march["edge_max"],
            "peak_memory_mb": peak_memory_mb(mem), "bytes_per_vertex": mem / n,
        })
        print_row(rows[-1])
    return rows


def peak_memory_mb(b):
    return b / 2 ** 20


HEADER = ("size", "verts", "linear ms", "march ms", "in-betw ms", "(cpu ms)", "closure ms",
          "x linear",
          "CG f/p", "bake/frame ms", "edge rms", "edge max", "march max", "MB", "B/vert")


def print_row(r):
    if not getattr(print_row, "done", False):
        print(" | ".join(f"{h:>10}" for h in HEADER))
        print_row.done = True
    cells = (r["size"], r["vertices"], f"{r['linear_ms']:.2f}", f"{r['marching_ms']:.0f}",
             f"{r['inbetween_ms']:.0f}", f"{r['inbetween_cpu_ms']:.0f}",
             f"{r['closure_solve_ms']:.0f}",
             f"{r['ratio_vs_linear']:.0f}",
             f"{r['frame_cg_iterations']}/{r['position_cg_iterations']}",
             f"{r['bake24_ms_per_frame']:.0f}", f"{r['edge_rms']:.4f}", f"{r['edge_max']:.3f}",
             f"{r['marching_edge_max']:.2f}", f"{r['peak_memory_mb']:.0f}",
             f"{r['bytes_per_vertex']:.0f}")
    print(" | ".join(f"{c:>10}" for c in cells), flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="sizes up to 1e4 only")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    sizes = {k: v for k, v in SIZES.items() if not args.quick or k in ("2.5e3", "1e4")}
    rows = run(sizes, args.repeat)
    # linear memory: bytes per vertex should stay about constant across sizes
    per_vertex = [r["bytes_per_vertex"] for r in rows]
    summary = {
        "targets": {"1e4_inbetween_ms": 100.0, "1e5_inbetween_ms": 1000.0},
        "memory_bytes_per_vertex_range": [min(per_vertex), max(per_vertex)],
        "numpy": np.__version__,
        # the machine is shared: timings scale with the load (2 cores)
        "load_average_1_5_15": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
    }
    publish("mesh_closure", "Meshes with closure: a bent cylinder, one in-between at t = 0.5",
            {"rows": rows, "summary": summary},
            [("vertices", "vertices", ""), ("straight line ms", "linear_ms", ".2f"),
             ("marching ms", "marching_ms", ".0f"), ("one in-between ms", "inbetween_ms", ".0f"),
             ("x straight line", "ratio_vs_linear", ".0f"),
             ("CG its frames / positions",
              lambda r: f"{r['frame_cg_iterations']} / {r['position_cg_iterations']}", ""),
             ("24-frame bake ms per frame", "bake24_ms_per_frame", ".0f"),
             ("edge rms", "edge_rms", ".4f"), ("edge max", "edge_max", ".3f"),
             ("marching edge max", "marching_edge_max", ".2f"),
             ("peak MB", "peak_memory_mb", ".0f"), ("bytes per vertex", "bytes_per_vertex", ".0f")],
            notes="Best of the repeats; the baseline is the straight line of the same run. "
                  "Targets: one in-between under 100 ms at 1e4 vertices and under 1 s at 1e5; "
                  "memory linear in size, at most 5 kB per vertex (tracemalloc peak of preparing "
                  "and solving).")
    print(f"memory per vertex {min(per_vertex):.0f}..{max(per_vertex):.0f} bytes; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
