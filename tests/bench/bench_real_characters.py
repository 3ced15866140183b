"""Benchmark of the mesh engine on real characters: quality and time at default settings.

Run from the repository root (core venv):

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_real_characters.py \
        [--pairs horse,lion] [--quick]

Pairs: the Sumner-Popovic poses in tests/data/poses/ (horse, elephant, lion, face; pose 1 to
pose 5; see tests/data/poses/README.md). Per pair and t in 0.25, 0.5, 0.75: the straight line
(the baseline, same run), ``MeshBlender`` at default settings and a fully converged solve
(``closure_tol=1e-9``), each as edge RMS / worst edge / folded triangles of
``quality_report``, and the CPU times (``time.process_time``: the machine is shared, wall time
varies with its load) of preparation and of one in-between, and the memory per vertex
(tracemalloc peak of preparing the closure and solving one in-between at t = 0.5, measured
as tests/bench/bench_mesh_closure.py measures the bent cylinder: ``MeshClosure`` of the
pair's triangles; and the same of ``MeshBlender``'s default path, welded). Checks the targets
(tests/core/test_real_characters.py holds them too) and prints a verdict per pair. Writes
out/bench/real_characters.json and its section of docs/benchmarks.md.
"""

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from addon.core.mesh import MeshBlender  # noqa: E402
from addon.core.mesh_closure import MeshClosure  # noqa: E402
from addon.core.quality import QualityMeter  # noqa: E402
from tests.bench.publish import publish  # noqa: E402
from tests.bench.timing import peak_memory  # noqa: E402
from tests.core.poses import POSE_PAIRS, load_pair  # noqa: E402

TIMES = (0.25, 0.5, 0.75)


def figures(report):
    return {"rms": report["edge_rms"], "worst": report["edge_max"], "folded": report["flipped"]}


def fmt(fig):
    return f"{fig['rms']:.4f} / {fig['worst']:.2f} / {fig['folded']}"


#: Edge RMS the default in-between may have per pair (0.4 x the straight line's, at most 0.03;
#: None: no worse than the straight line's at the same t, where that is already good).
RMS_TARGET = {"horse": 0.03, "elephant": 0.015, "lion": 0.086, "face": None}


def targets(name, line, default, converged):
    """What the real-character table asks of the default in-between at one t: a list of
    the failures (empty when every target is met)."""
    fails = []
    bound = RMS_TARGET.get(name)
    bound = line["rms"] if bound is None else bound
    if default["rms"] > bound:
        fails.append(f"rms {default['rms']:.4f} > {bound:.4f}")
    if default["worst"] > line["worst"]:
        fails.append(f"worst {default['worst']:.2f} > line {line['worst']:.2f}")
    if default["folded"] > line["folded"]:
        fails.append(f"folded {default['folded']} > line {line['folded']}")
    if default["rms"] > 1.05 * converged["rms"] + 1e-4:
        fails.append(f"rms not converged ({default['rms']:.4f} vs {converged['rms']:.4f})")
    if default["worst"] > 1.10 * converged["worst"] + 1e-3:
        fails.append(f"worst not converged ({default['worst']:.2f} vs {converged['worst']:.2f})")
    return fails


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", default=",".join(POSE_PAIRS))
    parser.add_argument("--quick", action="store_true", help="skip the converged solve")
    parser.add_argument("--out", default=str(REPO / "out" / "bench" / "real_characters.json"))
    args = parser.parse_args()
    rows = []
    header = (f"{'pair':10s} {'t':>5s} | {'straight line':>20s} | {'default':>20s} | "
              f"{'converged':>20s} | {'prep s':>6s} {'at s':>6s} {'conv s':>6s} (CPU) | "
              f"{'B/vert':>6s} {'(blend)':>7s} | verdict")
    print(header)
    print("-" * len(header))
    all_ok = True
    for name in args.pairs.split(","):
        v0, v1, faces = load_pair(name)
        meter = QualityMeter(v0, v1, faces)
        t0 = time.process_time()
        blender = MeshBlender(v0, v1, faces)
        prep = time.process_time() - t0
        converged_blender = None if args.quick else MeshBlender(v0, v1, faces, closure_tol=1e-9)
        n = v0.shape[0]
        memory = {"closure": peak_memory(lambda: MeshClosure(v0, v1, faces).solve(0.5)) / n,
                  "blender": peak_memory(lambda: MeshBlender(v0, v1, faces).at(0.5)) / n}
        for t in TIMES:
            line = figures(meter.report((1 - t) * v0 + t * v1, t))
            t0 = time.process_time()
            x = blender.at(t)
            at = time.process_time() - t0
            default = figures(meter.report(x, t))
            iters = dict(blender.last_report)
            conv, conv_time = default, float("nan")
            if converged_blender is not None:
                t0 = time.process_time()
                conv = figures(meter.report(converged_blender.at(t), t))
                conv_time = time.process_time() - t0
            fails = targets(name, line, default, conv)
            all_ok &= not fails
            print(f"{name:10s} {t:5.2f} | {fmt(line):>20s} | {fmt(default):>20s} | "
                  f"{fmt(conv):>20s} | {prep:6.2f} {at:6.2f} {conv_time:6.2f}       | "
                  f"{memory['closure']:6.0f} {memory['blender']:7.0f} | "
                  f"{'ok' if not fails else '; '.join(fails)}", flush=True)
            rows.append({"pair": name, "t": t, "vertices": int(v0.shape[0]),
                         "line": line, "default": default, "converged": conv,
                         "prepare_s": prep, "at_s": at, "converged_s": conv_time,
                         "closure_bytes_per_vertex": memory["closure"],
                         "blender_bytes_per_vertex": memory["blender"],
                         "solver": iters, "failures": fails})
    out = Path(args.out)
    fig = lambda key: lambda r: fmt(r[key])  # noqa: E731
    publish("real_characters", "Meshes: real characters at default settings beside the straight line",
            {"rows": rows},
            [("pair", "pair", ""), ("vertices", "vertices", ""), ("t", "t", ".2f"),
             ("straight line", fig("line"), ""), ("default", fig("default"), ""),
             ("converged (closure_tol=1e-9)", fig("converged"), ""),
             ("prepare s (CPU)", "prepare_s", ".2f"), ("in-between s (CPU)", "at_s", ".2f"),
             ("bytes per vertex (closure / MeshBlender)",
              lambda r: f"{r['closure_bytes_per_vertex']:.0f} / {r['blender_bytes_per_vertex']:.0f}",
              ""),
             ("verdict", lambda r: "; ".join(r["failures"]) or "ok", "")],
            notes="Edge RMS / worst edge / folded triangles of `quality_report`. The Sumner-Popovic "
                  "poses 1 to 5 (tests/data/poses). Targets: RMS at most 0.4 x the straight "
                  "line's (0.03 where that is above 0.05), worst edge and folds no worse than "
                  "the straight line's, default within 5 % (RMS) and 10 % (worst) of converged. "
                  "Time targets: elephant in-between 0.5 s, preparation 2 s. Memory: tracemalloc "
                  "peak of preparing and one in-between at t = 0.5, at most 5 kB per vertex.",
            json_path=out)
    print(f"\n{'all targets met' if all_ok else 'some targets missed'}; wrote {out}")


if __name__ == "__main__":
    main()
