"""Operator "Make compatible pair": two surfaces sampled on matching grids (section 19.1).

The user picks a surface type and its parameters for the source and for the target (or a
curve object as profile / rulings, or a NURBS surface object), the grid size m x n and the
spacing. The operator samples both with ``core.surfaces.sample_surface`` and writes two quad
grid meshes with identical topology. Shift and flip of the target's grid (the redo panel)
let the user try several correspondences and keep the best one, as 19.1 suggests.

Seams: a direction closed in both surfaces is welded into shared vertices (the grid wraps);
a direction closed in only one of them keeps a duplicated seam line in both meshes, so the
two meshes still have the same vertices and faces.
"""

import bpy
import numpy as np
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    StringProperty,
)

from ..core import surfaces as sf
from ..core.errors import MorphError

SURFACE_ITEMS = (
    ("CYLINDER", "Cylinder", "Cylinder around z (radius, height, caps)"),
    ("CONE", "Cone", "Cone around z, apex up (radius, height, caps)"),
    ("PYRAMID", "Pyramid", "Regular pyramid (radius of the base, height, sides, caps)"),
    ("BOX", "Box", "Box surface centred at the origin (size)"),
    ("ELLIPSOID", "Ellipsoid", "Ellipsoid with semi-axes a, b, c"),
    ("TORUS", "Torus", "Torus around z (major and minor radius)"),
    ("HYPERBOLIC_PARABOLOID", "Hyperbolic Paraboloid", "z = (x/a)^2 - (y/b)^2 over size"),
    ("GOURD", "Gourd", "Surface of revolution of the gourd profile (colour plate 19.6.1)"),
    ("TYRE", "Tyre", "Grooved ring surface (colour plate 19.6.1): tyre profile revolved"),
    ("REVOLUTION", "Revolve Curve", "Surface of revolution about world z of a 3-D curve, or "
                                    "of a 2-D curve drawn as (r, z) in its x, y plane"),
    ("RULED", "Ruled (Two Curves)", "Ruled surface between two curve objects"),
    ("NURBS", "NURBS Surface Object", "A NURBS surface object, evaluated as Blender does"),
)

SPACING_ITEMS = (
    ("uniform", "Uniform", "Equal steps of the surface parameters"),
    ("arc_length", "Arc Length", "Equal steps of arc length along each direction"),
)


def _side_properties(prefix, kind, label):
    """Annotations for one side (source or target) of the pair."""
    return {
        f"{prefix}_kind": EnumProperty(name=f"{label} Type", items=SURFACE_ITEMS, default=kind),
        f"{prefix}_name": StringProperty(name=f"{label} Name", default=label),
        f"{prefix}_radius": FloatProperty(name="Radius", default=1.0, min=0.0, soft_min=0.01),
        f"{prefix}_height": FloatProperty(name="Height", default=2.0, min=0.0, soft_min=0.01),
        f"{prefix}_caps": BoolProperty(name="Caps", default=False,
                                       description="Close the ends with disks"),
        f"{prefix}_sides": IntProperty(name="Sides", default=4, min=3, max=64),
        f"{prefix}_size": FloatVectorProperty(name="Size", default=(2.0, 2.0, 2.0), min=0.0,
                                              size=3, subtype="XYZ"),
        f"{prefix}_axes": FloatVectorProperty(name="Semi-axes", default=(1.0, 1.0, 1.0),
                                              min=0.0, size=3, subtype="XYZ"),
        f"{prefix}_major_radius": FloatProperty(name="Major Radius", default=1.0, min=0.0),
        f"{prefix}_minor_radius": FloatProperty(name="Minor Radius", default=0.35, min=0.0),
        f"{prefix}_object": StringProperty(
            name="Object", description="Curve (profile, first ruling) or NURBS surface object"),
        f"{prefix}_object2": StringProperty(name="Second Curve",
                                            description="Second curve of a ruled surface"),
    }


# ----------------------------------------------------------------------------- reading objects


def _curve_points(name, what, *, profile=False):
    """Evaluated points of a one-spline curve object in world coordinates, and its cyclic flag.

    World coordinates, because where the curves are matters: the z axis of a revolution, the
    relative placement of two rulings. A 2-D curve read as a ``profile`` is a drawing of
    (r, z) in its own x, y plane: it gives (k, 2) local points.
    """
    obj = bpy.data.objects.get(name) if name else None
    if obj is None or obj.type != "CURVE":
        raise MorphError(f"{what}: choose a curve object (got {name or 'nothing'!r})")
    if len(obj.data.splines) != 1:
        raise MorphError(f"{what}: curve {obj.name!r} must have exactly one spline, "
                         f"it has {len(obj.data.splines)}")
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    if evaluated.data.bevel_depth or evaluated.data.extrude or evaluated.data.bevel_object:
        raise MorphError(f"{what}: curve {obj.name!r} is bevelled or extruded; "
                         "use a plain curve as profile or ruling")
    mesh = evaluated.to_mesh()
    try:
        co = np.empty(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", co)
    finally:
        evaluated.to_mesh_clear()
    if profile and obj.data.dimensions == "2D":
        return co.reshape(-1, 3)[:, :2].copy(), bool(obj.data.splines[0].use_cyclic_u)
    matrix = np.array(obj.matrix_world)
    points = co.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]
    if len(points) < 2:
        raise MorphError(f"{what}: curve {obj.name!r} evaluates to fewer than 2 points")
    return points, bool(obj.data.splines[0].use_cyclic_u)


