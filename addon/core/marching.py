"""Triangle meshes by marching (19.5.2), vectorized by levels.

Every vertex D except the roots is placed by its spherical coordinates ``(rho, theta, phi)``
in the local frame ``<A, B, C>`` (origin C, definition 19.3.1) of a known triangle ABC of the
mesh, with C a neighbour of D: the marching definition. The plan (which triangle places
which vertex) is shared by both keys, so their intrinsic sets correspond; interpolating them
and decoding gives the in-between.

Traversal rule (the same for both keys, documented because it must be):

* The vertex graph (edges of the triangulated faces) is split into connected components.
  Each component with a triangle is rooted at a triangle (r0, r1, r2) at its approximate
  graph centre (BFS sweeps, topology only: short dependency chains), the lowest-index one
  there that is not degenerate in either key. Levels and order therefore depend on topology
  only (unless a key has a degenerate triangle at the centre). The root's shape is kept as
  ``|r1 - r0|``, ``|r2 - r0|`` and the angle at r0; its frame is origin r0,
  ``X = unit(r1 - r0)``, ``Z = unit((r1 - r0) x (r2 - r0))``.
* Levels are BFS hop distances from the roots (topology only); all vertices of one level are
  decoded in one vectorized step.
* A vertex D of level L is placed from a neighbour C of level L - 1 in the frame of a
  triangle (A, B, C) around C whose three vertices are known before level L. Wings come
  first: triangles with B also a neighbour of D, so that D lies across the edge BC as in the
  chapter's figure 19.5.4 (in a test bend this halves the error against any triangle around
  C). Then the best shape, measured on both keys jointly (the smaller of the two qualities),
  so swapping the keys or moving either rigidly gives the same plan; ties go to the lowest
  C, then the lowest triangle index. The corners keep the triangle's cyclic order (A, B, C) =
  (t[k+2], t[k+1], t[k]) with C = t[k] (reversed when D is next to t[k+2]), so Z is the
  triangle's normal with a fixed orientation.
* The *main* root is that of the component containing the anchor vertex; other components
  are rigidly linked to it (the offset of their r0 as spherical coordinates in the main root
  frame, their relative rotation by slerp). Vertices in no triangle are loose: placed by
  spherical coordinates in the main root frame.

Degenerate frames (collinear A, B, C in a key, or a zero-length edge): the frame of C's own
triangle is used instead (or, if that is degenerate too, the first defined one up the
chain; a root's frame at the top: the chapter's T_i := T_{i-1}), turned onto the new X axis
where C != B. A degenerate root triangle (where every triangle at the centre is degenerate
in a key) gets its frame from its component's geometry (``anchor.frame_from_nodes``), so
the frames that fall back on it move with the key. Qualities of near-degenerate triangles
are measured by the cross product, so their ties are exact and no plan depends on rounding.

Decoding is a chain of relative rigid transforms. Besides D's spherical coordinates, the
intrinsic set keeps each placing frame relative to the frame that placed C (``turn``, a
quaternion; interpolated by slerp). Decoding composes these turns from the roots down and
never rebuilds a frame from decoded positions: rounding then adds up along a chain instead
of being multiplied by every level (frames built on decoded corners turn by the corners'
errors over the edge lengths, and the next level multiplies that again: a tube twisted by
720 degrees came back from its own code off by its size). In a key the composed frames are
the key's own, so keys come back to rounding; in an in-between each frame turns between
the two keys' frames, so degenerate in-between triangles need no rule of their own.
"""

from dataclasses import dataclass

import numpy as np

from . import frames, parallel
from .anchor import frame_from_nodes, shorter_turn, slerp_rotations
from .errors import MorphError
from .graph import bfs_distances, csr_of_sorted_edges, neighbour_table
from .tolerances import tol
from .topology import connected_components

__all__ = [
    "MarchingPlan",
    "MeshIntrinsics",
    "plan_mesh",
    "encode",
    "interpolate",
    "Interpolator",
    "decode",
    "shortest_angle",
    "lerp_spherical",
    "triangle_quality",
    "fallback_frames",
    "share_polar_angles",
    "share_polar_codes",
]

#: BFS sweeps of the centre estimate (the first from the lowest vertex, then from the vertex
#: farthest from all previous sources).
CENTRE_SWEEPS = 4

#: A root triangle must have at least this quality in both keys (if the centre has one):
#: a degenerate root has no frame.
ROOT_MIN = 0.05

#: A wing triangle of lower quality (in either key) loses its precedence: a degenerate wing
#: gives no frame (its fallback is the frame of C's own parent, far from D).
WING_MIN = 1e-3

#: Triangle qualities closer than this are equal for the plan (``_topological_ties``): far
#: above the rounding of a quality (~1e-15) and far below any difference of shape that
#: matters to the choice of a frame.
QUALITY_STEP = 2.0 ** -24

#: Triangle qualities below this (far above the ~1e-8 the edge products' cancellation
#: leaves on a collinear triangle) are measured again by the cross product.
QUALITY_RECHECK = 1e-6

#: Back neighbours of a vertex compared one by one in the wing test; vertices with more
#: (hubs) look their pairs up in the sorted pair list instead.
WING_SCAN = 4

#: Triangles per block of ``triangle_quality`` on large meshes.
QUALITY_BLOCK = 1 << 16

#: Marched vertices per block of the encoding's local coordinates.
ENCODE_BLOCK = 1 << 16

#: Vertices per block of the parent choice (its arrays stay small).
MARCH_BLOCK = 1 << 16


@dataclass(frozen=True)
class MarchingPlan:
    """The traversal shared by both keys (see the module docstring).

    roots : (K, 3) root triangle (r0, r1, r2) of each component; row 0 is the main root.
    order : (M,) the marched vertices (all but root and loose ones), level by level.
    parents : (M, 3) the triangle (A, B, C) placing each; frame <A, B, C>, origin C.
    level_starts : (L + 1,) offsets of the levels into ``order``.
    loose : (J,) vertices in no triangle.
    """

    n_vertices: int
    roots: np.ndarray
    order: np.ndarray
    parents: np.ndarray
    level_starts: np.ndarray
    loose: np.ndarray

    @property
    def n_levels(self):
        """Number of decode steps (the longest dependency chain)."""
        return self.level_starts.size - 1


@dataclass
class MeshIntrinsics:
    """Intrinsic set of one key (or an in-between) under a plan."""

    local: np.ndarray  # (M, 3) rho, theta, phi of each marched vertex in its frame
    root_shape: np.ndarray  # (K, 3) |r1 - r0|, |r2 - r0|, angle at r0
    root_offset: np.ndarray  # (K, 3) rho, theta, phi of each root r0 in the main root frame
    root_rotation: np.ndarray  # (K, 4) quaternion of each root frame in the main root frame
    loose: np.ndarray  # (J, 3) rho, theta, phi in the main root frame
    # (4, M) rows w, x, y, z: the quaternion of each placing frame in the frame that placed
    # its C (rows: decoding reads them level by level)
    turn: np.ndarray


