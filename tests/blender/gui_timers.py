"""What the scripts that run inside a Blender window share (the GUI scenarios of tier 3 and
the GUI bake benchmark's session): the 3D view's context, the result file, and the timer
that runs a scenario's steps once the window is up.

A scenario is a generator: each ``yield`` gives the seconds until its next step, so
Blender draws and handles events in between, as between a user's clicks.
"""

import json
import os
import traceback

import bpy


def view3d():
    """(window, area, region) of the first 3D viewport."""
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return window, area, region


def ui_context():
    """A context override of the 3D viewport, as an operator run from it sees."""
    window, area, region = view3d()
    return bpy.context.temp_override(window=window, area=area, region=region)


def save_json(result, path):
    """Write ``result`` to ``path`` whole or not at all (the caller may read it meanwhile)."""
    with open(path + ".tmp", "w") as stream:
        json.dump(result, stream, indent=1)
    os.replace(path + ".tmp", path)


def run_steps(start, result, path, quit_after=lambda result: True):
    """Run the generator ``start()`` from timers once Blender has a window. At its end
    ``result["finished"]`` is set (on an exception ``result["error"]`` holds the traceback),
    ``result`` is saved to ``path`` and Blender quits if ``quit_after(result)``."""
    state = {}

    def tick():
        try:
            if "steps" not in state:
                if not bpy.context.window_manager.windows:
                    return 0.2
                state["steps"] = start()
            return next(state["steps"])
        except StopIteration:
            result["finished"] = True
        except Exception:
            result["error"] = traceback.format_exc()
        save_json(result, path)
        if quit_after(result):
            bpy.ops.wm.quit_blender()
        return None

    bpy.app.timers.register(tick, first_interval=1.0)
