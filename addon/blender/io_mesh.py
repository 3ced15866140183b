"""Fast mesh I/O: Blender mesh data <-> flat numpy arrays (foreach_get / foreach_set).

Everything here moves arrays; no geometry logic. Coordinates cross the boundary as
float64 (n, 3) arrays for the core and as flat float32 buffers for Blender.
"""

import numpy as np


def _matrix(obj):
    """The object's world matrix as a (4, 4) float64 array."""
    return np.array(obj.matrix_world, dtype=np.float64)


def to_world(matrix, local):
    """Apply a (4, 4) matrix to (n, 3) points."""
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def to_local(matrix, world):
    """Apply the inverse of a (4, 4) matrix to (n, 3) points."""
    inverse = np.linalg.inv(matrix)
    return world @ inverse[:3, :3].T + inverse[:3, 3]


def vertex_positions(mesh):
    """(n, 3) float64 positions of a mesh's vertices (its own coordinates)."""
    flat = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", flat)
    return flat.reshape(-1, 3).astype(np.float64)


def face_arrays(mesh):
    """Polygons as (flat vertex indices (L,) int64, sizes (F,) int64)."""
    flat = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", flat)
    sizes = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", sizes)
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    # Polygons are stored in order in every Blender we support, but do not rely on it.
    if len(sizes) and not np.array_equal(starts, np.concatenate(([0], np.cumsum(sizes)[:-1]))):
        order = np.concatenate([np.arange(s, s + k) for s, k in zip(starts, sizes)])
        flat = flat[order]
    return flat.astype(np.int64), sizes.astype(np.int64)


def edge_array(mesh):
    """(E, 2) int64 vertex pairs of the mesh's edges."""
    flat = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", flat)
    return flat.reshape(-1, 2).astype(np.int64)


def set_positions(mesh, positions):
    """Write (n, 3) positions into a mesh (the fast path used by the live preview)."""
    flat = np.ascontiguousarray(positions, dtype=np.float32).ravel()
    attribute = mesh.attributes.get("position")
    if attribute is not None:
        attribute.data.foreach_set("vector", flat)
    else:  # very old meshes without generic attributes
        mesh.vertices.foreach_set("co", flat)
    mesh.update()


def set_shape_key_positions(key_block, positions):
    """Write (n, 3) positions into a shape key block."""
    flat = np.ascontiguousarray(positions, dtype=np.float32).ravel()
    key_block.points.foreach_set("co", flat)


def shape_key_positions(key_block):
    """(n, 3) float64 positions of a shape key block."""
    flat = np.empty(len(key_block.points) * 3, dtype=np.float32)
    key_block.points.foreach_get("co", flat)
    return flat.reshape(-1, 3).astype(np.float64)


def read_mesh_object(obj, *, depsgraph=None):
    """Read a mesh object in world space.

    Returns ``(positions (n, 3) world, faces (flat, sizes), edges (E, 2))``. With a depsgraph
    the evaluated mesh (modifiers and shape keys applied) is read; otherwise the mesh's own
    vertex positions (which equal the Basis key when the mesh has shape keys).
    """
    if depsgraph is None:
        mesh = obj.data
        return to_world(_matrix(obj), vertex_positions(mesh)), face_arrays(mesh), edge_array(mesh)
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        return (to_world(_matrix(obj), vertex_positions(mesh)), face_arrays(mesh),
                edge_array(mesh))
    finally:
        evaluated.to_mesh_clear()


def same_edges(edges0, edges1):
    """True when two edge arrays (E, 2) hold the same edges (in any order and direction)."""
    return np.array_equal(np.unique(np.sort(edges0, axis=1), axis=0),
                          np.unique(np.sort(edges1, axis=1), axis=0))
