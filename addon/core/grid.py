"""Quad grids (19.4) and Bezier triangle nets (19.5.1) by MSI.

Both structures place every node from three earlier nodes, by its spherical coordinates in
their local frame ``<A, B, C>`` (origin C, definition 19.3.1). With node (i, j):

* interior nodes (i, j >= 1): ``<P_{i-1,j}, P_{i-1,j-1}, P_{i,j-1}>`` (notes, errata 3; for
  a net P_{i,j,k} with k = n - i - j this is ``<P_{i-1,j,k+1}, P_{i-1,j-1,k+2},
  P_{i,j-1,k+1}>``, errata 4);
* boundary rows and columns are chains (definition 19.3.1): P_{i,0} in
  ``<P_{i-3,0}, P_{i-2,0}, P_{i-1,0}>`` with P_{-1,0} = P_{0,1}, and P_{0,j} in
  ``<P_{0,j-3}, P_{0,j-2}, P_{0,j-1}>`` with P_{0,-1} = P_{1,0};
* the three initial nodes P_00, P_01, P_10 keep ``rho_01``, ``rho_10`` and the angle gamma at
  P_00 (19.4.1 / 19.5.1); their frame (origin P_00, X towards P_01, Z the normal of the
  three) is the anchor frame of the chapter.

Each node depends only on nodes with a smaller i + j, so decoding is one vectorized step per
anti-diagonal (m + n steps for a grid, n for a net). Collinear frames (a straight boundary
row, a flat degenerate cell): the frame that placed C is reused, turned onto the new X axis
(the chapter's T_i := T_{i-1}), in encoding and decoding alike.

Point order: a grid is an array (m + 1, n + 1, 3), node (i, j) at ``[i, j]``. A Bezier net of
degree n is an array ((n + 1)(n + 2) / 2, 3) of P_{i,j,k} in lexicographic order of (i, j)
with k = n - i - j: P_{0,0,n}, P_{0,1,n-1}, ..., P_{0,n,0}, P_{1,0,n-1}, ..., P_{n,0,0}
(see :func:`net_index`). Results come back in the same order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import anchor as anc
from . import frames
from .anchor import frame_from_nodes
from .errors import MorphError
from .marching import (
    fallback_frames,
    lerp_spherical,
    share_polar_angles,
)
from .mesh import METHODS, anchor_frame, anchor_triangle
from .mesh_closure import MeshClosure
from .tolerances import tol

__all__ = [
    "TriplePlan",
    "grid_plan",
    "net_plan",
    "net_index",
    "grid_triangles",
    "grid_quads",
    "duplicated_seams",
    "has_pole_line",
    "net_triangles",
    "encode_triples",
    "decode_triples",
]


@dataclass(frozen=True)
class TriplePlan:
    """Nodes placed from three earlier nodes: ``root`` (r0, r1, r2), then ``order`` with
    ``parents`` (A, B, C) per node, level by level (``level_starts``)."""

    n_vertices: int
    root: np.ndarray  # (3,)
    order: np.ndarray  # (M,)
    parents: np.ndarray  # (M, 3)
    level_starts: np.ndarray  # (L + 1,)

    @property
    def n_levels(self):
        return self.level_starts.size - 1


def _lattice_plan(nodes_ij, index):
    """Plan for a set of (i, j) nodes containing (0, 0), (0, 1), (1, 0); ``index(i, j)``
    maps node coordinates to flat indices."""
    i, j = nodes_ij[:, 0], nodes_ij[:, 1]
    root = np.array([index(0, 0), index(0, 1), index(1, 0)], dtype=np.int64)
    rest = ~(((i == 0) & (j <= 1)) | ((i == 1) & (j == 0)))
    i, j = i[rest], j[rest]
    a = np.empty(i.size, dtype=np.int64)
    b = np.empty_like(a)
    c = np.empty_like(a)
    inner = (i >= 1) & (j >= 1)
    a[inner] = index(i[inner] - 1, j[inner])
    b[inner] = index(i[inner] - 1, j[inner] - 1)
    c[inner] = index(i[inner], j[inner] - 1)

    def chain(k, at):  # node k - 3, k - 2, k - 1 of a boundary chain, with the -1 node mapped
        def node(m):
            return np.where(m >= 0, at(np.maximum(m, 0)), at_minus_one)
        return node(k - 3), node(k - 2), node(k - 1)

    col = (j == 0) & (i >= 2)
    at_minus_one = index(0, 1)  # P_{-1,0} = P_{0,1}
    a[col], b[col], c[col] = chain(i[col], lambda m: index(m, 0))
    row = (i == 0) & (j >= 2)
    at_minus_one = index(1, 0)  # P_{0,-1} = P_{1,0}
    a[row], b[row], c[row] = chain(j[row], lambda m: index(0, m))
    level = i + j
    order_idx = np.argsort(level, kind="stable")
    level = level[order_idx]
    flat = index(i, j)[order_idx]
    parents = np.stack([a, b, c], axis=1)[order_idx]
    _, counts = np.unique(level, return_counts=True)
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return root, flat.astype(np.int64), parents, starts


def grid_plan(m, n):
    """Plan of a grid with nodes (i, j), i = 0..m, j = 0..n (m, n >= 1)."""
    if m < 1 or n < 1:
        raise MorphError(f"a quad grid needs at least 2 x 2 nodes, got {m + 1} x {n + 1}")
    ii, jj = np.meshgrid(np.arange(m + 1), np.arange(n + 1), indexing="ij")
    nodes = np.stack([ii.ravel(), jj.ravel()], axis=1)
    root, order, parents, starts = _lattice_plan(nodes, lambda i, j: i * (n + 1) + j)
    return TriplePlan((m + 1) * (n + 1), root, order, parents, starts)


def net_index(degree, i, j):
    """Flat index of P_{i,j,degree-i-j} in the lexicographic (i, j) order."""
    i = np.asarray(i)
    return i * (degree + 1) - (i * (i - 1)) // 2 + np.asarray(j)


def net_plan(degree):
    """Plan of a Bezier triangle net of the given degree (>= 1)."""
    if degree < 1:
        raise MorphError(f"a Bezier triangle net needs degree >= 1, got {degree}")
    nodes = np.array([(i, j) for i in range(degree + 1) for j in range(degree + 1 - i)])
    root, order, parents, starts = _lattice_plan(nodes, lambda i, j: net_index(degree, i, j))
    return TriplePlan(len(nodes), root, order, parents, starts)


def grid_triangles(m, n):
    """Triangles of a grid's cells: (P_ij, P_i,j+1, P_i+1,j), (P_i+1,j+1, P_i+1,j, P_i,j+1)."""
    ii, jj = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    a = (ii * (n + 1) + jj).ravel()
    right, down = a + 1, a + n + 1
    return np.concatenate([np.stack([a, right, down], 1), np.stack([down + 1, down, right], 1)])