# --- small shared helpers ---------------------------------------------------------------------


def triangle_quality(p, tris):
    """Shape quality 4 sqrt(3) area / (sum of squared edge lengths): 1 for an equilateral
    triangle, 0 for a degenerate one. p (n, 3), tris (T, 3) -> (T,).

    With u, v the edges from the first corner: |u x v|^2 = |u|^2 |v|^2 - (u.v)^2 and the
    squared sides sum to 2 (|u|^2 + |v|^2 - u.v) (fewer passes over large arrays). That
    difference cancels to about 1e-8 on a collinear triangle, in a way a rigid motion of
    the points changes, so qualities below ``QUALITY_RECHECK`` are measured again with the
    cross product (exact to rounding): ties between degenerate triangles are then exact.
    """
    p = np.asarray(p, dtype=np.float64)
    out = _product_quality(p, tris)
    near = np.flatnonzero(out < QUALITY_RECHECK)
    if near.size:
        # coordinate rows (strided views for a few triangles: no copy of all of p)
        x, y, z = np.ascontiguousarray(p.T) if 3 * near.size >= p.shape[0] else p.T
        for k in range(0, near.size, QUALITY_BLOCK):  # blocks: small arrays stay cached
            rows = near[k:k + QUALITY_BLOCK]
            t = tris[rows]
            i0, i1, i2 = t[:, 0], t[:, 1], t[:, 2]
            ax, ay, az = x[i0], y[i0], z[i0]
            ux, uy, uz = x[i1] - ax, y[i1] - ay, z[i1] - az
            vx, vy, vz = x[i2] - ax, y[i2] - ay, z[i2] - az
            cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            area2 = np.sqrt(cx * cx + cy * cy + cz * cz)  # twice the area
            s = 2.0 * (ux * ux + uy * uy + uz * uz + vx * vx + vy * vy + vz * vz
                       - ux * vx - uy * vy - uz * vz)
            out[rows] = np.where(s > 0, 2.0 * np.sqrt(3.0) * area2 / np.where(s > 0, s, 1.0), 0.0)
    return out


def _product_quality(p, tris):
    """``triangle_quality`` by the edge products alone (accurate to about 1e-8)."""
    if 3 * tris.shape[0] < p.shape[0]:  # a few triangles: gather rows, do not copy all of p
        a, b, c = (p[tris[:, k]].T for k in range(3))
        u, v = b - a, c - a
        return _quality_from_products(frames.dot_rows(u, u), frames.dot_rows(v, v),
                                      frames.dot_rows(u, v))
    # coordinate rows, in blocks of triangles (small arrays: cached, no fresh pages)
    x, y, z = np.ascontiguousarray(p.T)
    out = np.empty(tris.shape[0])
    for k in range(0, tris.shape[0], QUALITY_BLOCK):
        t = tris[k:k + QUALITY_BLOCK]
        i0, i1, i2 = t[:, 0], t[:, 1], t[:, 2]
        ax, ay, az = x[i0], y[i0], z[i0]  # 1-D gathers by intp indices (see ``graph.bfs_distances``)
        u = (x[i1] - ax, y[i1] - ay, z[i1] - az)
        v = (x[i2] - ax, y[i2] - ay, z[i2] - az)
        out[k:k + t.shape[0]] = _quality_from_products(
            frames.dot_rows(u, u), frames.dot_rows(v, v), frames.dot_rows(u, v))
    return out


def _quality_from_products(uu, vv, uv):
    """``triangle_quality`` from the edge products |u|^2, |v|^2, u.v."""
    area2 = np.sqrt(np.maximum(uu * vv - uv * uv, 0.0))  # twice the area
    s = 2.0 * (uu + vv - uv)
    return np.where(s > 0, 2.0 * np.sqrt(3.0) * area2 / np.where(s > 0, s, 1.0), 0.0)


#: Two angles closer than this to half a turn apart are a tie for the shorter turn: both
#: ways are as short, and rounding (which a rigid motion of the keys changes) would pick
#: one. Far above the rounding of an angle, far below any angle a user could see.
HALF_TURN_TIE = 1e-9


def shortest_angle(a0, a1):
    """a1 - a0 wrapped to [-pi, pi]: the shorter signed turn from a0 to a1.

    Half a turn apart (within ``HALF_TURN_TIE``: a direction that folds back in one key and
    goes straight on in the other, as on a flat box) either way is as short, so the way is
    chosen by where it passes, not by the rounding of a0 and a1: the way whose midway
    direction is nearer the frame's X axis, or, where both are as near, the one on the +Y
    side. Both midway directions belong to the pair, not to its order, so the swapped pair
    turns back along the same way (``shortest_angle(a1, a0) == -shortest_angle(a0, a1)``).
    """
    a0 = np.asarray(a0, dtype=np.float64)
    d = np.mod(np.asarray(a1, dtype=np.float64) - a0 + np.pi, 2.0 * np.pi) - np.pi
    d = np.where(d == -np.pi, np.pi, d)
    tie = np.abs(d) > np.pi - HALF_TURN_TIE
    if not np.any(tie):
        return d
    up = np.where(d > 0.0, d, d + 2.0 * np.pi)  # the way up, about +pi
    mid = a0 + 0.5 * up
    cos_mid, sin_mid = np.cos(mid), np.sin(mid)
    go_up = np.where(np.abs(cos_mid) > HALF_TURN_TIE, cos_mid > 0.0, sin_mid > 0.0)
    return np.where(tie, np.where(go_up, up, up - 2.0 * np.pi), d)


def lerp_spherical(s0, s1, f):
    """Spherical coordinates (..., 3) at blend value f: rho and phi linearly, theta by the
    shorter signed turn (so 170 and -170 degrees meet at 180, not at 0)."""
    out = (1.0 - f) * s0 + f * s1
    out[..., 1] = s0[..., 1] + f * shortest_angle(s0[..., 1], s1[..., 1])
    return out


#: Below this |cos phi| a direction counts as along the frame's Z axis: its theta is
#: rounding noise (arctan2 of two ulps), and moving theta moves the point by at most
#: 2 rho |cos phi|, far inside the keys' bar.
POLAR_COS = 1e-10


