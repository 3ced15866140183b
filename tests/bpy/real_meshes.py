"""Pairs built the way a Blender user builds them: a primitive, and a copy deformed by a
modifier that was then applied (so both share the topology). Helpers for test_real_meshes.

Imported by tests after conftest.py set up bpy (it imports bpy lazily).
"""

import math

import numpy as np

PRIMITIVES = {
    "uv_sphere": lambda ops: ops.primitive_uv_sphere_add(segments=16, ring_count=8),
    "ico_sphere": lambda ops: ops.primitive_ico_sphere_add(subdivisions=2),
    "cube": lambda ops: ops.primitive_cube_add(),
    "cylinder": lambda ops: ops.primitive_cylinder_add(vertices=12, end_fill_type="NGON"),
    "cone": lambda ops: ops.primitive_cone_add(vertices=12, end_fill_type="NGON"),
    "torus": lambda ops: ops.primitive_torus_add(major_segments=16, minor_segments=8),
    "suzanne": lambda ops: ops.primitive_monkey_add(),
    "grid": lambda ops: ops.primitive_grid_add(x_subdivisions=8, y_subdivisions=8),
    "suzanne_subdivided": lambda ops: _subdivided_monkey(ops),
}


def _subdivided_monkey(ops):
    """Suzanne with a level-1 Subdivision applied (about 2000 vertices, all quads)."""
    import bpy

    ops.primitive_monkey_add()
    bpy.ops.object.modifier_add(type="SUBSURF")
    bpy.context.active_object.modifiers[-1].levels = 1
    bpy.ops.object.modifier_apply(modifier=bpy.context.active_object.modifiers[-1].name)


def add_primitive(kind, name="Source", location=(0.0, 0.0, 0.0)):
    """A primitive mesh object (selected and active), named ``name``."""
    import bpy

    PRIMITIVES[kind](bpy.ops.mesh)
    obj = bpy.context.active_object
    obj.name = obj.data.name = name
    obj.location = location
    return obj


def add_modifier(obj, kind):
    """Add one deforming modifier (topology-preserving) of a named kind to ``obj``."""
    import bpy

    if kind == "bend":
        m = obj.modifiers.new("Bend", "SIMPLE_DEFORM")
        m.deform_method, m.angle, m.deform_axis = "BEND", math.radians(120), "Z"
    elif kind == "twist":
        m = obj.modifiers.new("Twist", "SIMPLE_DEFORM")
        m.deform_method, m.angle, m.deform_axis = "TWIST", math.radians(90), "Z"
    elif kind == "cast":
        m = obj.modifiers.new("Cast", "CAST")
        m.cast_type, m.factor = "SPHERE", 0.8
    elif kind == "wave":
        m = obj.modifiers.new("Wave", "WAVE")
        m.height, m.width, m.narrowness = 0.3, 1.0, 1.0
    elif kind == "lattice":
        lattice = bpy.data.lattices.new("MorphTestLattice")
        lattice_obj = bpy.data.objects.new("MorphTestLattice", lattice)
        bpy.context.scene.collection.objects.link(lattice_obj)
        lattice_obj.scale = (2.5, 2.5, 2.5)
        lattice.points_u = lattice.points_v = lattice.points_w = 2
        bpy.context.view_layer.update()
        for p in lattice.points:  # a taper: the top corners move in
            if p.co[2] > 0:
                p.co_deform = (p.co[0] * 0.4, p.co[1] * 0.4, p.co[2] + 0.2)
        m = obj.modifiers.new("Lattice", "LATTICE")
        m.object = lattice_obj
    elif kind == "armature":
        arm = bpy.data.armatures.new("MorphTestRig")
        rig = bpy.data.objects.new("MorphTestRig", arm)
        bpy.context.scene.collection.objects.link(rig)
        bpy.context.view_layer.objects.active = rig
        bpy.ops.object.mode_set(mode="EDIT")
        lower = arm.edit_bones.new("Lower")
        lower.head, lower.tail = (0, 0, -1.2), (0, 0, 0)
        upper = arm.edit_bones.new("Upper")
        upper.head, upper.tail, upper.parent = (0, 0, 0), (0, 0, 1.2), lower
        bpy.ops.object.mode_set(mode="OBJECT")
        # vertex groups by height: weights blend across the joint
        z = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
        obj.data.vertices.foreach_get("co", z)
        z = z.reshape(-1, 3)[:, 2]
        w_upper = np.clip((z + 0.3) / 0.6, 0.0, 1.0)
        g_lower, g_upper = obj.vertex_groups.new(name="Lower"), obj.vertex_groups.new(name="Upper")
        for i, w in enumerate(w_upper):  # test set-up only (tens of vertices)
            g_lower.add([i], float(1 - w), "REPLACE")
            g_upper.add([i], float(w), "REPLACE")
        rig.pose.bones["Upper"].rotation_mode = "XYZ"
        rig.pose.bones["Upper"].rotation_euler = (math.radians(70), 0, 0)
        m = obj.modifiers.new("Armature", "ARMATURE")
        m.object = rig
        bpy.context.view_layer.objects.active = obj
    else:
        raise ValueError(kind)
    return m


