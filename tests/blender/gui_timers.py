"""What the scripts that run inside a Blender window share (the GUI scenarios of tier 3 and
the GUI bake benchmark's session): the 3D view's context, the result file, the timer that
runs a scenario's steps once the window is up, and the big mesh pair they bake.

A scenario is a generator: each ``yield`` gives the seconds until its next step, so
Blender draws and handles events in between, as between a user's clicks.
"""

import json
import os
import traceback

import bpy
import numpy as np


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


def run_steps(start, result, path, quit_after=lambda result: True, persistent=False):
    """Run the generator ``start()`` from timers once Blender has a window. At its end
    ``result["finished"]`` is set (on an exception ``result["error"]`` holds the traceback),
    ``result`` is saved to ``path`` and Blender quits if ``quit_after(result)``.
    ``persistent``: the steps go on after a step loads a file (Blender drops other timers
    then)."""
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

    bpy.app.timers.register(tick, first_interval=1.0, persistent=persistent)


def rolled_grid_pair(cells):
    """Empty the scene, then add Source, a flat (cells+1)^2 grid of quads, and Target, a copy
    rolled into a half cylinder beside it; both selected, Target active. Returns
    ((source, target), quads)."""
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    s = np.linspace(-2.0, 2.0, cells + 1)
    x, y = np.meshgrid(s, s, indexing="ij")
    flat = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    angle = (flat[:, 0] + 2.0) / 4.0 * np.pi
    radius = 4.0 / np.pi
    rolled = np.column_stack((radius * np.sin(angle), flat[:, 1], radius * (1 - np.cos(angle))))
    i, j = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
    a = (i * (cells + 1) + j).ravel()
    quads = np.stack([a, a + cells + 1, a + cells + 2, a + 1], axis=1)
    objects = []
    for name, v in (("Source", flat), ("Target", rolled + (6.0, 0, 0))):
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata(v.tolist(), [], quads.tolist())
        obj = bpy.data.objects.new(name, mesh)
        bpy.context.scene.collection.objects.link(obj)
        obj.select_set(True)
        objects.append(obj)
    bpy.context.view_layer.objects.active = objects[1]
    return tuple(objects), quads


def thread_cpu():
    """CPU seconds of each thread of this process by name (Linux /proc; {} elsewhere): the
    main thread, a bake's or the preview's worker, a software GL's render threads."""
    out = {}
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return out
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/stat") as stream:
                stat = stream.read()
        except OSError:
            continue
        name = stat[stat.index("(") + 1:stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2:].split()
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out
