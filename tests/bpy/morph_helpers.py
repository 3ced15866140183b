"""Helpers for the Blender-layer tests: sample scenes in memory, scene fingerprints.

(A plain module next to the tests, imported as ``morph_helpers``: it does not import bpy
before conftest.py has set up the temporary user resources, because tests import it.)
"""

import hashlib
import importlib.util
import re
import sys
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[2]


def _make_scenes():
    name = "intrinsic_morph_make_scenes"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, REPO_ROOT / "sample_scenes" / "make_scenes.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[name] = module
    return sys.modules[name]


def build_scene(name):
    """Build sample scene ``name`` into the current (empty) file; returns (source, target)."""
    import bpy

    return _make_scenes().SCENES[name](bpy)


def world_positions(obj):
    """(n, 3) world-space positions of a mesh object's own vertices."""
    mesh = obj.data
    flat = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", flat)
    m = np.array(obj.matrix_world)
    return flat.reshape(-1, 3).astype(float) @ m[:3, :3].T + m[:3, 3]


def key_positions(block):
    flat = np.empty(len(block.points) * 3, dtype=np.float32)
    block.points.foreach_get("co", flat)
    return flat.reshape(-1, 3).astype(float)


def _digest(array):
    return hashlib.sha1(np.ascontiguousarray(array).tobytes()).hexdigest()


def _mesh_state(mesh):
    flat = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", flat)
    keys = []
    if mesh.shape_keys is not None:
        for block in mesh.shape_keys.key_blocks:
            keys.append((block.name, round(block.value, 6), block.mute, _digest(
                key_positions(block).astype(np.float32))))
        keys.append(("props", tuple(sorted(mesh.shape_keys.keys()))))
    return (mesh.name, len(mesh.vertices), len(mesh.polygons), _digest(flat), tuple(keys),
            tuple(m.name if m else None for m in mesh.materials))


def _curve_state(curve):
    splines = []
    for spline in curve.splines:
        if spline.type == "BEZIER":
            points = [(*(round(x, 6) for v in (p.co, p.handle_left, p.handle_right) for x in v),
                       p.handle_left_type, p.handle_right_type) for p in spline.bezier_points]
        else:
            points = [tuple(round(x, 6) for x in p.co) for p in spline.points]
        splines.append((spline.type, hashlib.sha1(repr(points).encode()).hexdigest()))
    keys = () if curve.shape_keys is None else tuple(
        (b.name, round(b.value, 6)) for b in curve.shape_keys.key_blocks)
    return (curve.name, tuple(splines), keys)


def fingerprint():
    """Everything a bake could change, as a comparable value (objects, data, keys, anim)."""
    import bpy

    objects = []
    for obj in sorted(bpy.data.objects, key=lambda o: o.name):
        anim = obj.animation_data.action.name if obj.animation_data and obj.animation_data.action else None
        objects.append((obj.name, obj.type, obj.data.name if obj.data else None,
                        tuple(tuple(round(x, 6) for x in row) for row in obj.matrix_world),
                        tuple((m.name, m.type) for m in obj.modifiers), anim,
                        tuple(sorted(obj.keys())), obj.hide_viewport, obj.hide_render,
                        tuple(sorted(c.name for c in obj.users_collection))))
    meshes = tuple(_mesh_state(m) for m in sorted(bpy.data.meshes, key=lambda m: m.name))
    return {
        "objects": tuple(objects),
        "meshes": meshes,
        "curves": tuple(_curve_state(c) for c in sorted(bpy.data.curves, key=lambda c: c.name)),
        "collections": tuple(sorted(c.name for c in bpy.data.collections)),
        "actions": tuple(sorted(a.name for a in bpy.data.actions)),
        "keys": tuple(sorted(k.name for k in bpy.data.shape_keys)),
        "materials": tuple(sorted(m.name for m in bpy.data.materials)),
        "selected": tuple(sorted(o.name for o in bpy.context.selected_objects)),
        "active": bpy.context.view_layer.objects.active.name
        if bpy.context.view_layer.objects.active else None,
    }


def make_active_vertex(obj, index):
    """Select vertex ``index`` of ``obj`` in Edit Mode as the active one (the last in the
    selection history, as a click makes it), then go back to Object Mode."""
    import bmesh
    import bpy

    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    bm.select_history.clear()
    bm.verts[index].select = True
    bm.select_history.add(bm.verts[index])
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.object.mode_set(mode="OBJECT")


def shown_percent(text):
    """A figure the report shows ("1.2%") as a fraction, and how far it may be from the
    exact value after rounding to the digits shown: half a unit of the last one, and a
    little more for the float32 of Blender's coordinates at a rounding boundary."""
    digits = text.split(".")[1] if "." in text else ""
    return float(text) / 100, 0.51 * 10.0 ** -len(digits) / 100


def read_report(text):
    """The figures of the panel's report (Scene.intrinsic_morph.report) as it words them:
    {"edge_rms", "edge_max": (fraction, rounding), "worst_vertex", "area", "volume"
    (signed (fraction, rounding); volume None on an open mesh),
    "folded", "folded_vertex"}; a key is missing when the report does not say it."""
    out = {}
    edges = re.search(r"Edges off by ([\d.]+)% on average, ([\d.]+)% at most "
                      r"\(vertex (\d+)\)\.", text)
    if edges:
        out["edge_rms"], out["edge_max"] = shown_percent(edges[1]), shown_percent(edges[2])
        out["worst_vertex"] = int(edges[3])
    for key, word in (("area", "Area"), ("volume", "volume")):
        if said := re.search(word + r" ([+-])([\d.]+)%", text):
            value, rounding = shown_percent(said[2])
            out[key] = (-value if said[1] == "-" else value, rounding)
    if "(an open mesh has no volume)" in text:
        out["volume"] = None
    if "No triangle folded over." in text:
        out["folded"] = 0
    elif folded := re.search(r"(\d+) triangles? folded over \(near vertex (\d+)\)\.", text):
        out["folded"], out["folded_vertex"] = int(folded[1]), int(folded[2])
    return out
