"""Tier 2: NURBS sampling against Blender's own evaluation, and "Make compatible pair".

How Blender samples a NURBS surface (what the comparison relies on, found by experiment and
matching ``BKE_nurb_makeFaces``): ``point_count_u * resolution_u`` samples along u (likewise
v), spread evenly over the knot domain ``[k[order-1], k[count]]`` - ends included - or, for a
cyclic direction, over ``[k[order-1], k[count+order-1]]`` without repeating the start. The
evaluated mesh numbers vertex ``(a, b)`` as ``a * samples_v + b`` (a along u).
"""

import itertools

import bpy
import numpy as np
import pytest

from addon.core import surfaces as sf
from addon.core.errors import MorphError

PRIMITIVES = ("surface", "sphere", "torus", "cylinder")
OP = "make_compatible_pair"


def add_primitive(name):
    getattr(bpy.ops.surface, f"primitive_nurbs_surface_{name}_add")()
    return bpy.context.object


def evaluated_vertices(obj):
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    return co.reshape(-1, 3)


def blender_parameters(lo, hi, count, cyclic):
    return lo + (hi - lo) * np.arange(count) / (count if cyclic else count - 1)


def nurbs_params(obj):
    from bl_ext.intrinsic_morph_tests.intrinsic_morph.blender import ops_surfaces

    return ops_surfaces.nurbs_object_params(obj.name)


def mesh_arrays(obj):
    me = obj.data
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    loops = np.empty(len(me.loops), dtype=np.int32)
    me.loops.foreach_get("vertex_index", loops)
    sizes = np.empty(len(me.polygons), dtype=np.int32)
    me.polygons.foreach_get("loop_total", sizes)
    return co.reshape(-1, 3), loops, sizes


def nearest(a, b):
    """For each point of a, the distance to the nearest point of b."""
    return np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min(axis=1)


FLAG_COMBOS = list(itertools.product([False, True], repeat=3))  # endpoint, bezier, cyclic


@pytest.mark.parametrize("primitive", PRIMITIVES)
def test_nurbs_sampling_matches_blender(empty_scene, primitive):
    """Random control points and weights, every flag combination, several orders."""
    rng = np.random.default_rng(PRIMITIVES.index(primitive))
    obj = add_primitive(primitive)
    spline = obj.data.splines[0]
    cu, cv = spline.point_count_u, spline.point_count_v
    co = np.empty(cu * cv * 4)
    spline.points.foreach_get("co", co)
    base = co.reshape(cv, cu, 4).transpose(1, 0, 2)
    compared = refused = 0
    for k, (flags_u, flags_v) in enumerate(itertools.product(FLAG_COMBOS, FLAG_COMBOS)):
        order_u = (2, 3, 4)[k % 3] if cu >= 4 else 2
        order_v = (3, 2, 4)[k % 3] if cv >= 4 else 2
        spline.use_endpoint_u, spline.use_bezier_u, spline.use_cyclic_u = flags_u
        spline.use_endpoint_v, spline.use_bezier_v, spline.use_cyclic_v = flags_v
        spline.order_u, spline.order_v = order_u, order_v
        spline.resolution_u, spline.resolution_v = 3, 2
        net = base.copy()
        net[..., :3] += rng.normal(scale=0.2, size=net[..., :3].shape)
        net[..., 3] = rng.uniform(0.5, 2.0, size=net.shape[:2])
        spline.points.foreach_set("co", net.transpose(1, 0, 2).ravel())
        obj.data.update_tag()
        blender = evaluated_vertices(obj)
        params = nurbs_params(obj)
        try:
            surf = sf.make_surface("nurbs", **params)
        except MorphError:
            assert len(blender) == 0, f"we refuse {flags_u, flags_v} but Blender draws it"
            refused += 1
            continue
        nu, nv = cu * 3, cv * 2
        assert blender.shape == (nu * nv, 3)
        u = blender_parameters(*surf.u_range, nu, spline.use_cyclic_u)
        v = blender_parameters(*surf.v_range, nv, spline.use_cyclic_v)
        ours = surf.evaluate(u[:, None], v[None, :]).reshape(-1, 3)
        assert np.abs(ours - blender).max() < 2e-5, (flags_u, flags_v, order_u, order_v)
        compared += 1
    assert compared >= 16


