"""Benchmark of the Bake button in a real Blender window: the modal bake beside the blocking
bake of the same mesh, measured in the same run.

Run from the repository root (Blender 4.3 of the chroot under Xvfb, or $BLENDER with a
DISPLAY):

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_gui_bake.py \
        [--case CELLS,COUNT ...]

Scene: a (CELLS + 1)^2 grid and a copy rolled into a half cylinder, MSI with closure, shape
keys output, COUNT in-betweens (COUNT + 2 shapes). Rows per case:

- ``blocking``: the operator's execute (what scripts and F3 > Redo run); the baseline;
- ``modal worker``: the Bake button as shipped (INVOKE, modal): engine and frames on a
  worker thread, the progress paced by what its redraws cost;
- ``modal tick 0.15`` / ``modal tick 0``: frames on the main thread for up to 0.15 s a
  timer tick / one frame a tick (the earlier modal bakes);
- ``modal worker poll X`` (``INTRINSIC_MORPH_BENCH_POLLS=X,...``): the worker looked at
  every X seconds (the shipped bake adapts it).

Columns: ``time s`` from the click to the output written (both bakes redraw the result
after that), ``ratio`` = time / blocking; ``CPU s`` the Blender process's CPU over the same
span (``CPU s seen``: until this session's timer saw the modal bake's output, which is after
the window's redraw of the result) (all threads: the worker, the main thread, a software GL's render threads),
``CPU ratio`` against the blocking bake's, ``worker CPU s`` the worker thread's own; ``max
gap`` the longest time the session's 0.1 s timer waited to run while the modal bake ran
(how long the window did not answer). Below each case: one full window redraw (wall and
process CPU) with the case's scene and with an empty scene (the software GL's own cost, the
baseline of a freeze), and how long the modal bake held the window itself: its invoke
(which only shows "Reading meshes"), its read and check of the meshes (the first timer
tick, after the redraw that shows the click) and its write (outputs and report). On a
loaded machine the wall times stretch with the load and the CPU figures say what the modal
bake itself adds. Each bake starts once the
window has stopped redrawing (the viewport's anti-aliasing draws several full samples
after every change). Times are the best of ``INTRINSIC_MORPH_BENCH_REPEAT`` (2)
interleaved rounds; max gap is the worst of them. ``INTRINSIC_MORPH_BENCH_MODES=a,b``
measures only those modes.

Prints a table and writes out/bench/gui_bake.json.
"""

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "out" / "bench"
sys.path.insert(0, str(ROOT))

from tests.bench.publish import publish  # noqa: E402

MODES = ("tick 0.15", "worker", "tick 0")


def blender_command(result, cases):
    session = ROOT / "tests" / "bench" / "gui_bake_session.py"
    args = ["--window-geometry", "0", "0", "1280", "800", "--python", str(session), "--",
            str(result), *cases]
    if os.environ.get("BLENDER"):
        return [os.environ["BLENDER"], *args]
    return ["bash", str(ROOT / "scripts" / "blender_in_chroot.sh"), "--xvfb", "--bind",
            str(OUT), "--", *args]


