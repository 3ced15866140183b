"""Benchmark of K-key mesh bakes: a 10-key bake against today's two-key bake, same run.

Run from the repository root (core venv):

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_keys.py [--quick]

Mesh: a cylinder of 1e5 vertices (2.5e3 with --quick) bent by up to 270 degrees with
smooth skinning-like weights; ten keys bend it by 0, 30, .., 270 degrees. Bakes of the same
frame count: the two-key bake (``MeshBlender`` of the first and the last key, the baseline)
and of the first two keys (30 degrees, the motion of one segment, the least bent), the keys
baked pair by pair as today (one ``MeshBlender`` per segment, at the segment's local time:
the same frames; each segment's preparation counted apart), and the ten-key bakes
(``MeshKeysBlender``, "smooth" and "linear"). Per bake: preparation (encoding every key
once, the first closure), the time per frame including the closures later segments build,
the steady time per frame (frames that built no closure), what a closure build adds, and
the quality of the middle frame against the straight line of its segment's keys (the
two-key bakes: of their keys). The bakes advance in turn, a frame each, so that the load of
a shared machine weighs on all alike. Against the pairwise bakes, also the whole bake's CPU time
with all preparations ("bake"). Ratios are of CPU time (``time.process_time``), which the
other processes of a shared machine do not inflate as much as wall time.
``--no-whole-motion`` skips the two-key bake of all 270 degrees (the slowest, at 1e5
vertices), ``--no-pairwise`` the pairwise bakes, ``--interpolations smooth`` the linear
ten-key bake. Writes out/bench/keys.json.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from addon.core.keyframes import KeyTimeline  # noqa: E402
from addon.core.mesh import MeshBlender  # noqa: E402
from addon.core.mesh_keys import MeshKeysBlender  # noqa: E402
from addon.core.quality import QualityMeter  # noqa: E402
from tests.bench.publish import publish  # noqa: E402
from tests.shapes import bent_tube_keys  # noqa: E402


def timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


class Bake:
    """One bake of the comparison, advanced a frame at a time (``frame``) in turn with the
    others, so that every bake's frames see the same load of a shared machine."""

    def __init__(self, label, make, meter_for):
        self.label, self.meter_for = label, meter_for
        self.prep_wall, self.prep_cpu, self.blender = timed(make)
        self.walls, self.cpus, self.shapes, self.built = [], [], [], []

    def frame(self, t):
        """The in-between at t, timed (as the bake operator calls it, one time per call)."""
        before = set(getattr(self.blender, "_closures", {}))
        wall, cpu, x = timed(lambda: self.blender.at(float(t)))
        self.built.append(bool(set(getattr(self.blender, "_closures", {})) - before))
        self.walls.append(wall)
        self.cpus.append(cpu)
        self.shapes.append(x)

    def row(self, frames):
        walls, cpus, built = np.array(self.walls), np.array(self.cpus), np.array(self.built)
        steady = walls[~built] if (~built).any() else walls
        steady_cpu = cpus[~built] if (~built).any() else cpus
        mid = len(frames) // 2
        print(f"  {self.label}: prepared in {self.prep_cpu:.2f} s cpu, {np.mean(cpus):.3f} s "
              f"cpu per frame", flush=True)
        meter, f = self.meter_for(self.blender, frames[mid])
        q = meter.against_line(self.shapes[mid], f)
        return {
            "bake": self.label, "prepare_s": self.prep_wall, "prepare_cpu_s": self.prep_cpu,
            "per_frame_s": float(np.mean(walls)), "per_frame_cpu_s": float(np.mean(cpus)),
            "best_frame_s": float(np.min(walls)), "frames": len(frames),
            "frames_building_a_closure": int(built.sum()),
            "steady_frame_s": float(np.mean(steady)),
            "steady_frame_cpu_s": float(np.mean(steady_cpu)),
            "closure_build_s": (float(np.mean(cpus[built]) - np.mean(steady_cpu)) if built.any()
                                else 0.0),
            "middle_edge_rms": q["edge_rms"], "middle_line_edge_rms": q["line_edge_rms"],
            "middle_flipped": q["flipped"], "middle_line_flipped": q["line_flipped"],
        }


