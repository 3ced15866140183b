"""Benchmark of the live preview: start, slider steps and the exact in-between, and a bake.

Run from the repository root with a bpy venv:

    ~/.cache/intrinsic-morph/venvs/bpy-5.0.1/bin/python tests/bench/bench_preview.py [--cells N]

The add-on is enabled from the source tree as an extension (as scripts/batch_bake.py does).
Scene: a grid plane of (N + 1)^2 vertices (N = 100: 10 201; N = 316: 100 489) and a copy
rolled into a half cylinder. Rows (best of ``--repeat`` unless noted):

- ``write floor``: one foreach_set of the positions + mesh.update (the fast path alone);
- ``preview straight`` (the baseline, same run: the straight line evaluated and written with
  foreach_set, what a shape-key slider costs);
- ``preview start MSI``: Live Preview's start (reading and the copy; the engine is prepared
  on the preview's worker thread), and ``engine ready``: until that worker has it (once);
- ``slider step MSI``: one slider move while the worker solves (the interpolated shape is
  written at once; worst of the drag's steps, not best);
- ``exact after rest``: from the slider's last move to the exact in-between shown (waited
  for as the GUI timer would; once per t of the drag's end, best of the repeats);
- ``exact after rest, engine ready``: the same once the engine is ready, the drag coming
  while the worker solves the t the preview started at (best of the repeats; with
  ``--baseline-worker FILE`` also an older preview_worker.py, interleaved), and ``its
  worker CPU`` and ``its worker queued``: the worker thread's CPU and its time queued for
  a CPU (Linux schedstat: the machine's load) over that span, beside ``one solve CPU`` (the
  process's CPU of one solve on the main thread; CPU figures hold under load); the exact
  shape is looked for every POLL_INTERVAL and written as the GUI's timer does (``its
  write``: from that poll to the write's end), and ``worker CPU 1 s after``: what the worker
  computes in the second after the write (the redraw's time in the GUI: a fill, or
  nothing while the slider rests), and whether at the rest the worker was already solving
  the rested t (it begins at the drag's last request) rather than an earlier t's solve;
- ``main-thread start`` and ``main-thread step``: the same engine prepared and solved on
  the caller's thread, what Live Preview cost when it waited for the engine (same run);
- ``bake MSI 24 frames``: the bake operator, shape keys output.

Prints a table and writes out/bench/preview.json (and its docs/benchmarks.md section) with the
ratios against the straight-line preview.
"""

import argparse
import importlib.util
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


def schedule(thread):
    """(CPU s, queued for a CPU s) of a running thread so far (Linux /proc schedstat), or
    None elsewhere: a wait's wall time is its CPU, its time queued (the machine's load) and
    its time asleep (locks, the GIL, nothing to do)."""
    try:
        with open(f"/proc/self/task/{thread.native_id}/schedstat") as stream:
            run_ns, queued_ns, _ = stream.read().split()
    except (OSError, ValueError, AttributeError):
        return None
    return int(run_ns) / 1e9, int(queued_ns) / 1e9


