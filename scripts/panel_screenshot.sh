#!/usr/bin/env bash
# Regenerate docs/morph_panel.png: the Morph panel after a bake of the bending bar, in the
# chroot's Blender 4.3 under Xvfb (scripts/provision_blender.sh builds the chroot).
# Usage: bash scripts/panel_screenshot.sh [OUT.png [SCENE.blend [KEYS]]]
#   (default docs/morph_panel.png of sample_scenes/bending_bar.blend; KEYS: the panel's Keys
#   source, PAIR, SHAPE_KEYS or OBJECTS, e.g. SHAPE_KEYS with bending_arm_keys.blend)
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="$(realpath -m "${1:-$REPO/docs/morph_panel.png}")"
SCENE="$(realpath -m "${2:-$REPO/sample_scenes/bending_bar.blend}")"
KEYS="${3:-PAIR}"
mkdir -p "$(dirname "$OUT")"
exec timeout 180 bash "$REPO/scripts/blender_in_chroot.sh" --xvfb \
    --env PANEL_SCREENSHOT="$OUT" --env PANEL_KEYS="$KEYS" \
    --env BLENDER_USER_RESOURCES=/tmp/im_panel_user -- \
    --factory-startup --window-geometry 0 0 1280 800 "$SCENE" \
    --python "$REPO/scripts/panel_screenshot.py"