class PairwiseBake(Bake):
    """The ten keys baked as today, one two-key bake per segment (``MeshBlender`` of the
    segment's keys at its linear local time u, one segment's blender alive at a time): the
    solves per frame, and apart from them every segment's preparation, which a K-key bake
    replaces by re-keying its closure."""

    def __init__(self, keys, tris):
        super().__init__(f"two keys per segment ({len(keys) - 1} MeshBlender bakes)",
                         lambda: None, self._meter)
        self.keys, self.tris = keys, tris
        self.timeline = KeyTimeline(len(keys), None, "linear", False, "linear")
        self.segment, self.prep_wall = None, float("nan")
        self.located = []

    def frame(self, t):
        seg, u = (int(x[0]) if i == 0 else float(x[0])
                  for i, x in enumerate(self.timeline.weights(np.array([t]))[2:4]))
        if seg != self.segment:
            self.blender = None  # the previous segment's closure is freed first (memory)
            _, cpu, self.blender = timed(
                lambda: MeshBlender(self.keys[seg], self.keys[seg + 1], self.tris))
            self.prep_cpu, self.segment = self.prep_cpu + cpu, seg
        self.located.append((seg, u))
        super().frame(u)

    def _meter(self, blender, t):
        seg, u = self.located[len(self.located) // 2]
        return QualityMeter(self.keys[seg], self.keys[seg + 1], self.tris), u


def run(n_around, n_along, n_frames, whole_motion=True, pairwise=True,
        interpolations=("smooth", "linear")):
    angles = np.linspace(0.0, 270.0, 10)
    keys, tris = bent_tube_keys(n_around, n_along, angles)
    n = keys[0].shape[0]
    frames = np.linspace(0.0, 1.0, n_frames)
    bakes = []

    def pair_meter(blender, t):
        return QualityMeter(keys[0], keys[-1], tris), t

    if whole_motion:
        bakes.append(Bake("two keys, 270 deg (MeshBlender, first, last)",
                          lambda: MeshBlender(keys[0], keys[-1], tris), pair_meter))

    def first_pair_meter(blender, t):
        return QualityMeter(keys[0], keys[1], tris), t

    bakes.append(Bake("two keys, 30 deg (MeshBlender, keys 0, 1)",
                      lambda: MeshBlender(keys[0], keys[1], tris), first_pair_meter))

    def segment_meter(blender, t):
        seg, u = blender.timeline.locate(np.array([t]))
        a, b = int(seg[0]), int(seg[0]) + 1
        f = float(blender.timeline.f_of_u(u)[0])
        return QualityMeter(keys[a], keys[b], tris), f

    if pairwise:
        bakes.append(PairwiseBake(keys, tris))
    for interp in interpolations:
        bakes.append(Bake(f"ten keys, {interp} (MeshKeysBlender)",
                          lambda: MeshKeysBlender(keys, tris, interpolation=interp),
                          segment_meter))
    for t in frames:  # the bakes in turn, a frame each: the same load for all
        for bake in bakes:
            bake.frame(t)
    rows = [bake.row(frames) for bake in bakes]
    # CPU time is the measure: wall time on a shared machine measures the other processes
    whole = rows[0] if whole_motion else None
    segment = rows[1] if whole_motion else rows[0]
    pairwise = (rows[2] if whole_motion else rows[1]) if pairwise else None
    nan = float("nan")
    for r in rows:
        r["per_frame_vs_two_keys_270"] = (r["per_frame_cpu_s"] / whole["per_frame_cpu_s"]
                                          if whole else float("nan"))
        r["per_frame_vs_two_keys_30"] = r["per_frame_cpu_s"] / segment["per_frame_cpu_s"]
        r["steady_vs_two_keys_30"] = r["steady_frame_cpu_s"] / segment["steady_frame_cpu_s"]
        r["per_frame_vs_pairwise"] = (r["per_frame_cpu_s"] / pairwise["per_frame_cpu_s"]
                                      if pairwise else nan)
        # the whole bake, preparations included: what baking the keys pair by pair costs
        r["bake_vs_pairwise"] = ((r["prepare_cpu_s"] + n_frames * r["per_frame_cpu_s"])
                                 / (pairwise["prepare_cpu_s"]
                                    + n_frames * pairwise["per_frame_cpu_s"])
                                 if pairwise else nan)
        r["vertices"] = n
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2.5e3 vertices")
    parser.add_argument("--around", type=int, default=None, help="vertices around the tube")
    parser.add_argument("--along", type=int, default=None, help="rings along the tube")
    parser.add_argument("--frames", type=int, default=28)
    parser.add_argument("--no-whole-motion", action="store_true",
                        help="skip the two-key bake of the whole 270 degrees (the slowest)")
    parser.add_argument("--no-pairwise", action="store_true",
                        help="skip the pairwise bakes (one two-key bake per segment)")
    parser.add_argument("--interpolations", default="smooth,linear",
                        help="the ten-key bakes' interpolations, comma-separated")
    args = parser.parse_args()
    around, along = (50, 50) if args.quick else (250, 400)
    around, along = args.around or around, args.along or along
    rows = run(around, along, args.frames, whole_motion=not args.no_whole_motion,
               pairwise=not args.no_pairwise,
               interpolations=tuple(args.interpolations.split(",")))
    head = (f"{'bake':46s} {'verts':>7s} {'prep s':>7s} {'frame s':>8s} {'cpu s':>7s} "
            f"{'st cpu':>7s} {'build':>6s} {'x270':>5s} {'x30':>5s} {'st x30':>6s} "
            f"{'xpair':>5s} {'bake':>5s} {'rms':>7s} {'line':>7s} {'folds':>5s}")
    print(head)
    print("(ratios x270, x30, st x30, xpair: CPU time per frame against the two-key bakes; "
          "bake: the whole bake's CPU, preparation included, against the pairwise bakes')")
    for r in rows:
        print(f"{r['bake']:46s} {r['vertices']:7d} {r['prepare_cpu_s']:7.2f} "
              f"{r['per_frame_s']:8.3f} {r['per_frame_cpu_s']:7.3f} "
              f"{r['steady_frame_cpu_s']:7.3f} {r['closure_build_s']:6.2f} "
              f"{r['per_frame_vs_two_keys_270']:5.2f} {r['per_frame_vs_two_keys_30']:5.2f} "
              f"{r['steady_vs_two_keys_30']:6.2f} {r['per_frame_vs_pairwise']:5.2f} "
              f"{r['bake_vs_pairwise']:5.2f} {r['middle_edge_rms']:7.4f} "
              f"{r['middle_line_edge_rms']:7.4f} {r['middle_flipped']:5d}")
    publish("keys", f"Meshes through ten keys against two-key bakes ({rows[0]['vertices']} vertices, "
            f"{args.frames} frames)", {"rows": rows, "frames": args.frames, "quick": bool(args.quick)},
            [("bake", "bake", ""), ("prepare cpu s", "prepare_cpu_s", ".2f"),
             ("cpu s per frame", "per_frame_cpu_s", ".3f"),
             ("steady cpu s per frame", "steady_frame_cpu_s", ".3f"),
             ("closure build cpu s", "closure_build_s", ".2f"),
             ("cpu x two keys 270 deg", "per_frame_vs_two_keys_270", ".2f"),
             ("cpu x two keys 30 deg", "per_frame_vs_two_keys_30", ".2f"),
             ("cpu x two keys per segment", "per_frame_vs_pairwise", ".2f"),
             ("whole bake x two keys per segment", "bake_vs_pairwise", ".2f"),
             ("middle edge rms", "middle_edge_rms", ".4f"), ("straight line", "middle_line_edge_rms", ".4f"),
             ("folds", "middle_flipped", "")],
            notes="A bent tube, ten keys from 0 to 270 degrees. Baselines of the same run: the two-key "
                  "bake of the whole motion (first and last key), of one segment (keys 0 and 1, the "
                  "least bent) and the keys baked pair by pair (one two-key bake per segment, "
                  "preparations in their own column).")


if __name__ == "__main__":
    main()
