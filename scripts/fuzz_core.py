"""The fuzz suite's long run: many seeded cases per engine, a table of what failed.

Usage: python scripts/fuzz_core.py [--cases N] [--seed FIRST] [--engine NAME ...]
[--seeds S ...] (run from the repository root with the core venv's Python; exit code 1 if
anything failed). The same checks as tests/core/test_fuzz.py (see tests/core/fuzz_cases.py);
a failing seed is run again by ``--engine NAME --seeds S`` (``--failures`` prints what
failed), or in Python by ``fuzz_cases.check_case(fuzz_cases.GENERATORS[engine](seed))``.
"""

import argparse
import collections
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.core import fuzz_cases as fc  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=500, help="seeds per engine")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--engine", action="append", choices=list(fc.GENERATORS) + ["quality"])
    ap.add_argument("--examples", type=int, default=3, help="seeds listed per failure kind")
    ap.add_argument("--seeds", type=int, nargs="+", help="these seeds instead of a range")
    ap.add_argument("--failures", action="store_true", help="print each failure in full")
    args = ap.parse_args(argv)
    cases = len(args.seeds) if args.seeds else args.cases
    warnings.simplefilter("ignore")
    print(f"{'engine':<14} {'cases':>6} {'failed':>6} {'seconds':>8}  failure kinds (seeds)")
    any_failed = False
    for engine in args.engine or list(fc.GENERATORS) + ["quality"]:
        start = time.perf_counter()
        found = fc.run_all(args.cases, args.seed, [engine], seeds=args.seeds)[engine]
        kinds = collections.defaultdict(list)
        for seed, fails in found.items():
            for f in fails:
                kinds[f.split(":")[0][:48]].append(seed)
        print(f"{engine:<14} {cases:>6} {len(found):>6} {time.perf_counter() - start:>8.1f}")
        for kind, seeds in sorted(kinds.items()):
            print(f"{'':<38}{kind}: {len(seeds)} ({', '.join(map(str, seeds[:args.examples]))})")
        if args.failures:
            for seed, fails in found.items():
                print(f"  {engine} seed {seed}: {fails}")
        any_failed |= bool(found)
    return 1 if any_failed else 0


if __name__ == "__main__":
    sys.exit(main())
