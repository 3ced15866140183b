"""Realistic pose pairs made by Blender itself: armatures deforming meshes (tier 2 helper).

Each pair is the same rig evaluated (depsgraph, armature modifier) at angle 0 (key 0), at the
full angle (key 1) and at half the angle (the ground truth of the in-between at t = 0.5).
Only bpy is needed, not the add-on. Call the builders on an empty scene (the ``empty_scene``
fixture); each leaves its objects in the scene.

- ``elbow(angle)``: a subdivided cylinder (radius 0.3, 48 vertices around, 16 rows per unit
  of length: 3k to 5k vertices) bent at the middle: rigid upper arm and forearm bones and a
  short chain of elbow bones sharing the angle, explicit vertex groups with a smooth falloff
  and dual quaternion skinning (preserve volume, so the elbow does not collapse).
- ``twisted_column(angle)``: a square column (open tube, 32 x 60 vertices) twisted about its
  axis by a chain of four bones rolling about their own axes.
- ``suzanne(angle)``: Suzanne with a level-1 subdivision surface (3 components: head and
  eyes) bent forwards by a two-bone armature whose weights fade over most of the head (a
  sharp falloff crushes the face so much that even the rig's half pose has 10 % edge RMS).
"""

from dataclasses import dataclass

import bmesh
import bpy
import numpy as np

from tests.shapes import cylinder_grid


@dataclass
class PosePair:
    name: str
    v0: np.ndarray      # (n, 3) rest pose (angle 0)
    v1: np.ndarray      # (n, 3) full angle
    half: np.ndarray    # (n, 3) half angle: the ground truth at t = 0.5
    faces: tuple        # (flat vertex indices, face sizes), Blender's loops
    angle: float        # degrees


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _mesh_object(name, verts, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in verts], [], [tuple(f) for f in faces])
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _armature(name, bones):
    """Armature object with a chain of bones [(name, head, tail)], each parented to the last."""
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    previous = None
    for bone_name, head, tail in bones:
        eb = arm.edit_bones.new(bone_name)
        eb.head, eb.tail = head, tail
        if previous is not None:
            eb.parent = previous
            eb.use_connect = True
        previous = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    return obj


def _skin(mesh_obj, arm_obj, weights, preserve_volume=True):
    """Vertex groups (one per bone, weights (n,) each) and an armature modifier."""
    for bone_name, w in weights.items():
        group = mesh_obj.vertex_groups.new(name=bone_name)
        for value in np.unique(np.round(w, 6)):  # one add() per distinct weight, not per vertex
            if value > 0:
                idx = np.flatnonzero(np.round(w, 6) == value).tolist()
                group.add(idx, float(value), "REPLACE")
    mod = mesh_obj.modifiers.new("Armature", "ARMATURE")
    mod.object = arm_obj
    mod.use_vertex_groups = True
    mod.use_bone_envelopes = False
    mod.use_deform_preserve_volume = preserve_volume
    mesh_obj.parent = arm_obj
    return mod


def _evaluated(obj):
    """World-space vertex positions (n, 3) and faces of the evaluated mesh."""
    bpy.context.view_layer.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    flat = np.empty(len(mesh.loops), dtype=np.int64)
    mesh.loops.foreach_get("vertex_index", flat)
    sizes = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_total", sizes)
    world = np.array(ev.matrix_world)
    ev.to_mesh_clear()
    return co @ world[:3, :3].T + world[:3, 3], (flat, sizes)


def _pose_pair(name, mesh_obj, arm_obj, set_pose, angle):
    keys = []
    for a in (0.0, angle, angle / 2.0):
        set_pose(arm_obj, np.radians(a))
        pts, faces = _evaluated(mesh_obj)
        keys.append(pts)
    set_pose(arm_obj, 0.0)
    return PosePair(name, keys[0], keys[1], keys[2], faces, angle)


def _bend_pose(bone_name, axis=0):
    def set_pose(arm_obj, radians):
        pb = arm_obj.pose.bones[bone_name]
        pb.rotation_mode = "XYZ"
        rot = [0.0, 0.0, 0.0]
        rot[axis] = radians
        pb.rotation_euler = rot
    return set_pose


def _chain_weights(z, centres):
    """Hat-function weights (n, k) of points at heights z between bone centres (sum 1)."""
    spacing = np.diff(centres)
    w = np.zeros((z.size, centres.size))
    for k in range(centres.size):  # loop over bones
        left = spacing[k - 1] if k > 0 else np.inf
        right = spacing[k] if k < spacing.size else np.inf
        d = z - centres[k]
        w[:, k] = np.where(d < 0, 1.0 + d / left, 1.0 - d / right)
    w = _smoothstep(np.clip(w, 0.0, 1.0))
    return w / w.sum(axis=1, keepdims=True)