def share_polar_angles(s0, s1, floor0=0.0, floor1=0.0):
    """Spherical coordinates (..., 3) of two keys with their angles made well defined.

    Where one key's direction is along Z (|cos phi| < ``POLAR_COS``: theta undefined) it
    takes the other key's theta; where one key's rho is at most its ``floor`` (coincident
    points: both angles undefined) it takes both of the other key's angles (0 where both
    keys are undefined). The in-between then turns the way the defined key says, instead of
    by rounding noise that a rigid motion of the keys changes. Returns new arrays; each key
    is still reproduced (to 2 rho POLAR_COS, or 2 floor).
    """
    s0, s1 = np.array(s0, dtype=np.float64), np.array(s1, dtype=np.float64)
    if s0.size == 0:
        return s0, s1
    z0, z1 = s0[..., 0] <= floor0, s1[..., 0] <= floor1
    p0 = z0 | (np.abs(np.cos(s0[..., 2])) < POLAR_COS)
    p1 = z1 | (np.abs(np.cos(s1[..., 2])) < POLAR_COS)
    for k, u0, u1 in ((1, p0, p1), (2, z0, z1)):  # theta, then phi
        a0, a1 = s0[..., k].copy(), s1[..., k]
        both = u0 & u1
        s0[..., k] = np.where(both, 0.0, np.where(u0, a1, a0))
        s1[..., k] = np.where(both, 0.0, np.where(u1, a0, a1))
    return s0, s1


def fallback_frames(rot, valid, x_new, ref, min_length=0.0):
    """Replace undefined frames (``valid`` False) by the reference frame ``ref``, turned to
    the new X axis where it is defined: X = unit(x_new) (ref's X if |x_new| <= min_length),
    Z = ref's Z
    made perpendicular to X (ref's Y if Z is nearly along X), Y = Z x X.

    rot (k, 3, 3), valid (k,), x_new (k, 3), ref (k, 3, 3) or (3, 3). Returns a new array.
    """
    bad = ~np.asarray(valid, dtype=bool)
    if not bad.any():
        return rot
    rot = rot.copy()
    ref_b = np.broadcast_to(ref, rot.shape)[bad]
    xn = x_new[bad]
    xl = np.linalg.norm(xn, axis=1)
    has_x = xl > min_length
    x = np.where(has_x[:, None], xn / np.where(has_x, xl, 1.0)[:, None], ref_b[:, :, 0])
    z = ref_b[:, :, 2] - np.sum(ref_b[:, :, 2] * x, axis=1)[:, None] * x
    y_alt = ref_b[:, :, 1] - np.sum(ref_b[:, :, 1] * x, axis=1)[:, None] * x
    use_alt = np.linalg.norm(z, axis=1) < 0.5
    z = frames.unit(np.where(use_alt[:, None], y_alt, z))
    rot[bad] = np.stack([x, np.cross(z, x), z], axis=-1)
    return rot


# --- centres of the plan (BFS sweeps: graph.bfs_distances) -----------------------------------


def _first_per_group(sorted_items, group_of_sorted):
    """Mask of the first item of each run of equal groups in a sorted sequence."""
    first = np.ones(sorted_items.size, dtype=bool)
    first[1:] = group_of_sorted[1:] != group_of_sorted[:-1]
    return first


def _centres(v_ptr, v_idx, labels, members, n, table=None, first=None):
    """Approximate graph centre of each component (the components of ``members``).
    ``first``: the BFS distances from ``members[0]`` (the lowest member), if at hand."""
    group = labels
    member_group = group[members]
    single = bool((member_group == member_group[0]).all())
    # members grouped by component, ascending inside each (one sort, before the sweeps)
    by_group = members if single else members[np.argsort(member_group, kind="stable")]

    def pick(score_keys):
        """Per component, the member with the smallest keys (last key first), lowest index
        on ties: a few passes keeping each component's minima, no sort."""
        cand = by_group
        for key in reversed(score_keys):
            vals = key[cand]
            if single:
                cand = cand[vals == vals.min()]
                continue
            starts = np.flatnonzero(_first_per_group(cand, group[cand]))
            low = np.minimum.reduceat(vals, starts)
            cand = cand[vals == np.repeat(low, np.diff(np.append(starts, cand.size)))]
        return cand[:1] if single else cand[_first_per_group(cand, group[cand])]

    source = pick(())  # lowest vertex of each component
    nearest = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    ecc = np.zeros(n, dtype=np.int64)
    spread = np.zeros(n, dtype=np.float64)
    for sweep in range(CENTRE_SWEEPS):
        if sweep == 0 and first is not None:  # members[0]'s part is done: the others only
            rest = source[source != members[0]]
            d = first if not rest.size else np.maximum(
                first, bfs_distances(v_ptr, v_idx, rest, n, table))
        else:
            d = bfs_distances(v_ptr, v_idx, source, n, table)
        nearest = np.minimum(nearest, d)
        ecc = np.maximum(ecc, d)
        spread += d.astype(np.float64) ** 2
        source = pick((-nearest,))  # farthest from every source so far
    # smallest estimated eccentricity; ties (common on grids) by the smaller spread
    return pick((spread, ecc))


# --- planning ---------------------------------------------------------------------------------


def plan_mesh(n_vertices, tris, keys=None, anchor_vertex=0):
    """Marching plan of a triangle mesh (see the module docstring for the rule).

    Parameters
    ----------
    n_vertices : int
    tris : (T, 3) int array
        Triangles (the fan triangulation of the faces).
    keys : sequence of (n, 3) arrays, optional
        The keys, used only to choose well-shaped frame triangles (jointly, symmetric).
    anchor_vertex : int
        Its component's root becomes the main root.

    Returns
    -------
    MarchingPlan

    Raises
    ------
    MorphError
        If there is no triangle, or the anchor vertex is in no triangle.
    """
    n = int(n_vertices)
    # C order: every pass below reads rows or the flat corner list (a fan of quads comes
    # transposed from fancy indexing; a strided copy in each pass costs ~0.1 s at 10^6)
    tris = np.ascontiguousarray(np.asarray(tris, dtype=np.int64).reshape(-1, 3))
    if tris.shape[0] == 0:
        raise MorphError("the mesh has no faces: MSI marching needs at least one triangle "
                         "(use method=\"linear\", or blend_polyline for a chain of edges)")
    if not 0 <= anchor_vertex < n:
        raise MorphError(f"anchor vertex {anchor_vertex} is out of range 0..{n - 1}")
    in_tri = np.zeros(n, dtype=bool)
    in_tri[tris.reshape(-1)] = True
    if not in_tri[anchor_vertex]:
        raise MorphError(
            f"anchor vertex {anchor_vertex} is in no face; choose a vertex of a face as anchor"
        )
    keys = None if keys is None else [np.asarray(k, dtype=np.float64) for k in keys]
    # the keys' triangle shapes on a second thread while this one builds the graph
    with parallel.Background(tris.shape[0], _joint_quality, keys, tris) as joint_quality:
        v_ptr, v_idx, table, labels, first = _vertex_graph(tris, n, in_tri)
        members = np.flatnonzero(in_tri)
        centre = _centres(v_ptr, v_idx, labels, members, n, table, first)
        quality = _topological_ties(joint_quality.result())
    main_label = labels[anchor_vertex]
    centre = centre[np.argsort(labels[centre] != main_label, kind="stable")]
    roots = _root_triangles(tris, centre, quality if keys is not None else None)
    level = bfs_distances(v_ptr, v_idx, roots.reshape(-1), n, table)
    del table
    order, parents, level_starts = _march(tris, quality, roots, level, v_ptr, v_idx, n)
    known = np.zeros(n, dtype=bool)
    known[roots.reshape(-1)] = True
    known[order] = True
    loose = np.flatnonzero(~known)
    return MarchingPlan(n, roots, order, parents, level_starts, loose)


