"""Closure correction for triangle meshes: least squares over every edge.

Marching (19.5.2) interpolates only the edges of its traversal tree; where its fronts meet the
in-between tears. This module makes every edge follow the intrinsic interpolation, the mesh
analogue of the polygon closure (19.3.2). Two sparse least-squares solves per in-between:

1. Frames. Each triangle k = (p0, p1, p2) has a frame F_k (columns X, Y, Z: X along p1 - p0,
   Z its normal). For every pair of adjacent triangles (k, l) the relative rotation
   R_kl = F_k^T F_l of each key is interpolated by quaternion slerp (shortest arc). Relative
   rotations of neighbours are small even when a limb swings 270 degrees, which is why this
   beats per-triangle rotation interpolation. Solve ``min sum ||F_l - F_k R_kl(f)||^2`` with
   one anchor triangle per edge-connected component held at the identity: a connection
   Laplacian, SPD, solved by PCG for two rows of F (the rows decouple; the third is their
   cross product), then the nearest rotation (closed-form polar factor). Warm start: the
   relative rotations chained along a breadth-first tree; preconditioner: the multigrid of
   the triangles' graph Laplacian, applied in the warm start's frames.
2. Positions. Each triangle's edge vectors in its own frame are rebuilt from its three side
   lengths, interpolated linearly (so the triangle inequality holds at every f).
   Solve ``min sum_k sum_(a,b) ||x_b - x_a - F_k e_ab(f)||^2`` with one vertex per component
   fixed: a graph Laplacian whose matrix depends on topology only (built once, with its
   multigrid preconditioner, per ``MeshClosure``).

At f = 0 and 1 every least-squares residual can be zero, so a solve warm-started from an exact
guess (the marching result, or the trees: both exact at the keys) stops at once and returns
the key; nothing special-cases f. Only intrinsic quantities enter, so the result does not
depend on the keys' position or orientation. Separate components are placed relative to the
largest one from the keys; the whole comes back fitted rigidly to ``initial`` when given
(else in an arbitrary placement), and ``mesh.py`` places it by the anchor.
"""

import numpy as np

from . import frames as fr
from . import marching
from . import sparse
from .errors import MorphError
from .topology import connected_components, triangle_adjacency

#: Relative residual at which the PCG solves stop (per right-hand side).
DEFAULT_TOL = 1e-3
#: Iteration caps of the frame and position solves.
DEFAULT_MAXITER = 500
#: Triangles of lower shape quality (``marching.triangle_quality``, about the smallest
#: height over the longest side) in either key count as degenerate: their own frame is not
#: trusted (coincident vertices, zero-area faces of poles and seams).
DEGENERATE_QUALITY = 1e-6


def triangle_frames(points, tris, return_valid=False):
    """Frames of triangles (T, 3, 3), columns X = unit(p1 - p0), Y = Z x X, Z = unit normal.

    Degenerate triangles get a finite rotation (X along p1 - p0 or the world x axis, Z an
    arbitrary perpendicular), so the solves stay defined; ``return_valid`` also returns the
    (T,) mask of non-degenerate triangles.
    """
    p = np.asarray(points, dtype=np.float64)[tris]
    # frame_from_points(a, b, c): X = unit(c - b), Z = unit((b - a) x (c - b))
    rot, valid = fr.frame_from_points(p[:, 2], p[:, 0], p[:, 1])
    return (rot, valid) if return_valid else rot


def side_lengths(points, tris):
    """Side lengths (T, 3) of triangles: |p1 - p0|, |p2 - p0|, |p2 - p1|."""
    p = np.asarray(points, dtype=np.float64)[tris]
    return np.stack([np.linalg.norm(p[:, 1] - p[:, 0], axis=1),
                     np.linalg.norm(p[:, 2] - p[:, 0], axis=1),
                     np.linalg.norm(p[:, 2] - p[:, 1], axis=1)], axis=1)


def local_edges_from_lengths(lengths):
    """In-frame edge vectors (T, 2, 3) of p1 - p0 and p2 - p0 from side lengths (T, 3).

    p1 - p0 = (a, 0, 0); p2 - p0 = (x, y, 0) with x = (a^2 + b^2 - c^2) / 2a, y >= 0.
    """
    a, b, c = lengths[:, 0], lengths[:, 1], lengths[:, 2]
    safe_a = np.where(a > 0, a, 1.0)
    x = np.where(a > 0, (a * a + b * b - c * c) / (2.0 * safe_a), 0.0)
    y = np.sqrt(np.maximum(b * b - x * x, 0.0))
    out = np.zeros((lengths.shape[0], 2, 3))
    out[:, 0, 0] = a
    out[:, 1, 0] = x
    out[:, 1, 1] = y
    return out


