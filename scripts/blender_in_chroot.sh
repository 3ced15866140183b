#!/usr/bin/env bash
# Run the Debian 13 chroot's Blender 4.3 (scripts/provision_blender.sh builds the chroot).
#
# Usage: scripts/blender_in_chroot.sh [options] [--] [blender arguments...]
#   --xvfb            start Xvfb inside the chroot and export DISPLAY (GUI runs)
#   --bind DIR        also bind-mount DIR into the chroot at the same path (repeatable);
#                     the project directory is always bound, at its own path
#   --env NAME=VALUE  set a variable inside the chroot (repeatable); BLENDER_* and
#                     INTRINSIC_MORPH_* variables of the caller are passed on as well
#   --exec CMD        run CMD (a program inside the chroot) instead of blender
# INTRINSIC_MORPH_CHROOT_BINDS (colon-separated directories) adds binds like --bind, for
# callers that can only pass Blender arguments (e.g. build_extension.py --blender).
#
# Paths are the same inside and outside, so tests pass absolute paths through; the command
# starts in the caller's working directory when that is inside a bound directory. Everything
# runs in a private mount namespace (unshare): /proc, /dev, /dev/shm, /sys, a private /tmp
# and the binds disappear when the command ends, and a killed wrapper takes every process
# inside with it (a private PID namespace). GUI runs also get a
# private network namespace, so concurrent Xvfb servers never share an X socket.
set -euo pipefail

SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PROJECT_DIR="$(dirname "$SCRIPT_DIR")"
CACHE="${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}"
ROOT="${INTRINSIC_MORPH_CHROOT:-$CACHE/blender-chroot}"

die() { echo "[blender_in_chroot] ERROR: $*" >&2; exit 2; }

XVFB=0
BINDS=("$PROJECT_DIR")
ENVS=()
CMD=(blender)
INNER=0
while [[ $# -gt 0 ]]; do
    case "$1" in
        --xvfb) XVFB=1; shift ;;
        --bind) BINDS+=("$(realpath "$2")"); shift 2 ;;
        --env) ENVS+=("$2"); shift 2 ;;
        --exec) CMD=("$2"); shift 2 ;;
        --inner) INNER=1; shift ;;
        --) shift; break ;;
        *) break ;;
    esac
done

if [[ "$INNER" == 0 ]]; then
    IFS=':' read -r -a extra_binds <<<"${INTRINSIC_MORPH_CHROOT_BINDS:-}"
    for dir in "${extra_binds[@]}"; do [[ -n "$dir" ]] && BINDS+=("$(realpath "$dir")"); done
    [[ "$(id -u)" == 0 ]] || die "the chroot needs root (chroot, mount); set BLENDER to a Blender executable instead"
    [[ -f "$ROOT/.intrinsic-morph-ready" && -x "$ROOT/usr/bin/blender" ]] \
        || die "no provisioned chroot at $ROOT; run: bash scripts/provision_blender.sh"
    for name in $(compgen -e); do
        case "$name" in BLENDER_*|INTRINSIC_MORPH_*) ENVS+=("$name=${!name}") ;; esac
    done
    args=(--inner)
    [[ "$XVFB" == 1 ]] && args+=(--xvfb)
    for dir in "${BINDS[@]}"; do args+=(--bind "$dir"); done
    for pair in "${ENVS[@]}"; do args+=(--env "$pair"); done
    args+=(--exec "${CMD[0]}" --)
    net=()
    [[ "$XVFB" == 1 ]] && net=(--net)
    # --pid + --kill-child: if this wrapper is killed, every process started inside (Blender,
    # Xvfb) dies with the namespace, and so do its mounts.
    exec unshare --mount --propagation private --pid "${net[@]}" --fork --kill-child \
        bash "${BASH_SOURCE[0]}" "${args[@]}" "$@"
fi

# ---- inside the private mount namespace ----
# shellcheck source=scripts/mounts.sh
source "$SCRIPT_DIR/mounts.sh"
trap unmount_all EXIT

mount_into() {  # mount_into <path inside ROOT> <mount args...>
    local target="$ROOT$1"; shift
    mount_at "$target" "$@"
}

mount_into /proc -t proc proc
mount_into /dev --bind /dev
mount_into /dev/shm -t tmpfs -o mode=1777 tmpfs
mount_into /sys --bind /sys
mount -o remount,bind,ro "$ROOT/sys" 2>/dev/null || true
mount_into /tmp -t tmpfs -o mode=1777 tmpfs
for dir in "${BINDS[@]}"; do
    [[ -d "$dir" ]] || die "bind directory $dir does not exist"
    mount_into "$dir" --bind "$dir"
done

ENV_ARGS=(PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/tmp/home LANG=C.UTF-8 "${ENVS[@]}")
# Runs inside the chroot: optional Xvfb, then the command; Xvfb stops with it.
INNER_SCRIPT='
set -u
mkdir -p "$HOME"
cd "$IM_CWD" 2>/dev/null || cd /
if [ "$IM_XVFB" = 1 ]; then
    Xvfb :99 -screen 0 1280x800x24 -nolisten tcp >/tmp/xvfb.log 2>&1 &
    xvfb_pid=$!
    for _ in $(seq 100); do [ -S /tmp/.X11-unix/X99 ] && break; sleep 0.1; done
    [ -S /tmp/.X11-unix/X99 ] || { echo "Xvfb did not start:" >&2; cat /tmp/xvfb.log >&2; exit 2; }
    export DISPLAY=:99
fi
"$@"
rc=$?
[ "$IM_XVFB" = 1 ] && kill "$xvfb_pid" 2>/dev/null
exit $rc
'
set +e
chroot "$ROOT" /usr/bin/env -i "${ENV_ARGS[@]}" IM_XVFB="$XVFB" IM_CWD="$PWD" \
    /bin/sh -c "$INNER_SCRIPT" sh "${CMD[@]}" "$@"
rc=$?
exit $rc