def _topological_ties(quality):
    """Qualities rounded to multiples of ``QUALITY_STEP``: triangles equal in exact
    arithmetic (a regular grid, slivers of coincident vertices at 0 or 1e-17) then tie
    exactly, and the ranking's tie rule (lowest index) decides instead of rounding noise,
    which a rigid motion of the keys changes."""
    return np.round(quality / QUALITY_STEP) * QUALITY_STEP


def _joint_quality(keys, tris):
    """The smaller of the keys' ``triangle_quality`` per triangle (zeros without keys)."""
    if keys is None:
        return np.zeros(tris.shape[0])
    quality = triangle_quality(keys[0], tris)
    for k in keys[1:]:
        np.minimum(quality, triangle_quality(k, tris), out=quality)
    return quality


def _vertex_graph(tris, n, in_tri):
    """The vertex graph of the triangles: CSR (v_ptr, v_idx), its neighbour table (or
    None), component labels, and the BFS distances from the lowest vertex in a triangle
    (-1 outside its component)."""
    lo, hi = _tri_edges(tris, n)
    v_ptr, v_idx = csr_of_sorted_edges(lo, hi, n)
    table = neighbour_table(v_ptr, v_idx, n)
    members = np.flatnonzero(in_tri)
    first = bfs_distances(v_ptr, v_idx, members[:1], n, table)
    if (first[members] >= 0).all():  # one component (the common case): no union-find
        return v_ptr, v_idx, table, np.zeros(n, dtype=np.int64), first
    _, labels = connected_components(n, np.stack([lo, hi], axis=1))
    return v_ptr, v_idx, table, labels, first


def _march(tris, quality, roots, level, v_ptr, v_idx, n):
    """Levels and parent triangles of the march, all levels at once.

    ``level``: each vertex's hop distance from the roots (-1: unreached). Every vertex of a
    level has a frame triangle, so the march adds exactly the next BFS ring. A vertex D of
    level L
    takes its frame from a neighbour C of level L - 1 and a triangle around C whose
    vertices all have levels < L (so its highest level is C's); the candidates of all
    levels are ranked in one pass, grouped by D with C ascending, then the incidences of C
    ascending (the tie order of the module's rule).
    """
    idx = np.int32 if n < 2**31 - 1 and tris.size < 2**31 - 1 else np.int64  # half the traffic
    level = level.astype(idx)
    flat = tris.reshape(-1).astype(idx)
    # back pairs (D, C): C a neighbour of D one level lower; sorted by D, then C
    degree = np.diff(v_ptr)
    # (a neighbour of a reached vertex is reached: lc = -1 never meets a row of level 0)
    back = level[v_idx] == np.repeat(level - 1, degree)
    bd = np.repeat(np.arange(n, dtype=idx), degree)[back]
    bc = v_idx[back].astype(idx)
    del back, degree
    if bd.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, np.zeros((0, 3), dtype=np.int64), np.zeros(1, dtype=np.int64)
    # incidences (triangle, corner) of each C whose triangle's highest level is C's own
    # (filtered first, then grouped by C with a stable sort: ascending incidences per C)
    lev_corner = level[flat].reshape(-1, 3)  # one gather; a max over axis 1 is slow in numpy
    top = np.maximum(np.maximum(lev_corner[:, 0], lev_corner[:, 1]), lev_corner[:, 2])
    own = np.flatnonzero(lev_corner == top[:, None]).astype(idx)
    del lev_corner, top
    q_inc = own[np.argsort(flat[own], kind="stable")]
    del own
    q_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat[q_inc], minlength=n), out=q_ptr[1:])
    # what the ranking reads of each incidence, in q_inc order: the corners after and before
    # C and the triangle's quality (the candidates of one C are then a contiguous run)
    corner = q_inc % 3
    q_nxt = flat[q_inc + np.where(corner == 2, -2, 1).astype(idx)]
    q_prv = flat[q_inc + np.where(corner == 0, 2, -1).astype(idx)]
    q_quality = quality[q_inc // 3]
    del corner
    b_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(bd, minlength=n), out=b_ptr[1:])
    b_first = b_ptr[:-1].astype(idx)
    b_count = np.diff(b_ptr).astype(idx)
    # the candidates in blocks of D (small arrays: cached, and no fresh pages per call)
    # (independent blocks: on two threads when large)
    spans = [(b_ptr[lo], b_ptr[min(lo + MARCH_BLOCK, n)]) for lo in range(0, n, MARCH_BLOCK)]

    def block(span):
        j0, j1 = span
        return _best_frames(bd[j0:j1], bc[j0:j1], bc, b_first, b_count, q_ptr, q_nxt, q_prv,
                            q_quality, n, idx)

    parts = parallel.map_tasks(block, [s for s in spans if s[1] > s[0]], size=bd.size)
    d = np.concatenate([part[0] for part in parts])
    at = np.concatenate([part[1] for part in parts])  # positions in q_inc
    flip = np.concatenate([part[2] for part in parts])
    # level by level, vertex index ascending within a level (d is ascending already)
    lev = level[d]
    # numpy's stable sort of 16-bit keys is a radix sort (5x faster on scrambled meshes)
    by_level = np.argsort(lev.astype(np.uint16) if lev.max() < 2**16 else lev, kind="stable")
    order = d[by_level]
    at, flip = at[by_level], flip[by_level]
    # (A, B, C) = (corner before C, corner after C, C), swapped when D is next to t[k+2]
    nxt, prv = q_nxt[at], q_prv[at]
    parents = np.empty((order.size, 3), dtype=np.int64)
    parents[:, 0] = np.where(flip, nxt, prv)
    parents[:, 1] = np.where(flip, prv, nxt)
    parents[:, 2] = flat[q_inc[at]]
    level_starts = np.zeros(int(lev.max()) + 1, dtype=np.int64)
    np.cumsum(np.bincount(lev - 1, minlength=int(lev.max())), out=level_starts[1:])
    return order, parents, level_starts


