"""Which lines of the core wake numpy's BLAS worker threads (a diagnostic, not a benchmark).

Run from the repository root (core venv):

    ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/trace_blas_wakes.py \
        [--pairs elephant] [--cylinder]

A line tracer over addon/core: at every line it reads the CPU clocks of the threads
Python did not start (``tests.core.blas_probe``); when they moved, the line just run woke
them, and the tracer waits for them to settle (the worker's spin, tens of milliseconds)
before going on, so that each wake is charged to its own line. Prints, per step
(preparation, in-betweens at t = 0.25, 0.5, 0.75), each waking line with its wakes, the
CPU the threads spent after it and its callers. Slow (the tracer, and the settling after
every wake); CPU figures are per isolated wake, not what a run without the tracer pays.
tests/core/test_blas_threads.py guards that the engines wake none.
"""

import argparse
import collections
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from addon.core.mesh import MeshBlender  # noqa: E402
from tests.core import blas_probe  # noqa: E402
from tests.core.poses import load_pair  # noqa: E402

CORE = str(REPO / "addon" / "core") + "/"


class WakeTracer:
    """``run(fn)`` under a line tracer; ``lines``: {(file, line, function): [wakes, CPU s,
    callers]} of the lines after which the foreign threads had run."""

    def __init__(self):
        self.tids = blas_probe.foreign_threads()
        self.lines = collections.defaultdict(lambda: [0, 0.0, ""])
        self.current, self.callers, self.clock = ("<start>", 0, ""), "", 0

    def _total(self, snap):
        return sum(cpu for cpu, _, _ in snap.values())

    def _charge(self):
        now = self._total(blas_probe.snapshot(self.tids))
        if now != self.clock:
            now = self._total(blas_probe.settle(self.tids))
            entry = self.lines[self.current]
            entry[0] += 1
            entry[1] += (now - self.clock) * 1e-9
            entry[2] = entry[2] or self.callers
            self.clock = now

    def _where(self, frame):
        return (frame.f_code.co_filename[len(CORE):], frame.f_lineno, frame.f_code.co_name)

    def _local(self, frame, event, arg):
        if event == "line":
            self._charge()
            self.current = self._where(frame)
            callers, f = [], frame.f_back
            while f is not None and len(callers) < 3:
                if f.f_code.co_filename.startswith(CORE):
                    callers.append(f"{f.f_code.co_name}:{f.f_lineno}")
                f = f.f_back
            self.callers = " < ".join(callers)
        elif event == "return":
            self._charge()
            back = frame.f_back
            if back is not None and back.f_code.co_filename.startswith(CORE):
                self.current = self._where(back)
        return self._local

    def _global(self, frame, event, arg):
        if frame.f_code.co_filename.startswith(CORE):
            self._charge()
            return self._local
        return None

    def run(self, fn):
        self.clock = self._total(blas_probe.settle(self.tids))
        sys.settrace(self._global)
        try:
            return fn()
        finally:
            sys.settrace(None)
            self._charge()

    def print(self, title):
        wakes = sum(e[0] for e in self.lines.values())
        cpu = sum(e[1] for e in self.lines.values())
        print(f"{title}: {wakes} wakes, {1e3 * cpu:.0f} ms of the threads' CPU")
        for (path, line, name), (n, sec, callers) in sorted(self.lines.items(),
                                                            key=lambda kv: -kv[1][1]):
            print(f"  {path}:{line} {name}: {n} x, {1e3 * sec:.0f} ms  [{callers}]")


def traced(title, fn):
    tracer = WakeTracer()
    out = tracer.run(fn)
    tracer.print(title)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", default="elephant")
    parser.add_argument("--cylinder", action="store_true",
                        help="also the 1e5-vertex bent cylinder of bench_mesh_closure.py")
    args = parser.parse_args()
    if not blas_probe.available() or not blas_probe.foreign_threads():
        print("no BLAS worker threads to watch here (not Linux, or one BLAS thread)")
        return
    cases = [(name, load_pair(name)) for name in args.pairs.split(",") if name]
    if args.cylinder:
        from tests.bench.bench_mesh_closure import bent_cylinder
        cases.append(("cylinder 1e5", bent_cylinder(250, 400)))
    for name, (v0, v1, faces) in cases:
        blender = traced(f"{name}: preparation", lambda: MeshBlender(v0, v1, faces))
        for t in (0.25, 0.5, 0.75):
            traced(f"{name}: in-between at t = {t}", lambda: blender.at(t))


if __name__ == "__main__":
    main()
