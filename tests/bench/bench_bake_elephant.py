"""Benchmark of a whole bake of a real character in bpy: the elephant (42 321 vertices,
tests/data/poses, poses 1 -> 5), FRAMES shapes (default 24: source, 22 in-betweens, target)
written by the Bake operator (``intrinsic_morph.bake``, EXEC, as scripts/batch_bake.py and
F3 run it), at default settings.

Run with a Python that has the bpy module, from the repository root:

    ~/.cache/intrinsic-morph/venvs/bpy-5.0.1/bin/python tests/bench/bench_bake_elephant.py \
        [--frames 24] [--output SHAPE_KEYS --output FRAMES --output PC2] [--repeat 2]

Each bake is timed whole (CPU: ``time.process_time``, all threads of the process; wall:
``time.perf_counter``) and by phase, through wrappers put around the functions that do each
phase (the product has no timing hooks):

- ``read``: reading and checking the scene (``prepare_job`` without the engine);
- ``prepare``: the engine's preparation (``BakeJob.build_engine``);
- ``solve``: the in-betweens, ``MeshBlender.at`` summed over the frames (and per frame);
- ``quality``: the report of the worst in-between against the straight line (``_quality``);
- ``write``: the output written (``outputs.write``: shape keys and their keyframes, frame
  objects or the point cache with its copy);
- ``other``: the rest (options, warnings, the report's text, undo-free operator overhead).

``engine share`` = (prepare + solve) / total: what the engine costs, the rest is the bpy
layer's. Prints a table and writes out/bench/bake_elephant.json (tests/bench/publish.py).
"""

import argparse
import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "scripts")]
# before bpy is imported: a fresh user folder, so no installed copy or saved preference counts
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="im_bench_user_"))

import batch_bake  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402

from tests.bench.publish import publish  # noqa: E402

POSES = ROOT / "tests" / "data" / "poses" / "elephant.npz"
PHASES = ("read", "prepare", "solve", "quality", "write", "other")


def mesh_object(name, positions, triangles):
    """A mesh object from (n, 3) positions and (T, 3) triangles, built by foreach_set."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(positions))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(positions, np.float32).ravel())
    mesh.loops.add(triangles.size)
    mesh.loops.foreach_set("vertex_index", np.ascontiguousarray(triangles, np.int32).ravel())
    mesh.polygons.add(len(triangles))
    mesh.polygons.foreach_set("loop_start", np.arange(0, triangles.size, 3, dtype=np.int32))
    mesh.update(calc_edges=True)
    mesh.validate()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def elephant_scene():
    """An empty scene with Source (pose 1) and Target (pose 5) selected, Target active."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    data = np.load(POSES)
    keys, triangles = data["keys"].astype(np.float64), data["faces"]
    source = mesh_object("Source", keys[0], triangles)
    target = mesh_object("Target", keys[1], triangles)
    for obj in (source, target):
        obj.select_set(True)
    bpy.context.view_layer.objects.active = target
    return source, target


class PhaseClock:
    """CPU and wall seconds spent inside wrapped functions, by phase (nested calls are
    subtracted from the phase that called them)."""

    def __init__(self):
        self.cpu = dict.fromkeys(PHASES, 0.0)
        self.wall = dict.fromkeys(PHASES, 0.0)
        self.frames = []  # (cpu, wall) of each MeshBlender.at call
        self._stack = []

    @contextlib.contextmanager
    def phase(self, name):
        start = (time.process_time(), time.perf_counter())
        self._stack.append([0.0, 0.0])  # time of nested phases
        try:
            yield
        finally:
            nested = self._stack.pop()
            cpu = time.process_time() - start[0]
            wall = time.perf_counter() - start[1]
            self.cpu[name] += cpu - nested[0]
            self.wall[name] += wall - nested[1]
            if self._stack:
                self._stack[-1][0] += cpu
                self._stack[-1][1] += wall
            if name == "solve":
                self.frames.append((cpu, wall))


@contextlib.contextmanager
def phases_timed(package, clock):
    """Wrap the functions of each phase for the duration of the block."""
    bake_job = sys.modules[package + ".blender.bake_job"]
    bake_mesh = sys.modules[package + ".blender.bake_mesh"]
    core_mesh = sys.modules[package + ".core.mesh"]
    patched = []

    def wrap(owner, attribute, phase):
        original = getattr(owner, attribute)

        def timed(*args, **kwargs):
            with clock.phase(phase):
                return original(*args, **kwargs)

        patched.append((owner, attribute, original))
        setattr(owner, attribute, timed)

    wrap(bake_job, "prepare_job", "read")
    wrap(bake_mesh.BakeJob, "build_engine", "prepare")
    wrap(core_mesh.MeshBlender, "at", "solve")
    wrap(bake_mesh.BakeJob, "_quality", "quality")
    wrap(bake_job.outputs, "write", "write")
    try:
        yield
    finally:
        for owner, attribute, original in reversed(patched):
            setattr(owner, attribute, original)