def deformed_copy(source, kind, name="Target"):
    """A copy of ``source`` whose mesh is the source deformed by modifier ``kind`` (applied)."""
    import bpy

    tmp = source.copy()
    tmp.data = source.data.copy()
    tmp.modifiers.clear()
    bpy.context.scene.collection.objects.link(tmp)
    add_modifier(tmp, kind)
    bpy.context.view_layer.update()
    mesh = bpy.data.meshes.new_from_object(tmp.evaluated_get(bpy.context.evaluated_depsgraph_get()))
    helper_objects = [m.object for m in tmp.modifiers if getattr(m, "object", None) is not None]
    old_data = tmp.data
    bpy.data.objects.remove(tmp)
    bpy.data.meshes.remove(old_data)
    for h in helper_objects:
        data = h.data
        bpy.data.objects.remove(h)
        (bpy.data.lattices if isinstance(data, bpy.types.Lattice) else bpy.data.armatures).remove(data)
    bpy.context.view_layer.update()
    mesh.name = name
    target = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(target)
    target.matrix_world = source.matrix_world
    return target


def select_pair(source, target):
    """Select source and target, target active (Join as Shapes convention)."""
    import bpy

    bpy.context.view_layer.update()  # bases of objects removed just before are gone
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    source.select_set(True)
    target.select_set(True)
    bpy.context.view_layer.objects.active = target


def make_pair(primitive, deform):
    """(source, target): a primitive and its copy deformed by ``deform``, target active."""
    source = add_primitive(primitive)
    target = deformed_copy(source, deform)
    select_pair(source, target)
    return source, target


def world(obj, local):
    m = np.array(obj.matrix_world)
    return local @ m[:3, :3].T + m[:3, 3]


def local_positions(mesh):
    flat = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", flat)
    return flat.reshape(-1, 3).astype(float)


def key_local(block):
    flat = np.empty(len(block.points) * 3, dtype=np.float32)
    block.points.foreach_get("co", flat)
    return flat.reshape(-1, 3).astype(float)


def read_pc2(path):
    """(samples, points, 3) float32 positions of a .pc2 file (independent reader)."""
    with open(path, "rb") as stream:
        header = stream.read(32)
        assert header[:12] == b"POINTCACHE2\0"
        points, start, sampling, samples = np.frombuffer(header[16:32], dtype="<i4,<f4,<f4,<i4")[0]
        data = np.frombuffer(stream.read(), dtype="<f4")
    assert data.size == samples * points * 3
    return data.reshape(samples, points, 3).astype(float), float(start), float(sampling)


def baked_world_shapes(source, output, scene):
    """Every baked shape of the source in world space, in frame order: (m, n, 3)."""
    import bpy

    name = source.name
    if output == "SHAPE_KEYS":
        keys = source.data.shape_keys
        ours = list(keys["intrinsic_morph_keys"])
        blocks = [keys.reference_key] + [keys.key_blocks[n] for n in ours]
        return np.stack([world(source, key_local(b)) for b in blocks])
    if output == "FRAMES":
        objs = sorted((o for o in bpy.data.objects
                       if o.get("intrinsic_morph_source") == name
                       and o.get("intrinsic_morph_kind") == "FRAME"), key=lambda o: o.name)
        # Frames have no parent: their world matrix is their own transform (matrix_world of
        # a hidden object is not evaluated after a file loads, so it is not used here).
        assert all(o.parent is None for o in objs)
        return np.stack([local_positions(o.data) @ np.array(o.matrix_basis)[:3, :3].T
                         + np.array(o.matrix_basis)[:3, 3] for o in objs])
    if output == "PC2":
        cache = next(o for o in bpy.data.objects if o.get("intrinsic_morph_source") == name
                     and o.get("intrinsic_morph_kind") == "CACHE")
        path = bpy.path.abspath(cache.modifiers["Morph Cache"].filepath)
        samples, _, _ = read_pc2(path)
        return np.stack([world(cache, s) for s in samples])
    raise ValueError(output)


def edge_lengths(points, edges):
    return np.linalg.norm(points[..., edges[:, 0], :] - points[..., edges[:, 1], :], axis=-1)


def mesh_edges(mesh):
    flat = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", flat)
    return flat.reshape(-1, 2)
