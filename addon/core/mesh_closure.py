"""Closure correction for triangle meshes: least squares over every edge.

Marching (19.5.2) interpolates only the edges of its traversal tree; where its fronts meet the
in-between tears. This module makes every edge follow the intrinsic interpolation, the mesh
analogue of the polygon closure (19.3.2). Two sparse least-squares solves per in-between:

1. Frames. Each triangle k = (p0, p1, p2) has a frame F_k (columns X, Y, Z: X along p1 - p0,
   Z its normal). For every pair of adjacent triangles (k, l) the relative rotation
   R_kl = F_k^T F_l is rebuilt at f from intrinsic quantities: the angle of the shared edge
   in each triangle's frame (from the blended side lengths) and the signed dihedral angle
   about the shared edge, blended the shorter way round (where a fold passes +-180 degrees,
   the branch the straight-line in-between's own dihedral supports). Relative rotations of
   neighbours are small even when a limb swings 270 degrees, which is why this beats
   per-triangle rotation interpolation. Solve ``min sum w_kl ||F_l - F_k R_kl(f)||^2``
   (slivers weigh less: their angles are the least reliable data) with one anchor triangle
   per edge-connected component held: a connection Laplacian, SPD, solved by PCG for two
   rows of F (the rows decouple; the third is their cross product), then the nearest
   rotation (closed-form polar factor). Warm start and gauge: each triangle's own polar
   rotation between the keys, slerped from the identity (a few tens of iterations on real
   characters, against hundreds from a spanning tree's chained rotations, whose accumulated
   inconsistency is kept only as a second candidate for rotations past 180 degrees), then
   one linearized rotation-averaging step on the better of the two (``_lie_step``: a loose
   solve of the fixed scalar dual Laplacian for the pairs' disagreement rotation vectors),
   which takes out the smooth part of the inconsistency that the PCG converges on slowest.
   Preconditioner: a Jacobi step, the weighted dual-graph multigrid in the gauge's frames,
   a Jacobi step.
2. Positions. Each triangle's edge vectors in its own frame are rebuilt from its three side
   lengths, interpolated linearly (so the triangle inequality holds at every f).
   Solve ``min sum_k sum_(a,b) ||x_b - x_a - F_k e_ab(f)||^2 / l_ab^2`` with one vertex per
   component fixed: relative errors weigh alike, as the quality report measures them. A
   graph Laplacian whose matrix depends on topology and key lengths only (built once, with
   its multigrid preconditioner, per ``MeshClosure``).
3. Repair. Where the result is still worse than the straight line (an edge far off, a fold
   the straight line does not have), that region takes the straight line's code (relative
   rotations and triangle shapes) and is solved again: the straight line is locally right
   where the motion is small, as in the creases of a face (``mesh_repair``).

At f = 0 and 1 every least-squares residual can be zero, so the solves start from exact
guesses (the polar frames and the straight line are the keys there) and return the key;
nothing special-cases f. Only intrinsic quantities enter, so the result does not depend on
the keys' position or orientation, and a solve depends on f alone (a bake's frames equal
one-off calls). Separate components are placed relative to the largest one from the keys;
the whole comes back fitted rigidly to ``initial`` when given, and ``mesh.py`` places it.
"""

import numpy as np

from . import anchor, marching, sparse
from . import frames as fr
from .degenerate_frames import frames_without_host, host_triangles, labelled_frames
from .errors import MorphError
from .graph import (
    bfs_tree,
    csr_of_sorted_edges,
    gather,
    graph_centres,
    index_dtype,
    stable_order,
)
from .keyframes import LENGTH_KNEE, positive_lengths
from .lie_step import PAIR_CHUNK, averaging_turns, clearly_lower
from .mesh_measures import (
    KeyMeasures,
    edge_weights_of_lengths,
    in_frame_edges,
    length_formula_fix,
    local_edges_from_lengths,
    measure_key,
    pair_rotations,
    pair_weights_of_quality,
    triangle_frames,
)
from .mesh_repair import REPAIR_PASSES, repair
from .quality import QualityMeter
from .rotations import (
    proper_polar,
    quat_conj_rows,
    quat_mul_rows,
    quat_rows_exp,
    quat_rows_from_entries,
    quat_rows_from_matrix,
    rotation_log_rows,
    rotation_rows,
    rotation_rows_from_two_rows,
    rz,
    slerp_near,
    unit_quat_to_matrix,
    wrap_angle,
)
from .shared_multigrids import (
    SharedPreconditioners,
    multigrid_weights,
    preconditioners_of_keys,
    stray_multigrid,
    weights_stray,
)
from .sparse import AnchoredPattern
from .tolerances import tol
from .topology import connected_components, triangle_adjacency

#: Angles within this of half a turn are a tie (both ways as short; rounding, which a rigid
#: motion of the keys changes, would choose): the marching code's bar.
HALF_TURN_TIE = marching.HALF_TURN_TIE

#: Relative residual at which the frame solve stops (per right-hand side). Chosen on the
#: real character poses (tests/bench/bench_real_characters.py): the default in-between is
#: the converged one to within a few per cent in edge RMS and worst edge, and folds the same
#: slivers (at 1e-5, after the Lie step's warm start, the face at t = 0.5 kept one fold more
#: than the converged solve; at 3e-6 the repair took another region of the elephant).
DEFAULT_TOL = 5e-6
#: The position solve stops at this multiple of the frame solve's tolerance (its residual
#: is relative to the right-hand side, a stricter scale).
POSITION_TOL_FACTOR = 10.0
#: Iteration caps of the frame and position solves.
DEFAULT_MAXITER = 500
#: Damping of the Jacobi steps in the frame preconditioner (the weighted connection
#: Laplacian's D^-1 A has eigenvalues in [0, 2]).
FRAME_JACOBI = 0.7
#: Where the frame solve's warm start is far from consistent (frustrated hinges: relative
#: rotations that no frames satisfy, where a character stretches or folds most), the
#: connection Laplacian has slow modes of a few hundred triangles that the dual-graph
#: multigrid in the warm start's frames does not see (elephant at t = 0.5: 28 PCG
#: iterations against 8 at t = 0.25; lion 59 against 12). The preconditioner therefore
#: solves such a patch on its own before and after its other steps: the triangles whose
#: start residual is at least ``FRAME_PATCH_RESIDUAL`` of their degree, grown by
#: ``FRAME_PATCH_RINGS`` rings of vertices, by ``FRAME_PATCH_STEPS`` Chebyshev steps on
#: [``FRAME_PATCH_LOWER``, 2] (the spectrum of D^-1 A of such patches starts at 0.02 to 0.06;
#: with 20 steps the elephant's default at t = 0.5 stopped where its repair took 200
#: triangles instead of the converged solve's 120: edge RMS 8 % above the converged).
FRAME_PATCH_RESIDUAL = 0.05
FRAME_PATCH_RINGS = 1
FRAME_PATCH_STEPS = 30
FRAME_PATCH_LOWER = 0.01
#: ... with at most this share of the triangles as seeds (the most inconsistent ones) ...
FRAME_PATCH_SHARE = 0.01
#: ... and only while its steps cost at most this many products of the whole matrix per
#: application (2 FRAME_PATCH_STEPS products of its size, each with numpy's per-call cost):
#: on a small mesh a large patch costs more than the iterations it saves (lion, 10^4
#: triangles: a patch of 865 took 59 iterations to 18 at t = 0.5 but made each 5 to 6
#: times dearer).
FRAME_PATCH_BUDGET = 1.0


def _segment_rigid_fit(src, dst, label, m):
    """Kabsch fits of many point sets at once: segment j = points with label j (0..m-1).

    Returns (R (m, 3, 3) proper rotations with dst ~ R (src - c_src) + c_dst, c_src (m, 3),
    c_dst (m, 3)). Covariances by bincount, one batched SVD (``rotations.proper_polar``).
    """
    count = np.maximum(np.bincount(label, minlength=m), 1).astype(np.float64)

    def means(p):
        return np.stack([np.bincount(label, p[:, j], m) for j in range(3)], axis=1) / count[:, None]

    c_src, c_dst = means(src), means(dst)
    a, b = src - c_src[label], dst - c_dst[label]
    h = np.stack([np.bincount(label, a[:, i] * b[:, j], m) for i in range(3) for j in range(3)],
                 axis=1).reshape(m, 3, 3)  # sum a b^T
    return proper_polar(h), c_src, c_dst


