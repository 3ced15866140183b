"""Frames of degenerate triangles: where a triangle whose own frame is rounding noise gets one.

A triangle whose corners coincide or are collinear (in either key) has no frame of its own:
``frames.frame_from_points`` returns one, but it is rounding noise (X along a 1e-17 edge),
which a rigid motion of the keys changes. The mesh closure (``mesh_closure``) therefore gives
it the frame of its nearest good neighbour across the dual graph (``host_triangles``: the
same in both keys, 19.3.1's T_i := T_(i-1)). A triangle whose whole edge-connected component
has no triangle good in both keys has no host; it takes the frame of the nearest triangle
good in that one key, or, where the key has none either, one frame of the whole component
built from its geometry (``frames_without_host``, ``component_frames``). That frame of a set
of points (``labelled_frames``, many sets at once) turns along with any rigid motion of the
points; the closure also places its separate components in it. Topology, masks and points
only: no closure state.
"""

import numpy as np

from . import frames as fr
from .graph import bfs_tree
from .tolerances import tol
from .topology import connected_components


def host_triangles(bad, pairs):
    """Per triangle, the nearest triangle with ``bad`` False across adjacent pairs (itself
    if good; itself too if its component has no good triangle). Topology and mask only."""
    n_tri = bad.size
    host = np.arange(n_tri)
    if not bad.any() or bad.all():
        return host
    rows = np.r_[pairs[:, 0], pairs[:, 1]]
    cols = np.r_[pairs[:, 1], pairs[:, 0]]
    for child, parent, _ in bfs_tree(rows, cols, n_tri, np.flatnonzero(~bad)):
        host[child] = host[parent]  # loop over BFS levels
    return host


def frames_without_host(points, tris, pairs, orphan, good, frames):
    """One key's frames (T, 3, 3) with those of the triangles ``orphan`` replaced: triangles
    whose edge-connected component has no triangle good in both keys, so that
    ``host_triangles`` leaves them their own frame (rounding noise where their corners are
    collinear or coincide, which a rigid motion of the keys changes). Each takes the frame
    of the nearest triangle good in this key (``good``), or, in a component with none (the
    key is one line there, or every triangle has coincident corners), one frame of the
    whole component built from its geometry (``component_frames``). Other triangles keep
    ``frames``. Topology, masks and the key's points only."""
    out = np.array(frames, copy=True)
    host = host_triangles(~(orphan & good), pairs)
    reached = orphan & good[host]
    out[reached] = frames[host[reached]]
    rest = np.flatnonzero(orphan & ~good[host])
    if rest.size:
        out[rest] = component_frames(points, tris, pairs, rest)
    return out


def component_frames(points, tris, pairs, sel):
    """Per triangle of ``sel`` (sorted indices), a frame (k, 3, 3) shared by all triangles
    of ``sel`` in its edge-connected component: ``labelled_frames`` of the component's
    corners (triangles in index order, corners in order). Where every corner is on one line
    the turn about X is free (any perpendicular): in that key each such triangle's edges
    lie along X and the relative rotations of the component are the identity, whatever
    the turn."""
    comp = connected_components(tris.shape[0], pairs.reshape(-1, 2))[1][sel]
    _, comp = np.unique(comp, return_inverse=True)
    m = int(comp.max()) + 1
    nodes = tris[sel].reshape(-1)
    frames = labelled_frames(np.asarray(points, dtype=np.float64)[nodes],
                             np.repeat(comp, 3), m)
    return frames[comp]


def labelled_frames(points, label, m):
    """Per label j (0..m-1), a frame (m, 3, 3) built from the geometry of the points with
    that label, taken in their order (``anchor.frame_from_nodes`` at the first point, all
    sets at once): X towards the first point farther than ``tol.coincident`` of the set's
    reach, Z the normal of X and the first point after it off that line. It turns along
    with any rigid motion of the points, so quantities measured in it do not depend on the
    placement. A set on one line gets any perpendicular Z, a set at one point the world
    axes."""
    n = label.size
    position = np.arange(n)

    def first_where(mask):
        pick = np.full(m, n, dtype=np.int64)
        np.minimum.at(pick, label[mask], position[mask])
        return pick

    first = first_where(np.ones(n, dtype=bool))
    d = points - points[np.minimum(first, n - 1)][label]
    length = fr.row_norm(d)
    reach = np.zeros(m)
    np.maximum.at(reach, label, length)
    floor = (tol.coincident * reach)[label]
    far = first_where(length > floor)
    has_far = far < n
    x = np.tile([1.0, 0.0, 0.0], (m, 1))
    x[has_far] = d[far[has_far]] / length[far[has_far], None]
    off = fr.cross3(x[label], d)
    off_len = fr.row_norm(off)
    side = first_where(has_far[label] & (off_len > np.maximum(tol.collinear_sin * length, floor)))
    has_side = side < n
    z = fr.any_perpendicular(x)
    z[has_side] = off[side[has_side]] / off_len[side[has_side], None]
    return np.stack([x, fr.cross3(z, x), z], axis=-1)
