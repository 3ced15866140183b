#!/bin/sh
# GUI check session, run where an X server is (DISPLAY set): start Blender on SCENE with
# gui_startup.py, wait until the Morph panel has drawn, screenshot the X root window.
# Usage: gui_session.sh OUT_DIR SCENE   (BLENDER defaults to "blender")
# Writes OUT_DIR/draw.log, ready.json, screen.ppm (for the checks: trivial to parse),
# screen.png, blender.log. Exit 0 when all exist.
set -u
out="$1"
scene="$2"
here="$(cd "$(dirname "$0")" && pwd)"
export INTRINSIC_MORPH_DRAW_LOG="$out/draw.log"
export INTRINSIC_MORPH_GUI_READY="$out/ready.json"
rm -f "$out/draw.log" "$out/ready.json" "$out/ready.json.failed" "$out/screen.png" "$out/screen.ppm"
"${BLENDER:-blender}" --window-geometry 0 0 1280 800 "$scene" \
    --python "$here/gui_startup.py" >"$out/blender.log" 2>&1 &
pid=$!
i=0
while [ ! -f "$out/ready.json" ] && [ ! -f "$out/ready.json.failed" ] && kill -0 "$pid" 2>/dev/null; do
    i=$((i + 1))
    [ "$i" -gt 1200 ] && break  # 120 s
    sleep 0.1
done
rc=0
if [ -f "$out/ready.json" ]; then
    xdotool mousemove 400 600  # no hover highlight on the tabs
    sleep 1  # let the last redraw reach the screen
    import -window root -depth 8 "$out/screen.ppm" && convert "$out/screen.ppm" "$out/screen.png" || rc=3
else
    import -window root "$out/screen.png"  # for the diagnosis
    echo "gui_session: the Morph panel never reported a draw (see $out/blender.log, $out/screen.png)" >&2
    rc=4
fi
kill "$pid" 2>/dev/null
wait "$pid" 2>/dev/null
exit $rc
