#!/usr/bin/env bash
# Set up (and cache) everything the main job and the tests need. Idempotent: a second run
# only checks what is there.
#
# Usage: bash scripts/setup.sh [--tiers LIST]
#   LIST: comma-separated from  core    venvs/core        numpy<2 + pytest
#                               bpy     venvs/bpy-5.0.1   bpy 5.0.1 + numpy<2 + pytest
#                               compat  venvs/bpy-4.2.23  bpy 4.2.23 + numpy<2 + pytest
#                               blender a Blender >= 4.2: $BLENDER, else the Debian 13 chroot
#                               numpy2  the Debian 13 chroot (its Python 3.13 + numpy 2 run
#                                       tests/core), even when $BLENDER is set
#   default: core,bpy,compat,blender,numpy2. The main job uses --tiers core,bpy.
# Cache root: ${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}. Each venv is pinned by
# scripts/requirements-<venv>.txt; a venv is ready when its marker records that file's hash
# (or, for a venv made elsewhere, when its installed versions match the pins).
set -euo pipefail

SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
CACHE="${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}"
TIERS="core,bpy,compat,blender,numpy2"

while [[ $# -gt 0 ]]; do
    case "$1" in
        --tiers) TIERS="$2"; shift 2 ;;
        --tiers=*) TIERS="${1#--tiers=}"; shift ;;
        -h|--help) sed -n '2,15p' "${BASH_SOURCE[0]}"; exit 0 ;;
        *) echo "setup.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
[[ "$TIERS" == all ]] && TIERS="core,bpy,compat,blender,numpy2"

log() { echo "[setup] $*" >&2; }
die() { log "ERROR: $*"; exit 1; }

mkdir -p "$CACHE/venvs"
# One setup at a time per cache (several engineers or jobs may start it together).
exec 9>"$CACHE/.setup.lock"
flock 9

# A CPython for the venvs: bpy wheels exist for exactly one minor version (3.11 for both).
find_python() {  # find_python <major.minor>
    local want="$1" candidate
    for candidate in "python$want" python3 python; do
        if command -v "$candidate" >/dev/null 2>&1 \
            && [[ "$("$candidate" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" == "$want" ]]; then
            command -v "$candidate"
            return 0
        fi
    done
    return 1
}

# Prints "ok" when every name==version pin of $2 is installed in the venv python $1.
pins_installed() {
    "$1" - "$2" <<'EOF' 2>/dev/null
import sys
from importlib.metadata import PackageNotFoundError, version
ok = True
for line in open(sys.argv[1]):
    line = line.split("#", 1)[0].strip()
    if not line:
        continue
    name, _, pinned = line.partition("==")
    try:
        ok &= version(name.strip()) == pinned.strip()
    except PackageNotFoundError:
        ok = False
print("ok" if ok else "missing")
EOF
}

ensure_venv() {  # ensure_venv <venv name> <python minor version>
    local name="$1" pyver="$2"
    local dir="$CACHE/venvs/$name" req="$SCRIPT_DIR/requirements-$name.txt"
    local marker="$dir/.intrinsic-morph-ready" hash python
    [[ -f "$req" ]] || die "missing $req"
    hash="$(sha256sum "$req" | cut -d' ' -f1)"
    if [[ -x "$dir/bin/python" ]]; then
        if [[ -f "$marker" && "$(cat "$marker")" == "$hash" ]]; then
            log "$name: ready (cached) $dir"
            return 0
        fi
        if [[ "$(pins_installed "$dir/bin/python" "$req")" == ok ]]; then
            echo "$hash" >"$marker"
            log "$name: ready (existing venv matches $(basename "$req")) $dir"
            return 0
        fi
        log "$name: updating $dir to $(basename "$req")"
    else
        python="$(find_python "$pyver")" \
            || die "$name needs CPython $pyver (python$pyver not found on PATH)"
        log "$name: creating $dir with $python"
        rm -rf "$dir"
        "$python" -m venv "$dir"
    fi
    local started=$SECONDS
    "$dir/bin/python" -m pip install -q --disable-pip-version-check --no-input -r "$req" \
        || die "$name: pip install -r $req failed"
    [[ "$(pins_installed "$dir/bin/python" "$req")" == ok ]] \
        || die "$name: installed versions do not match $req"
    echo "$hash" >"$marker"
    log "$name: ready in $((SECONDS - started)) s: $dir"
}

ensure_blender() {
    if [[ -n "${BLENDER:-}" ]]; then
        local version
        version="$("$BLENDER" --version 2>/dev/null | head -n 1 || true)"
        [[ "$version" =~ ^Blender\ ([0-9]+)\.([0-9]+) ]] \
            || die "BLENDER=$BLENDER does not run (--version printed '$version')"
        (( BASH_REMATCH[1] > 4 || (BASH_REMATCH[1] == 4 && BASH_REMATCH[2] >= 2) )) \
            || die "BLENDER=$BLENDER is $version; tier 3 needs Blender >= 4.2"
        log "blender: using BLENDER=$BLENDER ($version)"
        return 0
    fi
    bash "$SCRIPT_DIR/provision_blender.sh" || die "could not provision the Blender chroot"
}

IFS=',' read -r -a tier_list <<<"$TIERS"
for tier in "${tier_list[@]}"; do
    case "$tier" in
        core) ensure_venv core 3.11 ;;
        bpy) ensure_venv bpy-5.0.1 3.11 ;;
        compat) ensure_venv bpy-4.2.23 3.11 ;;
        blender) ensure_blender ;;
        numpy2) bash "$SCRIPT_DIR/provision_blender.sh" || die "could not provision the Debian chroot" ;;
        "") ;;
        *) die "unknown tier '$tier' (core, bpy, compat, blender, numpy2, all)" ;;
    esac
done
log "done: $TIERS (cache $CACHE)"