def net_triangles(degree):
    """Triangles of a Bezier net: (i, j), (i, j+1), (i+1, j) and (i+1, j+1), (i+1, j), (i, j+1)."""
    up = [(i, j) for i in range(degree) for j in range(degree - i)]
    down = [(i, j) for i in range(degree - 1) for j in range(degree - 1 - i)]
    up = np.array(up).reshape(-1, 2)
    down = np.array(down).reshape(-1, 2)
    ix = lambda i, j: net_index(degree, i, j)  # noqa: E731
    t_up = np.stack([ix(up[:, 0], up[:, 1]), ix(up[:, 0], up[:, 1] + 1), ix(up[:, 0] + 1, up[:, 1])], 1)
    if down.size == 0:
        return t_up
    t_down = np.stack([ix(down[:, 0] + 1, down[:, 1] + 1), ix(down[:, 0] + 1, down[:, 1]),
                       ix(down[:, 0], down[:, 1] + 1)], 1)
    return np.concatenate([t_up, t_down])


# --- encoding and decoding ----------------------------------------------------------------


def _root_frame(r0, r1, r2):
    # frame_from_points(a, b, c): X = unit(c - b), Z = unit((b - a) x (c - b))
    rot, _ = frames.frame_from_points(r2[None], r0[None], r1[None])
    return rot[0]