def _vertex_tree_levels(levels, n, n_edges):
    """The vertex tree of the position solve's warm start from ``bfs_tree`` levels (child,
    parent, entry) with all parents: per level (children (c,), starts of their runs of
    entries (c,), 1 / run lengths (c,), parents, edges (mod ``n_edges``), signs (+1 where the
    entry walks its edge forwards)), the entries grouped by child. Grouped for all levels in
    one sort, then cut per level: a thin strip has ten thousand levels, and a sort per level
    cost a tenth of its preparation."""
    if not levels:
        return []
    sizes = np.array([level[0].size for level in levels])
    child, parent, e = (np.concatenate([level[k] for level in levels]) for k in range(3))
    level_of = np.repeat(np.arange(sizes.size), sizes)
    order = stable_order(level_of * n + child)[0]  # by level, then child
    child, parent, e, level_of = child[order], parent[order], e[order], level_of[order]
    new_run = np.r_[True, (child[1:] != child[:-1]) | (level_of[1:] != level_of[:-1])]
    start = np.flatnonzero(new_run)
    weight = 1.0 / np.diff(np.r_[start, child.size]).astype(np.float64)
    entry_at = np.r_[0, np.cumsum(sizes)]
    run_at = np.searchsorted(start, entry_at)  # each level's first run
    start_in_level = start - np.repeat(entry_at[:-1], np.diff(run_at))
    # kept for every in-between: indices in int32, signs in int8 (a float64 times an int8
    # +-1 is the float64 times +-1.0, to the bit)
    kind = index_dtype(max(n, n_edges, child.size))
    runs_child, start_in_level = child[start].astype(kind), start_in_level.astype(kind)
    parent, edge = parent.astype(kind), (e % n_edges).astype(kind)
    sign = np.where(e < n_edges, 1, -1).astype(np.int8)
    return [(runs_child[r0:r1], start_in_level[r0:r1], weight[r0:r1], parent[e0:e1],
             edge[e0:e1], sign[e0:e1])
            for r0, r1, e0, e1 in zip(run_at[:-1], run_at[1:], entry_at[:-1], entry_at[1:])]