def load_worker_class(path):
    """PreviewWorker of another preview_worker.py (it imports numpy only); one from before
    the main thread told the worker what it shows gets a ``shown`` that does nothing."""
    spec = importlib.util.spec_from_file_location("baseline_preview_worker", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    worker_class = module.PreviewWorker
    if not hasattr(worker_class, "shown"):
        worker_class = type("PreviewWorker", (worker_class,), {"shown": lambda self, exact: None})
    return worker_class


def wait_as_the_timer_does(ops_preview, scene, t, timeout=600):
    """Until the exact in-between at t is written, looked for every POLL_INTERVAL as the
    GUI's timer does (not woken by the worker). Returns (stored, written): perf_counter
    seconds when the poll found it stored and when its write had ended."""
    entry = ops_preview._cache[scene.name]
    worker, begun = entry["worker"], time.perf_counter()
    while not worker.exact_ready(t) and time.perf_counter() - begun < timeout:
        time.sleep(ops_preview.POLL_INTERVAL)
    stored = time.perf_counter()
    ops_preview._show_ready(scene, entry)
    return stored, time.perf_counter()


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--cells", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-bake", action="store_true", help="skip the 24-frame bake row")
    parser.add_argument("--baseline-worker", metavar="FILE",
                        help="an older preview_worker.py to measure beside the shipped one")
    args = parser.parse_args()
    cleanup = batch_bake.enable_extension(False)
    (source, target), flat, rolled = build(args.cells)
    n = len(source.data.vertices)
    settings = bpy.context.scene.intrinsic_morph
    package = f"bl_ext.{batch_bake.REPO_MODULE}.intrinsic_morph.blender"
    ops_preview = sys.modules[f"{package}.ops_preview"]
    bake_job = sys.modules[f"{package}.bake_job"]
    io_mesh = sys.modules[f"{package}.io_mesh"]
    options_of = sys.modules[f"{package}.options"].options_of
    ops_preview.WAIT_IN_BACKGROUND = False  # what the GUI's slider does (no waiting)
    rows = {}

    mesh = source.data
    positions = (0.5 * (flat + rolled)).astype(np.float32)
    rows["write floor"] = best_of(lambda: (mesh.attributes["position"].data.foreach_set(
        "vector", positions.ravel()), mesh.update()), args.repeat)

    settings.method = "LINEAR"
    bpy.ops.intrinsic_morph.preview(action="START")
    values = iter(np.linspace(0.05, 0.95, 64))

    def move():
        settings.preview_t = float(next(values))

    rows["preview straight"] = best_of(move, args.repeat)
    bpy.ops.intrinsic_morph.preview(action="STOP")

    settings.method = "MSI"
    starts, steps, exact, ready = [], [], [], None
    for round_ in range(args.repeat):
        settings.preview_t = 0.5
        started = time.perf_counter()
        bpy.ops.intrinsic_morph.preview(action="START")
        starts.append(time.perf_counter() - started)
        worker = ops_preview._cache[bpy.context.scene.name]["worker"]
        for t in np.linspace(0.1, 0.9, 9) + 0.01 * round_:  # a drag while the worker works
            begun = time.perf_counter()
            settings.preview_t = float(t)
            steps.append(time.perf_counter() - begun)
            time.sleep(0.05)
        rested = time.perf_counter()
        ops_preview.wait_preview(bpy.context.scene, timeout=600)
        exact.append(time.perf_counter() - rested)
        if ready is None:
            while not worker.ready:
                time.sleep(0.01)
            ready = time.perf_counter() - started
        bpy.ops.intrinsic_morph.preview(action="STOP")
    rows["preview start MSI"] = min(starts)
    rows["engine ready (once)"] = ready
    rows["slider step MSI (worst)"] = max(steps)
    rows["exact after rest"] = min(exact)

    # The usual case: a drag once the engine is ready, while the worker solves the t it was
    # started at. Interleaved rounds of the shipped worker and, with --baseline-worker, an
    # older preview_worker.py (same run, same engine).
    variants = {"": ops_preview.PreviewWorker}
    if args.baseline_worker:
        variants[" (baseline worker)"] = load_worker_class(args.baseline_worker)
    ready_exact = {name: [] for name in variants}
    superseded = {name: [] for name in variants}
    ready_cpu = {name: [] for name in variants}  # the worker thread's CPU over the same span
    ready_queued = {name: [] for name in variants}  # ... and its time queued for a CPU
    ready_write = {name: [] for name in variants}  # from the poll that found it to written
    ready_main = {name: [] for name in variants}  # the main thread's CPU over the span
    ready_after = {name: [] for name in variants}  # the worker's CPU the second after it
    solving_at_rest = {name: [] for name in variants}  # the rested t being solved at the rest
    for round_ in range(args.repeat):
        for name, worker_class in variants.items():
            ops_preview.PreviewWorker = worker_class
            settings.preview_t = 0.5
            bpy.ops.intrinsic_morph.preview(action="START")
            worker = ops_preview._cache[bpy.context.scene.name]["worker"]
            while not worker.ready:
                time.sleep(0.05)
            time.sleep(0.5)  # the solve of t = 0.5 is under way
            for t in np.linspace(0.1, 0.9, 9) + 0.01 * round_:
                settings.preview_t = float(t)
                time.sleep(0.05)
            clock = time.pthread_getcpuclockid(worker._thread.ident)
            rested, rested_cpu = time.perf_counter(), time.clock_gettime(clock)
            # what the worker does when the slider rests: the rested t's solve already (it
            # begins at the drag's last request), or an earlier t's that it must abandon
            solving_at_rest[name].append(getattr(worker, "_solving", None)
                                         == float(settings.preview_t))
            rested_schedule = schedule(worker._thread)
            main_cpu = time.thread_time()
            stored, written = wait_as_the_timer_does(ops_preview, bpy.context.scene,
                                                     float(settings.preview_t))
            ready_exact[name].append(written - rested)
            ready_write[name].append(written - stored)
            ready_main[name].append(time.thread_time() - main_cpu)
            ready_cpu[name].append(time.clock_gettime(clock) - rested_cpu)
            exact_schedule = schedule(worker._thread)
            if rested_schedule and exact_schedule:
                ready_queued[name].append(exact_schedule[1] - rested_schedule[1])
            superseded[name].append(getattr(worker, "abandoned", 0))
            # the second after the write: what a viewport redraw of the new shape shares
            # the CPU with (a fill solve, or nothing)
            after = time.clock_gettime(clock)
            time.sleep(1.0)
            ready_after[name].append(time.clock_gettime(clock) - after)
            bpy.ops.intrinsic_morph.preview(action="STOP")
    ops_preview.PreviewWorker = variants[""]
    for name, times in ready_exact.items():
        rows["exact after rest, engine ready" + name] = min(times)
        rows["  median" + name] = float(np.median(times))
        rows["  its worker CPU" + name] = min(ready_cpu[name])
        if ready_queued[name]:  # the same round as the fastest wait
            fastest = times.index(min(times))
            rows["  its worker queued" + name] = ready_queued[name][fastest]
        rows["  its write (median)" + name] = float(np.median(ready_write[name]))
        rows["  worker CPU 1 s after (median)" + name] = float(np.median(ready_after[name]))
        print(f"exact after rest, engine ready{name}: {[round(x, 2) for x in times]} s, "
              f"worker CPU {[round(x, 2) for x in ready_cpu[name]]} s, "
              f"queued for a CPU {[round(x, 2) for x in ready_queued[name]]} s, "
              f"main-thread CPU {[round(x, 3) for x in ready_main[name]]} s, "
              f"write after the poll {[round(x, 3) for x in ready_write[name]]} s, "
              f"worker CPU in the second after {[round(x, 2) for x in ready_after[name]]} s, "
              f"solves superseded {superseded[name]}, "
              f"the rested t already being solved at the rest {solving_at_rest[name]}",
              flush=True)

    # The same engine on the caller's thread: what a preview that waits for it costs.
    started = time.perf_counter()
    job = bake_job.prepare_job(bpy.context, dict(options_of(settings), output="FRAMES"))
    rows["main-thread start"] = time.perf_counter() - started
    ts = iter(np.linspace(0.12, 0.88, 64))
    rows["main-thread step"] = best_of(
        lambda: io_mesh.set_positions(mesh, job.blender.at(float(next(ts)))),
        min(args.repeat, 3))
    solve_cpu = []
    for _ in range(min(args.repeat, 3)):  # one solve's CPU: what a resting slider must wait
        begun = time.process_time()
        job.blender.at(float(next(ts)))
        solve_cpu.append(time.process_time() - begun)
    rows["  one solve CPU"] = min(solve_cpu)

    if not args.no_bake:
        print("baking 24 frames (one progress line per frame follows)", flush=True)
        rows["bake MSI 24 frames"] = best_of(
            lambda: bpy.ops.intrinsic_morph.bake(method="MSI", count=22, frame_start=1,
                                                 frame_end=24), 1)
    cleanup()

    base = rows["preview straight"]
    print(f"live preview, {n} vertices (best of {args.repeat})")
    print(f"{'row':26s} {'seconds':>10s} {'x straight line':>16s}")
    for name, seconds in rows.items():
        print(f"{name:26s} {seconds:10.4f} {seconds / base:16.1f}")
    table = [{"row": k, "seconds": v, "ratio": v / base} for k, v in rows.items()]
    publish("preview", f"Live preview and bake in the bpy module, {n} vertices",
            {"vertices": n, "bpy": bpy.app.version_string, "rows": table},
            [("row", "row", ""), ("seconds", "seconds", ".4f"), ("x straight-line preview", "ratio", ".1f")],
            notes=f"bpy {bpy.app.version_string}, best of {args.repeat} (slider step: the worst "
                  "step of the drags); the baseline is the straight-line preview of the same "
                  "mesh (evaluate and write with foreach_set).")


if __name__ == "__main__":
    main()