def nurbs_object_params(name, what="NURBS surface"):
    """``sample_surface("nurbs", ...)`` parameters of a NURBS surface object.

    Local coordinates: the surface's own shape, placed like the analytic kinds (the new mesh
    goes to the 3D cursor).
    """
    obj = bpy.data.objects.get(name) if name else None
    if obj is None or obj.type != "SURFACE":
        raise MorphError(f"{what}: choose a NURBS surface object (got {name or 'nothing'!r})")
    splines = obj.data.splines
    if len(splines) != 1:
        raise MorphError(f"{what}: surface {obj.name!r} must have exactly one spline, "
                         f"it has {len(splines)}")
    spline = splines[0]
    cu, cv = spline.point_count_u, spline.point_count_v
    if cv < 2:
        raise MorphError(f"{what}: {obj.name!r} is a curve (one row of points), not a surface")
    co = np.empty(cu * cv * 4)
    spline.points.foreach_get("co", co)
    net = co.reshape(cv, cu, 4).transpose(1, 0, 2)  # Blender stores u fastest
    return dict(points=net[..., :3].copy(), weights=net[..., 3].copy(),
                order_u=spline.order_u, order_v=spline.order_v,
                endpoint_u=spline.use_endpoint_u, endpoint_v=spline.use_endpoint_v,
                bezier_u=spline.use_bezier_u, bezier_v=spline.use_bezier_v,
                cyclic_u=spline.use_cyclic_u, cyclic_v=spline.use_cyclic_v)


def surface_spec(op, prefix, label):
    """(kind, params) for ``sample_surface`` from one side's properties. Raises MorphError."""
    get = lambda key: getattr(op, f"{prefix}_{key}")  # noqa: E731
    kind = get("kind")
    if kind == "CYLINDER":
        return "cylinder", dict(radius=get("radius"), height=get("height"), caps=get("caps"))
    if kind == "CONE":
        return "cone", dict(radius=get("radius"), height=get("height"), caps=get("caps"))
    if kind == "PYRAMID":
        return "pyramid", dict(radius=get("radius"), height=get("height"), sides=get("sides"),
                               caps=get("caps"))
    if kind == "BOX":
        return "box", dict(size=tuple(get("size")))
    if kind == "ELLIPSOID":
        a, b, c = get("axes")
        return "ellipsoid", dict(a=a, b=b, c=c)
    if kind == "TORUS":
        return "torus", dict(major_radius=get("major_radius"), minor_radius=get("minor_radius"))
    if kind == "HYPERBOLIC_PARABOLOID":
        a, b, _ = get("axes")
        x, y, _ = get("size")
        return "hyperbolic_paraboloid", dict(a=a, b=b, size=(x, y))
    if kind == "GOURD":
        return "revolution", dict(profile=sf.gourd_profile(height=get("height")))
    if kind == "TYRE":
        return "revolution", dict(profile=sf.tyre_profile(
            major_radius=get("major_radius"), minor_radius=get("minor_radius")), closed=True)
    if kind == "REVOLUTION":
        points, cyclic = _curve_points(get("object"), f"{label} profile", profile=True)
        return "revolution", dict(profile=points, closed=cyclic)
    if kind == "RULED":
        c0, cyc0 = _curve_points(get("object"), f"{label} first ruling curve")
        c1, cyc1 = _curve_points(get("object2"), f"{label} second ruling curve")
        if cyc0 != cyc1:
            raise MorphError(f"{label}: both ruling curves must be cyclic, or neither")
        # point counts may differ: each curve is parametrized over [0, 1] by its point index
        return "ruled", dict(curve0=c0, curve1=c1, closed=cyc0)
    if kind == "NURBS":
        return "nurbs", nurbs_object_params(get("object"), f"{label} NURBS surface")
    raise MorphError(f"{label}: unknown surface type {kind!r}")


# ----------------------------------------------------------------------------- building meshes