def print_schedule(row):
    """Where the computing thread's wall time went (medians of the rounds): CPU, queued for a
    CPU (the machine's load) and asleep (waiting for the GIL or a lock): the blocking bake's
    main thread beside the modal bake's worker."""
    print(f"{'':>9} {'computing thread':<22} {'wall s':>8} {'CPU s':>7} {'queued s':>8} "
          f"{'asleep s':>8} {'sleeps':>7}")
    for mode, timings in row["worker"].items():
        timings = [t for t in timings if "asleep_s" in t]
        if not timings:
            continue

        def median(key):
            values = sorted(t[key] for t in timings)
            return values[len(values) // 2]
        print(f"{'':>9} {mode:<22} {median('wall_s'):>8.2f} {median('cpu_s'):>7.2f} "
              f"{median('queued_s'):>8.2f} {median('asleep_s'):>8.2f} "
              f"{median('voluntary_switches'):>7}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--case", action="append", metavar="CELLS,COUNT",
                        help="grid cells and in-betweens (default: 44,23 and 150,23)")
    parser.add_argument("--timeout", type=float, default=1800)
    args = parser.parse_args()
    cases = args.case or ["44,23", "150,23"]
    OUT.mkdir(parents=True, exist_ok=True)
    raw = OUT / "gui_bake_session.json"
    raw.unlink(missing_ok=True)
    user = OUT / "gui_bake_user"  # fresh: a GUI session may save preferences on quit
    shutil.rmtree(user, ignore_errors=True)
    user.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    command = blender_command(raw, cases)
    started = time.perf_counter()
    run = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True,
                         timeout=args.timeout, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - started
    if not raw.is_file():
        sys.exit(f"bench_gui_bake: no result from {shlex.join(command)}\n"
                 f"{run.stdout[-3000:]}\n{run.stderr[-3000:]}")
    data = json.loads(raw.read_text())
    if "error" in data or not data.get("finished"):
        sys.exit(f"bench_gui_bake: the session failed:\n{data.get('error')}\n"
                 f"{run.stdout[-3000:]}")
    rows = []
    print(f"Blender {data['version']} under X; modal bake vs blocking bake, same run "
          f"({wall:.0f} s in all; load average {os.getloadavg()[0]:.1f})")
    print(f"{'vertices':>9} {'frames':>6} {'bake':<22} {'time s':>8} {'ratio':>6} "
          f"{'CPU s':>7} {'CPU ratio':>9} {'worker CPU s':>12} {'max gap s':>9} "
          f"{'CPU s seen':>10}")
    for row in data["rows"]:
        base = min(row["times_s"]["blocking"])
        base_cpu = min(row["cpu_s"]["blocking"])
        print(f"{row['vertices']:>9} {row['frames']:>6} {'blocking':<22} {base:>8.2f} "
              f"{1.0:>6.2f} {base_cpu:>7.2f} {1.0:>9.2f}")
        print(f"{'':>9} {'':>6} {'(one window redraw)':<22} {row['window_redraw_s']:>8.3f} "
              f"{'':>6} {row.get('window_redraw_cpu_s', float('nan')):>7.3f}")
        print(f"{'':>9} {'':>6} {'(empty window redraw)':<22} "
              f"{row.get('empty_redraw_s', float('nan')):>8.3f} {'':>6} "
              f"{row.get('empty_redraw_cpu_s', float('nan')):>7.3f}")
        entry = {"vertices": row["vertices"], "frames": row["frames"], "blocking_s": base,
                 "window_redraw_cpu_s": row.get("window_redraw_cpu_s"),
                 "empty_redraw_s": row.get("empty_redraw_s"),
                 "empty_redraw_cpu_s": row.get("empty_redraw_cpu_s"),
                 "main_blocks": row.get("main_blocks"), "seen_cpu_s": row.get("seen_cpu_s"),
                 "blocking_cpu_s": base_cpu, "window_redraw_s": row["window_redraw_s"],
                 "repeat": row["repeat"], "all_times_s": row["times_s"],
                 "all_cpu_s": row["cpu_s"], "main_cpu_s": row["main_cpu_s"],
                 "thread_cpu_s": row["thread_cpu_s"], "worker": row["worker"],
                 "draws": row["draws"], "draws_during": row.get("draws_during"),
                 "modal": []}
        for mode in [m for m in MODES if m in row["times_s"]] + sorted(
                m for m in row["times_s"] if m not in MODES and m != "blocking"):
            t = min(row["times_s"][mode])
            cpu = min(row["cpu_s"][mode])
            gap = max(row["max_gap_s"][mode])
            workers = [w["cpu_s"] for w in row["worker"].get(mode, []) if w]
            worker_cpu = min(workers) if workers else float("nan")
            seen = min(row.get("seen_cpu_s", {}).get(mode, [float("nan")]))
            print(f"{'':>9} {'':>6} {'modal ' + mode:<22} {t:>8.2f} {t / base:>6.2f} "
                  f"{cpu:>7.2f} {cpu / base_cpu:>9.2f} {worker_cpu:>12.2f} {gap:>9.2f} "
                  f"{seen:>10.2f}")
            entry["modal"].append({"mode": mode, "time_s": t, "ratio_to_blocking": t / base,
                                   "cpu_s": cpu, "cpu_ratio_to_blocking": cpu / base_cpu,
                                   "worker_cpu_s": worker_cpu, "max_gap_s": gap})
        rows.append(entry)
        print_schedule(row)
        for mode, counts in row.get("draws_during", {}).items():  # the bake's own redraws
            print(f"{'':>9} {mode:<22} region redraws from the click to the write {counts}")
        for mode, blocks in row.get("main_blocks", {}).items():  # the window held by our code
            print(f"{'':>9} {mode:<22} invoke s {[b['invoke_s'] for b in blocks]}, "
                  f"read s {[b.get('read_s') for b in blocks]}, "
                  f"write s {[b['write_s'] for b in blocks]}")
    table = [dict(vertices=r["vertices"], frames=r["frames"], mode=m["mode"], time_s=m["time_s"],
                  ratio=m["ratio_to_blocking"], cpu_ratio=m["cpu_ratio_to_blocking"],
                  gap=m["max_gap_s"], blocking_s=r["blocking_s"],
                  redraw=r["window_redraw_s"]) for r in rows for m in r["modal"]]
    publish("gui_bake", "The Bake button in a real Blender (modal) beside the blocking bake",
            {"blender": data["version"], "rows": table, "cases": rows},
            [("vertices", "vertices", ""), ("frames", "frames", ""), ("modal mode", "mode", ""),
             ("modal s", "time_s", ".2f"), ("blocking s", "blocking_s", ".2f"),
             ("x blocking", "ratio", ".2f"), ("CPU x blocking", "cpu_ratio", ".2f"),
             ("longest gap s", "gap", ".2f"),
             ("one window redraw s", "redraw", ".2f")],
            notes=f"Blender {data['version']} under Xvfb with software OpenGL (a window redraw costs "
                  "much more than on a GPU); best of the interleaved rounds; load average "
                  f"{os.getloadavg()[0]:.1f} at the end.")


if __name__ == "__main__":
    main()
