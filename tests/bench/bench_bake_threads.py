"""Would a bake gain from solving two frames at once on two threads? The elephant
(tests/data/poses, poses 1 -> 5, 42 321 vertices), FRAMES in-betweens of a 24-frame bake,
default settings, solved one after the other on one thread, and split between two threads
(every other frame each), in interleaved rounds, CPU (``time.process_time``: all threads)
and wall time per round; the frames of both are compared bit for bit with one-off calls.

A solve changes state of its engine between calls (the frame matrix's block storage, the
latest report), so each thread has an engine of its own, both prepared before the clock
starts: this measures what numpy's release of the GIL gives, not the cost of sharing an
engine. Run from the repository root with the core venv:

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_bake_threads.py \
        [--frames 8] [--rounds 2]

Prints a table and writes out/bench/bake_threads.json (tests/bench/publish.py).
"""

import argparse
import os
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from addon.core.mesh import MeshBlender  # noqa: E402
from tests.bench.publish import publish  # noqa: E402
from tests.core.poses import load_pair  # noqa: E402


def sequential(engines, times):
    return [engines[0].at(float(t)) for t in times]


def two_threads(engines, times):
    out = [None] * len(times)

    def work(engine, first):
        for i in range(first, len(times), 2):  # every other frame
            out[i] = engine.at(float(times[i]))

    threads = [threading.Thread(target=work, args=(engine, k)) for k, engine in enumerate(engines)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=8,
                        help="in-betweens solved, every third of a 24-frame bake's (default 8)")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    v0, v1, faces = load_pair("elephant")
    engines = [MeshBlender(v0, v1, faces) for _ in range(2)]
    times = np.linspace(0.0, 1.0, 24)[1:-1][::3][:args.frames]
    reference = [MeshBlender(v0, v1, faces).at(float(t)) for t in times]
    runs = []
    for round_index in range(args.rounds):  # interleaved: the load affects both alike
        for name, run in (("one thread", sequential), ("two threads", two_threads)):
            cpu, wall = time.process_time(), time.perf_counter()
            frames = run(engines, times)
            cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
            identical = all(np.array_equal(a, b) for a, b in zip(frames, reference))
            runs.append({"round": round_index, "mode": name, "cpu_s": cpu, "wall_s": wall,
                         "identical": identical})
    rows = []
    base = {k: np.median([r[k] for r in runs if r["mode"] == "one thread"])
            for k in ("cpu_s", "wall_s")}
    print(f"Elephant, {len(times)} in-betweens, {args.rounds} interleaved rounds, "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    print(f"{'mode':<12} {'CPU s':>7} {'wall s':>7} {'CPU ratio':>9} {'wall ratio':>10} identical")
    for name in ("one thread", "two threads"):
        mine = [r for r in runs if r["mode"] == name]
        cpu = float(np.median([r["cpu_s"] for r in mine]))
        wall = float(np.median([r["wall_s"] for r in mine]))
        same = all(r["identical"] for r in mine)
        rows.append({"mode": name, "cpu_s": cpu, "wall_s": wall, "cpu_ratio": cpu / base["cpu_s"],
                     "wall_ratio": wall / base["wall_s"], "identical": same})
        print(f"{name:<12} {cpu:>7.2f} {wall:>7.2f} {cpu / base['cpu_s']:>9.3f} "
              f"{wall / base['wall_s']:>10.3f} {same}")
    publish("bake_threads", "Two frames at once on two threads (elephant in-betweens)",
            {"frames": len(times), "rows": rows, "runs": runs},
            [("mode", "mode", ""), ("CPU s", "cpu_s", ".2f"), ("wall s", "wall_s", ".2f"),
             ("CPU ratio", "cpu_ratio", ".3f"), ("wall ratio", "wall_ratio", ".3f"),
             ("bit for bit", "identical", "")],
            notes="medians of interleaved rounds; one engine per thread, prepared before "
                  "the clock starts.")


if __name__ == "__main__":
    main()