def compatible_grids(spec0, spec1, m, n, spacing, shift=(0, 0), flip=(False, False),
                     pole_offset=0.0):
    """Both grids with duplicated seams, the target shifted and flipped, and the weld flags.

    A direction is welded where both surfaces close. Raises MorphError (nothing created yet).
    """
    closed0 = sf.closed_directions(spec0[0], **spec0[1])
    closed1 = sf.closed_directions(spec1[0], **spec1[1])
    grid0 = sf.sample_surface(spec0[0], m, n, spacing=spacing, pole_offset=pole_offset,
                              **spec0[1])
    grid1 = sf.sample_surface(spec1[0], m, n, spacing=spacing, pole_offset=pole_offset,
                              **spec1[1])
    for axis, name in ((0, "U"), (1, "V")):
        if flip[axis]:
            grid1 = sf.flip_grid(grid1, axis)
        if shift[axis] and not closed1[axis]:
            raise MorphError(f"Shift {name}: the target is open along {name.lower()}, "
                             "only closed directions can shift their start vertex")
    grid1 = sf.shift_grid(grid1, shift[0] if closed1[0] else 0, shift[1] if closed1[1] else 0)
    weld = (closed0[0] and closed1[0], closed0[1] and closed1[1])
    return grid0, grid1, weld


