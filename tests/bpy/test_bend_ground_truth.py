"""Ground truth from Blender itself: Simple Deform (Bend) at half the angle.

A subdivided bar and a subdivided plane are bent by Blender's Simple Deform modifier (Bend,
evaluated through the depsgraph) from 0 to 90, 180, 270 and 360 degrees. The MSI in-between
at t = 0.5 (marching, closure off) must match the modifier at half the angle after a rigid
alignment: within 1% of the bar length, and far better than the straight-line blend. The
errors of both (and of MSI with the mesh closure, held to the same bounds) are printed (run with -s)
and recorded as test properties.
"""

import math

import bmesh
import bpy
import numpy as np
import pytest

from addon.core import blend_mesh
from addon.core.frames import rigid_fit

LENGTH = 4.0
ANGLES = (90, 180, 270, 360)


def _link(bm, name):
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def make_bar(width=0.4, cuts=39):
    """A box LENGTH x width x width along X, its long faces cut into cuts + 1 segments."""
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=1.0)
    for v in bm.verts:
        v.co.x *= LENGTH
        v.co.y *= width
        v.co.z *= width
    long_edges = [e for e in bm.edges if abs(e.verts[0].co.x - e.verts[1].co.x) > 1e-9]
    bmesh.ops.subdivide_edges(bm, edges=long_edges, cuts=cuts, use_grid_fill=True)
    return _link(bm, "Bar")


def make_plane(x_segments=40, z_segments=10, height=1.0):
    """A plane in XZ (normal Y), LENGTH x height, so that bending about Z curls it."""
    bm = bmesh.new()
    bmesh.ops.create_grid(bm, x_segments=x_segments + 1, y_segments=z_segments + 1, size=0.5)
    for v in bm.verts:
        x, y = v.co.x, v.co.y
        v.co.x, v.co.y, v.co.z = x * LENGTH, 0.0, y * height
    return _link(bm, "Plane")


def bend_series(ob, angles):
    """Vertex positions (n, 3) of ``ob`` under Simple Deform Bend about Z at each angle."""
    mod = ob.modifiers.new("Bend", "SIMPLE_DEFORM")
    mod.deform_method = "BEND"
    mod.deform_axis = "Z"
    out = {}
    for a in angles:
        mod.angle = math.radians(a)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        me = ob.evaluated_get(depsgraph).data
        co = np.empty(len(me.vertices) * 3)
        me.vertices.foreach_get("co", co)
        out[a] = co.reshape(-1, 3)
    return out


def faces_of(ob):
    me = ob.data
    flat = np.empty(len(me.loops), dtype=np.int64)
    me.loops.foreach_get("vertex_index", flat)
    sizes = np.empty(len(me.polygons), dtype=np.int64)
    me.polygons.foreach_get("loop_total", sizes)
    return flat, sizes


def aligned_error(a, b):
    rot, shift = rigid_fit(a, b)
    return float(np.linalg.norm(a @ rot.T + shift - b, axis=1).max())


@pytest.mark.parametrize("shape", ["bar", "plane"])
def test_msi_in_between_matches_half_angle_bend(empty_scene, shape, record_property):
    ob = make_bar() if shape == "bar" else make_plane()
    faces = faces_of(ob)
    angles = sorted({0} | set(ANGLES) | {a / 2 for a in ANGLES})
    series = bend_series(ob, angles)
    # the modifier really bends: the chord shrinks as the angle grows
    assert np.ptp(series[360][:, 0]) < 0.5 * np.ptp(series[0][:, 0])
    rows = []
    for a in ANGLES:
        k0, k1, half = series[0], series[a], series[a / 2]
        msi = blend_mesh(k0, k1, faces, 0.5, closure=False)
        lin = blend_mesh(k0, k1, faces, 0.5, method="linear")
        closed = blend_mesh(k0, k1, faces, 0.5, closure=True)  # the default
        e_msi = aligned_error(msi, half) / LENGTH
        e_lin = aligned_error(lin, half) / LENGTH
        e_clo = aligned_error(closed, half) / LENGTH
        rows.append((a, e_msi, e_lin, e_clo))
        record_property(f"{shape}_{a}_msi", e_msi)
        record_property(f"{shape}_{a}_linear", e_lin)
        record_property(f"{shape}_{a}_msi_closure", e_clo)
    print(f"\n{shape}: max vertex error after rigid alignment / bar length")
    print(" angle      MSI        linear     MSI+closure")
    for a, e_msi, e_lin, e_clo in rows:
        print(f" {a:5d}   {e_msi:.2e}   {e_lin:.2e}   {e_clo:.2e}")
    for a, e_msi, e_lin, e_clo in rows:
        assert e_msi < 0.01, f"{shape} bent {a} deg: MSI error {e_msi:.2%} of the length"
        assert e_msi < 0.1 * e_lin, f"{shape} bent {a} deg: MSI {e_msi:.2e} vs linear {e_lin:.2e}"
        assert e_clo < 0.01, f"{shape} bent {a} deg: closure error {e_clo:.2%} of the length"
        assert e_clo < 0.1 * e_lin, f"{shape} bent {a} deg: closure {e_clo:.2e} vs linear {e_lin:.2e}"
    # clean up what we made (the fixture reloads an empty scene for the next test anyway)
    me = ob.data
    bpy.data.objects.remove(ob)
    bpy.data.meshes.remove(me)