def _best_frames(bd, bc_block, bc, b_first, b_count, q_ptr, q_nxt, q_prv, q_quality, n, idx):
    """The frame of each D of one block of back pairs (D, C) (sorted by D, then C):
    (D, position in q_inc of C's chosen incidence, flip) per D. See ``_march``."""
    # the candidates: each pair's run of C's incidences (positions `off` into the q arrays)
    starts = q_ptr[bc_block].astype(idx)
    runs = (q_ptr[bc_block + 1] - q_ptr[bc_block]).astype(idx)
    off = np.repeat(starts - np.cumsum(runs, dtype=idx) + runs, runs)
    off += np.arange(off.size, dtype=idx)
    d = np.repeat(bd, runs)
    nxt, prv = q_nxt[off], q_prv[off]
    # wings: B (nxt or prv) is also a back neighbour of D; D's back list is short
    count = np.repeat(b_count[bd], runs)
    at = np.repeat(b_first[bd], runs)  # every D has a back neighbour: its candidates' own C
    nb = bc[at]
    # kept apart (B after C, B before C): the best one's flip is read off them, no lookup
    wing_n, wing_p = nb == nxt, nb == prv
    sel = np.flatnonzero(count > 1)
    at = at[sel]
    for k in range(1, WING_SCAN):
        at += 1
        nb = bc[at]
        wing_n[sel] |= nb == nxt[sel]
        wing_p[sel] |= nb == prv[sel]
        keep = count[sel] > k + 1
        sel, at = sel[keep], at[keep]
        if not sel.size:
            break
    pair_key = bd.astype(np.int64) * n + bc_block  # sorted

    def is_back(dd, u):
        key = dd.astype(np.int64) * n + u
        pos = np.minimum(np.searchsorted(pair_key, key), pair_key.size - 1)
        return pair_key[pos] == key

    long = np.flatnonzero(count > WING_SCAN)
    if long.size:  # hubs with many back neighbours: look the pairs up
        wing_n[long] = is_back(d[long], nxt[long])
        wing_p[long] = is_back(d[long], prv[long])
    wing = wing_n | wing_p
    q_tri = q_quality[off]
    score = (wing & (q_tri > WING_MIN)) * 2.0 + q_tri
    # best per D (candidates are grouped by D): the highest score, the first one on ties
    starts = np.flatnonzero(_first_per_group(d, d))
    sizes = np.diff(np.append(starts, d.size))
    best = np.flatnonzero(score == np.repeat(np.maximum.reduceat(score, starts), sizes))
    best = best[_first_per_group(best, d[best])]
    # which corner is D's neighbour (only a wing's B is): then the cyclic order flips
    flip = wing_p[best] & ~wing_n[best]
    return d[best].astype(np.int64), off[best].astype(np.int64), flip


def _tri_edges(tris, n):
    """Distinct edges of valid triangles as two arrays (lo, hi), lo < hi, sorted by lo then
    hi (no re-validation: a hot path). The keys are written column by column into one
    buffer (a fan of quads comes transposed; whole-array temporaries cost fresh pages)."""
    t = tris.shape[0]
    key = np.empty(3 * t, dtype=np.int64)
    larger = np.empty(t, dtype=np.int64)
    for k in range(3):
        a, b = tris[:, k], tris[:, (k + 1) % 3]
        part = key[k * t:(k + 1) * t]
        np.minimum(a, b, out=part)
        part *= n
        np.maximum(a, b, out=larger)
        part += larger
    key.sort()  # in place; then keep the first of each run (np.unique's copies avoided)
    keep = np.empty(key.size, dtype=bool)
    keep[:1] = True
    np.not_equal(key[1:], key[:-1], out=keep[1:])
    return np.divmod(key[keep], n)


def _root_triangles(tris, centre, quality):
    """For each centre vertex, its lowest-index triangle that is not degenerate in either key
    (``quality`` (T,) > ROOT_MIN; the best one if none is), rolled so that the centre comes
    first. ``quality`` None: the lowest-index triangle."""
    n_c = centre.size
    pos = np.full(int(tris.max()) + 1, -1, dtype=np.int64)
    pos[centre] = np.arange(n_c)
    t_idx, corner = np.nonzero(pos[tris] >= 0)
    quality = quality[t_idx] if quality is not None else np.ones(t_idx.size)
    which = pos[tris[t_idx, corner]]
    pick = np.lexsort((t_idx, np.where(quality > ROOT_MIN, 0.0, 2.0 - quality), which))
    t_idx, corner, which = t_idx[pick], corner[pick], which[pick]
    first = _first_per_group(which, which)
    t_idx, corner, which = t_idx[first], corner[first], which[first]
    tri = tris[t_idx]
    rows = np.arange(tri.shape[0])
    rolled = np.stack([tri[rows, (corner + k) % 3] for k in range(3)], axis=1)
    out = np.empty((n_c, 3), dtype=np.int64)
    out[which] = rolled
    return out


# --- encoding ---------------------------------------------------------------------------------


def root_frames(p, roots):
    """Root frames (K, 3, 3): origin r0, X = unit(r1 - r0), Z = unit((r1 - r0) x (r2 - r0))."""
    r0, r1, r2 = p[roots[:, 0]], p[roots[:, 1]], p[roots[:, 2]]
    # frame_from_points(a, b, c): X = unit(c - b), Z = unit((b - a) x (c - b))
    rot, _ = frames.frame_from_points(r2, r0, r1)
    return rot


def _check_key(plan, p):
    p = np.asarray(p, dtype=np.float64)
    if p.shape != (plan.n_vertices, 3):
        raise MorphError(f"key has shape {p.shape}, the mesh has ({plan.n_vertices}, 3)")
    finite = np.all(np.isfinite(p), axis=1)
    if not finite.all():
        raise MorphError(f"vertex {int(np.flatnonzero(~finite)[0])} has a non-finite coordinate")
    return p


def _position_maps(plan):
    """(pos, root_of): each vertex's position in ``order`` and its root's row (-1 if none)."""
    n = plan.n_vertices
    pos = np.full(n, -1, dtype=np.int64)
    pos[plan.order] = np.arange(plan.order.size)
    root_of = np.full(n, -1, dtype=np.int64)
    for k in range(3):
        root_of[plan.roots[:, k]] = np.arange(plan.roots.shape[0])
    return pos, root_of


def _length_floor(rho, root_shape):
    """Length below which a frame edge counts as zero (see ``tol.edge_floor``)."""
    scale = max(float(np.max(rho, initial=0.0)), float(np.max(root_shape[:, :2], initial=0.0)))
    return tol.edge_floor * scale


def _frames_checked(a, b, c, floor):
    """``frames.frame_from_points`` with edges of at most ``floor`` counting as degenerate."""
    rot, valid = frames.frame_from_points(a, b, c)
    valid &= (np.linalg.norm(b - a, axis=-1) > floor) & (np.linalg.norm(c - b, axis=-1) > floor)
    return rot, valid