def test_operator_reproduces_blenders_nurbs_sphere(empty_scene):
    """m x n chosen as Blender's own sample counts: the same vertices (an end-to-end check)."""
    sphere = add_primitive("sphere")
    spline = sphere.data.splines[0]
    spline.resolution_u, spline.resolution_v = 3, 2
    sphere.data.update_tag()
    reference = evaluated_vertices(sphere)
    nu = spline.point_count_u * 3   # open u: samples include both ends -> m = nu - 1
    nv = spline.point_count_v * 2   # cyclic v: nv distinct samples -> n = nv (seam repeated)
    result = getattr(bpy.ops.intrinsic_morph, OP)(
        source_kind="NURBS", source_object=sphere.name, target_kind="ELLIPSOID",
        m=nu - 1, n=nv, gap=0.0, pole_offset=0.0)
    assert result == {"FINISHED"}
    source = bpy.data.objects["Source"]
    verts, _, _ = mesh_arrays(source)
    assert nearest(verts, reference).max() < 2e-5
    assert nearest(reference, verts).max() < 2e-5
    # Blender's NURBS sphere primitive has radius 1: a check of the rational weights too
    assert np.abs(np.linalg.norm(verts, axis=1) - 1.0).max() < 1e-5


def test_make_compatible_pair_builds_matching_grids(empty_scene):
    bpy.ops.mesh.primitive_cube_add(location=(0, 0, 5))
    cube = bpy.context.object
    cube_before = (tuple(cube.location), len(cube.data.vertices), cube.data.name)
    collection = bpy.data.collections.new("Pairs")
    empty_scene.collection.children.link(collection)
    layer = bpy.context.view_layer.layer_collection.children["Pairs"]
    bpy.context.view_layer.active_layer_collection = layer

    result = getattr(bpy.ops.intrinsic_morph, OP)(
        source_kind="CYLINDER", source_radius=0.8, source_height=2.0,
        target_kind="TORUS", target_major_radius=1.5, target_minor_radius=0.4,
        m=12, n=6, source_name="Can", target_name="Ring")
    assert result == {"FINISHED"}
    can, ring = bpy.data.objects["Can"], bpy.data.objects["Ring"]
    assert set(collection.objects) == {can, ring}
    assert bpy.context.view_layer.objects.active == ring
    v0, loops0, sizes0 = mesh_arrays(can)
    v1, loops1, sizes1 = mesh_arrays(ring)
    # u closed in both: welded; v closed only in the torus: a duplicated seam line in both
    assert len(v0) == len(v1) == 12 * 7
    assert np.array_equal(loops0, loops1) and np.all(sizes0 == 4) and len(sizes0) == 12 * 6
    assert np.abs(np.hypot(v0[:, 0], v0[:, 1]) - 0.8).max() < 1e-6
    d = np.hypot(np.hypot(v1[:, 0], v1[:, 1]) - 1.5, v1[:, 2]) - 0.4
    assert np.abs(d).max() < 1e-6
    grid = v1.reshape(12, 7, 3)
    assert np.array_equal(grid[:, 0], grid[:, -1])  # the torus's v seam, duplicated
    # nothing else changed
    assert (tuple(cube.location), len(cube.data.vertices), cube.data.name) == cube_before
    assert len(bpy.data.objects) == 3 and len(bpy.data.meshes) == 3


def test_shift_and_flip_controls_renumber_the_target(empty_scene):
    op = getattr(bpy.ops.intrinsic_morph, OP)
    common = dict(source_kind="ELLIPSOID", target_kind="TORUS", m=10, n=8, gap=0.0)
    op(**common, target_name="Plain")
    op(**common, target_name="Shifted", shift_u=3, shift_v=2, flip_v=True)
    plain, _, _ = mesh_arrays(bpy.data.objects["Plain"])
    shifted, loops, _ = mesh_arrays(bpy.data.objects["Shifted"])
    assert not np.allclose(plain, shifted)
    assert np.array_equal(np.unique(plain, axis=0), np.unique(shifted, axis=0))
    # the same as the core's flip then shift of the duplicated-seam grid, welded along u
    grid = sf.sample_surface("torus", 10, 8, major_radius=1.0, minor_radius=0.35)
    expected = sf.shift_grid(sf.flip_grid(grid, 1), 3, 2)[:-1].reshape(-1, 3)
    assert np.abs(shifted - expected).max() < 1e-6
    assert np.array_equal(loops, mesh_arrays(bpy.data.objects["Plain"])[1])


