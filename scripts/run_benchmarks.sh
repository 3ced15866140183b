#!/usr/bin/env bash
# Run the benchmarks (tests/bench/bench_<topic>.py), each with the Python it needs: the
# core venv, or the bpy 5.0.1 venv for benchmarks that import bpy. Each prints its table
# and writes out/bench/<topic>.json (ratios against a baseline measured in the same run).
#
# Usage: bash scripts/run_benchmarks.sh [TOPIC...]   e.g. mesh polygon (default: all)
# Extra arguments of one benchmark: run it directly, e.g.
#   ~/.cache/intrinsic-morph/venvs/core/bin/python tests/bench/bench_mesh.py --sizes 1e4 1e5
# Exits non-zero when a benchmark fails (the others still run).
set -uo pipefail

SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PROJECT_DIR="$(dirname "$SCRIPT_DIR")"
CACHE="${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}"
cd "$PROJECT_DIR"

if [[ $# -gt 0 ]]; then
    benches=()
    for topic in "$@"; do benches+=("tests/bench/bench_${topic#bench_}.py"); done
else
    benches=()
    for bench in tests/bench/bench_*.py; do
        # the scipy comparison needs a Python with scipy, which no venv of ours has
        [[ "$bench" == tests/bench/bench_closure_scipy.py ]] && continue
        benches+=("$bench")
    done
    echo "run_benchmarks: not run: tests/bench/bench_closure_scipy.py (needs scipy; see its docstring)"
fi

bash "$SCRIPT_DIR/setup.sh" --tiers core,bpy || exit 1
USER_RESOURCES="$(mktemp -d)"
trap 'rm -rf "$USER_RESOURCES"' EXIT
STARTED_MARK="$USER_RESOURCES/.started"
touch "$STARTED_MARK"

failed=()
for bench in "${benches[@]}"; do
    [[ -f "$bench" ]] || { echo "run_benchmarks: no $bench" >&2; failed+=("$bench"); continue; }
    if grep -qE '^\s*(import bpy|from bpy)' "$bench"; then
        python="$CACHE/venvs/bpy-5.0.1/bin/python"
    else
        python="$CACHE/venvs/core/bin/python"
    fi
    echo
    echo "===== $bench ($python) ====="
    started=$SECONDS
    BLENDER_USER_RESOURCES="$USER_RESOURCES" "$python" "$bench" || failed+=("$bench")
    echo "($((SECONDS - started)) s)"
done
echo
find out/bench -name '*.json' -newer "$STARTED_MARK" 2>/dev/null | sort | sed 's/^/wrote /'
if [[ ${#failed[@]} -gt 0 ]]; then
    echo "run_benchmarks: FAILED: ${failed[*]}" >&2
    exit 1
fi