def _root_frame_checked(p, plan, floor, gamma):
    """(frame, gamma) of the root (P_00, P_01, P_10): the chapter's frame, or where the
    root triangle is degenerate (a grid whose first row is a pole: P_00 = P_01) a frame
    built from the geometry instead of from rounding noise, so that a rigid motion of the
    key turns it along (``anchor.frame_from_nodes`` of P_01, P_10 and the nodes in plan
    order): X towards the first farther than ``floor`` from P_00, Z the normal of X and the
    next node off that line.
    ``decode_triples`` places P_01 and P_10 on X and in the XY plane at angle gamma, which
    stays true: gamma is 0 where X comes from P_10 or P_10 is at P_00, and P_10 is on the
    X line where Z comes from a later node."""
    r0, r1, r2 = p[plan.root]
    rot = _root_frame(r0, r1, r2)
    e1, e2 = r1 - r0, r2 - r0
    l1, l2 = np.linalg.norm(e1), np.linalg.norm(e2)
    sin_tol = tol.collinear_sin
    if l1 > floor and l2 > floor and np.linalg.norm(np.cross(e1, e2)) > sin_tol * l1 * l2:
        return rot, gamma
    cand = np.concatenate([[plan.root[1], plan.root[2]], plan.order])
    frame, first = frame_from_nodes(r0, p[cand], floor)
    if first != 0 or l2 <= floor:
        gamma = 0.0  # P_01 or P_10 at P_00 (within the floor): its angle is noise
    return frame, gamma


def _edge_floor(rho, root_shape):
    """Frame edges this short count as zero (``tol.edge_floor`` of an intrinsic
    scale, the same when encoding and decoding): coincident nodes (poles) decode a few ulps
    apart, and a frame on that noise would differ from the encoder's."""
    scale = max(float(np.max(rho, initial=0.0)), float(root_shape[0]), float(root_shape[1]))
    return tol.edge_floor * scale


def _checked_frames(A, B, C, floor):
    rot, valid = frames.frame_from_points(A, B, C)
    valid &= (np.linalg.norm(B - A, axis=1) > floor) & (np.linalg.norm(C - B, axis=1) > floor)
    return rot, valid


def encode_triples(plan, p):
    """Intrinsic set of ``p`` (N, 3): (root shape (3,), spherical coordinates (M, 3))."""
    p = np.asarray(p, dtype=np.float64)
    r0, r1, r2 = p[plan.root]
    e1, e2 = r1 - r0, r2 - r0
    gamma = np.arctan2(np.linalg.norm(np.cross(e1, e2)), np.dot(e1, e2))
    root_shape = np.array([np.linalg.norm(e1), np.linalg.norm(e2), gamma])
    A, B, C = (p[plan.parents[:, k]] for k in range(3))
    floor = _edge_floor(np.linalg.norm(p[plan.order] - C, axis=1), root_shape)
    vf = np.broadcast_to(np.eye(3), (plan.n_vertices, 3, 3)).copy()
    vf[plan.root], root_shape[2] = _root_frame_checked(p, plan, floor, gamma)
    rot, valid = _checked_frames(A, B, C, floor)
    vf[plan.order] = rot
    bad = np.flatnonzero(~valid)
    if bad.size:  # degenerate frames need their predecessor's resolved frame: by levels
        level_of = np.searchsorted(plan.level_starts, bad, side="right") - 1
        for level in np.unique(level_of):
            idx = bad[level_of == level]
            rot[idx] = fallback_frames(rot[idx], valid[idx], C[idx] - B[idx],
                                       vf[plan.parents[idx, 2]], floor)
            vf[plan.order[idx]] = rot[idx]
    local = np.einsum("nji,nj->ni", rot, p[plan.order] - C)
    return root_shape, np.stack(frames.to_spherical(local), axis=1)