def _placing_frames(plan, p, root_rot, rows, rot, valid, maps=None, floor=0.0):
    """Resolve undefined frames of marched vertices ``rows`` (positions in ``order``): the
    frame of C's own triangle, or the first defined one up the chain (a vectorized loop up
    the chains, a few steps). ``maps``: ``_position_maps(plan)``, if already at hand.
    ``floor``: edges this short count as zero (``_length_floor``)."""
    pos, root_of = _position_maps(plan) if maps is None else maps
    rot = rot.copy()
    b, c = p[plan.parents[rows, 1]], p[plan.parents[rows, 2]]
    ref = np.empty((rows.size, 3, 3))
    todo = np.arange(rows.size)
    vertex = plan.parents[rows, 2]  # whose placing frame we need: C's
    while todo.size:
        v = vertex[todo]
        r = root_of[v]
        at_root = r >= 0
        ref[todo[at_root]] = root_rot[r[at_root]]
        todo, v = todo[~at_root], v[~at_root]
        if not todo.size:
            break
        prow = pos[v]
        A, B, C = (p[plan.parents[prow, k]] for k in range(3))
        fr, ok = _frames_checked(A, B, C, floor)
        ref[todo[ok]] = fr[ok]
        todo = todo[~ok]
        vertex[todo] = plan.parents[prow[~ok], 2]
        # (an undefined frame up the chain is itself turned onto its X; C's own placing frame
        # is then the first defined one above it: the same in encode and decode)
    return fallback_frames(rot, valid, c - b, ref, floor)


def _local_block(x, y, z, ia, ib, ic, iw):
    """Local coordinates of vertices ``iw`` in the frames <ia, ib, ic> of the coordinate rows
    x, y, z: (lx, ly, lz, rho, shaped, shortest, quat), where ``shaped`` says the frame's
    edges are not collinear, ``shortest`` is the smaller squared frame edge (for the length
    floor, which needs every rho first; see ``_local_spherical``) and ``quat`` (k, 4) the
    frames as quaternions."""
    ax, ay, az = x[ia], y[ia], z[ia]  # 1-D gathers by intp indices (see ``graph.bfs_distances``)
    bx, by, bz = x[ib], y[ib], z[ib]
    cx, cy, cz = x[ic], y[ic], z[ic]
    dx, dy, dz = x[iw], y[iw], z[iw]
    dx -= cx
    dy -= cy
    dz -= cz
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = cx - bx, cy - by, cz - bz
    zx, zy, zz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    v2 = vx * vx + vy * vy + vz * vz
    z2 = zx * zx + zy * zy + zz * zz
    u2 = ux * ux + uy * uy + uz * uz
    shaped = z2 > tol.collinear_sin ** 2 * u2 * v2  # False if an edge has length 0
    iv = 1.0 / np.sqrt(np.where(shaped, v2, 1.0))
    iz = 1.0 / np.sqrt(np.where(shaped, z2, 1.0))
    # Y = Z x X = (z x e2) / (|z| |e2|)
    iy = iv * iz
    yx, yy, yz = (zy * vz - zz * vy) * iy, (zz * vx - zx * vz) * iy, (zx * vy - zy * vx) * iy
    vx, vy, vz, zx, zy, zz = vx * iv, vy * iv, vz * iv, zx * iz, zy * iz, zz * iz
    return ((vx * dx + vy * dy + vz * dz), (yx * dx + yy * dy + yz * dz),
            (zx * dx + zy * dy + zz * dz), np.sqrt(dx * dx + dy * dy + dz * dz), shaped,
            np.minimum(u2, v2), _quat_of_axes(vx, vy, vz, yx, yy, yz, zx, zy, zz))


def _quat_of_axes(xx, xy, xz, yx, yy, yz, zx, zy, zz):
    """Unit quaternions as rows (w, x, y, z) of the frames with columns X = (xx, xy, xz),
    Y, Z: the rule of ``frames.quat_from_matrix`` (Shepperd's largest pivot, accurate at
    every angle) on coordinate rows, the pivot's formulas picked by ``np.choose``."""
    # matrix m[i, j] = component i of axis j: m00 = xx, m01 = yx, m02 = zx, m10 = xy, ...
    t = (1.0 + xx + yy + zz, 1.0 + xx - yy - zz, 1.0 - xx + yy - zz, 1.0 - xx - yy + zz)
    k = np.argmax(np.stack(t), axis=0)
    r = 2.0 * np.sqrt(np.choose(k, t))  # 4 |q_k| for the largest |q_k|
    quarter = 0.25 * r
    d1, d2, d3 = yz - zy, zx - xz, xy - yx  # m21 - m12, m02 - m20, m10 - m01
    s1, s2, s3 = yx + xy, zx + xz, zy + yz  # m01 + m10, m02 + m20, m12 + m21
    q = np.empty((4, r.size))
    inv = 1.0 / r
    q[0] = np.choose(k, (quarter, d1 * inv, d2 * inv, d3 * inv))
    q[1] = np.choose(k, (d1 * inv, quarter, s1 * inv, s2 * inv))
    q[2] = np.choose(k, (d2 * inv, s1 * inv, quarter, s3 * inv))
    q[3] = np.choose(k, (d3 * inv, s2 * inv, s3 * inv, quarter))
    q /= np.sqrt(np.einsum("ij,ij->j", q, q))
    return q


def _local_spherical(plan, p, rf, root_shape):
    """Spherical coordinates (M, 3) of each marched vertex in its frame <A, B, C>, those
    frames as quaternions, rows (4, M), and the root frames and shapes
    (``_root_frames_checked``: degenerate roots get a frame from the geometry).

    The frame of ``frames.frame_from_points`` (X = unit(C - B), Z = unit(e1 x e2), the same
    degeneracy test), written out on coordinate rows because it runs on every vertex, in
    one pass over blocks of vertices (small arrays stay cached). Frames with an edge at most
    the length floor (``_length_floor`` of all steps rho and the root sides ``root_shape``)
    are then degenerate as well; those go through ``_placing_frames`` as in decoding.
    """
    x, y, z = np.ascontiguousarray(p.T)
    pa, pb, pc = (np.ascontiguousarray(plan.parents[:, k]) for k in range(3))
    m = plan.order.size
    lx, ly, lz, rho, shortest = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    ok = np.empty(m, dtype=bool)
    quat = np.empty((4, m))  # rows w, x, y, z
    for k in range(0, m, ENCODE_BLOCK):
        blk = slice(k, k + ENCODE_BLOCK)
        lx[blk], ly[blk], lz[blk], rho[blk], ok[blk], shortest[blk], quat[:, blk] = _local_block(
            x, y, z, pa[blk], pb[blk], pc[blk], plan.order[blk])
    floor = _length_floor(rho, root_shape)
    rf, root_shape = _root_frames_checked(plan, p, rf, root_shape, floor)
    ok &= shortest > floor * floor
    if not ok.all():
        bad = np.flatnonzero(~ok)
        pts = [p[plan.parents[bad, k]] for k in range(3)]
        rot, _ = frames.frame_from_points(*pts)
        rot = _placing_frames(plan, p, rf, bad, rot, np.zeros(bad.size, bool), floor=floor)
        quat[:, bad] = frames.quat_from_matrix(rot).T
        lx[bad], ly[bad], lz[bad] = np.einsum("nji,nj->ni", rot, p[plan.order[bad]] - pts[2]).T
    out = np.empty((m, 3))
    out[:, 0] = rho  # |D - C|: the frame is orthonormal
    theta = np.arctan2(ly, lx)
    out[:, 1] = np.where(theta == -np.pi, np.pi, theta)  # as frames.to_spherical
    out[:, 2] = np.arctan2(lz, np.hypot(lx, ly))
    return out, quat, rf, root_shape


