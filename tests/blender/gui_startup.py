"""Startup script of the GUI check: open the 3D viewport sidebar on the "Morph" tab.

Run as ``blender scene.blend --python gui_startup.py`` under X. A timer opens the sidebar of
the 3D viewport and switches it to the Morph tab. ``Region.active_panel_category`` is
read-only before Blender 4.4, so the tab is changed the way a user does it: xdotool clicks
down the sidebar's tab strip (its right edge), one click per tick, until the region
reports "Morph". The Morph panel's draw is wrapped here (the product has no test hook):
each draw appends ``drawn <panel idname> <blender version>`` to the file named by
INTRINSIC_MORPH_DRAW_LOG. Once the panel has drawn, the script writes the file named by
INTRINSIC_MORPH_GUI_READY with the state it saw. The caller then takes the screenshot and
ends Blender.
"""

import json
import os
import subprocess

import bpy

CATEGORY = "Morph"
draw_log = os.environ["INTRINSIC_MORPH_DRAW_LOG"]
ready_file = os.environ["INTRINSIC_MORPH_GUI_READY"]
state = {"ticks": 0, "switched": 0}
PANEL = "VIEW3D_PT_intrinsic_morph"


def observe_panel_draws():
    """Wrap the registered panel's draw so every draw is logged; False if not registered.

    Blender looks the method up on the class at each draw, so the wrapper takes effect
    without registering the panel again."""
    cls = getattr(bpy.types, PANEL, None)
    if cls is None:
        return False
    original = cls.draw
    if getattr(original, "logs_draws", False):
        return True

    def draw(self, context):
        original(self, context)
        try:
            with open(draw_log, "a", encoding="utf-8") as stream:
                stream.write(f"drawn {self.bl_idname} {bpy.app.version_string}\n")
        except OSError:
            pass

    draw.logs_draws = True
    cls.draw = draw
    return True


def sidebars():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                for region in area.regions:
                    if region.type == "UI":
                        yield window, area, region


def click_tab_strip(window, region, step):
    """Click the tab strip at the right edge of the sidebar, ``step`` rows down."""
    scale = bpy.context.preferences.system.ui_scale
    x = window.x + region.x + region.width - int(10 * scale)
    top = window.y + window.height - (region.y + region.height)  # X counts from the top
    y = top + int((8 + 8 * step) * scale)
    subprocess.run(["xdotool", "mousemove", str(x), str(y), "click", "1"],
                   check=False, timeout=10)


def frame_scene(window, area):
    """Zoom the viewport onto the objects so the screenshot shows them."""
    main = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=window, area=area, region=main):
        bpy.ops.view3d.view_all()


def tick():
    state["ticks"] += 1
    state["observed"] = observe_panel_draws()
    found = False
    for window, area, region in sidebars():
        found = True
        if not area.spaces.active.show_region_ui:
            area.spaces.active.show_region_ui = True
            frame_scene(window, area)
        elif region.width > 1 and region.active_panel_category not in (CATEGORY, "UNSUPPORTED"):
            click_tab_strip(window, region, state["switched"] % 60)
            state["switched"] += 1
        area.tag_redraw()
        break  # the first 3D viewport is enough
    drawn = os.path.isfile(draw_log) and os.path.getsize(draw_log) > 0
    categories = [region.active_panel_category for _, _, region in sidebars()]
    if found and drawn and CATEGORY in categories:
        window, _, region = next(sidebars())
        top = window.y + window.height - (region.y + region.height)
        with open(ready_file, "w") as stream:
            json.dump({"categories": categories, "ticks": state["ticks"],
                       "sidebar_xywh": [window.x + region.x, top, region.width, region.height],
                       "tab_steps": state["switched"],
                       "version": bpy.app.version_string}, stream)
        return None  # stop the timer
    if state["ticks"] > 240:
        with open(ready_file + ".failed", "w") as stream:
            json.dump({"found_sidebar": found, "drawn": drawn, "categories": categories,
                       "tab_steps": state["switched"],
                       "panel_registered": hasattr(bpy.types, PANEL),
                       "draw_wrapped": state.get("observed", False),
                       "addons": list(bpy.context.preferences.addons.keys())}, stream)
        return None
    return 0.2


bpy.app.timers.register(tick, first_interval=0.5, persistent=True)