def elbow(angle, n_around=48, radius=0.3, arm_length=1.5, rows_per_unit=16):
    """Cylinder bent at its middle by ``angle`` degrees (see the module docstring).

    The elbow is a short chain of bones (one per 45 degrees, at least two) between a rigid
    upper arm and forearm of ``arm_length``: a joint of two bones alone would take the short
    way round beyond 180 degrees (skinning blends rotations along the shorter arc). The elbow
    is long enough (bend radius 3 tube radii) for the inner side not to fold into itself.
    """
    elbow_length = max(1.0, 3.0 * radius * np.radians(abs(angle)))
    height = 2.0 * arm_length + elbow_length
    verts, quads = cylinder_grid(n_around, int(rows_per_unit * height), radius, height)
    obj = _mesh_object(f"Elbow{angle:g}", verts, quads)
    n_bend = max(2, int(np.ceil(abs(angle) / 45.0)))
    start = height / 2.0 - elbow_length / 2.0
    seg = elbow_length / n_bend
    joints = np.r_[0.0, start + seg * np.arange(n_bend + 1), height]
    bones = [(f"bone{k}", (0, 0, joints[k]), (0, 0, joints[k + 1])) for k in range(joints.size - 1)]
    arm = _armature(f"ElbowRig{angle:g}", bones)
    centres = 0.5 * (joints[:-1] + joints[1:])
    centres[0], centres[-1] = start, start + elbow_length  # the arm and forearm are rigid
    w = _chain_weights(verts[:, 2], centres)
    _skin(obj, arm, {name: w[:, k] for k, (name, _, _) in enumerate(bones)})

    def set_pose(arm_obj, radians):
        for k in range(1, n_bend + 1):  # the bend bones share the angle
            pb = arm_obj.pose.bones[f"bone{k}"]
            pb.rotation_mode = "XYZ"
            pb.rotation_euler = (radians / n_bend, 0.0, 0.0)

    return _pose_pair(f"elbow {angle:g}", obj, arm, set_pose, angle)


def _square_ring(n_side, width):
    """Points around a square of side ``width`` (4 n_side of them, counter-clockwise)."""
    t = np.arange(n_side) / n_side
    h = width / 2.0
    sides = [np.c_[-h + width * t, np.full(n_side, -h)], np.c_[np.full(n_side, h), -h + width * t],
             np.c_[h - width * t, np.full(n_side, h)], np.c_[np.full(n_side, -h), h - width * t]]
    return np.concatenate(sides)


def twisted_column(angle, n_side=8, n_along=60, width=0.6, height=4.0, n_bones=4):
    """Square column (an open tube of 4 n_side x n_along vertices) twisted about its axis by
    ``angle`` degrees in total."""
    ring = _square_ring(n_side, width)
    n_around = ring.shape[0]
    z = np.linspace(0.0, height, n_along)
    verts = np.c_[np.tile(ring, (n_along, 1)), np.repeat(z, n_around)]
    idx = np.arange(n_around * n_along).reshape(n_along, n_around)
    nxt = np.roll(idx, -1, axis=1)
    faces = np.stack([idx[:-1], nxt[:-1], nxt[1:], idx[1:]], axis=-1).reshape(-1, 4)
    obj = _mesh_object(f"Column{angle:g}", verts, faces)
    seg = height / n_bones
    arm = _armature(f"ColumnRig{angle:g}", [(f"seg{k}", (0, 0, k * seg), (0, 0, (k + 1) * seg))
                                            for k in range(n_bones)])
    # each vertex: weights of the two nearest bone centres, smooth in z
    centres = (np.arange(n_bones) + 0.5) * seg
    d = np.abs(verts[:, 2][:, None] - centres[None, :]) / seg
    w = np.clip(1.0 - d, 0.0, None)
    w[:, 0] = np.where(verts[:, 2] < centres[0], 1.0, w[:, 0])
    w[:, -1] = np.where(verts[:, 2] > centres[-1], 1.0, w[:, -1])
    w /= w.sum(axis=1, keepdims=True)
    _skin(obj, arm, {f"seg{k}": w[:, k] for k in range(n_bones)})

    def set_pose(arm_obj, radians):
        for k in range(1, n_bones):  # each bone rolls about its own (Y) axis
            pb = arm_obj.pose.bones[f"seg{k}"]
            pb.rotation_mode = "XYZ"
            pb.rotation_euler = (0.0, radians / (n_bones - 1), 0.0)

    return _pose_pair(f"twisted column {angle:g}", obj, arm, set_pose, angle)


def suzanne(angle, subdivision=1, falloff=1.5):
    """Suzanne (subdivided) whose upper half bends forwards by ``angle`` degrees."""
    bm = bmesh.new()
    bmesh.ops.create_monkey(bm)
    verts = np.array([v.co[:] for v in bm.verts])
    faces = [[v.index for v in f.verts] for f in bm.faces]
    bm.free()
    obj = _mesh_object(f"Suzanne{angle:g}", verts, faces)
    sub = obj.modifiers.new("Subdivision", "SUBSURF")
    sub.levels = subdivision
    sub.render_levels = subdivision
    z_lo, z_hi = verts[:, 2].min(), verts[:, 2].max()
    mid = 0.5 * (z_lo + z_hi)
    arm = _armature(f"SuzanneRig{angle:g}", [("neck", (0, 0, z_lo - 0.1), (0, 0, mid)),
                                            ("head", (0, 0, mid), (0, 0, z_hi + 0.1))])
    w_head = _smoothstep((verts[:, 2] - (mid - falloff)) / (2.0 * falloff))
    _skin(obj, arm, {"neck": 1.0 - w_head, "head": w_head})  # after the subdivision modifier
    return _pose_pair(f"suzanne {angle:g}", obj, arm, _bend_pose("head"), angle)


#: The pose pairs of the closure tests: (builder, angle in degrees).
POSE_PAIRS = [
    (elbow, 90.0),
    (elbow, 150.0),
    (elbow, 270.0),
    (twisted_column, 180.0),
    (suzanne, 90.0),
]
