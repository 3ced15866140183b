"""Copies of the source that frames, the point cache and the preview are made of: its
placement without shear, its data without shape keys, the object with its look."""

import bpy
import numpy as np
from mathutils import Matrix

from .. import io_curve, io_mesh
from .tagging import HIDDEN_TAG


def copy_placement(source):
    """The world matrix a parentless copy of ``source`` really gets: location, rotation and
    scale of the source's world matrix. A source rotated under a non-uniformly scaled parent
    has shear, which an object's own transform cannot hold; copies (frames, cache, preview)
    get this matrix and their points are written in its coordinates."""
    location, rotation, scale = source.matrix_world.decompose()
    return Matrix.LocRotScale(location, rotation, scale)


def local_positions(source, world_positions, matrix=None):
    """World-space (m, n, 3) positions in the source object's own coordinates (or in those
    of ``matrix``, the placement of a copy)."""
    matrix = np.array(source.matrix_world if matrix is None else matrix, dtype=np.float64)
    m, n, _ = world_positions.shape
    return io_mesh.to_local(matrix, world_positions.reshape(-1, 3)).reshape(m, n, 3)


def copy_without_keys(data):
    """A copy of a mesh or curve datablock without its shape keys (no orphan Key is left:
    a copied Key would keep our keys' action alive after Clear)."""
    copy = data.copy()
    if getattr(copy, "shape_keys", None) is not None:
        bpy.data.batch_remove([copy.shape_keys])
    return copy


def new_curve_frame(name, splines, source, use_template):
    """A curve datablock for one frame, built by ``io_curve.new_curve_data``.

    The template is a key-free copy of the source's curve: a copied Key would keep driving
    the frame's points (and our action alive), so the frame must not inherit one.
    """
    template = copy_without_keys(source.data) if use_template else None
    try:
        return io_curve.new_curve_data(name, splines, template=template,
                                       world_matrix=copy_placement(source))
    finally:
        if template is not None:
            bpy.data.curves.remove(template)


def copy_data(source, depsgraph=None):
    """A copy of the source's data without shape keys (the evaluated mesh if asked)."""
    if depsgraph is not None:
        return bpy.data.meshes.new_from_object(source.evaluated_get(depsgraph))
    return copy_without_keys(source.data)


def copy_object(source, data, name, modifiers_applied):
    """A copy of the source object (materials, display, modifiers) showing ``data``.

    No animation, custom properties or parent of the source come along; the copy sits at
    the source's world transform. ``modifiers_applied``: ``data`` already holds the
    modifiers' result (evaluated meshes), so the copy gets none.
    """
    obj = source.copy()
    obj.name = name
    obj.data = data
    obj.animation_data_clear()
    for key in list(obj.keys()):
        del obj[key]
    if modifiers_applied:
        obj.modifiers.clear()
    hidden = source.get(HIDDEN_TAG)
    if hasattr(hidden, "get"):  # a source an earlier bake hid: the copy renders as it did
        obj.hide_render = bool(hidden.get("render", False))
    obj.parent = None
    obj.matrix_world = copy_placement(source)
    return obj
