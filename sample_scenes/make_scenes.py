"""Regenerate the sample scenes: one small .blend per morph the add-on is meant for.

Each scene has two objects named ``Source`` and ``Target`` (the target active and both
selected, ready for Bake) and a text datablock ``README`` that says what the scene shows.

Run either way (both write ``sample_scenes/<name>.blend``)::

    python sample_scenes/make_scenes.py [NAME ...]          # a Python with the bpy module
    blender -b --factory-startup --python sample_scenes/make_scenes.py -- [NAME ...]

Write them with the oldest Blender we support (the 4.2 bpy venv:
``~/.cache/intrinsic-morph/venvs/bpy-4.2.23/bin/python``): Blender 5.0 saves a newer file
format that 4.2 and 4.3 cannot read, while every newer Blender reads 4.2's files.

The builders (``SCENES``) are also imported by the tests to build a scene in memory.
"""

import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)


# --------------------------------------------------------------------------- helpers

def grid_faces(rows, cols):
    """Quads of a rows x cols vertex grid (row-major vertex order) as an (F, 4) array."""
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (i * cols + j).ravel()
    return np.stack([a, a + cols, a + cols + 1, a + 1], axis=1)


def mesh_object(bpy, name, vertices, faces=(), edges=()):
    """A new mesh object linked to the scene collection."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(vertices, float).tolist(), [list(map(int, e)) for e in edges],
                     [list(map(int, f)) for f in faces])
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def finish(bpy, source, target, text, frame_end=25):
    """Select both, make the target active, write the README text, set the frame range."""
    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    source.select_set(True)
    target.select_set(True)
    bpy.context.view_layer.objects.active = target
    readme = bpy.data.texts.get("README") or bpy.data.texts.new("README")
    readme.clear()
    readme.write(text.strip() + "\n")
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frame_end
    bpy.context.view_layer.update()  # matrix_world follows the locations set above
    return source, target


def _material(bpy, name, color):
    material = bpy.data.materials.new(name)
    material.diffuse_color = (*color, 1.0)
    return material


# --------------------------------------------------------------------------- scenes

def bar_vertices(length=4.0, width=0.4, segments=24):
    """A square bar along x: rings of 4 vertices, (segments + 1) rings."""
    x = np.linspace(0.0, length, segments + 1)
    h = width / 2
    ring = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])  # (y, z)
    xs = np.repeat(x, 4)
    yz = np.tile(ring, (segments + 1, 1))
    return np.column_stack([xs, yz])


def bar_faces(segments=24):
    """Side quads of the bar plus the two end caps."""
    ring = np.arange(segments)[:, None] * 4
    k = np.arange(4)[None, :]
    a, b = ring + k, ring + (k + 1) % 4
    sides = np.stack([a, b, b + 4, a + 4], axis=-1).reshape(-1, 4)
    caps = np.array([[3, 2, 1, 0], [segments * 4 + 0, segments * 4 + 1, segments * 4 + 2,
                                    segments * 4 + 3]])
    return np.vstack([sides, caps])


def bend(vertices, angle):
    """Bend a bar lying along x by ``angle`` about an axis parallel to y (arc length kept)."""
    length = vertices[:, 0].max()
    radius = length / angle
    a = vertices[:, 0] / radius
    r = radius - vertices[:, 2]
    return np.column_stack([r * np.sin(a), vertices[:, 1], radius - r * np.cos(a)])


def bending_bar(bpy, segments=24):
    """A straight bar and a copy bent 180 degrees: straight lines shrink the middle."""
    v = bar_vertices(segments=segments)
    faces = bar_faces(segments)
    source = mesh_object(bpy, "Source", v, faces)
    target = mesh_object(bpy, "Target", bend(v, math.pi), faces)
    target.location = (0.0, 2.0, 0.0)
    mat = _material(bpy, "Bar", (0.8, 0.45, 0.2))
    source.data.materials.append(mat)
    target.data.materials.append(mat)
    return finish(bpy, source, target, """
