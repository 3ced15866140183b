#!/usr/bin/env bash
# Build the installable extension zip in one command: dist/intrinsic_morph-<version>.zip.
#
# Usage: bash scripts/build.sh [build_extension.py options, e.g. --output-dir DIR]
# With $BLENDER set (a Blender >= 4.2), Blender's own `extension build` makes the zip;
# otherwise the bpy module venv that scripts/setup.sh creates (cached after the first run)
# runs the same builder. The zip is validated before and after the build.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CACHE="${INTRINSIC_MORPH_CACHE:-$HOME/.cache/intrinsic-morph}"

if [[ -n "${BLENDER:-}" ]]; then
    exec python3 "$REPO/scripts/build_extension.py" --blender "$BLENDER" "$@"
fi
bash "$REPO/scripts/setup.sh" --tiers bpy
# Blender's builder writes its own settings under the user resource folder: keep it temporary.
USER_RESOURCES="$(mktemp -d)"
trap 'rm -rf "$USER_RESOURCES"' EXIT
BLENDER_USER_RESOURCES="$USER_RESOURCES" \
    "$CACHE/venvs/bpy-5.0.1/bin/python" "$REPO/scripts/build_extension.py" "$@"