def decode_triples(plan, root_shape, sph):
    """Positions (N, 3) from an intrinsic set, root at the origin with the world frame."""
    p = np.zeros((plan.n_vertices, 3))
    vf = np.broadcast_to(np.eye(3), (plan.n_vertices, 3, 3)).copy()
    rho01, rho10, gamma = root_shape
    p[plan.root[1]] = (rho01, 0.0, 0.0)
    p[plan.root[2]] = (rho10 * np.cos(gamma), rho10 * np.sin(gamma), 0.0)
    local = frames.from_spherical(sph[:, 0], sph[:, 1], sph[:, 2])
    pa, pb, pc = plan.parents[:, 0], plan.parents[:, 1], plan.parents[:, 2]
    floor = _edge_floor(np.abs(sph[:, 0]), root_shape)
    for level in range(plan.n_levels):  # anti-diagonals
        s, e = plan.level_starts[level], plan.level_starts[level + 1]
        A, B, C = p[pa[s:e]], p[pb[s:e]], p[pc[s:e]]
        rot, valid = _checked_frames(A, B, C, floor)
        rot = fallback_frames(rot, valid, C - B, vf[pc[s:e]], floor)
        vf[plan.order[s:e]] = rot
        p[plan.order[s:e]] = C + np.einsum("kij,kj->ki", rot, local[s:e])
    return p


# --- facades ----------------------------------------------------------------------------------


class LatticeBlender:
    """Two keys of a quad grid or Bezier net by the lattice algorithm (19.4, 19.5.1),
    prepared once: both keys encoded, the closure set up, the anchor frames measured;
    ``at_f(f)`` then decodes (and closes, and places) one in-between per blend value.

    ``grid_keys.GridKeysBlender`` and ``grid_keys.BezierNetKeysBlender`` use it for each
    segment of a "linear" key sequence on an open lattice. ``p0``, ``p1`` (N, 3) checked;
    ``plan`` and ``tris`` from ``grid_plan``/``net_plan`` and ``grid_triangles``/
    ``net_triangles``; ``anchor_index`` a flat node index.
    """

    def __init__(self, p0, p1, plan, tris, *, method="msi", closure=True,
                 anchor="interpolate", anchor_index=0, closure_tol=None):

        if method not in METHODS:
            raise MorphError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
        if not isinstance(closure, (bool, np.bool_)):  # 'no' would read as True
            raise MorphError(f"closure must be True or False, got {closure!r}")
        self.mode = anc.check_anchor_mode(anchor)
        n = p0.shape[0]
        if isinstance(anchor_index, bool) or not isinstance(anchor_index, (int, np.integer)) \
                or not 0 <= anchor_index < n:
            raise MorphError(f"anchor_index must be an integer in 0..{n - 1}, got {anchor_index!r}")
        self.method, self.keys, self.report = method, (p0, p1), {}
        if method == "linear":
            return
        # keys of extreme size (1e150) by a power of two (exact) into range, as for meshes
        self.unit = unit = frames.power_of_two_unit(p0, p1)
        if unit != 1.0:
            p0, p1 = p0 / unit, p1 / unit
        self.plan = plan
        codes = [encode_triples(plan, p) for p in (p0, p1)]
        sph = share_polar_angles(codes[0][1], codes[1][1],
                                 *(_edge_floor(c[1][:, 0], c[0]) for c in codes))
        self.codes = [(codes[0][0], sph[0]), (codes[1][0], sph[1])]
        self.solver = None
        if closure:
            opts = {} if closure_tol is None else {"tol": closure_tol}
            self.solver = MeshClosure(p0, p1, tris, **opts)
        self.tri = anchor_triangle(tris, int(anchor_index), (p0, p1))
        key_anchors = [tuple(anchor_frame(p, self.tri)) + (p,) for p in (p0, p1)]
        # every triangle near the anchor degenerate in a key: its frame is rounding noise,
        # so the shape is placed by the rigid fit instead
        self.mode, self.key0, self.key1, self.line_reference = anc.frameless_fallback(
            self.mode, *key_anchors, [anc.anchor_quality(p, self.tri) for p in (p0, p1)])

    def at_f(self, fs):
        """In-betweens (len(fs), N, 3) at blend values fs (1-D)."""

        fs = np.atleast_1d(np.asarray(fs, dtype=np.float64))
        p0, p1 = self.keys
        if self.method == "linear" or fs.size == 0:
            return (1.0 - fs)[:, None, None] * p0 + fs[:, None, None] * p1
        (root0, sph0), (root1, sph1) = self.codes
        shapes = []
        for f in fs:  # loop over times
            shape = decode_triples(self.plan, (1 - f) * root0 + f * root1,
                                   lerp_spherical(sph0, sph1, f))
            if self.solver is not None:
                shape = self.solver.solve(float(f), initial=shape)
            shapes.append(shape)
        shapes = np.stack(shapes)
        if self.solver is not None:
            self.report = dict(getattr(self.solver, "last_report", None) or {})
        point, frame = anchor_frame(shapes, self.tri)
        out = anc.place(shapes, self.mode, fs, canon_point=point, canon_frame=frame,
                        key0=self.key0, key1=self.key1, line_reference=self.line_reference)
        return out * self.unit if self.unit != 1.0 else out