Bending bar: a subdivided square bar (Source) and a copy bent 180 degrees (Target, moved
2 units along y: baking works in world space). Straight-line in-betweens cut the corner and
shrink the bar; the intrinsic (MSI) bake keeps its length and thickness.
""")


def plane_flip(bpy, cells=8):
    """A grid plane and the same plane turned over (a 180 degree turn in the target's transform)."""
    s = np.linspace(-1.0, 1.0, cells + 1)
    x, y = np.meshgrid(s, s, indexing="ij")
    v = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    faces = grid_faces(cells + 1, cells + 1)
    source = mesh_object(bpy, "Source", v, faces)
    target = mesh_object(bpy, "Target", v, faces)
    target.location = (3.0, 0.0, 0.0)
    target.rotation_euler = (0.0, math.pi, 0.0)
    return finish(bpy, source, target, """
Plane flipped over: a grid plane (Source) and the same plane turned upside down by the
Target's object rotation (180 degrees about y) and moved 3 units along x. Straight lines
squash the plane flat to a line half way; the intrinsic bake turns it over rigidly.
""")


def _horse_outline(legs):
    """A horse-like closed silhouette (x forward, y up); ``legs`` = 4 swing angles (radians)."""
    body = [(-1.2, 0.0), (-1.3, 0.5), (-0.6, 0.7), (0.4, 0.7), (0.9, 1.2), (1.4, 1.3),
            (1.6, 1.0), (1.2, 0.9), (0.9, 0.5), (0.9, 0.0)]
    hips = [(0.7, 0.0), (0.4, 0.0), (-0.7, 0.0), (-1.0, 0.0)]  # front to back, at belly line
    points = list(body)  # rump -> over the back -> head -> chest
    leg_length, hoof = 1.0, 0.12
    for (hx, hy), swing in zip(hips, legs):
        ca, sa = math.cos(swing), math.sin(swing)
        down = np.array([sa, -ca])  # leg direction
        side = np.array([-ca, -sa]) * hoof  # towards the back of the horse
        top = np.array([hx, hy])
        foot = top + leg_length * down
        points += [tuple(top), tuple(foot), tuple(foot + side), tuple(top + side)]
    return np.array(points)


def horse(bpy):
    """A running figure as a closed planar polygon: the chapter's horse, two strides."""
    p0 = _horse_outline([0.5, 0.1, -0.2, -0.6])
    p1 = _horse_outline([-0.5, -0.2, 0.4, 0.6])
    n = len(p0)
    v0 = np.column_stack([p0[:, 0], np.zeros(n), p0[:, 1]])
    v1 = np.column_stack([p1[:, 0], np.zeros(n), p1[:, 1]])
    ring = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    source = mesh_object(bpy, "Source", v0, edges=ring)
    target = mesh_object(bpy, "Target", v1, edges=ring)
    target.location = (4.0, 0.0, 0.0)
    return finish(bpy, source, target, """
Running horse: a closed planar polygon (a mesh ring of edges, no faces, vertices in order)
in two strides of a gallop, as in the chapter's figure. The legs swing about the hips;
intrinsic blending (edge lengths and turning angles, with closure) keeps the legs' length
where straight lines shorten them.
""")


def gourd_tyre(bpy, m=32, n=24):
    """A gourd (surface of revolution) and a tyre (grooved torus) on the same quad grid."""
    if REPO not in sys.path:
        sys.path.insert(0, REPO)
    from addon.core.surfaces import gourd_profile, grid_mesh, sample_surface, tyre_profile

    # The gourd is open at its poles (a few profile points dropped) so that no quad
    # collapses; the tyre's cross-section is closed. The seam around the axis is closed in
    # both and welded (an unwelded seam cracks open in the in-betweens); the other seam
    # stays a duplicated vertex line of the tyre, where the gourd's pole openings meet.
    gourd = sample_surface("revolution", m, n, profile=gourd_profile()[3:-3])
    tyre = sample_surface("revolution", m, n, profile=tyre_profile(), closed=True)
    v0, faces = grid_mesh(gourd, weld=(True, False))
    v1, faces1 = grid_mesh(tyre, weld=(True, False))
    assert np.array_equal(faces, faces1)
    source = mesh_object(bpy, "Source", v0, faces)
    target = mesh_object(bpy, "Target", v1, faces)
    target.location = (3.0, 0.0, 0.0)
    for obj in (source, target):
        obj.data.shade_smooth() if hasattr(obj.data, "shade_smooth") else None
    return finish(bpy, source, target, f"""
Gourd to tyre (the chapter's colour plate 19.6.1): a gourd, a surface of revolution of a
two-bulb profile (open at the poles), and a grooved tyre, sampled on the same
{m} x {n + 1} quad grid with core.sample_surface, welded around the axis: both are tubes
of the same topology. The gourd's pole openings become the tyre's inner seam.
""")


def _bezier_object(bpy, name, points, handles_left, handles_right):
    curve = bpy.data.curves.new(name, "CURVE")
    curve.dimensions = "3D"
    spline = curve.splines.new("BEZIER")
    spline.bezier_points.add(len(points) - 1)
    for point, co, left, right in zip(spline.bezier_points, points, handles_left, handles_right):
        point.handle_left_type = point.handle_right_type = "FREE"
        point.co, point.handle_left, point.handle_right = co, left, right
    obj = bpy.data.objects.new(name, curve)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def bezier_pair(bpy):
    """Two Bezier splines of four points: a half circle and an S wave, joints G2 and G1."""
    # Source: a half circle from four points; at each joint the handles are collinear with
    # equal length (G2 on a circle: same curvature on both sides).
    angles = np.linspace(np.pi, 0.0, 4)
    k = 4.0 / 3.0 * np.tan((np.pi / 3) / 4)  # handle length of a 60 degree circular arc
    co = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(4)])
    tangent = np.column_stack([np.sin(angles), -np.cos(angles), np.zeros(4)])
    source = _bezier_object(bpy, "Source", co, co - k * tangent, co + k * tangent)
    # Target: an S wave from a uniform cubic B-spline (de Boor points d), whose Bezier form
    # is C2 (so G2) at every joint; then joint 1's right handle is lengthened along its
    # direction, which keeps it G1 but breaks its curvature match.
    d = np.array([[-1.3, -0.3], [-0.8, 0.8], [-0.2, 0.5], [0.2, -0.5], [0.8, -0.8], [1.3, 0.3]])
    d = np.column_stack([d, np.zeros(len(d))])
    k = np.arange(4)
    co1 = (d[k] + 4 * d[k + 1] + d[k + 2]) / 6
    left = (d[k] + 2 * d[k + 1]) / 3
    right = (2 * d[k + 1] + d[k + 2]) / 3
    right[1] = co1[1] + 1.6 * (right[1] - co1[1])
    target = _bezier_object(bpy, "Target", co1, left, right)
    target.location = (3.0, 0.0, 0.0)
    return finish(bpy, source, target, """
Bezier curve pair: a half circle (Source) and an S wave (Target), each one cubic Bezier
spline of four points with free handles. The source's joints are G2 (collinear handles of
equal length on a circle); the target's first inner joint is G1 only (unequal handle
lengths), its second G2. Bake with continuity G1 or G2 to keep the in-betweens smooth at
the joints (plain point blending breaks the collinearity of the handles).
""")