@pytest.mark.parametrize("props,message", [
    (dict(source_kind="CYLINDER", source_radius=0.0), "radius must be positive"),
    (dict(target_kind="TORUS", target_major_radius=0.3, target_minor_radius=0.5),
     "must be smaller than major_radius"),
    (dict(target_kind="GOURD", shift_v=1), "Shift V: the target is open along v"),
    (dict(source_kind="REVOLUTION", source_object=""), "choose a curve object"),
    (dict(target_kind="NURBS", target_object="Cube"), "choose a NURBS surface object"),
])
def test_bad_input_reports_and_changes_nothing(empty_scene, props, message):
    bpy.ops.mesh.primitive_cube_add()
    counts = (len(bpy.data.objects), len(bpy.data.meshes))
    with pytest.raises(RuntimeError, match=message):
        getattr(bpy.ops.intrinsic_morph, OP)(**props)
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == counts


def test_curve_objects_as_profile_and_rulings(empty_scene):
    # a poly profile in the xz plane: (r, z) = (x, z)
    profile = np.array([[0.0, 0, -1], [0.6, 0, -0.8], [0.9, 0, 0.0], [0.5, 0, 0.7], [0.0, 0, 1]])
    curve = bpy.data.curves.new("Profile", "CURVE")
    curve.dimensions = "3D"
    spline = curve.splines.new("POLY")
    spline.points.add(len(profile) - 1)
    spline.points.foreach_set("co", np.c_[profile, np.ones(len(profile))].ravel())
    prof_obj = bpy.data.objects.new("Profile", curve)
    empty_scene.collection.objects.link(prof_obj)
    bpy.ops.curve.primitive_bezier_circle_add(radius=1.0)
    circle_lo = bpy.context.object
    bpy.ops.curve.primitive_bezier_circle_add(radius=0.5, location=(0.0, 0.0, 2.0))
    circle_hi = bpy.context.object  # rulings are read in world coordinates
    result = getattr(bpy.ops.intrinsic_morph, OP)(
        source_kind="REVOLUTION", source_object="Profile",
        target_kind="RULED", target_object=circle_lo.name, target_object2=circle_hi.name,
        m=16, n=8, spacing="arc_length")
    assert result == {"FINISHED"}
    src, loops0, _ = mesh_arrays(bpy.data.objects["Source"])
    tgt, loops1, _ = mesh_arrays(bpy.data.objects["Target"])
    assert np.array_equal(loops0, loops1)
    rz = np.c_[np.hypot(src[:, 0], src[:, 1]), src[:, 2]]
    seg_a, seg_b = profile[:-1][:, [0, 2]], profile[1:][:, [0, 2]]
    ab = seg_b - seg_a
    t = np.clip(((rz[:, None] - seg_a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    dist = np.linalg.norm(rz[:, None] - (seg_a + t[..., None] * ab), axis=-1).min(1)
    assert dist.max() < 1e-6
    # the rulings run from the lower circle (z = 0) to the upper one (z = 2)
    grid = tgt.reshape(16, 9, 3)
    assert np.allclose(grid[:, 0, 2], 0.0, atol=1e-6) and np.allclose(grid[:, -1, 2], 2.0)


def test_operator_is_undoable_and_registers_a_menu_entry(empty_scene, addon_operators):
    assert OP in addon_operators
    cls = bpy.types.INTRINSIC_MORPH_OT_make_compatible_pair
    assert {"REGISTER", "UNDO"} <= set(cls.bl_options)
    assert any(getattr(f, "__name__", "") == "_menu_entry"
               for f in bpy.types.VIEW3D_MT_mesh_add._dyn_ui_initialize())


def test_default_pair_is_the_gourd_and_the_tyre(empty_scene):
    """Colour plate 19.6.1: the gourd (poles, u closed) and the tyre (u and v closed)."""
    op = getattr(bpy.ops.intrinsic_morph, OP)
    assert op(m=24, n=16, gap=0.0) == {"FINISHED"}
    src, loops0, _ = mesh_arrays(bpy.data.objects["Source"])
    tgt, loops1, _ = mesh_arrays(bpy.data.objects["Target"])
    assert np.array_equal(loops0, loops1) and len(src) == 24 * 17  # u welded, v duplicated
    expected0 = sf.sample_surface("revolution", 24, 16, profile=sf.gourd_profile(),
                                  pole_offset=0.01)[:-1]  # the operator's default
    expected1 = sf.sample_surface("revolution", 24, 16, profile=sf.tyre_profile(
        major_radius=1.0, minor_radius=0.35), closed=True)[:-1]
    assert np.abs(src - expected0.reshape(-1, 3)).max() < 1e-6
    assert np.abs(tgt - expected1.reshape(-1, 3)).max() < 1e-6
    assert op(m=24, n=16, weld=False, source_name="Open") == {"FINISHED"}
    assert len(bpy.data.objects["Open"].data.vertices) == 25 * 17


def test_the_pair_bakes_into_a_crack_free_morph(empty_scene):
    """End to end: Make Compatible Pair, then the add-on's MSI bake on the two meshes."""
    assert getattr(bpy.ops.intrinsic_morph, OP)(m=16, n=12, gap=0.0) == {"FINISHED"}
    source, target = bpy.data.objects["Source"], bpy.data.objects["Target"]
    result = bpy.ops.intrinsic_morph.bake(method="MSI", count=3, frame_start=1, frame_end=5,
                                          output="SHAPE_KEYS")
    assert result == {"FINISHED"}
    keys = source.data.shape_keys.key_blocks
    target_co, _, _ = mesh_arrays(target)
    final = np.empty(len(target_co) * 3, dtype=np.float32)
    keys["Morph Target"].points.foreach_get("co", final)
    assert np.abs(final.reshape(-1, 3) - target_co).max() < 1e-4
    for name in ("Morph 01", "Morph 02", "Morph 03"):
        co = np.empty(len(target_co) * 3, dtype=np.float32)
        keys[name].points.foreach_get("co", co)
        grid = co.reshape(16, 13, 3)  # u welded: the seam is shared, v is open
        assert np.isfinite(grid).all() and np.ptp(grid.reshape(-1, 3), axis=0).min() > 0.3


def test_a_2d_curve_is_read_as_an_r_z_profile(empty_scene):
    rz = np.array([[0.0, -1.0], [0.8, -0.5], [0.6, 0.5], [0.0, 1.0]])
    curve = bpy.data.curves.new("Drawn", "CURVE")
    curve.dimensions = "2D"
    spline = curve.splines.new("POLY")
    spline.points.add(len(rz) - 1)
    spline.points.foreach_set("co", np.c_[rz, np.zeros(len(rz)), np.ones(len(rz))].ravel())
    obj = bpy.data.objects.new("Drawn", curve)
    obj.location = (4.0, 0.0, 0.0)  # where it is drawn does not matter for a 2-D profile
    empty_scene.collection.objects.link(obj)
    op = getattr(bpy.ops.intrinsic_morph, OP)
    assert op(source_kind="REVOLUTION", source_object="Drawn", m=8, n=6,
              pole_offset=0.0) == {"FINISHED"}
    verts, _, _ = mesh_arrays(bpy.data.objects["Source"])
    expected = sf.sample_surface("revolution", 8, 6, profile=rz)[:-1].reshape(-1, 3)
    assert np.abs(verts - expected).max() < 1e-6


def test_shift_grid_start_renumbers_an_existing_grid(empty_scene):
    op = getattr(bpy.ops.intrinsic_morph, OP)
    op(source_kind="TORUS", target_kind="TORUS", m=10, n=8, target_name="Later", gap=0.0)
    op(source_kind="TORUS", target_kind="TORUS", m=10, n=8, target_name="AtOnce", gap=0.0,
       shift_u=3, shift_v=-2, flip_u=True)
    later = bpy.data.objects["Later"]
    bpy.context.view_layer.objects.active = later
    result = bpy.ops.intrinsic_morph.shift_grid_start(shift_u=3, shift_v=-2, flip_u=True)
    assert result == {"FINISHED"}
    a, loops_a, _ = mesh_arrays(later)
    b, loops_b, _ = mesh_arrays(bpy.data.objects["AtOnce"])
    assert np.abs(a - b).max() < 1e-6 and np.array_equal(loops_a, loops_b)
    # refused on open directions and on objects that are not our grids
    op(source_kind="GOURD", target_kind="CYLINDER", m=10, n=8, target_name="Can", gap=0.0)
    bpy.context.view_layer.objects.active = bpy.data.objects["Can"]
    with pytest.raises(RuntimeError, match="dv=1 but direction v is open"):
        bpy.ops.intrinsic_morph.shift_grid_start(shift_v=1)
    bpy.ops.mesh.primitive_cube_add()
    assert not bpy.ops.intrinsic_morph.shift_grid_start.poll()