def bake_once(package, frames, output, cache_path):
    source, _ = elephant_scene()
    options = dict(frame_start=1, frame_end=frames, count=frames - 2, output=output)
    if output == "PC2":
        options["cache_path"] = cache_path
    clock = PhaseClock()
    with phases_timed(package, clock):
        started = (time.process_time(), time.perf_counter())
        result = bpy.ops.intrinsic_morph.bake("EXEC_DEFAULT", **options)
        total_cpu = time.process_time() - started[0]
        total_wall = time.perf_counter() - started[1]
    if result != {"FINISHED"}:
        raise SystemExit(f"bench_bake_elephant: the bake did not finish: {result}")
    clock.cpu["other"] = total_cpu - sum(clock.cpu[p] for p in PHASES if p != "other")
    clock.wall["other"] = total_wall - sum(clock.wall[p] for p in PHASES if p != "other")
    return {"output": output, "vertices": len(source.data.vertices), "frames": frames,
            "total_cpu_s": total_cpu, "total_wall_s": total_wall,
            "cpu_s": dict(clock.cpu), "wall_s": dict(clock.wall),
            "frame_cpu_s": [c for c, _ in clock.frames],
            "frame_wall_s": [w for _, w in clock.frames],
            "engine_share": (clock.cpu["prepare"] + clock.cpu["solve"]) / total_cpu}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=24,
                        help="shapes written, source and target included (default 24)")
    parser.add_argument("--output", action="append", choices=("SHAPE_KEYS", "FRAMES", "PC2"),
                        help="the bake's output (default SHAPE_KEYS; repeat for several)")
    parser.add_argument("--repeat", type=int, default=1, help="bakes per output (the best "
                                                              "total's figures are kept)")
    args = parser.parse_args()
    outputs = args.output or ["SHAPE_KEYS"]
    cleanup = batch_bake.enable_extension(False)
    package = f"bl_ext.{batch_bake.REPO_MODULE}.{batch_bake.PACKAGE_ID}"
    work = Path(tempfile.mkdtemp(prefix="im_bench_bake_"))
    runs = []
    try:
        for _ in range(args.repeat):  # interleaved, so the load affects every output alike
            for output in outputs:
                runs.append(bake_once(package, args.frames, output, str(work / "morph.pc2")))
    finally:
        cleanup()
    rows = []
    print(f"Bake of the elephant in bpy {bpy.app.version_string}, {args.frames} shapes, "
          f"defaults; seconds (CPU / wall), best of {args.repeat}")
    print(f"{'output':<11} {'phase':<9} {'CPU s':>8} {'wall s':>8} {'of total':>8}")
    for output in outputs:
        best = min((r for r in runs if r["output"] == output), key=lambda r: r["total_cpu_s"])
        for phase in PHASES + ("total",):
            cpu = best["total_cpu_s"] if phase == "total" else best["cpu_s"][phase]
            wall = best["total_wall_s"] if phase == "total" else best["wall_s"][phase]
            share = cpu / best["total_cpu_s"]
            print(f"{output:<11} {phase:<9} {cpu:>8.2f} {wall:>8.2f} {share:>8.1%}")
            rows.append({"output": output, "phase": phase, "cpu_s": cpu, "wall_s": wall,
                         "share": share})
        frame_cpu = np.array(best["frame_cpu_s"])
        print(f"{output:<11} {'per frame':<9} {np.median(frame_cpu):>8.2f} "
              f"{np.median(best['frame_wall_s']):>8.2f}   (median; min {frame_cpu.min():.2f}, "
              f"max {frame_cpu.max():.2f} CPU s)")
        print(f"{output:<11} engine share {best['engine_share']:.1%} of the CPU time")
        rows.append({"output": output, "phase": "per frame (median)",
                     "cpu_s": float(np.median(frame_cpu)),
                     "wall_s": float(np.median(best["frame_wall_s"])), "share": None})
    publish("bake_elephant", "A whole bake of the elephant in bpy (Bake operator, defaults)",
            {"blender": bpy.app.version_string, "frames": args.frames, "rows": rows,
             "runs": runs},
            [("output", "output", ""), ("phase", "phase", ""), ("CPU s", "cpu_s", ".2f"),
             ("wall s", "wall_s", ".2f"), ("share of CPU", "share", ".1%")],
            notes="bpy module, background; phases timed by wrappers around the functions "
                  "that do them; engine = prepare + solve.")


if __name__ == "__main__":
    main()