def _root_frames_checked(plan, p, rf, root_shape, floor):
    """Root frames ``rf`` (K, 3, 3) and ``root_shape`` (K, 3) with every degenerate root
    triangle (an edge within ``floor``, or collinear to ``tol.collinear_sin``) given a frame
    built from its component's geometry (``anchor.frame_from_nodes`` of r1, r2 and the
    component's vertices in plan order) instead of rounding noise: every frame that falls
    back on it, and so every turn of the code, then moves with a rigid motion of the key.
    ``decode`` puts r1 on X and r2 in the XY plane at the root angle, which stays true: the
    angle becomes 0 where X does not come from r1 or r2 is at r0, and r2 is on the X line
    where Z comes from a later vertex. The main root's nodes go on with the other roots' r0
    and the loose vertices (placed in its frame). Returns new arrays where a root changes."""
    roots = plan.roots
    r0, r1, r2 = (p[roots[:, k]] for k in range(3))
    l1, l2 = root_shape[:, 0], root_shape[:, 1]
    shaped = (l1 > floor) & (l2 > floor) & (
        np.linalg.norm(np.cross(r1 - r0, r2 - r0), axis=1) > tol.collinear_sin * l1 * l2)
    if shaped.all():
        return rf, root_shape
    rf, root_shape = rf.copy(), root_shape.copy()
    # each marched vertex's component: linked to its C, the roots' corners to their r0
    links = np.concatenate([np.stack([plan.order, plan.parents[:, 2]], axis=1),
                            roots[:, [0, 1]], roots[:, [0, 2]]])
    _, labels = connected_components(plan.n_vertices, links)
    marched_label = labels[plan.order]
    for k in np.flatnonzero(~shaped):
        members = plan.order[marched_label == labels[roots[k, 0]]]
        nodes = np.concatenate([roots[k, 1:], members])
        if k == 0:
            # what hangs on the main root frame comes after its own component: where that
            # is one line, its frame's turn about the line places the other components and
            # the loose vertices, so it comes from them, not from the world axes
            nodes = np.concatenate([nodes, roots[1:, 0], plan.loose])
        rf[k], first = frame_from_nodes(r0[k], p[nodes], floor)
        if first != 0 or l2[k] <= floor:
            root_shape[k, 2] = 0.0  # r1 or r2 at r0 (within the floor): the angle is noise
    return rf, root_shape


def _frame_turns(plan, rf, quat):
    """Quaternions as rows (4, M): each placing frame (``quat``, rows too) relative to the
    frame that placed its C (the root frame for a root's vertex): the chain of relative rigid
    transforms ``decode`` composes."""
    pos, root_of = _position_maps(plan)
    c = plan.parents[:, 2]
    r = root_of[c]
    at_root = r >= 0
    src = np.where(at_root, 0, pos[c])
    aw, ax, ay, az = (quat[k][src] for k in range(4))  # the frame of C (conjugated below)
    if at_root.any():
        rq = frames.quat_from_matrix(rf)[r[at_root]]
        for row, k in zip((aw, ax, ay, az), range(4)):
            row[at_root] = rq[:, k]
    bw, bx, by, bz = quat
    turn = np.empty((4, c.size))
    turn[0] = aw * bw + ax * bx + ay * by + az * bz  # conj(a) * b
    turn[1] = aw * bx - ax * bw - ay * bz + az * by
    turn[2] = aw * by + ax * bz - ay * bw - az * bx
    turn[3] = aw * bz - ax * by + ay * bx - az * bw
    turn /= np.sqrt(np.einsum("ij,ij->j", turn, turn))  # unit: no drift down long chains
    return turn


def encode(plan, p):
    """Intrinsic set of key ``p`` (n, 3) under ``plan``, all vertices at once."""
    p = _check_key(plan, p)
    roots = plan.roots
    rf = root_frames(p, roots)
    r0, r1, r2 = (p[roots[:, k]] for k in range(3))
    e1, e2 = r1 - r0, r2 - r0
    gamma = np.arctan2(np.linalg.norm(np.cross(e1, e2), axis=1), np.sum(e1 * e2, axis=1))
    root_shape = np.stack([np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1), gamma], 1)
    local, quat, rf, root_shape = _local_spherical(plan, p, rf, root_shape)
    turn = _frame_turns(plan, rf, quat)
    del quat
    main_rot, main_org = rf[0], r0[0]
    root_offset = frames.rotate_points(r0 - main_org, main_rot.T)
    root_rotation = frames.quat_from_matrix(np.einsum("ji,kjl->kil", main_rot, rf))
    loose = frames.rotate_points(p[plan.loose] - main_org, main_rot.T)

    def sph(v):
        return np.stack(frames.to_spherical(v), axis=1).reshape(-1, 3)

    return MeshIntrinsics(local, root_shape, sph(root_offset), root_rotation, sph(loose), turn)


def share_polar_codes(i0, i1):
    """Two keys' intrinsic sets with ``share_polar_angles`` applied to every direction."""
    out = [dict(vars(i0)), dict(vars(i1))]
    # the floors of decoding (``_length_floor``), and the same fraction of the root sides
    # for the offsets of roots and loose vertices
    floors = [_length_floor(i.local[:, 0], i.root_shape) for i in (i0, i1)]
    for name in ("local", "root_offset", "loose"):
        out[0][name], out[1][name] = share_polar_angles(getattr(i0, name), getattr(i1, name),
                                                        *floors)
    return MeshIntrinsics(**out[0]), MeshIntrinsics(**out[1])


def interpolate(i0, i1, f):
    """Intrinsic set at blend value f (a scalar: f(t), not t)."""
    return MeshIntrinsics(
        lerp_spherical(i0.local, i1.local, f),
        (1.0 - f) * i0.root_shape + f * i1.root_shape,
        lerp_spherical(i0.root_offset, i1.root_offset, f),
        slerp_rotations(i0.root_rotation, i1.root_rotation, f),
        lerp_spherical(i0.loose, i1.loose, f),
        slerp_rotations(i0.turn.T, i1.turn.T, f).T,
    )


