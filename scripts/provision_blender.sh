#!/usr/bin/env bash
# Provision tier 3's Blender: a minimal Debian 13 (trixie) chroot with Debian's Blender 4.3,
# Xvfb and the X tools the GUI check uses. Cached: a second run only checks the marker.
#
# Usage: scripts/provision_blender.sh [ROOT]
#   ROOT defaults to ${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}/blender-chroot.
# Needs root (debootstrap, chroot, mount). The chroot is built in ROOT.partial and renamed
# to ROOT only when complete, so an interrupted run never leaves a half-ready ROOT behind.
set -euo pipefail

CACHE="${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}"
ROOT="${1:-$CACHE/blender-chroot}"
SUITE=trixie
# python3-numpy: Debian's blender only recommends it, and the add-on needs it.
# python3-pytest: the numpy2 tier runs tests/core with Debian's Python 3.13 and numpy 2.
PACKAGES=(blender python3-numpy python3-pytest xvfb xauth imagemagick xdotool libgl1-mesa-dri)
MARKER_NAME=.intrinsic-morph-ready
# The marker records what was installed: a changed package list installs what is missing
# into the existing chroot (or rebuilds it if that fails).
MARKER_TEXT="suite=$SUITE packages=${PACKAGES[*]}"

log() { echo "[provision_blender] $*" >&2; }
die() { log "ERROR: $*"; exit 1; }

is_ready() {
    [[ -f "$ROOT/$MARKER_NAME" && "$(cat "$ROOT/$MARKER_NAME")" == "$MARKER_TEXT" \
        && -x "$ROOT/usr/bin/blender" ]]
}
if is_ready; then
    log "ready (cached): $ROOT"
    exit 0
fi
mkdir -p "$(dirname "$ROOT")"
# One provisioning at a time; a run that waited finds the chroot ready.
exec 8>"$ROOT.lock"
flock 8
if is_ready; then
    log "ready (made by a concurrent run): $ROOT"
    exit 0
fi

[[ "$(id -u)" == 0 ]] || die "building the Debian chroot needs root (debootstrap, chroot, mount); set BLENDER to an existing Blender >= 4.2 instead"

# A chroot provisioned from an older package list: add the packages in place, in a private
# mount namespace (its mounts vanish with it), instead of rebuilding everything.
if [[ -f "$ROOT/$MARKER_NAME" && -x "$ROOT/usr/bin/blender" ]]; then
    log "installing ${PACKAGES[*]} into the existing $ROOT"
    if unshare --mount --propagation private --fork --kill-child bash -c '
        set -e
        root="$1"; shift
        mount -t proc proc "$root/proc"
        mount --bind /dev "$root/dev"
        cp /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true
        printf "#!/bin/sh\nexit 101\n" >"$root/usr/sbin/policy-rc.d"
        chmod +x "$root/usr/sbin/policy-rc.d"
        trap "rm -f \"$root/usr/sbin/policy-rc.d\"" EXIT
        run() { chroot "$root" /usr/bin/env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin \
            DEBIAN_FRONTEND=noninteractive LANG=C.UTF-8 "$@"; }
        run apt-get update -qq
        run apt-get install -y -qq --no-install-recommends "$@"
        run apt-get clean
        run blender --version | head -n 1
    ' bash "$ROOT" "${PACKAGES[@]}" >"$ROOT.apt.log" 2>&1; then
        echo "$MARKER_TEXT" >"$ROOT/$MARKER_NAME"
        log "ready (packages added): $ROOT"
        exit 0
    fi
    tail -n 20 "$ROOT.apt.log" >&2
    log "adding packages failed (log: $ROOT.apt.log); rebuilding the chroot"
fi

# Mirror: the host's Debian mirror (deb822 sources), else the public one.
mirror_from_host() {
    local file uri
    for file in /etc/apt/sources.list.d/debian.sources /etc/apt/sources.list.d/*.sources; do
        [[ -f "$file" ]] || continue
        while read -r uri; do
            case "$uri" in
                *security*) ;;
                */debian|*/debian/) echo "${uri%/}"; return 0 ;;
            esac
        done < <(awk '/^URIs:/ {for (i = 2; i <= NF; i++) print $i}' "$file")
    done
    return 1
}
MIRROR="${INTRINSIC_MORPH_DEBIAN_MIRROR:-$(mirror_from_host || echo http://deb.debian.org/debian)}"

