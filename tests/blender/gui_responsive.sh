#!/bin/sh
# One scenario of tests/blender/gui_responsive.py, run where an X server is (DISPLAY set).
# Usage: gui_responsive.sh OUT_DIR SCENARIO CELLS   (BLENDER defaults to "blender")
# Writes OUT_DIR/result.json and OUT_DIR/blender.log. Blender is ended here whatever happens
# (300 s at most). Exit 0 when result.json says the scenario finished.
set -u
out="$1"
scenario="$2"
cells="$3"
here="$(cd "$(dirname "$0")" && pwd)"
rm -f "$out/result.json"
"${BLENDER:-blender}" --window-geometry 0 0 1280 800 \
    --python "$here/gui_responsive.py" -- "$scenario" "$out/result.json" "$cells" \
    >"$out/blender.log" 2>&1 &
pid=$!
finished() { grep -q '"finished": true' "$out/result.json" 2>/dev/null; }
i=0
while kill -0 "$pid" 2>/dev/null; do
    i=$((i + 1))
    [ "$i" -gt 3000 ] && break  # 300 s
    grep -q '"error"' "$out/result.json" 2>/dev/null && break
    sleep 0.1
done
kill "$pid" 2>/dev/null
wait "$pid" 2>/dev/null
finished || { echo "gui_responsive: $scenario did not finish (see $out/result.json, $out/blender.log)" >&2; exit 4; }
exit 0