class MeshClosure:
    """Least-squares closure of a triangle mesh between two keys (prepared once, solved per f).

    Parameters
    ----------
    v0, v1 : (n, 3) key positions.
    tris : (T, 3) int triangles (for example ``topology.triangulate(faces)[0]``).
    tol : relative residual at which the frame solve stops (the position solve stops at
        ``POSITION_TOL_FACTOR * tol``); the default gives the converged in-between to well
        within 5 % in edge RMS (measured on real character meshes, tests/bench).
    maxiter, frame_maxiter : iteration caps of the position and frame solves.
    repair_passes : how often a solve may pull its worst regions toward the straight line
        (``mesh_repair.REPAIR_*``; 0 turns the repair off).
    like : another MeshClosure of the same triangles whose topology-only structures (and
        multigrids, where the weights are equal) are reused; ``rekeyed`` passes it.
    preconditioners : ``SharedPreconditioners`` of the same triangles (another closure's
        ``shared_preconditioners()``, or ``shared_preconditioners(keys)`` of all keys of a
        bake): their frame and position multigrids precondition this closure's solves
        instead of multigrids of its own weights (the frame one only where the anchor
        triangles agree, each only while this closure's weights stay within
        ``OWN_MULTIGRID_SPREAD`` of the multigrid's). The preconditioner changes the rounding
        of a converged solve only, so the closures of a K-key bake can all share those of
        one fixed reference and skip the larger half of their preparation.
    key_measures : optional (``measure_key(v0, tris)``, ``measure_key(v1, tris)``), when the
        keys were measured before (a K-key bake measures each key once); the closure is the
        same as without them.

    ``solve(f, initial=None)`` returns (n, 3) positions. ``last_report`` holds the iteration
    counts and residuals of the latest solve and the size of its repaired region.
    A solve depends on f alone, never on the solves before it.

    Raises MorphError for mismatched or non-finite keys and out-of-range triangles.
    """

    def __init__(self, v0, v1, tris, *, tol=DEFAULT_TOL, maxiter=DEFAULT_MAXITER,
                 frame_maxiter=None, repair_passes=REPAIR_PASSES, like=None,
                 preconditioners=None, key_measures=None):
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
        # key 1 moved rigidly onto key 0 (least squares): the warm start and the straight line
        # the repair compares with are built from it, so that nothing depends on where the
        # keys are placed
        self._turn_1_to_0 = fr.rigid_fit(v1, v0)[0] if n >= 3 else np.eye(3)
        if n >= 3:
            # a fit free to turn about one axis (a key whose rows collapse to points, one
            # line, square to the other's second direction) has that turn by rounding:
            # settled to the smallest turn, which moves with the keys as the identity does
            self._turn_1_to_0 = anchor.settle_free_fits(self._turn_1_to_0[None], v1[None], v0,
                                                        np.eye(3)[None])[0]
        self.v1_aligned = (fr.rotate_points(v1 - v1.mean(0), self._turn_1_to_0) + v0.mean(0)
                           if n else v1)
        self.tol, self.maxiter = tol, maxiter
        self.frame_maxiter = maxiter if frame_maxiter is None else frame_maxiter
        self.repair_passes = int(repair_passes)
        self.last_report = {}
        if like is not None and not np.array_equal(like.tris, tris):
            raise MorphError("MeshClosure: like= must be a closure of the same triangles")
        # ``like``: a closure of the same triangles between other keys; what depends on the
        # topology only is taken from it, and what depends on the keys wherever it is equal
        # (not kept: a closure must not hold another alive)
        self._like = like
        if preconditioners is not None and not isinstance(preconditioners,
                                                          SharedPreconditioners):
            raise MorphError("MeshClosure: preconditioners= must come from another closure's "
                             f"shared_preconditioners(), got {type(preconditioners).__name__}")
        if preconditioners is not None and preconditioners.n_vertices != n:
            raise MorphError("MeshClosure: preconditioners= must be of a closure of the same "
                             "triangles")
        self._shared = preconditioners
        if key_measures is not None:
            if len(key_measures) != 2 or any(
                    not isinstance(m, KeyMeasures) or m.lengths.shape != tris.shape
                    or m.frames.shape != (tris.shape[0], 3, 3) or m.local is None
                    or m.local.shape != (tris.shape[0], 2, 3) for m in key_measures):
                raise MorphError("MeshClosure: key_measures= must be measure_key() of v0 and "
                                 "of v1 with these triangles")
        self._key_measures = key_measures
        self._prepare_frames()
        # key 1's frames serve the preparation only, key 0's stay as quaternion rows (memory)
        self.frames1 = self._frames0 = None
        # the meter measures the same triangles: it takes their adjacency (dropped then,
        # before the position multigrid's peak of memory), or like's meter's topology
        self.meter = (QualityMeter(v0, v1, tris, adjacency=self._adjacency, triangles=True)
                      if like is None
                      else QualityMeter(v0, v1, tris, like=like.meter))
        self._adjacency = None
        if self.frame_precond_scalar is None and self.n_triangles:
            self._prepare_frame_multigrid()
        shared = preconditioners
        if (shared is not None and self.frame_precond_scalar is shared.frame
                and weights_stray(self.pair_weight, shared.frame_weight)):
            # keys far from the lent multigrid's weights: PCG would need many more iterations
            self.frame_precond_scalar = stray_multigrid(shared.frame, self._dual_fixed)
        self._prepare_positions()
        if (shared is not None and self.position_precond is shared.position
                and weights_stray(self._edge_weight, shared.position_weight)):
            like = self._like
            own = (like is not None and like.position_precond is not shared.position
                   and np.array_equal(self._edge_weight, like._edge_weight))
            # a multigrid of the same matrix is the same multigrid: reuse like's
            self.position_precond = (like.position_precond if own
                                     else stray_multigrid(shared.position, self.laplacian_fixed))
        # the weights each multigrid was built from (lent ones: the lender's), which
        # ``shared_preconditioners()`` passes on with it
        lenders = [] if like is None else [like.shared_preconditioners()]
        lenders += [] if shared is None else [shared]
        self._multigrid_weights = (
            multigrid_weights(self.frame_precond_scalar, self.pair_weight,
                              [(lent.frame, lent.frame_weight) for lent in lenders]),
            multigrid_weights(self.position_precond, self._edge_weight,
                              [(lent.position, lent.position_weight) for lent in lenders]))
        self._like = self._shared = self._key_measures = None

    @property
    def frames0(self):
        """Key 0's triangle frames (T, 3, 3), degenerate triangles' their hosts': after the
        preparation rebuilt from the quaternion rows the polar frames start from (less than
        half the memory of the matrices)."""
        if self._frames0 is not None:
            return self._frames0
        return unit_quat_to_matrix(self._frames0_q.T)

    @frames0.setter
    def frames0(self, value):
        self._frames0 = value

    def rekeyed(self, v0, v1, preconditioners=None, key_measures=None):
        """A closure between other keys (n, 3) of the same triangles, with this one's options.

        It solves exactly as ``MeshClosure(v0, v1, tris)`` would, but reuses what depends on
        the triangles only (adjacent pairs, hinges, components, centres and anchors,
        spanning trees, block layout) and what depends on the keys where it comes out equal
        (the frame multigrid when the pair weights are, the position Laplacian and its
        multigrid when the edge weights are): the segments of a K-key bake share a topology.
        With ``preconditioners`` (``shared_preconditioners()`` of a reference closure, or of
        all keys) it builds no multigrid unless its weights stray from theirs: it solves as
        ``MeshClosure(v0, v1, tris, preconditioners=preconditioners)`` would, to the solve
        tolerance of a fresh closure. ``key_measures``: as in ``MeshClosure``.
        """
        return MeshClosure(v0, v1, self.tris, tol=self.tol, maxiter=self.maxiter,
                           frame_maxiter=self.frame_maxiter, repair_passes=self.repair_passes,
                           like=self, preconditioners=preconditioners,
                           key_measures=key_measures)

    def shared_preconditioners(self, keys=None):
        """Frame and position multigrids for other closures of the same triangles
        (``preconditioners=``); they hold no reference to the closure.

        Without ``keys``, this closure's own. With ``keys`` (a sequence of (n, 3) shapes of
        these triangles, for example all keys of a K-key bake) new ones whose weights favour
        no pair of keys: the position solve's edge weights of the keys' mean side lengths,
        the frame solve's pair weights the geometric mean of each key's (this closure's
        anchor triangles fixed; ``shared_multigrids.preconditioners_of_keys``). Raises
        MorphError for keys of another shape.
        """
        if keys is None:
            return SharedPreconditioners(self.n_vertices, self.anchor_tris,
                                         self.frame_precond_scalar, self.position_precond,
                                         *self._multigrid_weights)
        return preconditioners_of_keys(self, keys)

    # -- preparation (topology and keys only) ------------------------------------------------

    def _prepare_frames(self):
        tris, n_tri = self.tris, self.n_triangles
        m0, m1 = self._key_measures or (measure_key(self.v0, tris), measure_key(self.v1, tris))
        self.lengths0, self.lengths1 = m0.lengths, m1.lengths
        # copies: degenerate triangles take their hosts' frames below
        self.frames0, valid0 = m0.frames.copy(), m0.valid
        self.frames1, valid1 = m1.frames.copy(), m1.valid
        like = self._like
        # the adjacency is not kept (150 bytes per vertex): a re-keyed closure needs only the
        # pairs and the hinges, which it takes from ``like``
        adj = triangle_adjacency(tris) if like is None else None
        self._adjacency = adj  # until the quality meter has taken it
        pairs = adj.pairs if like is None else like.pairs
        self.pairs = pairs
        # Degenerate triangles (in either key; relative test, so near-coincident vertices
        # count): their own frame would be rounding noise (X along a 1e-17 edge), so they
        # take the frame of a non-degenerate neighbour (nearest across the dual graph, the
        # same in both keys: 19.3.1's T_i := T_(i-1)); their in-frame edge vectors are the
        # keys' own in that frame, blended linearly (exact at the keys).
        good0 = valid0 & (m0.quality >= tol.degenerate_quality)
        good1 = valid1 & (m1.quality >= tol.degenerate_quality)
        quality = np.minimum(m0.quality, m1.quality)
        bad = ~(good0 & good1)
        self._degenerate = np.flatnonzero(bad)
        self.frame_host = host_triangles(bad, pairs)
        if self._degenerate.size:
            host = self.frame_host[self._degenerate]
            self.frames0[self._degenerate] = self.frames0[host]
            self.frames1[self._degenerate] = self.frames1[host]
            # no triangle good in both keys in the component (a key that is one line):
            # frames from each key's own geometry instead of rounding noise
            orphan = bad & (self.frame_host == np.arange(n_tri))
            if orphan.any():
                self.frames0 = frames_without_host(self.v0, tris, pairs, orphan, good0,
                                                   self.frames0)
                self.frames1 = frames_without_host(self.v1, tris, pairs, orphan, good1,
                                                   self.frames1)
        self._deg_local = []
        self._length_fix = []
        key_local = []
        deg = self._degenerate
        for key, rot, m in ((self.v0, self.frames0, m0), (self.v1, self.frames1, m1)):
            # the key's in-frame edges and what the side-length formula misses of them, as
            # measured in the key's own frames; degenerate triangles, in their hosts' frames,
            # measured again (a row depends on its own triangle alone)
            exact, fix = m.local, m.length_fix
            if deg.size:
                exact, fix = exact.copy(), fix.copy()
                exact[deg] = in_frame_edges(key, tris[deg], rot[deg])
                fix[deg] = length_formula_fix(exact[deg], m.lengths[deg])
            key_local.append(exact)
            self._deg_local.append(exact[deg])
            self._length_fix.append(fix)
        self._key_dihedrals = (m0.dihedrals, m1.dihedrals)
        self._prepare_hinges(adj, bad)
        self._prepare_polar(key_local)
        self.pair_weight = pair_weights_of_quality(quality, ~bad, pairs)
        rows = np.r_[pairs[:, 0], pairs[:, 1]]
        cols = np.r_[pairs[:, 1], pairs[:, 0]]
        if like is None:
            # components of the triangles' dual graph: one anchor triangle each, at its centre
            self.n_tri_comp, self.tri_comp = connected_components(n_tri, pairs)
            self._dual_centres = graph_centres(rows, cols, n_tri, self.tri_comp,
                                               self.n_tri_comp)
            # block layout of the connection Laplacian: A_kk = deg_k I, A_kl = -w R_kl,
            # A_lk = -w R_kl^T
            self._nbr, slot, row = sparse.BlockELLMatrix.slots(rows, cols, n_tri)
            # where each pair's blocks go, kept for every solve: the slot (below the dual
            # graph's largest degree) in int8 where it fits and the row in int32; the
            # neighbours stay intp, as the products gather by them every iteration
            self._slot = slot.astype(np.int8 if self._nbr.shape[0] <= 127 else np.int64)
            self._row = row.astype(index_dtype(n_tri))
        else:
            self.n_tri_comp, self.tri_comp = like.n_tri_comp, like.tri_comp
            self._dual_centres = like._dual_centres
            self._nbr, self._slot, self._row = like._nbr, like._slot, like._row
        self._main_comp = int(np.argmax(np.bincount(self.tri_comp))) if n_tri else 0
        # a degenerate anchor would place the component by its noise frame: take its host
        self.anchor_tris = self.frame_host[self._dual_centres]
        same_anchors = like is not None and np.array_equal(self.anchor_tris, like.anchor_tris)
        self._fixed_tri = np.zeros(n_tri, dtype=bool)
        self._fixed_tri[self.anchor_tris] = True
        weights = np.r_[self.pair_weight, self.pair_weight]
        self._deg_full = np.bincount(rows, weights=weights, minlength=n_tri)
        self._tree_levels = (like._tree_levels if same_anchors
                             else self._spanning_tree(rows, cols, n_tri))
        shared = self._shared
        if shared is not None and not np.array_equal(self.anchor_tris, shared.anchor_tris):
            shared = None  # its multigrid fixes other triangles: this closure builds its own
        self._dual_pattern = like._dual_pattern if same_anchors else None
        if same_anchors and np.array_equal(self.pair_weight, like.pair_weight):
            self._dual_fixed = like._dual_fixed
            self.frame_precond_scalar = (like.frame_precond_scalar if shared is None
                                         else shared.frame)
        else:
            # the weighted scalar Laplacian of the dual graph (anchors fixed): in the frames
            # of a good warm start the connection Laplacian is close to it, so its multigrid
            # preconditions the frame solve (topology and keys only: built once)
            values = np.r_[-weights, weights]
            if like is not None and same_anchors and pairs.size:
                # the segments of a K-key bake: one sparsity for all, only the weights change
                self._dual_pattern = (like._dual_pattern if like._dual_pattern is not None
                                      else AnchoredPattern(np.r_[rows, rows], np.r_[cols, rows],
                                                           n_tri, self.anchor_tris))
                self._dual_fixed = self._dual_pattern.anchored(values)
            else:
                dual = sparse.CSRMatrix.from_coo(np.r_[rows, rows], np.r_[cols, rows], values,
                                                 (n_tri, n_tri))
                self._dual_fixed = dual.with_fixed(self.anchor_tris)
            # a multigrid of its own: built by _prepare_frame_multigrid, once the keys'
            # measures here are freed (its set-up is the preparation's peak of memory)
            self.frame_precond_scalar = shared.frame if shared is not None else None
            # the solves only multiply by it: its entries once, in the products' layout
            self._dual_fixed.compact()

    def _prepare_frame_multigrid(self):
        """The frame preconditioner's multigrid of the anchored dual Laplacian, in float32 as
        the whole frame preconditioner: half the memory traffic of its products for a few
        more PCG iterations (elephant t = 0.5: 67 against 63)."""
        self.frame_precond_scalar = sparse.AggregationAMG(self._dual_fixed, dtype=np.float32)

    def _prepare_hinges(self, adj, bad):
        """Per adjacent pair (k, l) the shared edge (lo, hi), where it sits in both triangles
        and the keys' signed dihedral angles about it (from k's normal to l's, about lo -> hi).

        The relative rotation of the pair is rebuilt from these at every f: F_k^T F_l =
        Rz(g_k) Rx(theta) Rz(-g_l), with g the angle of the shared edge in each triangle's own
        frame (from the blended side lengths) and theta the blended dihedral. Slerping F_k^T F_l
        of the keys instead would mix the triangles' in-plane shear into the hinge.
        """
        pairs = self.pairs
        if self._like is not None:
            self._hinge, self._hinge_corners = self._like._hinge, self._like._hinge_corners
        else:
            hinge = adj.edges[adj.pair_edge] if pairs.size else np.zeros((0, 2), np.int64)
            self._hinge = hinge
            self._hinge_corners = []
            for side in (0, 1):
                corner_tris = self.tris[pairs[:, side]]
                # corners 0..2: int8 (a third of the hinges' memory in int64)
                self._hinge_corners.append(
                    (np.argmax(corner_tris == hinge[:, :1], axis=1).astype(np.int8),
                     np.argmax(corner_tris == hinge[:, 1:], axis=1).astype(np.int8)))
        # a hinge folded flat (+-180 degrees, as in a flat key's folded rows) has its sign by
        # rounding, which a rigid motion of the keys changes: both signs are the same fold,
        # taken as +180 degrees
        bad_pair = bad[pairs[:, 0]] | bad[pairs[:, 1]] if pairs.size else np.zeros(0, bool)
        self.dihedral0, self.dihedral1 = (
            np.where(d < HALF_TURN_TIE - np.pi, d + 2.0 * np.pi, d)
            for d in (self._key_dihedral(self.v0, self.frames0, self._key_dihedrals[0], bad_pair),
                      self._key_dihedral(self.v1, self.frames1, self._key_dihedrals[1],
                                         bad_pair)))
        self._key_dihedrals = None
        delta = self.dihedral1 - self.dihedral0
        # the shorter way round; half a turn either way is as short, and then the way through
        # the flatter hinge is taken (the rule of the marching code's angles)
        self._dihedral_step = marching.shortest_angle(self.dihedral0, self.dihedral1)
        # hinges whose shorter way and straight blend differ (a fold passing +-180 degrees):
        # the straight-line in-between's own dihedral picks the branch at each f (at a tie
        # the straight blend is one of the two ways: the rule above has chosen)
        self._ambiguous = np.flatnonzero(np.abs(delta) > np.pi + HALF_TURN_TIE)
        # pairs with a degenerate triangle have no hinge geometry: their relative rotation is
        # the keys' slerped (their frames are a neighbour's)
        self._slerp_pairs = np.flatnonzero(bad_pair)
        self._slerp_q = tuple(fr.quat_from_matrix(pair_rotations(rot, pairs[self._slerp_pairs]))
                              for rot in (self.frames0, self.frames1))

    def _key_dihedral(self, points, frames, measured, bad_pair):
        """A key's dihedral angles (P,) in its closure frames ``frames``: ``measured`` (in the
        key's own frames, ``KeyMeasures.dihedrals``) with the pairs of a degenerate triangle
        (``bad_pair``, whose frames are their hosts') measured again; all measured without."""
        if measured is None:
            return self.dihedrals(points, frames)
        out = np.array(measured, dtype=np.float64)
        again = np.flatnonzero(bad_pair)
        if again.size:
            out[again] = self.dihedrals(points, frames, pair_index=again)
        return out

    def dihedrals(self, points, frames=None, pair_index=None):
        """Signed dihedral angles (P,) of the adjacent pairs (or of ``pair_index``) in
        ``points``: from the first triangle's normal to the second's, about the shared edge."""
        pairs, hinge = self.pairs, self._hinge
        if pair_index is not None:
            pairs, hinge = pairs[pair_index], hinge[pair_index]
        if frames is None:
            frames = triangle_frames(points, self.tris[np.r_[pairs[:, 0], pairs[:, 1]]])
            nk, nl = frames[:pairs.shape[0], :, 2], frames[pairs.shape[0]:, :, 2]
        else:
            nk, nl = frames[pairs[:, 0], :, 2], frames[pairs[:, 1], :, 2]
        u = points[hinge[:, 1]] - points[hinge[:, 0]]
        return np.arctan2(np.sum(u * fr.cross3(nk, nl), axis=1),
                          fr.row_norm(u) * np.sum(nk * nl, axis=1))

    def _prepare_polar(self, key_local):
        """Each triangle's rotation from key 0 to key 1: the polar factor of its deformation
        gradient (in-plane part from the two keys' in-frame edges, normal onto normal), as an
        axis and half angle (the shorter arc), and the in-plane angle psi it leaves between
        the rotated key-0 frame and the key-1 frame. The polar frames of ``polar_frames`` are
        the warm start and gauge of the frame solve; degenerate triangles take their host's."""
        m0 = np.swapaxes(key_local[0][:, :, :2], 1, 2)  # columns: in-frame p1 - p0, p2 - p0
        m1 = np.swapaxes(key_local[1][:, :, :2], 1, 2)
        det = m0[:, 0, 0] * m0[:, 1, 1] - m0[:, 0, 1] * m0[:, 1, 0]
        det = np.where(det != 0, det, 1.0)
        inv = np.stack([np.stack([m0[:, 1, 1], -m0[:, 0, 1]], 1),
                        np.stack([-m0[:, 1, 0], m0[:, 0, 0]], 1)], 1) / det[:, None, None]
        b = m1 @ inv  # in-plane map, key 0's frame to key 1's
        psi = np.arctan2(b[:, 1, 0] - b[:, 0, 1], b[:, 0, 0] + b[:, 1, 1])
        frames1 = self._turn_1_to_0 @ self.frames1  # key 1's frames, aligned onto key 0
        rot = frames1 @ rz(np.cos(psi), np.sin(psi)) @ np.swapaxes(self.frames0, 1, 2)
        # in the triangle's key-0 frame: a half turn's way (its axis sign, by rounding of the
        # quaternion) is then chosen by the shape (anchor.shorter_turn), not by the placement
        q = fr.quat_from_matrix(rot)
        q_local = np.concatenate([q[:, :1], np.einsum("tji,tj->ti", self.frames0, q[:, 1:])], 1)
        q_local = anchor.shorter_turn(q_local)
        vec_norm = fr.row_norm(q_local[:, 1:])
        half = np.arctan2(vec_norm, q_local[:, 0])
        axis = np.einsum("tij,tj->ti", self.frames0,
                         q_local[:, 1:] / np.where(vec_norm > 0, vec_norm, 1.0)[:, None])
        if self._degenerate.size:
            host = self.frame_host[self._degenerate]
            half[self._degenerate], axis[self._degenerate] = half[host], axis[host]
            psi[self._degenerate] = psi[host]
        self._polar = (half, axis, psi)
        # key 0's frames as quaternion rows (4, T): the polar frames are built as quaternions
        self._frames0_q = quat_rows_from_matrix(self.frames0)

    def polar_frames(self, f):
        """Frames (T, 3, 3) of the triangles turned by their own polar rotation, slerped from
        the identity, and by f psi in their plane: key 0's at f = 0, key 1's at f = 1. Takes
        the shorter arc per triangle, so it is a warm start only: the relative rotations of
        the solve carry rotations beyond 180 degrees."""
        return unit_quat_to_matrix(self._polar_quats(f).T)

    def _polar_quats(self, f):
        """``polar_frames(f)`` as quaternion rows (4, T): the slerped polar turn times key
        0's frame times the in-plane turn by -f psi, as Hamilton products of rows (two
        batched 3 x 3 matmuls cost several times as much)."""
        half, axis, psi = self._polar
        turn = np.concatenate([np.cos(f * half)[None], np.sin(f * half) * axis.T], axis=0)
        q = quat_mul_rows(turn, self._frames0_q)
        # times the turn about z by -f psi, (cos, 0, 0, -sin) of f psi / 2, written out
        c, s = np.cos(0.5 * f * psi), -np.sin(0.5 * f * psi)
        w, x, y, z = q
        return np.stack([w * c - z * s, x * c + y * s, y * c - x * s, w * s + z * c])

    def _spanning_tree(self, rows, cols, n_tri):
        """Breadth-first spanning tree of the dual graph from the anchors (see bfs_tree).

        Per level (child, parent, pair, transposed): pair is the adjacent-pair index of the
        tree edge; transposed says the parent is the pair's second triangle (then
        F_child = F_parent R^T, else F_child = F_parent R).
        """
        n_pairs = self.pairs.shape[0]
        pair_of = np.r_[np.arange(n_pairs), np.arange(n_pairs)]
        transposed = np.r_[np.zeros(n_pairs, bool), np.ones(n_pairs, bool)]
        kind = index_dtype(max(n_tri, n_pairs))  # kept: int32, half the memory
        return [(child.astype(kind), parent.astype(kind), pair_of[e].astype(kind), transposed[e])
                for child, parent, e in bfs_tree(rows, cols, n_tri, self.anchor_tris)]

    def propagated_frames(self, anchor_frames, rel):
        """Frames (T, 3, 3) by chaining the relative rotations ``rel`` (P, 3, 3) along the
        tree from the anchors. Exact at the keys; in between, the small inconsistency of the
        blended relative rotations accumulates along the tree. A warm start for rotations
        past 180 degrees, which the polar frames cannot follow."""
        return unit_quat_to_matrix(self._propagated_quats(
            fr.quat_from_matrix(anchor_frames).T, self._pair_quats(rel)).T)

    def _pair_quats(self, rel):
        """Quaternion rows (4, P) of relative rotations (P, 3, 3), a block of pairs at a time
        (the conversion's temporaries are several times the result). The entries are read
        as rows (9, P): a view for ``relative_rotations``' own layout."""
        entries = np.transpose(rel, (1, 2, 0)).reshape(9, -1)
        out = np.empty((4, rel.shape[0]))
        for lo in range(0, rel.shape[0], PAIR_CHUNK):  # loop over blocks: bounded temporaries
            out[:, lo:lo + PAIR_CHUNK] = quat_rows_from_entries(entries[:, lo:lo + PAIR_CHUNK])
        return out

    def _propagated_quats(self, anchor_q, rel_q):
        """``propagated_frames`` on quaternion rows: anchors' (4, components), the pairs'
        relative rotations (4, P); returns (4, T). A transposed tree edge's conjugate is
        taken once for all; each level is then one gather of its parents and a Hamilton
        product, of complex pairs (``frames.quat_mul_pairs``: a level averages a few hundred
        triangles, so numpy's calls, half as many as on four rows, are its cost)."""
        q = np.zeros((2, self.n_triangles), dtype=np.complex128)
        q[0] = 1.0
        q[:, self.anchor_tris] = anchor_q[0::2] + 1j * anchor_q[1::2]
        if self._tree_levels:
            pair = np.concatenate([level[2] for level in self._tree_levels])
            transposed = np.concatenate([level[3] for level in self._tree_levels])
            tree_q = np.take(rel_q, pair, axis=1)
            tree_q[1:, transposed] *= -1.0  # F_child = F_parent R^T: the conjugate
            tree = tree_q[0::2] + 1j * tree_q[1::2]  # pairs (w + x i, y + z i)
            del tree_q
        start = 0
        for child, parent, _, _ in self._tree_levels:  # loop over levels
            stop = start + child.size
            step = tree[:, start:stop]
            q[:, child] = fr.quat_mul_pairs(np.take(q, parent, axis=1), step, out=step)
            start = stop
        return np.stack([q[0].real, q[0].imag, q[1].real, q[1].imag])

    def _prepare_positions(self):
        n, tris = self.n_vertices, self.tris
        like = self._like
        # Each edge is weighted by 1 / its length squared: the least squares then weighs
        # every edge's relative error alike (what the quality report measures). Unweighted,
        # the tiny triangles of folds and creases were stretched many times their length.
        self._edge_weight = edge_weights_of_lengths(0.5 * (self.lengths0 + self.lengths1))
        if like is not None:
            for name in ("_edge_a", "_edge_b", "n_vert_comp", "vert_comp", "fixed_vertices",
                         "_fixed_vert", "_n_rigid", "_comp_rank", "_main", "_in_tri",
                         "_vertex_tree"):  # the triangles' alone
                setattr(self, name, getattr(like, name))
            if np.array_equal(self._edge_weight, like._edge_weight):
                self.laplacian_fixed, self._fixed_columns = (like.laplacian_fixed,
                                                             like._fixed_columns)
                self.position_precond = (like.position_precond if self._shared is None
                                         else self._shared.position)
            else:
                self._prepare_position_matrix()
            return
        # directed triangle edges (a, b): p1 - p0, p2 - p0, p2 - p1 per triangle
        kind = index_dtype(n)  # kept: int32, half the memory
        self._edge_a = tris[:, [0, 0, 1]].reshape(-1).astype(kind)
        self._edge_b = tris[:, [1, 2, 2]].reshape(-1).astype(kind)
        a, b = self._edge_a, self._edge_b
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
        self._in_tri = np.zeros(n, dtype=bool)
        self._in_tri[tris.reshape(-1)] = True
        # vertex spanning tree over the triangle edges: entry e < 3T walks edge e forwards
        # every edge from the previous level counts: a vertex is placed at the mean of its
        # parents' predictions, which smooths the seams where tree branches meet
        self._vertex_tree = _vertex_tree_levels(
            bfs_tree(np.r_[a, b], np.r_[b, a], n, fixed, all_parents=True), n, a.size)
        self._prepare_position_matrix()

    def _prepare_position_matrix(self):
        """The position solve's Laplacian of the edge weights, its anchored form and its
        multigrid (keys' lengths and topology)."""
        laplacian = self.laplacian
        self.laplacian_fixed = laplacian.with_fixed(self.fixed_vertices)
        # only the anchored form is kept (a Laplacian is 230 bytes per vertex): the free rows'
        # entries in the fixed vertices' columns, which the elimination took out, are what
        # the residual of a candidate needs besides it
        rows, cols, vals = laplacian.to_coo()
        cut = self._fixed_vert[cols] & ~self._fixed_vert[rows]
        self._fixed_columns = (rows[cut], cols[cut], vals[cut])
        if self._shared is not None:  # its fixed vertices are these: the topology's
            self.position_precond = self._shared.position
        else:
            self.position_precond = sparse.AggregationAMG(self.laplacian_fixed)
        # the solves only multiply by it: its entries once, in the products' layout
        self.laplacian_fixed.compact()

    @property
    def laplacian(self):
        """The position solve's Laplacian of the edge weights (n, n), without the fixed
        vertices eliminated: built on demand (the solves use ``laplacian_fixed``)."""
        return sparse.CSRMatrix.edge_laplacian(self._edge_a, self._edge_b, self._edge_weight,
                                               self.n_vertices)

    # -- per in-between -------------------------------------------------------------------

    def straight_line(self, f):
        """The straight-line in-between of key 0 and key 1 moved rigidly onto key 0 (n, 3)."""
        return (1.0 - f) * self.v0 + f * self.v1_aligned

    def local_edges(self, f, lengths=None):
        """In-frame edge vectors (T, 2, 3) of p1 - p0, p2 - p0 at f (side lengths blended, or
        the given side lengths (T, 3) of a target code)."""
        if lengths is None:
            lengths = (1.0 - f) * self.lengths0 + f * self.lengths1
            if not 0.0 <= f <= 1.0:
                # an overshooting blend takes a side that shrinks between the keys below
                # zero; clipped there it has no direction and the turn about it would come
                # from rounding, so it is bent up as the K-key codes bend theirs
                lengths = positive_lengths(
                    lengths, LENGTH_KNEE * np.minimum(self.lengths0, self.lengths1))
        lengths = np.maximum(lengths, 0.0)
        local = local_edges_from_lengths(lengths)
        local += (1.0 - f) * self._length_fix[0] + f * self._length_fix[1]
        if self._degenerate.size:
            local[self._degenerate] = (1.0 - f) * self._deg_local[0] + f * self._deg_local[1]
        return local

    def blended_dihedrals(self, f, line=None):
        """Dihedral angles (P,) at f: the keys' blended the shorter way round; at hinges where
        that and the straight blend differ, the one nearer the straight-line in-between's
        dihedral (``line``: its positions, ``straight_line(f)`` when None)."""
        theta = self.dihedral0 + f * self._dihedral_step
        amb = self._ambiguous
        if amb.size:
            straight = (1.0 - f) * self.dihedral0[amb] + f * self.dihedral1[amb]
            if line is None:
                line = self.straight_line(f)
            seen = self.dihedrals(line, pair_index=amb)
            near = np.abs(wrap_angle(straight - seen)) < np.abs(wrap_angle(theta[amb] - seen))
            theta[amb] = np.where(near, straight, theta[amb])
        return theta

    def relative_rotations(self, f, local=None, dihedral=None):
        """Relative rotations R_kl(f) = F_k^T F_l (P, 3, 3) of the adjacent pairs, rebuilt
        from the blended side lengths (``local``: ``local_edges(f)``) and the blended
        dihedral angles (``dihedral``: ``blended_dihedrals(f)``)."""
        local = self.local_edges(f) if local is None else local
        theta = self.blended_dihedrals(f) if dihedral is None else dihedral
        # the corners' in-frame coordinates as rows (x or y, 3 T) (corner 0 at the origin):
        # one flat gather per hinge end, where a gather by triangle and corner together cost
        # two thirds of this function
        corners = np.zeros((2, self.n_triangles, 3))
        corners[:, :, 1:] = np.transpose(local[:, :, :2], (2, 0, 1))
        corners = corners.reshape(2, -1)
        turns = []
        for side, (c_lo, c_hi) in enumerate(self._hinge_corners):
            at = 3 * self.pairs[:, side]
            # the shared edge in the own frame
            d = (np.take(corners, at + c_hi, axis=1) - np.take(corners, at + c_lo, axis=1))
            d /= np.maximum(np.sqrt(np.einsum("ip,ip->p", d, d)), 1e-300)
            turns.append(d)
        (ck, sk), (cl, sl) = turns
        # Rz(g_k) Rx(theta) Rz(-g_l) written out (two batched 3 x 3 matmuls cost several
        # times these elementwise products), into entry rows (3, 3, P): contiguous writes,
        # and the frame matrix and the quaternions read them as rows
        ct, st = np.cos(theta), np.sin(theta)
        rel = np.empty((3, 3, theta.size))
        sk_ct, ck_ct = sk * ct, ck * ct
        rel[0, 0] = ck * cl + sk_ct * sl
        rel[0, 1] = ck * sl - sk_ct * cl
        rel[0, 2] = sk * st
        rel[1, 0] = sk * cl - ck_ct * sl
        rel[1, 1] = sk * sl + ck_ct * cl
        rel[1, 2] = -ck * st
        rel[2, 0] = -st * sl
        rel[2, 1] = st * cl
        rel[2, 2] = ct
        rel = np.moveaxis(rel, 2, 0)  # (P, 3, 3), a view of the rows
        if self._slerp_pairs.size:
            q0, q1 = self._slerp_q
            rel[self._slerp_pairs] = fr.matrix_from_quat(anchor.slerp_rotations(q0, q1, f))
        return rel

    def _frame_matrix(self, rel, weight):
        """The connection Laplacian with pair weights ``weight`` (no anchors eliminated), in
        component-major layout (``sparse.ComponentBlockMatrix``: vectors (2, 3, T), row m of
        every triangle's frame).

        The block array is kept between solves (its padding slots stay zero), which saves
        allocating and clearing 72 bytes x 3 per triangle each time.
        """
        if getattr(self, "_blocks", None) is None:
            self._blocks = np.zeros((3, 3, self._nbr.shape[0], self.n_triangles))
        n_pairs = rel.shape[0]
        slot, row = self._slot, self._row
        blocks = np.transpose(rel, (1, 2, 0)) * (-weight)  # A_kl = -w R_kl, (3, 3, P)
        self._blocks[:, :, slot[:n_pairs], row[:n_pairs]] = blocks
        self._blocks[:, :, slot[n_pairs:], row[n_pairs:]] = np.swapaxes(blocks, 0, 1)  # A_lk
        degree = (self._deg_full if weight is self.pair_weight else
                  np.bincount(row, weights=np.r_[weight, weight], minlength=self.n_triangles))
        return sparse.ComponentBlockMatrix(degree, self._nbr, self._blocks)

    def _frame_patch(self, full, residual, free):
        """The patch of the frame preconditioner (see ``FRAME_PATCH_RESIDUAL``) for the frame
        matrix ``full`` and the warm start's residual (2, 3, T), or None where the start is
        consistent everywhere. Returns (patch triangles (k,), its ``sparse.ChebyshevSolve``,
        the triangles it touches (patch and their neighbours, (e,)), the matrix restricted to
        those, where the patch sits among them (k,)) and the touched triangles' free mask."""
        degree = full.diag
        ratio = np.sqrt(np.sum(residual * residual, axis=(0, 1))) / np.where(degree > 0, degree,
                                                                             1.0)
        seeds = np.flatnonzero(ratio > FRAME_PATCH_RESIDUAL)
        cap = max(int(FRAME_PATCH_SHARE * self.n_triangles), 1)
        if seeds.size > cap:  # the most inconsistent ones (ties by index: stable)
            seeds = seeds[np.argsort(-ratio[seeds], kind="stable")[:cap]]
        if seeds.size == 0:
            return None
        mask = np.zeros(self.n_vertices, dtype=bool)
        mask[self.tris[seeds].reshape(-1)] = True
        mask = self._grow_region(mask, FRAME_PATCH_RINGS)
        patch = np.flatnonzero(mask[self.tris].any(axis=1) & ~self._fixed_tri)
        if (patch.size == 0
                or 2 * FRAME_PATCH_STEPS * patch.size > FRAME_PATCH_BUDGET * self.n_triangles):
            return None
        touched = np.zeros(self.n_triangles, dtype=bool)
        touched[full.neighbours[:, patch].reshape(-1)] = True
        touched[patch] = True
        touched = np.flatnonzero(touched)
        solve = sparse.ChebyshevSolve(full.restricted(patch), FRAME_PATCH_STEPS,
                                      FRAME_PATCH_LOWER)
        return (patch, solve, touched, full.restricted(touched),
                np.searchsorted(touched, patch), free[touched])

    def _frame_precond(self, w, matvec, free, degree, amg=None, dtype=np.float64,
                       patch=None):
        """M^-1 r: a damped Jacobi step on the frame system, the dual-graph multigrid in the
        frames w (G = F^T of the warm start, component-major (3, 3, T): w[i, a, t] = F_t[a, i])
        on what is left, and a Jacobi step again (symmetric). The multigrid sees the mesh as
        if the warm start were consistent; the Jacobi steps take out the local part of where
        it is not (folds, creases). Vectors (2, 3, T) as ``_frame_matrix``'s. ``amg``: the
        scalar multigrid of the system's dual Laplacian (default the whole mesh's; a repair's
        local system brings its own). ``dtype``: the float type the preconditioner computes
        in (``matvec`` must take and return it); PCG's own recurrences stay float64.
        ``patch``: ``_frame_patch``'s, solved on its own first and last (a symmetric
        product of corrections, each with the residual of the ones before: an SPD
        preconditioner again, and never a worse one)."""
        amg = self.frame_precond_scalar if amg is None else amg
        n_tri = w.shape[2]
        dtype = np.dtype(dtype)
        free = np.asarray(free, dtype=dtype)
        w = np.asarray(w, dtype=dtype)
        dinv = (FRAME_JACOBI / np.where(degree > 0, degree, 1.0) * free).astype(dtype)

        def gauge_amg(r):
            rh = np.einsum("iat,mit->mat", w, r)  # G^T r per triangle
            u = amg.apply_rows(rh.reshape(-1, n_tri), dtype=dtype).reshape(r.shape)
            out = np.einsum("iat,mat->mit", w, u)
            out *= free
            return out

        def residual(r, z):
            """r - A z, in the product's own storage (no temporaries of the vectors' size)."""
            out = matvec(z)
            return np.subtract(r, out, out=out)

        def apply(r):
            r = np.asarray(r, dtype=dtype)
            z = dinv * r
            z += gauge_amg(residual(r, z))
            step = residual(r, z)
            step *= dinv
            z += step
            return z.astype(np.float64, copy=False)

        if patch is None:
            return apply
        tris, solve, touched, near, at, near_free = patch

        def apply_with_patch(r):
            # float64 around the patch (small): z = S r; z += M (r - A z); z += S (r - A z),
            # each residual formed only where z has changed it (the touched triangles)
            r = np.asarray(r, dtype=np.float64)
            first = solve(r[:, :, tris])
            near_z = np.zeros(r.shape[:2] + (touched.size,))
            near_z[:, :, at] = first
            # the rest goes to the float32 steps at once: no float64 copy of the whole r
            rest = r.astype(dtype)
            rest[:, :, touched] -= near.matvec(near_z) * near_free
            z = apply(rest)
            z[:, :, tris] += first
            near_r = r[:, :, touched] - near.matvec(z[:, :, touched])
            z[:, :, tris] += solve(near_r[:, :, at])
            return z

        return apply_with_patch

    def solve_frames(self, f, rel, gauge=None, weight=None):
        """Least-squares frames at blend value f for relative rotations ``rel`` (P, 3, 3).

        ``gauge``: world frames (T, 3, 3) to start from (default ``polar_frames(f)``); the
        anchor triangles keep theirs. ``weight``: pair weights (default ``pair_weight``).
        Returns frames (T, 3, 3).
        """
        full = self._frame_matrix(rel, self.pair_weight if weight is None else weight)
        free = (~self._fixed_tri).astype(np.float64)

        def fixed_matvec(x):
            # x is zero on the anchors (PCG keeps it so: residuals and preconditioned
            # residuals vanish there), so the product restricted to the free rows is that of
            # the matrix with the anchors eliminated
            out = full.matvec(x)
            out *= free
            return out

        # Solve in the anchors' own frames (anchor = identity), rotate at the end.
        # The rows of F decouple (columns of G = F^T): solve for two, the third is their
        # cross product, which the projection onto SO(3) needs anyway. Two thirds of the work.
        # The warm starts are quaternion rows (4, T) until a residual needs their matrices:
        # turning, chaining and stepping them are then Hamilton products of rows.
        first = gauge is None
        gauge_q = self._polar_quats(f) if first else quat_rows_from_matrix(gauge)
        anchor_q = gauge_q[:, self.anchor_tris]
        anchor_final = unit_quat_to_matrix(anchor_q.T)
        to_anchor = quat_conj_rows(anchor_q)
        candidates = [quat_mul_rows(np.take(to_anchor, self.tri_comp, axis=1), gauge_q)]
        del gauge_q
        rel_q = self._pair_quats(rel) if self.pairs.size else None
        if first and self._tree_levels:  # past 180 degrees: the chained relative rotations
            identity = np.zeros((4, self.anchor_tris.size))
            identity[0] = 1.0
            candidates.append(self._propagated_quats(identity, rel_q))
        scale = max(np.sqrt(self.n_triangles * 2.0), 1.0)  # ||A G|| scale of a unit residual
        # the preconditioner computes in float32 (its products are the solve's bulk; PCG's
        # residuals and steps stay float64, so only M^-1 is approximate)
        low = full.astype(np.float32)
        free_low = free.astype(np.float32)

        def low_matvec(x):
            out = low.matvec(x)
            out *= free_low
            return out

        def residual(rows):
            """-A x on the free rows for rows (3, 3, T) of frames (x: their first two) and
            its norm, in the float type of ``rows``."""
            res = low_matvec(rows[:2]) if rows.dtype == np.float32 else full.matvec(rows[:2])
            res *= -(free_low if rows.dtype == np.float32 else free)
            flat = res.reshape(-1)
            return res, float(np.sqrt(np.einsum("i,i->", flat, flat, dtype=np.float64)))

        # the chain replaces the polar start only when clearly better: two candidates as good
        # within rounding (a rigid motion of the keys changes which is lower) keep the first.
        # Weighed in float32: its rounding of a residual's norm (1e-7 of the scale) is far
        # below the margin, and only the start that is kept needs its float64 residual.
        norms = [residual(rotation_rows(cand).astype(np.float32))[1] for cand in candidates]
        start, start_norm = candidates[0], norms[0]
        for cand, norm in zip(candidates[1:], norms[1:]):
            if clearly_lower(norm, norms[0], scale):
                start, start_norm = cand, norm
        del candidates  # not needed during the PCG (memory peak)
        best = self._lie_step(start, rel_q) if self.pairs.size else None
        del rel_q
        if best is not None:
            best = rotation_rows(best)  # best[a, i, t] = F_t[a, i]; best[:2]: the unknowns
            best_res, best_norm = residual(best)
        if best is None or not clearly_lower(best_norm, start_norm, scale):
            best = rotation_rows(start)
            best_res, best_norm = residual(best)
        del start
        patch = self._frame_patch(full, best_res, free)
        self.last_report["frame_patch_triangles"] = 0 if patch is None else int(patch[0].size)
        # the gauge G = F^T of the start, g[i, a, t] = F_t[a, i]
        precond = self._frame_precond(np.swapaxes(best, 0, 1), low_matvec, free, full.diag,
                                      dtype=np.float32, patch=patch)
        # the start's two solved rows only (the preconditioner holds its own copy of the
        # gauge): a third less of the warm start alive during the PCG
        start_rows = best[:2].copy()
        del best
        delta, info = sparse.pcg(fixed_matvec, best_res, precond=precond,
                                 tol=0.0, atol=self.tol * scale, maxiter=self.frame_maxiter,
                                 rhs_first=True, overwrite_b=True)
        del best_res, precond
        delta += start_rows  # the solution: rows m of F, (2, 3, T)
        solution = delta
        del start_rows
        self._anchor_final = anchor_final
        self._record("frames", info, best_norm, scale)
        frames = rotation_rows_from_two_rows(solution)  # (3, 3, T) rows, anchors' frames
        del solution
        # turned into the world by the anchors' final frames: F <- A F, three broadcast
        # products of rows (one component: by one matrix's entries)
        turn = np.moveaxis(anchor_final, 0, 2)  # turn[a, b, c] = A_c[a, b]
        if turn.shape[2] > 1:
            turn = np.take(turn, self.tri_comp, axis=2)
        world = turn[:, 0, None] * frames[0]
        world += turn[:, 1, None] * frames[1]
        world += turn[:, 2, None] * frames[2]
        return np.ascontiguousarray(np.moveaxis(world, 2, 0))

    def _lie_step(self, frames, rel):
        """One linearized step of rotation averaging from ``frames`` (quaternion rows (4, T),
        anchors at the identity) for the relative rotations ``rel`` (quaternion rows (4, P)):
        each pair's disagreement C_kl = F_k R_kl F_l^T as a rotation vector c_kl,
        then world-frame turns u minimizing sum w_kl |u_l - u_k - c_kl|^2 (anchors fixed),
        F <- exp(u) F. That is the scalar weighted dual Laplacian, fixed per MeshClosure with
        its multigrid, for three right-hand sides, solved loosely: a warm start only (the
        frame solve takes it when its residual is lower). It removes the smooth part of the
        warm start's inconsistency, which the gauge multigrid of the frame solve converges on
        slowest. Disagreements are clipped to ``LIE_STEP_CLIP`` radians so that a fold's
        pair (up to 180 degrees) does not turn its neighbourhood."""
        k, l = self.pairs[:, 0], self.pairs[:, 1]
        c = np.empty((3, k.size))
        for lo in range(0, k.size, PAIR_CHUNK):  # loop over blocks: bounded temporaries
            hi = lo + PAIR_CHUNK
            disagreement = quat_mul_rows(
                quat_mul_rows(np.take(frames, k[lo:hi], axis=1), rel[:, lo:hi]),
                quat_conj_rows(np.take(frames, l[lo:hi], axis=1)))
            # (half a turn apart: the way the rotation itself gives, in the anchors' frames,
            # which do not depend on the keys' placement)
            c[:, lo:hi] = rotation_log_rows(disagreement)
        # the three components as rows (3, T), the multigrid's own layout: no transposes
        # of the vectors at every product and preconditioner step
        u, info = averaging_turns(c, self.pair_weight, k, l, self.n_triangles,
                                  self._dual_fixed.matvec_columns,
                                  self.frame_precond_scalar.apply_rows, held=self._fixed_tri)
        previous = self.last_report.get("lie_step_iterations", 0)
        self.last_report["lie_step_iterations"] = previous + info.iterations
        return quat_mul_rows(quat_rows_exp(u), frames)

    def _record(self, solve, info, start_norm, scale):
        """Iterations and residuals (both relative to the same scale) of one PCG solve into
        ``last_report[solve]``; a repair pass's iterations add to the first pass's."""
        final = float(np.sqrt(np.sum(np.square(info.residual_norm))))
        previous = self.last_report.get(solve)
        self.last_report[solve] = {
            "iterations": info.iterations + (previous["iterations"] if previous else 0),
            "converged": info.converged, "initial_residual": start_norm / scale,
            "residual": final / scale}

    def solve_positions(self, f, frames, local=None, initial=None, previous=None):
        """Least-squares positions (n, 3) given triangle frames (T, 3, 3) at blend value f.
        ``previous``: a solution of a nearby problem (a repair pass's previous result), one more
        candidate warm start."""
        local = self.local_edges(f) if local is None else local
        # world edges (T, 2, 3) = F @ local, as three broadcast products (a batched 3 x 3
        # matmul is several times slower in numpy)
        d = (local[:, :, 0:1] * frames[:, None, :, 0] + local[:, :, 1:2] * frames[:, None, :, 1]
             + local[:, :, 2:3] * frames[:, None, :, 2])
        d = np.concatenate([d, d[:, 1:2] - d[:, 0:1]], axis=1).reshape(-1, 3)
        n = self.n_vertices
        wd = d * self._edge_weight[:, None]
        rhs = np.zeros((n, 3))
        for j in range(3):
            rhs[:, j] = (np.bincount(self._edge_b, weights=wd[:, j], minlength=n)
                         - np.bincount(self._edge_a, weights=wd[:, j], minlength=n))
        x0 = self.straight_line(f) if initial is None else initial
        # solved in the main anchor's frame: PCG stops each coordinate column on its own,
        # so world columns would make the result depend on the keys' orientation
        turn = self._anchor_final[self._main_comp]
        turn_t = turn.T  # rows @ turn, as einsum: matmul would wake BLAS threads
        d, rhs, x0 = (fr.rotate_points(a, turn_t) for a in (d, rhs, x0))
        # candidates (fixed vertices at x0's): x0 itself and the frames' edge vectors
        # integrated along the vertex tree
        tree = np.array(x0, dtype=np.float64)
        for child, start, weight, parent, e, sign in self._vertex_tree:  # loop over levels
            pred = tree[parent] + sign[:, None] * d[e]
            tree[child] = np.add.reduceat(pred, start, axis=0) * weight[:, None]
        cands = [x0, tree]
        if previous is not None:  # moved so that its fixed vertices sit where x0's do
            previous = fr.rotate_points(previous, turn_t)
            fixed = self.fixed_vertices  # one per component, in label order
            cands.append(previous + (x0[fixed] - previous[fixed])[self.vert_comp])
        best, best_res, best_norm = None, None, np.inf
        fixed_rows, fixed_cols, fixed_vals = self._fixed_columns
        for cand in cands:
            # rhs - L cand on the free rows: the anchored matrix and the fixed columns
            res = rhs - self.laplacian_fixed.matvec(cand)
            np.subtract.at(res, fixed_rows, fixed_vals[:, None] * cand[fixed_cols])
            res[self._fixed_vert] = 0.0
            norm = float(np.sqrt(np.sum(res * res)))
            if norm < best_norm:
                best, best_res, best_norm = cand, res, norm
        scale = max(float(np.sqrt(np.sum(rhs * rhs))), 1e-300)
        # the three coordinates as rows (3, n) throughout: the products and the multigrid
        # work on contiguous rows, with no transposes per iteration
        amg = self.position_precond
        delta, info = sparse.pcg(self.laplacian_fixed.matvec_columns,
                                 np.ascontiguousarray(best_res.T),
                                 precond=lambda r: amg.apply_rows(r), tol=0.0,
                                 atol=POSITION_TOL_FACTOR * self.tol * scale,
                                 maxiter=self.maxiter, rhs_first=True, overwrite_b=True)
        self._record("positions", info, best_norm, scale)
        return fr.rotate_points(best + delta.T, turn)


    def _grow_region(self, mask, rings):
        """Vertex mask (n,) grown by ``rings`` rings of neighbours: the dilation over the triangles (the
        corners of the triangles at a vertex are its edge neighbours), by a breadth-first
        search that touches only each ring's new vertices instead of every triangle per
        ring (the repair's halo of 16 rings cost 30 ms a pass on the elephant)."""
        if getattr(self, "_vertex_graph", None) is None:  # the meter's edges: sorted, unique
            edges = self.meter.edges
            self._vertex_graph = csr_of_sorted_edges(edges[:, 0], edges[:, 1],
                                                     self.n_vertices)
        indptr, indices = self._vertex_graph
        out = np.array(mask, dtype=bool, copy=True)
        frontier = np.flatnonzero(out)
        for _ in range(rings):  # loop over rings
            if frontier.size == 0:
                break
            reached = gather(indptr, indices, frontier)[1].astype(np.intp)
            reached = np.unique(reached[~out[reached]])
            out[reached] = True
            frontier = reached
        return out


    def intrinsic_code(self, points):
        """The code the solves use, measured on a shape: relative rotations F_k^T F_l (P, 3, 3)
        of the adjacent pairs and in-frame edges (T, 2, 3) (degenerate triangles in their
        hosts' frames, and those without a host in frames of the shape's own geometry, as
        in the keys: ``frames_without_host``)."""
        rot, valid = triangle_frames(points, self.tris, return_valid=True)
        if self._degenerate.size:
            host = self.frame_host[self._degenerate]
            rot[self._degenerate] = rot[host]
            orphan = np.zeros(self.n_triangles, dtype=bool)
            orphan[self._degenerate[host == self._degenerate]] = True
            if orphan.any():
                good = valid & (marching.triangle_quality(points, self.tris)
                                >= tol.degenerate_quality)
                rot = frames_without_host(points, self.tris, self.pairs, orphan, good, rot)
        return pair_rotations(rot, self.pairs), in_frame_edges(points, self.tris, rot)

    def solve(self, f, initial=None, *, fit_initial=True, target=None):
        """Closed in-between at blend value f (a float; f(t), not t).

        Parameters
        ----------
        f : float, the blend value (0 gives key 0, 1 key 1; values outside extrapolate).
        initial : (n, 3) optional guess (for example the marching result): a candidate warm
            start of the position solve, and the placement of the result.
        fit_initial : move the result rigidly onto ``initial`` (its largest component fitted),
            when given. Other components are placed relative to the largest one from the keys
            (see ``_arrange_components``), not from ``initial``.
        target : optional (side lengths (T, 3), dihedral angles (P,)): the code to close
            instead of the keys' blend at f (an in-between of more keys, combined elsewhere).
            The two keys then only give the warm start, gauge, straight line and repair
            reference at f, so f should say where the target lies between them.

        Where the least-squares in-between is worse than the straight line (an edge off by
        more than ``REPAIR_EDGE`` and more than the straight line's, or a fold the straight
        line does not have), that region takes the straight line's code (its relative
        rotations and triangle shapes, ``intrinsic_code``) and is solved again, up to
        ``repair_passes`` times: the straight line is locally right where the motion is
        small, as in the creases and folds where blended dihedrals turn triangles over each
        other (``mesh_repair``).

        Returns (n, 3) positions; without ``initial`` in key 0's placement (the anchor
        triangles at their polar frames, the fixed vertices on ``straight_line(f)``).
        """
        f = float(f)
        if self.n_triangles == 0:
            return self.solve_code(f, None, None, initial, fit_initial=fit_initial)
        if target is not None:
            code = (self.local_edges(f, np.asarray(target[0], dtype=np.float64)),
                    np.asarray(target[1], dtype=np.float64))
        else:
            code = self.target_code(f)
        return self.solve_code(f, *code, initial, fit_initial=fit_initial)

    def target_code(self, f):
        """The intrinsic code the closure aims at for blend value f: in-frame edge vectors
        (T, 2, 3) from the blended side lengths (``local_edges``) and signed dihedral angles
        (P,) of the adjacent pairs (``blended_dihedrals``). ``solve(f)`` is
        ``solve_code(f, *target_code(f))``."""
        f = float(f)
        return self.local_edges(f), self.blended_dihedrals(f, self.straight_line(f))

    def solve_code(self, f, local, dihedral, initial=None, *, fit_initial=True):
        """Closed shape (n, 3) for a given target code: in-frame edges ``local`` (T, 2, 3),
        p1 - p0 and p2 - p0 of each triangle in its own frame (x along p1 - p0, z its normal:
        ``local_edges_from_lengths`` of side lengths (T, 3) gives them), and signed dihedral
        angles ``dihedral`` (P,) of the adjacent pairs ``pairs`` (about the shared edge
        ``_hinge``, from the first triangle's normal to the second's, as ``dihedrals``).

        ``f`` is the blend value between this closure's two keys that the code is nearest
        to: it gives the warm starts (each triangle's polar rotation, the straight line), the
        straight line the repair compares with and falls back to, the relative rotations of
        pairs with a degenerate triangle (the keys' slerped) and the placement of separate
        components. ``initial`` and ``fit_initial`` as in ``solve``. Raises MorphError for a
        bad ``initial`` or code shapes other than (T, 2, 3) and (P,).
        """
        f = float(f)
        if initial is not None:
            initial = np.asarray(initial, dtype=np.float64)
            if initial.shape != self.v0.shape or not np.all(np.isfinite(initial)):
                raise MorphError(f"MeshClosure.solve: initial must be finite (n, 3) = "
                                 f"{self.v0.shape}, got {initial.shape}")
        self.last_report = {"f": f, "repaired_triangles": 0, "unfolded_vertices": 0}
        if self.n_triangles == 0:
            return (1.0 - f) * self.v0 + f * self.v1 if initial is None else initial.copy()
        local = np.asarray(local, dtype=np.float64)
        dihedral = np.asarray(dihedral, dtype=np.float64)
        if local.shape != (self.n_triangles, 2, 3) or dihedral.shape != (self.pairs.shape[0],):
            raise MorphError(f"MeshClosure.solve_code: the code must be local "
                             f"{(self.n_triangles, 2, 3)} and dihedral {(self.pairs.shape[0],)}, "
                             f"got {local.shape} and {dihedral.shape}")
        line = self.straight_line(f)
        rel = self.relative_rotations(f, local, dihedral)
        frames = self.solve_frames(f, rel)
        x = self.solve_positions(f, frames, local, initial)
        if self.repair_passes > 0 and self.pairs.size:
            x = repair(self, f, line, local, rel, frames, x, initial)
        x = self._arrange_components(x, f)
        if initial is not None and fit_initial:
            x = self._fit_to(x, initial)
        loose = ~self._in_tri  # vertices in no triangle: placed by _arrange_components,
        if loose.any() and initial is not None:  # or where the guess has them
            x[loose] = initial[loose]
        return x

    def _arrange_components(self, x, f):
        """Place every component but the largest relative to the largest one, intrinsically,
        and the loose vertices (in no triangle) with them.

        The solves leave separate components (Suzanne's eyes) in arbitrary relative
        placements. For key k, the key's largest component is fitted rigidly onto the
        in-between's, and moving the key's component c along gives a placement c_k of c;
        c is then placed by the rigid motions onto c_0 and c_1, blended at f (rotations by
        slerp about its centroid, centroids linearly). Loose vertices are moved along with
        each key's fit and blended linearly: they hang on the largest component as the
        keys hold them, wherever the solves have put it. Exact at the keys. All components
        at once (segment sums), so thousands of loose parts cost no Python loop.
        """
        loose = np.flatnonzero(~self._in_tri)
        if self._n_rigid < 2 and loose.size == 0:
            return x
        main = x[self._main]
        keys = (self.v0, self.v1)
        fits = [fr.rigid_fit(key[self._main], main)[0] for key in keys]
        # a key whose largest component is one line fits it free to turn about the line:
        # the turn nearest the other key's fit (as settled, where both are free), not
        # rounding
        for k, key in enumerate(keys):
            fits[k] = anchor.settle_free_fits(fits[k][None], key[self._main][None], main,
                                              fits[1 - k][None])[0]
        shifts = [main.mean(0) - rot_k @ key[self._main].mean(0)
                  for key, rot_k in zip(keys, fits)]
        out = x.copy()
        if loose.size:
            out[loose] = ((1.0 - f) * (fr.rotate_points(self.v0[loose], fits[0]) + shifts[0])
                          + f * (fr.rotate_points(self.v1[loose], fits[1]) + shifts[1]))
        if self._n_rigid < 2:
            return out
        others = np.flatnonzero(self._comp_rank > 0)
        label = self._comp_rank[others] - 1
        m = self._n_rigid - 1
        pts = x[others]
        rots, centres, placed = [], [], []
        for key, rot_k, shift_k in zip(keys, fits, shifts):
            placed.append(fr.rotate_points(key[others], rot_k) + shift_k)
            rot, centre, target = _segment_rigid_fit(pts, placed[-1], label, m)
            rots.append(rot)
            centres.append(target)
        # Slerped in a frame of key 0's part (as placed, carried onto the in-between by the
        # fit), the way round chosen by the keys alone: the one nearer the keys' own turn
        # between their placed parts, itself the shorter way, a half turn's way (both as
        # short; the quaternions' signs, rounding, would choose) decided by key 0's shape
        # (``anchor.shorter_turn``). The same for every placement of the keys and every f:
        # a frame of the in-between's own shape changed with f, and a part curling through
        # straight while turning half a turn switched its way round there.
        key_frame = labelled_frames(placed[0], label, m)
        own = np.swapaxes(rots[0], 1, 2) @ key_frame
        own_t = np.swapaxes(own, 1, 2)
        key_turn = _segment_rigid_fit(placed[0], placed[1], label, m)[0]
        way = anchor.shorter_turn(fr.quat_from_matrix(
            np.swapaxes(key_frame, 1, 2) @ key_turn @ key_frame))
        turn = slerp_near(*(fr.quat_from_matrix(own_t @ r @ own) for r in rots), way, f)
        rot_f = own @ fr.matrix_from_quat(turn) @ own_t
        moved = np.einsum("nij,nj->ni", rot_f[label], pts - centre[label])
        out[others] = moved + ((1.0 - f) * centres[0] + f * centres[1])[label]
        return out

    def _fit_to(self, x, target):
        """Rigid motion of the whole shape fitting its largest component onto ``target``."""
        rot, shift = fr.rigid_fit(x[self._main], target[self._main])
        return fr.rotate_points(x, rot) + shift