class Interpolator:
    """``interpolate(i0, i1, f)`` for many f: the differences are taken once, so each call
    is one multiply-add per quantity (the preview's per-frame path)."""

    def __init__(self, i0, i1):
        self.i0, self.i1 = i0, i1
        self.d_local = i1.local - i0.local
        self.d_local[:, 1] = shortest_angle(i0.local[:, 1], i1.local[:, 1])
        # the turns' slerp as q0 * (cos(f a / 2), sin(f a / 2) u), with q0^-1 q1 the turn
        # by a about u (the shorter way): one product per call
        # rows (4, M) contiguous: each call reads them row by row
        rel = np.ascontiguousarray(
            shorter_turn(frames.quat_mul(frames.quat_conj(i0.turn.T), i1.turn.T)).T)
        vec = np.sqrt(np.einsum("ij,ij->j", rel[1:], rel[1:]))
        self.half_angle = np.arctan2(vec, rel[0])
        self.axis = rel[1:] / np.where(vec > 0.0, vec, 1.0)  # rows (3, M)

    def at(self, f):
        """Intrinsic set at blend value f (a scalar); equal to ``interpolate(i0, i1, f)``."""
        i0, i1 = self.i0, self.i1
        return MeshIntrinsics(
            i0.local + f * self.d_local,
            (1.0 - f) * i0.root_shape + f * i1.root_shape,
            lerp_spherical(i0.root_offset, i1.root_offset, f),
            slerp_rotations(i0.root_rotation, i1.root_rotation, f),
            lerp_spherical(i0.loose, i1.loose, f),
            self._turn(f),
        )

    def _turn(self, f):
        if f == 0.0:
            return self.i0.turn
        a = f * self.half_angle
        bw, sa = np.cos(a), np.sin(a)
        bx, by, bz = self.axis[0] * sa, self.axis[1] * sa, self.axis[2] * sa
        aw, ax, ay, az = self.i0.turn
        out = np.empty((4, a.size))
        out[0] = aw * bw - ax * bx - ay * by - az * bz
        out[1] = aw * bx + ax * bw + ay * bz - az * by
        out[2] = aw * by - ax * bz + ay * bw + az * bx
        out[3] = aw * bz + ax * by - ay * bx + az * bw
        return out


# --- decoding ---------------------------------------------------------------------------------


def decode(plan, intr, workspace=None):
    """Positions (n, 3) from an intrinsic set, in the main root frame (main r0 at the
    origin, its frame the world axes).

    A chain of relative rigid transforms: the frame placing a vertex D is the frame that
    placed its C turned by D's ``turn`` (the roots' frames at the top), and D = C + frame
    (rho, theta, phi). No frame is rebuilt from decoded positions, so rounding adds up
    along the chain instead of being multiplied at every level (a frame built on its
    triangle's decoded corners turns by their errors over its edge lengths, which the next
    level multiplies again: a 720-degree twisted tube's key came back off by its size).
    One vectorized step per level; ``workspace`` (a dict the caller keeps) caches per-plan
    arrays between calls.
    """
    n = plan.n_vertices
    m = plan.order.size
    roots = plan.roots
    k_roots = roots.shape[0]
    rrot = frames.matrix_from_quat(intr.root_rotation)
    org = frames.from_spherical(*intr.root_offset.T)
    a1, a2, gamma = intr.root_shape.T
    corners = np.stack([org, org + rrot[:, :, 0] * a1[:, None],
                        org + rrot[:, :, 0] * (a2 * np.cos(gamma))[:, None]
                        + rrot[:, :, 1] * (a2 * np.sin(gamma))[:, None]], axis=1)  # (K, 3, 3)
    # Positions and frames are kept by row of ``order`` (then the roots' corners, 3 per
    # root): a level reads the rows of the levels just before it and writes one slice, so
    # the loop stays in cache instead of scattering over all n vertices.
    state = np.empty((7, m + 3 * k_roots))  # rows x, y, z, qw, qx, qy, qz
    state[:3, m:] = corners.reshape(-1, 3).T
    state[3:, m:] = np.repeat(frames.unit(intr.root_rotation), 3, axis=0).T
    rho, theta, phi = intr.local[:, 0], intr.local[:, 1], intr.local[:, 2]
    rc = rho * np.cos(phi)  # the local vector of frames.from_spherical, as three rows
    lx, ly, lz = rc * np.cos(theta), rc * np.sin(theta), rho * np.sin(phi)
    tw, tx, ty, tz = (np.ascontiguousarray(row) for row in intr.turn)
    ws = {} if workspace is None else workspace
    if "c_row" not in ws:
        pos, root_of = _position_maps(plan)
        corner_of = np.zeros(n, dtype=np.int64)
        for k in range(3):
            corner_of[roots[:, k]] = k
        c = plan.parents[:, 2]
        ws["c_row"] = np.where(pos[c] >= 0, pos[c], m + 3 * root_of[c] + corner_of[c])
    c_row, starts = ws["c_row"], plan.level_starts
    X, Y, Z, QW, QX, QY, QZ = state
    for level in range(plan.n_levels):
        s, e = starts[level], starts[level + 1]
        c = c_row[s:e]
        aw, ax, ay, az = QW[c], QX[c], QY[c], QZ[c]
        bw, bx, by, bz = tw[s:e], tx[s:e], ty[s:e], tz[s:e]
        qw = aw * bw - ax * bx - ay * by - az * bz  # q = (C's frame) * (D's turn)
        qx = aw * bx + ax * bw + ay * bz - az * by
        qy = aw * by - ax * bz + ay * bw + az * bx
        qz = aw * bz + ax * by - ay * bx + az * bw
        QW[s:e], QX[s:e], QY[s:e], QZ[s:e] = qw, qx, qy, qz
        # D = C + q l q*, as l + 2 w (u x l) + 2 u x (u x l) with u = (qx, qy, qz)
        vx, vy, vz = lx[s:e], ly[s:e], lz[s:e]
        cx = qy * vz - qz * vy
        cy = qz * vx - qx * vz
        cz = qx * vy - qy * vx
        X[s:e] = X[c] + vx + 2.0 * (qw * cx + qy * cz - qz * cy)
        Y[s:e] = Y[c] + vy + 2.0 * (qw * cy + qz * cx - qx * cz)
        Z[s:e] = Z[c] + vz + 2.0 * (qw * cz + qx * cy - qy * cx)
    p = np.zeros((n, 3))
    p[plan.order] = state[:3, :m].T
    p[roots.reshape(-1)] = corners.reshape(-1, 3)
    if plan.loose.size:
        p[plan.loose] = frames.from_spherical(*intr.loose.T)
    return p