def check_key_pair(a, b, name):
    """Two keys as real float arrays of one shape with finite coordinates; a MorphError
    prefixed by ``name`` otherwise."""
    a = frames.real_array(a, f"{name}: key 0")
    b = frames.real_array(b, f"{name}: key 1")
    if a.shape != b.shape:
        raise MorphError(f"{name}: the keys have different shapes {a.shape} and {b.shape}")
    for k, key in enumerate((a, b)):
        if not np.all(np.isfinite(key)):
            bad = np.flatnonzero(~np.isfinite(key).reshape(-1))[0] // max(key.shape[-1], 1)
            raise MorphError(f"{name}: key {k} has a NaN or inf coordinate at point {bad} "
                             "(flat index)")
    return a, b


SEAM_MODES = ("auto", "weld", "open")


def duplicated_seams(g0, g1, tol_rel=None):
    """Directions (rows i, columns j) whose first and last lines coincide in both grids
    (within ``tol_rel`` of each grid's size, default ``tol.weld``) and are not
    single points (two poles are not a seam). (bool, bool)."""
    tol_rel = tol.weld if tol_rel is None else tol_rel
    out = []
    for axis in (0, 1):
        closed = g0.shape[axis] >= 3  # a closed direction needs two distinct lines
        for g in (g0, g1):
            size = max(float(np.linalg.norm(np.ptp(g.reshape(-1, 3), axis=0))), 1e-300)
            first, last = np.take(g, 0, axis=axis), np.take(g, -1, axis=axis)
            closed &= (float(np.abs(first - last).max()) <= tol_rel * size
                       and float(np.ptp(first, axis=0).max()) > tol_rel * size)
        out.append(bool(closed))
    return tuple(out)


def has_pole_line(g0, g1, tol_rel=None):
    """True when a first or last grid line (along i or j) is one point in both grids (a
    pole, a cone's apex), within ``tol_rel`` of each grid's size (default
    ``tol.weld``)."""
    tol_rel = tol.weld if tol_rel is None else tol_rel
    sizes = [max(float(np.linalg.norm(np.ptp(g.reshape(-1, 3), axis=0))), 1e-300)
             for g in (g0, g1)]
    for axis in (0, 1):
        for end in (0, -1):
            if all(float(np.ptp(np.take(g, end, axis=axis), axis=0).max()) <= tol_rel * size
                   for g, size in zip((g0, g1), sizes)):
                return True
    return False


def grid_quads(m, n, cyclic=(False, False)):
    """Quads (F, 4) of an (m + 1) x (n + 1) grid's cells, node (i, j) = i * (n + 1) + j,
    corners (i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1); a cyclic direction adds the cells
    that join its last line to its first."""
    rows, cols = m + 1, n + 1
    ii, jj = np.meshgrid(np.arange(m + 1 if cyclic[0] else m),
                         np.arange(n + 1 if cyclic[1] else n), indexing="ij")
    i1, j1 = (ii + 1) % rows, (jj + 1) % cols
    return np.stack([ii * cols + jj, i1 * cols + jj, i1 * cols + j1, ii * cols + j1],
                    -1).reshape(-1, 4)