def bfs_tree(rows, cols, n, sources, all_parents=False):
    """Breadth-first spanning tree of the graph of directed entries rows[e] -> cols[e].

    Returns a list, one item per level, of (child, parent, entry) arrays: each child is first
    reached at that level from parent through entry e. With ``all_parents`` every entry from
    the previous level into a new child is listed (children repeat). Loops over levels only.
    """
    order = np.argsort(rows, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    visited = np.zeros(n, dtype=bool)
    frontier = np.unique(sources)
    visited[frontier] = True
    levels = []
    while frontier.size:  # loop over BFS levels
        starts, counts = indptr[frontier], indptr[frontier + 1] - indptr[frontier]
        total = int(counts.sum())
        if total == 0:
            break
        pos = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(total)
        e = order[pos]
        e = e[~visited[cols[e]]]
        if e.size == 0:
            break
        child, first = np.unique(cols[e], return_index=True)
        if not all_parents:
            e = e[first]
        visited[child] = True
        levels.append((cols[e], rows[e], e))
        frontier = child
    return levels


def _bfs_distances(rows, cols, n, sources):
    """Hop distances (n,) from the nearest source (-1 where unreachable)."""
    dist = np.full(n, -1, dtype=np.int64)
    dist[np.asarray(sources)] = 0
    for depth, (child, _, _) in enumerate(bfs_tree(rows, cols, n, sources), start=1):
        dist[child] = depth
    return dist


def _farthest(dist, labels, n_comp):
    """Per component, the node of largest distance (lowest index on ties)."""
    order = np.lexsort((np.arange(dist.size), -dist, labels))
    first = np.r_[True, labels[order][1:] != labels[order][:-1]]
    out = np.zeros(n_comp, dtype=np.int64)
    out[labels[order][first]] = order[first]
    return out


def graph_centres(rows, cols, n, labels, n_comp):
    """An approximate centre of each connected component of a graph (one node each).

    Two sweeps (lowest node -> farthest u -> farthest v), then the node minimizing
    max(d(u, .), d(v, .)): about the middle of a longest path, so breadth-first trees from it
    are about half as deep as from an end (less error accumulates along them).
    Topology only; vectorized over components.
    """
    first = np.full(n_comp, n, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(n))
    u = _farthest(_bfs_distances(rows, cols, n, first), labels, n_comp)
    dist_u = _bfs_distances(rows, cols, n, u)
    v = _farthest(dist_u, labels, n_comp)
    dist_v = _bfs_distances(rows, cols, n, v)
    return _farthest(-np.maximum(dist_u, dist_v), labels, n_comp)


def _host_triangles(bad, pairs):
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


def _segment_rigid_fit(src, dst, label, m):
    """Kabsch fits of many point sets at once: segment j = points with label j (0..m-1).

    Returns (R (m, 3, 3) proper rotations with dst ~ R (src - c_src) + c_dst, c_src (m, 3),
    c_dst (m, 3)). Covariances by bincount, one batched SVD.
    """
    count = np.maximum(np.bincount(label, minlength=m), 1).astype(np.float64)

    def means(p):
        return np.stack([np.bincount(label, p[:, j], m) for j in range(3)], axis=1) / count[:, None]

    c_src, c_dst = means(src), means(dst)
    a, b = src - c_src[label], dst - c_dst[label]
    h = np.stack([np.bincount(label, a[:, i] * b[:, j], m) for i in range(3) for j in range(3)],
                 axis=1).reshape(m, 3, 3)  # sum a b^T
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
    d = np.where(d == 0, 1.0, d)
    corr = np.ones((m, 3))
    corr[:, 2] = d
    rot = np.swapaxes(vt, 1, 2) @ (corr[:, :, None] * np.swapaxes(u, 1, 2))
    return rot, c_src, c_dst


def _unit_quat_to_matrix(q):
    """Rotation matrices (P, 3, 3) of quaternions (P, 4) (w, x, y, z), renormalized.

    As ``frames.matrix_from_quat``, computed on contiguous component rows (it runs for every
    pair of adjacent triangles at every in-between).
    """
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = np.ascontiguousarray(q.T) / np.sqrt(np.einsum("ij,ij->i", q, q))
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.empty((9, q.shape[0]))
    m[0], m[1], m[2] = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    m[3], m[4], m[5] = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    m[6], m[7], m[8] = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    return np.ascontiguousarray(m.T).reshape(-1, 3, 3)


def _cross(a, b):
    """Cross products of (..., 3) arrays (np.cross is slow on many short vectors)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def rotations_from_two_rows(rows):
    """Nearest rotations (T, 3, 3) to first-two-rows estimates rows (T, 2, 3).

    The two rows are replaced by their polar factor (the nearest orthonormal pair,
    M (M^T M)^-1/2 with a closed-form 2 x 2 inverse square root), the third row is their
    cross product. Degenerate estimates (rank < 2) fall back to the identity.
    """
    r0, r1 = rows[:, 0], rows[:, 1]
    a = np.sum(r0 * r0, axis=1)
    b = np.sum(r0 * r1, axis=1)
    c = np.sum(r1 * r1, axis=1)
    det = a * c - b * b
    ok = det > 1e-24 * np.maximum(a * c, 1e-300)
    sdet = np.sqrt(np.where(ok, det, 1.0))
    # sqrt(S) = (S + sqrt(det) I) / sqrt(tr S + 2 sqrt(det)) for S = [[a, b], [b, c]]
    tau = np.sqrt(np.where(ok, a + c + 2.0 * sdet, 1.0))
    sa, sb, sc = (a + sdet) / tau, b / tau, (c + sdet) / tau
    sdet_root = sa * sc - sb * sb  # det of sqrt(S)
    ia, ib, ic = sc / sdet_root, -sb / sdet_root, sa / sdet_root  # S^-1/2
    q0 = ia[:, None] * r0 + ib[:, None] * r1
    q1 = ib[:, None] * r0 + ic[:, None] * r1
    out = np.stack([q0, q1, _cross(q0, q1)], axis=1)
    out[~ok] = np.eye(3)
    return out


class MeshClosure:
    """Least-squares closure of a triangle mesh between two keys (prepared once, solved per f).

    Parameters
    ----------
    v0, v1 : (n, 3) key positions.
    tris : (T, 3) int triangles (for example ``topology.triangulate(faces)[0]``).
    tol, maxiter : PCG stopping rule of both solves (relative residual per right-hand side).
    frame_maxiter : iteration cap of the frame solve alone (default maxiter); the frames
        chained along a spanning tree are its warm start, so a few iterations already help.

    ``solve(f, initial=None)`` returns (n, 3) positions. ``last_report`` holds the iteration
    counts and residuals of the latest solve.

    Raises MorphError for mismatched or non-finite keys and out-of-range triangles.
    """

    def __init__(self, v0, v1, tris, *, tol=DEFAULT_TOL, maxiter=DEFAULT_MAXITER,
                 frame_maxiter=None):
        v0 = np.asarray(v0, dtype=np.float64)
        v1 = np.asarray(v1, dtype=np.float64)
        tris = np.asarray(tris, dtype=np.int64)
        if v0.ndim != 2 or v0.shape[1] != 3 or v0.shape != v1.shape:
            raise MorphError(f"MeshClosure: keys must both be (n, 3), got {v0.shape} and "
                             f"{v1.shape}")
        if not (np.all(np.isfinite(v0)) and np.all(np.isfinite(v1))):
            bad = int(np.flatnonzero(~(np.isfinite(v0).all(1) & np.isfinite(v1).all(1)))[0])
            raise MorphError(f"MeshClosure: vertex {bad} has a non-finite coordinate")
        tris = tris.reshape(-1, 3)
        n = v0.shape[0]
        if tris.size and (tris.min() < 0 or tris.max() >= n):
            bad = int(np.flatnonzero(((tris < 0) | (tris >= n)).any(1))[0])
            raise MorphError(f"MeshClosure: triangle {bad} has a vertex index outside 0..{n - 1}")
        self.v0, self.v1, self.tris = v0, v1, tris
        self.n_vertices, self.n_triangles = n, tris.shape[0]
        self.tol, self.maxiter = tol, maxiter
        self.frame_maxiter = maxiter if frame_maxiter is None else frame_maxiter
        self.last_report = {}
        self._prev = None  # corrections of the latest solve to its trees: a bake's warm start
        self._prepare_frames()
        self._prepare_positions()

    # -- preparation (topology and keys only) ------------------------------------------------

    def _prepare_frames(self):
        tris, n_tri = self.tris, self.n_triangles
        self.lengths0 = side_lengths(self.v0, tris)
        self.lengths1 = side_lengths(self.v1, tris)
        self.frames0, valid0 = triangle_frames(self.v0, tris, return_valid=True)
        self.frames1, valid1 = triangle_frames(self.v1, tris, return_valid=True)
        adj = triangle_adjacency(tris)
        pairs = adj.pairs
        # Degenerate triangles (in either key; relative test, so near-coincident vertices
        # count): their own frame would be rounding noise (X along a 1e-17 edge), so they
        # take the frame of a non-degenerate neighbour (nearest across the dual graph, the
        # same in both keys: 19.3.1's T_i := T_(i-1)); their in-frame edge vectors are the
        # keys' own in that frame, blended linearly (exact at the keys).
        quality = np.minimum(marching.triangle_quality(self.v0, tris),
                             marching.triangle_quality(self.v1, tris))
        bad = ~(valid0 & valid1) | (quality < DEGENERATE_QUALITY)
        self._degenerate = np.flatnonzero(bad)
        self.frame_host = _host_triangles(bad, pairs)
        if self._degenerate.size:
            host = self.frame_host[self._degenerate]
            self.frames0[self._degenerate] = self.frames0[host]
            self.frames1[self._degenerate] = self.frames1[host]
        self._deg_local = []
        self._length_fix = []
        for key, rot, lengths in ((self.v0, self.frames0, self.lengths0),
                                  (self.v1, self.frames1, self.lengths1)):
            p = key[tris]
            e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=1)
            exact = np.einsum("tji,tkj->tki", rot, e)  # F^T e: the key's in-frame edges
            self._deg_local.append(exact[self._degenerate])
            # what the side-length formula misses at this key (rounding in slivers: the
            # sqrt of a difference of squares); blended in, so both keys come back exactly
            self._length_fix.append(exact - local_edges_from_lengths(lengths))
        self.pairs = pairs
        rel0 = np.matmul(np.swapaxes(self.frames0[pairs[:, 0]], 1, 2), self.frames0[pairs[:, 1]])
        rel1 = np.matmul(np.swapaxes(self.frames1[pairs[:, 0]], 1, 2), self.frames1[pairs[:, 1]])
        self.rel_q0 = fr.quat_from_matrix(rel0)
        self.rel_q1 = fr.quat_from_matrix(rel1)
        # slerp constants, once per pair: the shorter arc and its angle
        dot = np.sum(self.rel_q0 * self.rel_q1, axis=1)
        self._q1_short = np.where(dot[:, None] < 0, -self.rel_q1, self.rel_q1)
        self._omega = 2.0 * np.arctan2(np.linalg.norm(self._q1_short - self.rel_q0, axis=1),
                                       np.linalg.norm(self._q1_short + self.rel_q0, axis=1))
        # components of the triangles' dual graph: one anchor triangle each, at its centre
        # (the spanning tree of the warm start is then shallow)
        self.n_tri_comp, self.tri_comp = connected_components(n_tri, pairs)
        rows = np.r_[pairs[:, 0], pairs[:, 1]]
        cols = np.r_[pairs[:, 1], pairs[:, 0]]
        # a degenerate anchor would place the component by its noise frame: take its host
        self.anchor_tris = self.frame_host[
            graph_centres(rows, cols, n_tri, self.tri_comp, self.n_tri_comp)]
        # block layout of the connection Laplacian: A_kk = deg_k I, A_kl = -R_kl, A_lk = -R_kl^T
        self._nbr, self._slot, self._row = sparse.BlockELLMatrix.slots(rows, cols, n_tri)
        self._fixed_tri = np.zeros(n_tri, dtype=bool)
        self._fixed_tri[self.anchor_tris] = True
        deg = np.bincount(rows, minlength=n_tri).astype(np.float64)
        self._deg_full = deg
        self._tree_levels = self._spanning_tree(rows, cols, n_tri)
        # the scalar Laplacian of the dual graph (anchors fixed): with the frames rotated by
        # the warm start the connection Laplacian is close to it, so its multigrid
        # preconditions the frame solve (topology only: built once)
        ones = np.ones(rows.size)
        dual = sparse.CSRMatrix.from_coo(np.r_[rows, rows], np.r_[cols, rows],
                                         np.r_[-ones, ones], (n_tri, n_tri))
        self.frame_precond_scalar = sparse.AggregationAMG(dual.with_fixed(self.anchor_tris)) \
            if n_tri else None

    def _spanning_tree(self, rows, cols, n_tri):
        """Breadth-first spanning tree of the dual graph from the anchors (see bfs_tree).

        Per level (child, parent, pair, transposed): pair is the adjacent-pair index of the
        tree edge; transposed says the parent is the pair's second triangle (then
        F_child = F_parent R^T, else F_child = F_parent R).
        """
        n_pairs = self.pairs.shape[0]
        pair_of = np.r_[np.arange(n_pairs), np.arange(n_pairs)]
        transposed = np.r_[np.zeros(n_pairs, bool), np.ones(n_pairs, bool)]
        return [(child, parent, pair_of[e], transposed[e])
                for child, parent, e in bfs_tree(rows, cols, n_tri, self.anchor_tris)]

    def propagated_frames(self, f, anchor_frames, rel_q=None):
        """Frames (T, 3, 3) by chaining the interpolated relative rotations along the tree.

        Exact at the keys; in between, the small inconsistency of the interpolated relative
        rotations accumulates along the tree (the least-squares solve spreads it evenly).
        Chained as quaternions (4 numbers a step instead of 9), converted once at the end.
        """
        if rel_q is None:
            rel_q = self.relative_quaternions(f)
        q = np.zeros((self.n_triangles, 4))
        q[:, 0] = 1.0
        q[self.anchor_tris] = fr.quat_from_matrix(anchor_frames)
        conj = np.array([1.0, -1.0, -1.0, -1.0])
        for child, parent, pair, transposed in self._tree_levels:  # loop over levels
            r = rel_q[pair]
            r = np.where(transposed[:, None], r * conj, r)  # R^T: the conjugate
            q[child] = fr.quat_mul(q[parent], r)
        return _unit_quat_to_matrix(q)

    def _prepare_positions(self):
        n, tris = self.n_vertices, self.tris
        # directed triangle edges (a, b): p1 - p0, p2 - p0, p2 - p1 per triangle
        self._edge_a = tris[:, [0, 0, 1]].reshape(-1)
        self._edge_b = tris[:, [1, 2, 2]].reshape(-1)
        a, b = self._edge_a, self._edge_b
        ones = np.ones(a.size)
        lap = sparse.CSRMatrix.from_coo(np.r_[a, b, a, b], np.r_[b, a, a, b],
                                        np.r_[-ones, -ones, ones, ones], (n, n))
        self.n_vert_comp, self.vert_comp = connected_components(n, tris)
        fixed = graph_centres(np.r_[a, b], np.r_[b, a], n, self.vert_comp, self.n_vert_comp)
        self.fixed_vertices = fixed
        self._fixed_vert = np.zeros(n, dtype=bool)
        self._fixed_vert[fixed] = True
        # components with a triangle, largest first (their relative placement: see
        # _arrange_components); lone vertices are left to ``initial`` or the key blend
        sizes = np.bincount(self.vert_comp[tris.reshape(-1)], minlength=self.n_vert_comp)
        order = np.argsort(-sizes, kind="stable")
        rank = np.empty(self.n_vert_comp, dtype=np.int64)
        rank[order] = np.arange(self.n_vert_comp)
        self._n_rigid = int(np.count_nonzero(sizes))
        # per vertex: 0 = the largest component, 1.. the others with triangles, -1 lone vertex
        self._comp_rank = np.where(sizes[self.vert_comp] > 0, rank[self.vert_comp], -1)
        self._main = np.flatnonzero(self._comp_rank == 0) if self._n_rigid else np.arange(n)
        self._vertex_tri_comp = np.zeros(n, dtype=np.int64)
        self._vertex_tri_comp[tris.reshape(-1)] = np.repeat(self.tri_comp, 3)
        self.laplacian = lap
        # vertex spanning tree over the triangle edges: entry e < 3T walks edge e forwards
        # every edge from the previous level counts: a vertex is placed at the mean of its
        # parents' predictions, which smooths the seams where tree branches meet
        self._vertex_tree = []
        for child, parent, e in bfs_tree(np.r_[a, b], np.r_[b, a], n, fixed, all_parents=True):
            order = np.argsort(child, kind="stable")  # entries grouped by child
            child, parent, e = child[order], parent[order], e[order]
            start = np.flatnonzero(np.r_[True, child[1:] != child[:-1]])
            count = np.diff(np.r_[start, child.size]).astype(np.float64)
            self._vertex_tree.append((child[start], start, 1.0 / count, parent, e % a.size,
                                      np.where(e < a.size, 1.0, -1.0)))
        self.laplacian_fixed = lap.with_fixed(fixed)
        self.position_precond = sparse.AggregationAMG(self.laplacian_fixed)

    # -- per in-between -------------------------------------------------------------------

    def relative_quaternions(self, f):
        """Interpolated relative rotations of the adjacent pairs as quaternions (P, 4).

        Quaternion slerp along the shorter arc (as ``frames.quat_slerp``, with the arc
        constants computed once per MeshClosure).
        """
        om = self._omega
        s = np.sinc(om / np.pi)  # sin(a w) / sin(w) = a sinc(a w) / sinc(w), fine as w -> 0
        w0 = (1.0 - f) * np.sinc((1.0 - f) * om / np.pi) / s
        w1 = f * np.sinc(f * om / np.pi) / s
        return w0[:, None] * self.rel_q0 + w1[:, None] * self._q1_short

    def relative_rotations(self, f):
        """Interpolated relative rotations R_kl(f) (P, 3, 3) of the adjacent pairs."""
        return _unit_quat_to_matrix(self.relative_quaternions(f))

    def local_edges(self, f):
        """In-frame edge vectors (T, 2, 3) of p1 - p0, p2 - p0 at f (side lengths blended)."""
        lengths = np.maximum((1.0 - f) * self.lengths0 + f * self.lengths1, 0.0)
        local = local_edges_from_lengths(lengths)
        local += (1.0 - f) * self._length_fix[0] + f * self._length_fix[1]
        if self._degenerate.size:
            local[self._degenerate] = (1.0 - f) * self._deg_local[0] + f * self._deg_local[1]
        return local

    def _frame_matrix(self, f, rel):
        """The connection Laplacian at f (no anchors eliminated): BlockELLMatrix.

        The block array is kept between solves (its padding slots stay zero), which saves
        allocating and clearing 72 bytes x 3 per triangle each time.
        """
        if getattr(self, "_blocks", None) is None:
            self._blocks = np.zeros((self._nbr.shape[0], self.n_triangles, 3, 3))
        n_pairs = rel.shape[0]
        slot, row = self._slot, self._row
        np.negative(rel, out=rel)
        self._blocks[slot[:n_pairs], row[:n_pairs]] = rel  # A_kl = -R_kl
        self._blocks[slot[n_pairs:], row[n_pairs:]] = np.swapaxes(rel, 1, 2)  # A_lk = -R_kl^T
        np.negative(rel, out=rel)
        return sparse.BlockELLMatrix(self._deg_full, self._nbr, self._blocks)

    def _anchor_frames(self, f, initial):
        """Frames the anchor triangles are held at: those of ``initial``, else key slerp."""
        a = self.anchor_tris
        if initial is not None:
            return triangle_frames(initial, self.tris[a])
        q = fr.quat_slerp(fr.quat_from_matrix(self.frames0[a]),
                          fr.quat_from_matrix(self.frames1[a]), f)
        return fr.matrix_from_quat(q)

    def _frame_precond(self, w):
        """M^-1 r = W (L^-1 x I) W^T r: the dual-graph multigrid in the warm start's frames."""
        amg = self.frame_precond_scalar
        w_t = np.ascontiguousarray(np.swapaxes(w, 1, 2))
        n_tri = self.n_triangles

        def apply(r):
            rh = np.matmul(w_t, r).reshape(n_tri, -1)
            return np.matmul(w, amg(rh).reshape(r.shape))

        return apply

    def solve_frames(self, f, initial=None):
        """Least-squares frames at blend value f.

        Returns frames (T, 3, 3) placed with the anchors' frames (those of ``initial``).
        """
        rel_q = self.relative_quaternions(f)
        full = self._frame_matrix(f, _unit_quat_to_matrix(rel_q))
        free = ~self._fixed_tri[:, None, None]

        def fixed_matvec(x):
            # x is zero on the anchors (PCG keeps it so: residuals and preconditioned
            # residuals vanish there), so the product restricted to the free rows is that of
            # the matrix with the anchors eliminated
            return full.matvec(x) * free

        # Solve with every anchor frame at the identity (an intrinsic, placement-free choice:
        # the rows of F are then coordinates in the anchor's own frame), rotate at the end.
        # The rows of F decouple (columns of G = F^T): solve for two, the third is their
        # cross product, which the projection onto SO(3) needs anyway. Two thirds of the work.
        anchor_final = self._anchor_frames(f, initial)
        anchor = np.broadcast_to(np.eye(3), anchor_final.shape)
        tree_full = np.swapaxes(self.propagated_frames(f, anchor, rel_q), 1, 2)  # G = F^T
        tree = np.ascontiguousarray(tree_full[..., :2])
        candidates = [tree]
        if self._prev is not None:  # a bake: the previous frame's correction of its tree
            candidates.append(tree + self._prev[0])  # (placement-free: anchors at I)
        best, best_res, best_norm = None, None, np.inf
        for cand in candidates:  # anchored at the identity, like the solution
            res = -full.matvec(cand) * free
            norm = float(np.sqrt(np.sum(res * res)))
            if norm < best_norm:
                best, best_res, best_norm = cand, res, norm
        # solve A' delta = r with delta = 0 on the anchors (residual form of the elimination)
        scale = max(np.sqrt(self.n_triangles * 2.0), 1.0)  # ||A G|| scale of a unit residual
        delta, info = sparse.pcg(fixed_matvec, best_res, precond=self._frame_precond(tree_full),
                                 tol=0.0, atol=self.tol * scale, maxiter=self.frame_maxiter)
        solution = best + delta
        self._frame_correction = solution - tree  # the next frame of a bake starts from it
        self._anchor_final = anchor_final
        rows01 = np.swapaxes(solution, 1, 2)  # (T, 2, 3): rows 0 and 1 of F
        self.last_report["frames"] = self._solve_report(info, best_norm, scale)
        frames = rotations_from_two_rows(rows01)
        placed = np.matmul(anchor_final[self.tri_comp], frames)
        return placed

    def _to_anchor(self, vectors, inverse=False):
        """Vectors (n, 3) per vertex into (or back from) their component's anchor frame."""
        rot = self._anchor_final
        if rot.shape[0] == 1:
            return vectors @ rot[0].T if inverse else vectors @ rot[0]
        r = rot[self._vertex_tri_comp]
        return np.einsum("nij,nj->ni" if inverse else "nji,nj->ni", r, vectors)

    @staticmethod
    def _solve_report(info, start_norm, scale):
        """Iterations and residuals (both relative to the same scale) of one PCG solve."""
        final = float(np.sqrt(np.sum(np.square(info.residual_norm))))
        return {"iterations": info.iterations, "converged": info.converged,
                "initial_residual": start_norm / scale, "residual": final / scale}

    def solve_positions(self, f, frames, initial=None):
        """Least-squares positions (n, 3) given triangle frames (T, 3, 3) at blend value f."""
        local = self.local_edges(f)
        # world edges (T, 2, 3) = F @ local, as three broadcast products (a batched 3 x 3
        # matmul is several times slower in numpy)
        d = (local[:, :, 0:1] * frames[:, None, :, 0] + local[:, :, 1:2] * frames[:, None, :, 1]
             + local[:, :, 2:3] * frames[:, None, :, 2])
        d = np.concatenate([d, d[:, 1:2] - d[:, 0:1]], axis=1).reshape(-1, 3)
        n = self.n_vertices
        rhs = np.zeros((n, 3))
        for j in range(3):
            rhs[:, j] = (np.bincount(self._edge_b, weights=d[:, j], minlength=n)
                         - np.bincount(self._edge_a, weights=d[:, j], minlength=n))
        if initial is not None:
            x0 = np.array(initial, dtype=np.float64)
        else:
            x0 = (1.0 - f) * self.v0 + f * self.v1
        # candidates (fixed vertices at x0's): x0 itself, the frames' edge vectors integrated
        # along the vertex tree, and in a bake that tree plus the previous frame's correction
        # (kept in the anchors' frames, so it follows the placement)
        tree = x0.copy()
        for child, start, weight, parent, e, sign in self._vertex_tree:  # loop over levels
            pred = tree[parent] + sign[:, None] * d[e]
            tree[child] = np.add.reduceat(pred, start, axis=0) * weight[:, None]
        cands = [x0, tree]
        if self._prev is not None:
            cands.append(tree + self._to_anchor(self._prev[1], inverse=True))
        best, best_res, best_norm = None, None, np.inf
        for cand in cands:
            res = rhs - self.laplacian.matvec(cand)
            res[self._fixed_vert] = 0.0
            norm = float(np.sqrt(np.sum(res * res)))
            if norm < best_norm:
                best, best_res, best_norm = cand, res, norm
        scale = max(float(np.sqrt(np.sum(rhs * rhs))), 1e-300)
        delta, info = sparse.pcg(self.laplacian_fixed.matvec, best_res,
                                 precond=self.position_precond, tol=0.0,
                                 atol=self.tol * scale, maxiter=self.maxiter)
        self.last_report["positions"] = self._solve_report(info, best_norm, scale)
        x = best + delta
        self._position_correction = self._to_anchor(x - tree)
        return x

    def solve(self, f, initial=None, *, fit_initial=True):
        """Closed in-between at blend value f (a float; f(t), not t).

        Parameters
        ----------
        f : float, the blend value (0 gives key 0, 1 key 1; values outside extrapolate).
        initial : (n, 3) optional guess (the marching result): warm start, anchor frames and
            placement. Without it the previous solve (in a bake) or the key blend is used.
        fit_initial : move the result rigidly onto ``initial`` (its largest component fitted),
            when given. Other components are placed relative to the largest one from the keys
            (see ``_arrange_components``), not from ``initial``.

        Returns (n, 3) positions.
        """
        f = float(f)
        if initial is not None:
            initial = np.asarray(initial, dtype=np.float64)
            if initial.shape != self.v0.shape or not np.all(np.isfinite(initial)):
                raise MorphError(f"MeshClosure.solve: initial must be finite (n, 3) = "
                                 f"{self.v0.shape}, got {initial.shape}")
        self.last_report = {"f": f}
        if self.n_triangles == 0:
            return (1.0 - f) * self.v0 + f * self.v1 if initial is None else initial.copy()
        frames = self.solve_frames(f, initial)
        x = self.solve_positions(f, frames, initial)
        self._prev = (self._frame_correction, self._position_correction)
        in_tri = np.zeros(self.n_vertices, dtype=bool)
        in_tri[self.tris.reshape(-1)] = True
        x = self._arrange_components(x, f)
        if initial is not None and fit_initial:
            x = self._fit_to(x, initial)
        x[~in_tri] = (((1.0 - f) * self.v0 + f * self.v1) if initial is None else initial)[~in_tri]
        return x

    def _arrange_components(self, x, f):
        """Place every component but the largest relative to the largest one, intrinsically.

        The solves leave separate components (Suzanne's eyes) in arbitrary relative
        placements. For key k, the key's largest component is fitted rigidly onto the
        in-between's, and moving the key's component c along gives a placement c_k of c;
        c is then placed by the rigid motions onto c_0 and c_1, blended at f (rotations by
        slerp about its centroid, centroids linearly). Exact at the keys. All components at
        once (segment sums), so thousands of loose parts cost no Python loop.
        """
        if self._n_rigid < 2:
            return x
        others = np.flatnonzero(self._comp_rank > 0)
        label = self._comp_rank[others] - 1
        m = self._n_rigid - 1
        pts = x[others]
        rots, centres = [], []
        for key in (self.v0, self.v1):
            rot_k, shift_k = fr.rigid_fit(key[self._main], x[self._main])
            placed = key[others] @ rot_k.T + shift_k
            rot, centre, target = _segment_rigid_fit(pts, placed, label, m)
            rots.append(fr.quat_from_matrix(rot))
            centres.append(target)
        rot_f = fr.matrix_from_quat(fr.quat_slerp(rots[0], rots[1], f))
        moved = np.einsum("nij,nj->ni", rot_f[label], pts - centre[label])
        out = x.copy()
        out[others] = moved + ((1.0 - f) * centres[0] + f * centres[1])[label]
        return out

    def _fit_to(self, x, target):
        """Rigid motion of the whole shape fitting its largest component onto ``target``."""
        rot, shift = fr.rigid_fit(x[self._main], target[self._main])
        return x @ rot.T + shift