def new_grid_object(context, name, verts, faces, grid_size, weld, location):
    """A mesh object with these vertices and quads, linked to the active collection."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(verts))
    mesh.vertices.foreach_set("co", verts.astype(np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 4, dtype=np.int32))
    mesh.update(calc_edges=True)
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    # What the grid is, for scripts and for trying other correspondences later.
    obj["intrinsic_morph_grid"] = grid_size
    obj["intrinsic_morph_weld"] = tuple(int(w) for w in weld)
    context.collection.objects.link(obj)
    return obj


class INTRINSIC_MORPH_OT_make_compatible_pair(bpy.types.Operator):
    """Sample two surfaces on the same m x n grid: meshes with identical topology to blend"""

    bl_idname = "intrinsic_morph.make_compatible_pair"
    bl_label = "Make Compatible Pair"
    bl_options = {"REGISTER", "UNDO"}

    __annotations__ = {
        **_side_properties("source", "GOURD", "Source"),
        **_side_properties("target", "TYRE", "Target"),
        "m": IntProperty(name="M (u)", default=32, min=2, max=1024,
                         description="Grid intervals along u (around closed surfaces)"),
        "n": IntProperty(name="N (v)", default=24, min=2, max=1024,
                         description="Grid intervals along v"),
        "spacing": EnumProperty(name="Spacing", items=SPACING_ITEMS, default="uniform"),
        "shift_u": IntProperty(name="Shift U", default=0,
                               description="Move the target's start vertex along u (closed u)"),
        "shift_v": IntProperty(name="Shift V", default=0,
                               description="Move the target's start vertex along v (closed v)"),
        "flip_u": BoolProperty(name="Flip U", default=False,
                               description="Reverse the target's u direction"),
        "flip_v": BoolProperty(name="Flip V", default=False,
                               description="Reverse the target's v direction"),
        "weld": BoolProperty(name="Weld Common Seams", default=True,
                             description="Join seams closed in both surfaces into shared "
                                         "vertices; off keeps duplicated seam lines (open "
                                         "grids of (m+1) x (n+1) vertices)"),
        "pole_offset": FloatProperty(
            name="Pole Offset", default=0.01, min=0.0, max=0.49, precision=3,
            description="Move grid lines that collapse to a pole this fraction of a step "
                        "inwards (a tiny ring instead of coincident vertices, which the mesh "
                        "blending cannot place); 0 keeps exact poles"),
        "gap": FloatProperty(name="Gap", default=3.0, unit="LENGTH",
                             description="Target placed this far along x from the source"),
    }

    def execute(self, context):
        try:
            spec0 = surface_spec(self, "source", "Source")
            spec1 = surface_spec(self, "target", "Target")
            grid0, grid1, weld = compatible_grids(
                spec0, spec1, self.m, self.n, self.spacing,
                shift=(self.shift_u, self.shift_v), flip=(self.flip_u, self.flip_v),
                pole_offset=self.pole_offset)
            weld = weld if self.weld else (False, False)
            mesh0 = sf.grid_mesh(grid0, weld=weld)
            mesh1 = sf.grid_mesh(grid1, weld=weld)
        except MorphError as err:  # nothing has been created yet
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        origin = np.array(context.scene.cursor.location)
        size = (self.m, self.n)
        source = new_grid_object(context, self.source_name or "Source", *mesh0, size, weld,
                                 origin)
        target = new_grid_object(context, self.target_name or "Target", *mesh1, size, weld,
                                 origin + np.array([self.gap, 0.0, 0.0]))
        for obj in context.view_layer.objects:
            obj.select_set(False)
        source.select_set(True)
        target.select_set(True)
        context.view_layer.objects.active = target
        welded = ", ".join(d for d, w in zip("uv", weld) if w) or "none"
        self.report({"INFO"}, f"{source.name} and {target.name}: {len(source.data.vertices)} "
                              f"vertices each, welded seams: {welded}")
        return {"FINISHED"}

    def draw(self, context):
        layout = self.layout
        for prefix, label in (("source", "Source"), ("target", "Target")):
            box = layout.box()
            box.label(text=label)
            self._draw_side(box, prefix)
        col = layout.column(align=True)
        col.prop(self, "m")
        col.prop(self, "n")
        layout.prop(self, "spacing")
        layout.prop(self, "weld")
        layout.prop(self, "pole_offset")
        box = layout.box()
        box.label(text="Correspondence (target)")
        row = box.row(align=True)
        row.prop(self, "shift_u")
        row.prop(self, "shift_v")
        row = box.row(align=True)
        row.prop(self, "flip_u", toggle=True)
        row.prop(self, "flip_v", toggle=True)
        layout.prop(self, "gap")

    def _draw_side(self, layout, prefix):
        kind = getattr(self, f"{prefix}_kind")
        layout.prop(self, f"{prefix}_kind", text="")
        layout.prop(self, f"{prefix}_name", text="Name")
        fields = {
            "CYLINDER": ("radius", "height", "caps"), "CONE": ("radius", "height", "caps"),
            "PYRAMID": ("radius", "height", "sides", "caps"), "BOX": ("size",),
            "ELLIPSOID": ("axes",), "TORUS": ("major_radius", "minor_radius"),
            "HYPERBOLIC_PARABOLOID": ("axes", "size"), "GOURD": ("height",),
            "TYRE": ("major_radius", "minor_radius"),
        }.get(kind, ())
        for field in fields:
            layout.prop(self, f"{prefix}_{field}")
        if kind in ("REVOLUTION", "RULED", "NURBS"):
            layout.prop_search(self, f"{prefix}_object", bpy.data, "objects")
        if kind == "RULED":
            layout.prop_search(self, f"{prefix}_object2", bpy.data, "objects")


class INTRINSIC_MORPH_OT_shift_grid_start(bpy.types.Operator):
    """Renumber the active grid mesh made by Make Compatible Pair: shift its start vertex
    along closed directions and flip directions (the correspondence with the other key)"""

    bl_idname = "intrinsic_morph.shift_grid_start"
    bl_label = "Shift Grid Start"
    bl_options = {"REGISTER", "UNDO"}

    __annotations__ = {
        "shift_u": IntProperty(name="Shift U", default=0),
        "shift_v": IntProperty(name="Shift V", default=0),
        "flip_u": BoolProperty(name="Flip U", default=False),
        "flip_v": BoolProperty(name="Flip V", default=False),
    }

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != "MESH" or "intrinsic_morph_grid" not in obj:
            cls.poll_message_set("The active object must be a grid made by Make Compatible Pair")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        mesh = obj.data
        try:
            if mesh.shape_keys is not None:
                raise MorphError(f"{obj.name!r} has shape keys (a baked morph); renumbering "
                                 "its vertices would scramble them: clear the morph first")
            m, n = (int(x) for x in obj["intrinsic_morph_grid"])
            weld = tuple(bool(w) for w in obj.get("intrinsic_morph_weld", (0, 0)))
            rows, cols = m + (0 if weld[0] else 1), n + (0 if weld[1] else 1)
            if len(mesh.vertices) != rows * cols:
                raise MorphError(f"{obj.name!r} has {len(mesh.vertices)} vertices, not the "
                                 f"{rows} x {cols} of its grid: was it edited?")
            co = np.empty(rows * cols * 3)
            mesh.vertices.foreach_get("co", co)
            grid = co.reshape(rows, cols, 3)
            for axis, flip in enumerate((self.flip_u, self.flip_v)):
                if flip:
                    grid = sf.flip_grid(grid, axis, cyclic=weld)
            grid = sf.shift_grid(grid, self.shift_u, self.shift_v, cyclic=weld)
        except MorphError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        mesh.vertices.foreach_set("co", grid.astype(np.float32).ravel())
        mesh.update()
        return {"FINISHED"}


def _menu_entry(self, context):
    self.layout.operator(INTRINSIC_MORPH_OT_make_compatible_pair.bl_idname,
                         text="Compatible Surface Pair", icon="MOD_UVPROJECT")


classes = (INTRINSIC_MORPH_OT_make_compatible_pair, INTRINSIC_MORPH_OT_shift_grid_start)


def register():
    bpy.types.VIEW3D_MT_mesh_add.append(_menu_entry)


def unregister():
    bpy.types.VIEW3D_MT_mesh_add.remove(_menu_entry)