def _nurbs_surface_object(bpy, name, grid, order=3):
    rows, cols, _ = grid.shape
    curve = bpy.data.curves.new(name, "SURFACE")
    curve.dimensions = "3D"
    for i in range(rows):  # Blender builds surfaces from rows of points, then joins them
        spline = curve.splines.new("NURBS")
        spline.points.add(cols - 1)
        for point, co in zip(spline.points, grid[i]):
            point.co = (*co, 1.0)
    obj = bpy.data.objects.new(name, curve)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    for obj_ in bpy.context.view_layer.objects:
        obj_.select_set(obj_ == obj)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.curve.select_all(action="SELECT")
    bpy.ops.curve.make_segment()  # join the rows into one surface patch
    bpy.ops.object.mode_set(mode="OBJECT")
    spline = curve.splines[0]
    spline.order_u = spline.order_v = order
    spline.use_endpoint_u = spline.use_endpoint_v = True
    spline.resolution_u = spline.resolution_v = 6
    return obj


def nurbs_pair(bpy, count=5):
    """Two NURBS surface patches on the same 5 x 5 control net: a flat sheet and a dome."""
    s = np.linspace(-1.0, 1.0, count)
    x, y = np.meshgrid(s, s, indexing="ij")
    flat = np.stack([x, y, np.zeros_like(x)], axis=-1)
    angle = x * (np.pi / 2)  # the target rolls the sheet into a half cylinder
    rolled = np.stack([np.sin(angle) * 2 / np.pi * 1.2, y, (1 - np.cos(angle)) * 0.8], axis=-1)
    source = _nurbs_surface_object(bpy, "Source", flat)
    target = _nurbs_surface_object(bpy, "Target", rolled)
    target.location = (3.0, 0.0, 0.0)
    return finish(bpy, source, target, """
NURBS surface pair: two patches with the same 5 x 5 control net (order 3, endpoint knots):
a flat sheet (Source) and the sheet rolled into a half cylinder (Target). The control nets
are quad grids: the intrinsic bake keeps the net's edge lengths while it rolls.
""")


