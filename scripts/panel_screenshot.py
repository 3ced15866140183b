"""Blender-side script of scripts/panel_screenshot.sh: the README's picture of the panel.

Run by the shell script as ``blender --factory-startup --window-geometry 0 0 1280 800
scene.blend --python scripts/panel_screenshot.py`` under Xvfb (the chroot's Blender 4.3).
It enables the add-on from the source tree, opens the 3D viewport's sidebar, clicks its
Morph tab (Blender 4.3 cannot set the tab from Python; the position is that of the fourth
tab at this window size and factory settings), bakes with ``INVOKE_DEFAULT`` (the modal
path a click on Bake Morph runs), moves to the middle frame and saves a screenshot of the
X screen to $PANEL_SCREENSHOT (default out/gui/morph_panel.png), then quits. $PANEL_KEYS sets
the panel's Keys source first (PAIR by default; OBJECTS fills the list with the selection).
"""

import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import batch_bake  # noqa: E402
import bpy  # noqa: E402

OUT = os.environ.get("PANEL_SCREENSHOT", os.path.join(os.path.dirname(HERE), "out", "gui",
                                                      "morph_panel.png"))
KEYS = os.environ.get("PANEL_KEYS", "PAIR")  # the panel's Keys source
MORPH_TAB = (1043, 245)  # screen position of the sidebar's fourth tab at 1280 x 800
batch_bake.enable_extension(False)
bpy.context.preferences.view.show_splash = False
state = {"tick": 0}


def _view3d():
    window = bpy.context.window_manager.windows[0]
    for area in window.screen.areas:
        if area.type == "VIEW_3D":
            return window, area
    raise RuntimeError("no 3D viewport in the startup screen")


def _tick():
    state["tick"] += 1
    tick = state["tick"]
    window, area = _view3d()
    area.spaces.active.show_region_ui = True
    area.tag_redraw()
    scene = bpy.context.scene
    if tick == 2:
        scene.intrinsic_morph.count = 7
        scene.intrinsic_morph.key_source = KEYS
        if KEYS == "OBJECTS":  # the selection, in the list
            with bpy.context.temp_override(window=window, area=area):
                bpy.ops.intrinsic_morph.keys(action="ADD")
    elif tick == 3:
        subprocess.run(["xdotool", "mousemove", *map(str, MORPH_TAB), "click", "1"], check=False)
    elif tick == 5:
        region = next(r for r in area.regions if r.type == "WINDOW")
        with bpy.context.temp_override(window=window, area=area, region=region):
            bpy.ops.intrinsic_morph.bake("INVOKE_DEFAULT")
    elif tick == 8:
        subprocess.run(["xdotool", "mousemove", "500", "650"], check=False)
        scene.frame_set(13)
    elif tick == 10:
        os.makedirs(os.path.dirname(OUT), exist_ok=True)
        subprocess.run(["import", "-window", "root", OUT], check=True)
        print(f"panel_screenshot: wrote {OUT}", flush=True)
        bpy.ops.wm.quit_blender()
        return None
    return 1.0


bpy.app.timers.register(_tick, first_interval=1.0)
