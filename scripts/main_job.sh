#!/usr/bin/env bash
# The main job: bake the bending-bar sample scene in the background and write
#   out/main_job/bending_bar_baked.blend   the scene with the baked in-between shape keys
#   out/main_job/bending_bar_contact.png   a contact sheet of the baked frames (Workbench)
#
# Runs with a real Blender when $BLENDER is set (blender -b ... --python), otherwise with the
# bpy module venv that scripts/setup.sh creates ($MAIN_JOB_PYTHON: another Python with bpy;
# a .blend written by bpy 5.0 opens in Blender 5.0+ only, the 4.2 venv's in 4.2+). Extra
# arguments go to scripts/batch_bake.py (e.g. --method LINEAR, --count 9). Preferences go
# to a temporary user resource folder.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CACHE="${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}"
OUT="${MAIN_JOB_OUT:-$REPO/out/main_job}"
SCENE="$REPO/sample_scenes/bending_bar.blend"
mkdir -p "$OUT"

USER_RESOURCES="$(mktemp -d)"
trap 'rm -rf "$USER_RESOURCES"' EXIT
export BLENDER_USER_RESOURCES="$USER_RESOURCES"

ARGS=(--method "${MAIN_JOB_METHOD:-MSI}" --count 7 --frame-start 1 --frame-end 33
      --output "$OUT/bending_bar_baked.blend" --contact-sheet "$OUT/bending_bar_contact.png"
      "$@")

# Set up (cached after the first run): the core and bpy venvs, or check $BLENDER.
if [[ -n "${BLENDER:-}" ]]; then
    bash "$REPO/scripts/setup.sh" --tiers core,blender
else
    bash "$REPO/scripts/setup.sh" --tiers core,bpy
fi

if [[ -n "${BLENDER:-}" ]]; then
    "$BLENDER" -b --factory-startup "$SCENE" --python "$REPO/scripts/batch_bake.py" -- "${ARGS[@]}"
else
    PYTHON="${MAIN_JOB_PYTHON:-$CACHE/venvs/bpy-5.0.1/bin/python}"
    if [[ ! -x "$PYTHON" ]]; then
        echo "main_job: $PYTHON not found: run scripts/setup.sh first (or set BLENDER)" >&2
        exit 1
    fi
    "$PYTHON" "$REPO/scripts/batch_bake.py" "$SCENE" "${ARGS[@]}"
fi
echo "main_job: wrote $OUT/bending_bar_baked.blend and $OUT/bending_bar_contact.png"