if ! command -v debootstrap >/dev/null 2>&1; then
    log "installing debootstrap on the host"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap \
        || die "could not install debootstrap on the host"
fi

STAGE="$ROOT.partial"
# shellcheck source=scripts/mounts.sh
source "$(dirname "${BASH_SOURCE[0]}")/mounts.sh"
trap unmount_all EXIT
trap 'exit 130' INT TERM

# Delete a chroot tree only when nothing is mounted inside it: a bind mount of the project
# (same device) would otherwise be deleted through it. Stale mounts of a killed run are
# released first (deepest first).
safe_remove() {
    local dir="$1" mnt
    [[ -e "$dir" ]] || return 0
    dir="$(realpath "$dir")"
    while read -r mnt; do
        umount "$mnt" 2>/dev/null || umount -l "$mnt" 2>/dev/null || true
    done < <(awk -v d="$dir/" 'index($2, d) == 1 {print $2}' /proc/mounts | sort -r)
    if awk -v d="$dir/" 'index($2, d) == 1 {found = 1} END {exit !found}' /proc/mounts; then
        die "refusing to delete $dir: something is still mounted inside it"
    fi
    rm -rf --one-file-system "$dir"
}
safe_remove "$STAGE"
mkdir -p "$(dirname "$ROOT")"

KEYRING_ARGS=()
for keyring in /usr/share/keyrings/debian-archive-keyring.gpg; do
    [[ -f "$keyring" ]] && KEYRING_ARGS=(--keyring="$keyring")
done

log "debootstrap $SUITE (minbase) from $MIRROR into $STAGE"
started=$SECONDS
debootstrap --variant=minbase "${KEYRING_ARGS[@]}" "$SUITE" "$STAGE" "$MIRROR" \
    >"$STAGE.debootstrap.log" 2>&1 \
    || { tail -n 30 "$STAGE.debootstrap.log" >&2; die "debootstrap failed (log: $STAGE.debootstrap.log)"; }
log "debootstrap done in $((SECONDS - started)) s"

# No services may start inside the chroot while packages install.
printf '#!/bin/sh\nexit 101\n' >"$STAGE/usr/sbin/policy-rc.d"
chmod +x "$STAGE/usr/sbin/policy-rc.d"
cp /etc/resolv.conf "$STAGE/etc/resolv.conf" 2>/dev/null || true

mount_at "$STAGE/proc" -t proc proc
mount_at "$STAGE/dev" --bind /dev
mount_at "$STAGE/dev/pts" --bind /dev/pts
mount_at "$STAGE/sys" --bind /sys -o ro 2>/dev/null || true

in_chroot() { chroot "$STAGE" /usr/bin/env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin \
    DEBIAN_FRONTEND=noninteractive LANG=C.UTF-8 "$@"; }

started=$SECONDS
log "apt-get install ${PACKAGES[*]}"
in_chroot apt-get update -qq
in_chroot apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}" >"$STAGE.apt.log" 2>&1 \
    || { tail -n 30 "$STAGE.apt.log" >&2; die "apt-get install failed in the chroot (log: $STAGE.apt.log)"; }
in_chroot apt-get clean
log "packages installed in $((SECONDS - started)) s"

# Blender asks for the mounted file systems; debootstrap's minbase has no /etc/mtab.
ln -sf /proc/self/mounts "$STAGE/etc/mtab"

version="$(in_chroot blender --version 2>/dev/null | head -n 1 || true)"
[[ "$version" == Blender* ]] || die "blender in the chroot does not run (got: '$version')"
log "$version"

unmount_all
rm -f "$STAGE/usr/sbin/policy-rc.d"
echo "$MARKER_TEXT" >"$STAGE/$MARKER_NAME"
safe_remove "$ROOT"
mv "$STAGE" "$ROOT"
mv -f "$STAGE.debootstrap.log" "$ROOT.debootstrap.log" 2>/dev/null || true
mv -f "$STAGE.apt.log" "$ROOT.apt.log" 2>/dev/null || true
log "ready: $ROOT"