def bending_arm_keys(bpy, segments=32):
    """An arm with four shape keys, bent 0, 120, 240 and 360 degrees, keyed at frames 1, 9,
    17 and 25: a morph through more than two keys."""
    v = bar_vertices(segments=segments)
    faces = bar_faces(segments)
    source = mesh_object(bpy, "Source", v, faces)
    mat = _material(bpy, "Arm", (0.3, 0.55, 0.8))
    source.data.materials.append(mat)
    basis = source.shape_key_add(name="Basis", from_mix=False)
    frames = (1, 9, 17, 25)
    names = []
    for degrees in (120, 240, 360):
        block = source.shape_key_add(name=f"Bend {degrees}", from_mix=False)
        block.data.foreach_set("co", bend(v, math.radians(degrees)).astype(np.float32).ravel())
        block.relative_key = basis
        names.append(block.name)
    keys = source.data.shape_keys
    for i, name in enumerate(names, start=1):  # Blender's own playback: per-vertex tents
        block = keys.key_blocks[name]
        for j, value in ((i - 1, 0.0), (i, 1.0), (i + 1, 0.0)):
            if j < len(frames):
                block.value = value
                block.keyframe_insert("value", frame=frames[j])
        block.value = 0.0
    target = mesh_object(bpy, "Target", bend(v, 2 * math.pi), faces)
    target.location = (0.0, 3.0, 0.0)
    target.data.materials.append(mat)
    return finish(bpy, source, target, """
Bending arm through four keys: Source is a subdivided square bar with shape keys Basis
(straight), Bend 120, Bend 240 and Bend 360 (a closed ring), keyed at frames 1, 9, 17
and 25. Played as they are, Blender's shape keys move every vertex on a straight line
and the arm shrinks between the keys. In the Morph panel choose Keys: Shape keys (Source
is the selected object with shape keys) and Bake: the intrinsic in-betweens run smoothly
through all four keys (Smooth interpolation) and keep the arm's length; a Shape keys
bake mutes the three Bend keys while its own play (Clear unmutes them). Target is a copy
of the last key for a two-key comparison.
""")


SCENES = {
    "bending_bar": bending_bar,
    "plane_flip": plane_flip,
    "horse": horse,
    "gourd_tyre": gourd_tyre,
    "bezier_pair": bezier_pair,
    "nurbs_pair": nurbs_pair,
    "bending_arm_keys": bending_arm_keys,
}


def build(name):
    """Empty the current file and build scene ``name`` in it; returns (source, target)."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    return SCENES[name](bpy)


def main(argv):
    import bpy

    names = argv or list(SCENES)
    unknown = [n for n in names if n not in SCENES]
    if unknown:
        print(f"make_scenes: unknown scene(s) {unknown}; known: {list(SCENES)}", file=sys.stderr)
        return 2
    notes = {}
    for name in names:
        build(name)
        notes[name] = bpy.data.texts["README"].as_string().strip()
        path = os.path.join(HERE, f"{name}.blend")
        bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)
        for backup in (path + "1",):
            if os.path.exists(backup):
                os.remove(backup)
        print(f"make_scenes: wrote {path}")
    if set(names) == set(SCENES):
        write_notes(notes)
    return 0


def write_notes(notes):
    """sample_scenes/README.md: the README text of every scene, and how to bake it."""
    lines = ["# Sample scenes", "",
             "Regenerate with `python sample_scenes/make_scenes.py` (the Blender 4.2 bpy module:",
             "`~/.cache/intrinsic-morph/venvs/bpy-4.2.23/bin/python`, so 4.2 and 4.3 can open",
             "the files). Each file has `Source` and `Target` (the target active, both selected)",
             "and a text datablock `README` with the note below. Bake one without the GUI:",
             "", "    python scripts/batch_bake.py sample_scenes/bending_bar.blend "
             "--output out/baked.blend --contact-sheet out/sheet.png", ""]
    for name, text in notes.items():
        lines += [f"## {name}.blend", "", " ".join(text.split()), ""]
    path = os.path.join(HERE, "README.md")
    with open(path, "w", encoding="utf-8") as stream:
        stream.write("\n".join(lines))
    print(f"make_scenes: wrote {path}")


if __name__ == "__main__":
    if "--" in sys.argv:  # blender -b --python make_scenes.py -- NAMES
        args = sys.argv[sys.argv.index("--") + 1:]
    elif sys.argv and sys.argv[0].endswith(".py"):  # python make_scenes.py NAMES
        args = sys.argv[1:]
    else:  # blender -b --python make_scenes.py: argv is Blender's own
        args = []
    sys.exit(main(args))
