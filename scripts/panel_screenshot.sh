#!/usr/bin/env bash
# Regenerate docs/morph_panel.png: the Morph panel after a bake of the bending bar, in the
# chroot's Blender 4.3 under Xvfb (scripts/provision_blender.sh builds the chroot).
# Usage: bash scripts/panel_screenshot.sh [OUT.png]   (default docs/morph_panel.png)
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="$(realpath -m "${1:-$REPO/docs/morph_panel.png}")"
mkdir -p "$(dirname "$OUT")"
exec timeout 180 bash "$REPO/scripts/blender_in_chroot.sh" --xvfb \
    --env PANEL_SCREENSHOT="$OUT" --env BLENDER_USER_RESOURCES=/tmp/im_panel_user -- \
    --factory-startup --window-geometry 0 0 1280 800 "$REPO/sample_scenes/bending_bar.blend" \
    --python "$REPO/scripts/panel_screenshot.py"
