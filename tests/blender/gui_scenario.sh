#!/bin/sh
# One GUI scenario of tests/blender/gui_scenarios.py, run where an X server is (DISPLAY set).
# Usage: gui_scenario.sh OUT_DIR SCENARIO [SCENE]   (BLENDER defaults to "blender")
# Writes OUT_DIR/result.json and OUT_DIR/blender.log; scenarios "report", "keys",
# "panel_states", "undo_preview", "pick", "redo", "eyedropper" and "first_feedback" also open the Morph tab (gui_startup.py);
# "report" writes OUT_DIR/screen.ppm
# and screen.png. Blender is ended here
# whatever happens (180 s at most: a loaded machine runs software GL slowly). Exit 0 when result.json says the scenario finished.
set -u
out="$1"
scenario="$2"
scene="${3:-}"
here="$(cd "$(dirname "$0")" && pwd)"
export INTRINSIC_MORPH_DRAW_LOG="$out/draw.log"
export INTRINSIC_MORPH_GUI_READY="$out/ready.json"
rm -f "$out/result.json" "$out/draw.log" "$out/ready.json" "$out/ready.json.failed"
startup=""
case "$scenario" in report|keys|panel_states|undo_preview|pick|redo|eyedropper|first_feedback) startup="--python $here/gui_startup.py" ;; esac
# shellcheck disable=SC2086  # $scene and $startup are empty or words on purpose
"${BLENDER:-blender}" --window-geometry 0 0 1280 800 $scene $startup \
    --python "$here/gui_scenarios.py" -- "$scenario" "$out/result.json" >"$out/blender.log" 2>&1 &
pid=$!
finished() { grep -q '"finished": true' "$out/result.json" 2>/dev/null; }
i=0
while kill -0 "$pid" 2>/dev/null; do
    i=$((i + 1))
    [ "$i" -gt 1800 ] && break  # 180 s
    [ "$scenario" = report ] && finished && break
    grep -q '"error"' "$out/result.json" 2>/dev/null && break
    sleep 0.1
done
rc=0
if [ "$scenario" = report ] && finished; then
    xdotool mousemove 400 600  # no hover highlight on the tabs
    sleep 1
    import -window root -depth 8 "$out/screen.ppm" && convert "$out/screen.ppm" "$out/screen.png" || rc=3
fi
kill "$pid" 2>/dev/null
wait "$pid" 2>/dev/null
cp /tmp/*.crash.txt "$out/" 2>/dev/null  # Blender's backtrace if it crashed
finished || { echo "gui_scenario: $scenario did not finish (see $out/result.json, $out/blender.log)" >&2; rc=4; }
exit $rc
