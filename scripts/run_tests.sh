#!/usr/bin/env bash
# The README's test command: set everything up, then run every tier with its own Python.
#
# Usage: bash scripts/run_tests.sh [--tiers LIST] [-- extra pytest arguments]
#   LIST: comma-separated from lint, core, numpy2, bpy, compat, blender (default: all six)
#     lint     ruff check . (pyproject.toml) in venvs/core: style, import order, likely bugs
#     core     tests/core    in venvs/core        (numpy 1.26 only)
#     numpy2   tests/core    with the chroot's Python 3.13 + numpy 2 (what Blender 4.3 runs)
#     bpy      tests/bpy     in venvs/bpy-5.0.1
#     compat   tests/bpy     in venvs/bpy-4.2.23  (the 4.2 LTS compatibility run)
#     blender  tests/blender in venvs/core, driving a real Blender ($BLENDER or the chroot)
# Prints each tier's pytest summary, then one line "N passed, N failed" over all tiers.
# Exits non-zero when a test fails or a tier cannot run (setup failed, no tests collected).
set -uo pipefail

SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PROJECT_DIR="$(dirname "$SCRIPT_DIR")"
CACHE="${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}"
TIERS="lint,core,numpy2,bpy,compat,blender"
PYTEST_EXTRA=()
while [[ $# -gt 0 ]]; do
    case "$1" in
        --tiers) TIERS="$2"; shift 2 ;;
        --tiers=*) TIERS="${1#--tiers=}"; shift ;;
        --) shift; PYTEST_EXTRA=("$@"); break ;;
        -h|--help) sed -n '2,12p' "${BASH_SOURCE[0]}"; exit 0 ;;
        *) echo "run_tests.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
cd "$PROJECT_DIR"

REPORTS="$(mktemp -d "${TMPDIR:-/tmp}/intrinsic_morph_tests.XXXXXX")"
trap 'rm -rf "$REPORTS"' EXIT

TOTAL_PASSED=0
TOTAL_FAILED=0
TIER_LINES=()
STARTED=$SECONDS

tier_python() {  # the venv Python that runs (or, for numpy2, reports on) the tier
    case "$1" in
        core|blender|numpy2) echo "$CACHE/venvs/core/bin/python" ;;
        bpy) echo "$CACHE/venvs/bpy-5.0.1/bin/python" ;;
        compat) echo "$CACHE/venvs/bpy-4.2.23/bin/python" ;;
    esac
}
tier_tests() {
    case "$1" in
        core|numpy2) echo tests/core ;;
        bpy|compat) echo tests/bpy ;;
        blender) echo tests/blender ;;
    esac
}

# Counts "passed failed skipped" from a junit XML report (errors count as failed).
junit_counts() {  # junit_counts <python> <report.xml>
    "$1" - "$2" <<'EOF'
import sys
import xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
total = sum(int(s.get("tests", 0)) for s in suites)
failed = sum(int(s.get("failures", 0)) + int(s.get("errors", 0)) for s in suites)
skipped = sum(int(s.get("skipped", 0)) for s in suites)
print(total - failed - skipped, failed, skipped)
EOF
}

fail_tier() {  # fail_tier <tier> <why>
    echo "[run_tests] TIER $1 FAILED: $2" >&2
    TIER_LINES+=("$1: FAILED ($2)")
    TOTAL_FAILED=$((TOTAL_FAILED + 1))
}

run_tier() {
    local tier="$1" python tests report rc started counts passed failed skipped
    python="$(tier_python "$tier")"
    tests="$(tier_tests "$tier")"
    report="$REPORTS/$tier.xml"
    local setup_tiers="$tier" runner=("$python")
    case "$tier" in
        blender) setup_tiers=core,blender ;;
        numpy2) setup_tiers=core,numpy2
                runner=(bash "$SCRIPT_DIR/blender_in_chroot.sh" --bind "$REPORTS" --exec python3 --) ;;
    esac
    echo
    echo "===== tier $tier: $tests with ${runner[*]} ====="
    if ! bash "$SCRIPT_DIR/setup.sh" --tiers "$setup_tiers"; then
        fail_tier "$tier" "cannot run: setup failed (see the [setup] messages above)"
        return
    fi
    [[ -x "$python" ]] || { fail_tier "$tier" "cannot run: $python is missing"; return; }
    started=$SECONDS
    "${runner[@]}" -m pytest "$tests" -q -p no:cacheprovider --junitxml="$report" "${PYTEST_EXTRA[@]}"
    rc=$?
    if [[ $rc == 5 ]]; then
        fail_tier "$tier" "no tests were collected in $tests"
        return
    fi
    if [[ ! -f "$report" ]]; then
        fail_tier "$tier" "pytest exited with $rc before running tests"
        return
    fi
    read -r passed failed skipped < <(junit_counts "$python" "$report")
    if [[ $rc != 0 && $failed == 0 ]]; then
        failed=1  # pytest failed outside any test (collection, conftest, internal error)
    fi
    TOTAL_PASSED=$((TOTAL_PASSED + passed))
    TOTAL_FAILED=$((TOTAL_FAILED + failed))
    TIER_LINES+=("$tier: $passed passed, $failed failed, $skipped skipped ($((SECONDS - started)) s)")
}

run_lint() {  # one check: every finding of ruff counts as one failure
    echo
    echo "===== tier lint: ruff check . ====="
    if ! bash "$SCRIPT_DIR/setup.sh" --tiers core; then
        fail_tier lint "cannot run: setup failed (see the [setup] messages above)"
        return
    fi
    local ruff="$CACHE/venvs/core/bin/ruff" started=$SECONDS findings
    [[ -x "$ruff" ]] || { fail_tier lint "cannot run: $ruff is missing"; return; }
    if "$ruff" check . ; then
        TOTAL_PASSED=$((TOTAL_PASSED + 1))
        TIER_LINES+=("lint: ruff check passed ($((SECONDS - started)) s)")
    else
        findings="$("$ruff" check . --output-format concise -q 2>/dev/null | grep -c ':' || true)"
        [[ "$findings" -gt 0 ]] || findings=1
        TOTAL_FAILED=$((TOTAL_FAILED + findings))
        TIER_LINES+=("lint: $findings ruff findings ($((SECONDS - started)) s)")
    fi
}

IFS=',' read -r -a tier_list <<<"$TIERS"
for tier in "${tier_list[@]}"; do
    case "$tier" in
        lint) run_lint ;;
        core|numpy2|bpy|compat|blender) run_tier "$tier" ;;
        *) fail_tier "$tier" "unknown tier (lint, core, numpy2, bpy, compat, blender)" ;;
    esac
done

echo
echo "===== summary ($((SECONDS - STARTED)) s) ====="
for line in "${TIER_LINES[@]}"; do echo "$line"; done
echo "$TOTAL_PASSED passed, $TOTAL_FAILED failed"
[[ $TOTAL_FAILED == 0 ]]
