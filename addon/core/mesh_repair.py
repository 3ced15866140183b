"""The mesh closure's repair: where its least-squares in-between is worse than the straight line.

An edge far off, or a fold the straight line does not have: that region takes the straight
line's code (relative rotations and triangle shapes, measured only where needed:
``RegionCode``) and is solved again (the frames on the region and a halo, ``solve_frames_local``;
the positions over the whole mesh), up to ``MeshClosure.repair_passes`` times: the straight
line is locally right where the motion is small, as in the creases of a face. Folds left
after that are unfolded on the positions alone (``unfold``). ``MeshClosure.solve_code`` calls
``repair``; every function takes the closure whose solve it repairs and reads its structures
(topology, weights, quality meter) and its solvers.
"""

import numpy as np

from . import anchor, marching, sparse
from . import frames as fr
from .mesh_measures import SLIVER_WEIGHT_MIN, in_frame_edges, pair_rotations, triangle_frames
from .rotations import proper_polar, rotations_from_two_rows
from .tolerances import tol

#: Repair: at most this many extra solves per in-between ...
REPAIR_PASSES = 2
#: ... for edges off by more than this relative deviation (and more than the straight line's)
REPAIR_EDGE = 0.5
#: ... in a region grown by this many rings of vertices (plus one ring fading out).
REPAIR_RINGS = 1
#: A repair pass solves the frames again on its region grown by this many rings of vertices,
#: the rest held at the previous pass's (``repair_domain``). Measured on the
#: lion at t = 0.5 (rms / worst / folded): 2 rings 0.071 / 0.79 / 1, 4 0.079 / 0.85 / 7,
#: 8 0.081 / 0.90 / 4, 16 0.064 / 0.92 / 2, the whole mesh 0.064 / 0.92 / 2.
REPAIR_HALO = 16
#: Folds the repair leaves (slivers of closed eyelids and lips: the frames follow the
#: straight line's code there, but a sliver's apex crosses its long edge for a position
#: error of a fraction of its small height) are unfolded on the positions: each such patch,
#: grown by these many rings of vertices in turn (the folds of one try join the next's), is
#: moved as rigidly as possible toward the straight line's shape with the vertices around it
#: held (``unfold_patch``, this many rotation fits per try). A try is kept when
#: it folds fewer triangles and its worst edge is no worse than the straight line's (or the
#: previous result's, if larger).
UNFOLD_RINGS = (2, 3, 4, 5)
UNFOLD_ITERATIONS = 10
#: ... on at most this many vertices (the patch's system is solved densely; the folds of
#: the real characters take patches of 30 to 250).
UNFOLD_MAX_VERTICES = 1000


class RegionCode:
    """The straight line's intrinsic code (``MeshClosure.intrinsic_code``) measured only
    where a repair needs it: the relative rotations of the pulled pairs and the in-frame
    edges of the pulled triangles, each row measured once and when first asked for (a
    repair's region is a few hundred of the mesh's triangles; the whole code cost the
    elephant 80 ms a repaired frame). Every row is the whole code's, bit for bit: a row
    depends on its own triangles (and a degenerate one's host) alone. Where a degenerate
    triangle without a host (``degenerate_frames.frames_without_host``, which looks across its
    component) is involved, the whole code is measured instead."""

    def __init__(self, closure, line, local):
        self.closure, self.line = closure, line
        self.frames = np.zeros((closure.n_triangles, 3, 3))
        self.measured = np.zeros(closure.n_triangles, dtype=bool)
        self.target = local
        self.local = np.array(local, copy=True)  # the straight line's rows once measured
        self.whole = None

    def rows(self, pair_index, tri_mask):
        """(relative rotations (len(pair_index), 3, 3) of those pairs, in-frame edges (T, 2, 3)
        with the straight line's rows where ``tri_mask`` and the target's elsewhere)."""
        c = self.closure
        if self.whole is None:
            need = np.zeros(c.n_triangles, dtype=bool)
            need[c.pairs[pair_index].reshape(-1)] = True
            need |= tri_mask
            if c._degenerate.size:
                deg = np.zeros(c.n_triangles, dtype=bool)
                deg[c._degenerate] = True
                if np.any(need & deg & (c.frame_host == np.arange(c.n_triangles))):
                    self.whole = c.intrinsic_code(self.line)
            if self.whole is None:
                self._measure(np.flatnonzero(need & ~self.measured))
        if self.whole is not None:
            rel, local = self.whole
            return rel[pair_index], np.where(tri_mask[:, None, None], local, self.target)
        pairs = c.pairs[pair_index]
        rel = pair_rotations(self.frames, pairs) if pairs.size else np.zeros((0, 3, 3))
        return rel, np.where(tri_mask[:, None, None], self.local, self.target)

    def _measure(self, new):
        """Frames and in-frame edges of the triangles ``new`` (as ``MeshClosure.intrinsic_code``)."""
        if new.size == 0:
            return
        c = self.closure
        source = new
        if c._degenerate.size:  # a degenerate triangle takes its host's frame
            source = c.frame_host[new]
        self.frames[new] = triangle_frames(self.line, c.tris[source])
        self.local[new] = in_frame_edges(self.line, c.tris[new], self.frames[new])
        self.measured[new] = True


class LineMeasures:
    """What the repair compares with on the straight line at blend value f, measured when
    first needed: its edges' relative deviations ``dev`` (E,) (the meter's
    ``edge_deviation``), their largest ``worst`` and its folded triangles ``folded`` (T,)."""

    def __init__(self, meter, line, f):
        self.meter, self.line, self.f = meter, line, f
        self._dev = self._folded = None

    @property
    def dev(self):
        if self._dev is None:
            self._dev = self.meter.edge_deviation(self.line, self.f)[0]
        return self._dev

    @property
    def worst(self):
        return float(self.dev.max(initial=0.0))

    @property
    def folded(self):
        if self._folded is None:
            self._folded = self.meter.folded_triangles(self.line)
        return self._folded


def repair(closure, f, line, local, rel, frames, x, initial):
    """``x``, the closure's least-squares in-between at blend value f (positions (n, 3) solved
    from the code ``local`` (T, 2, 3) and ``rel`` (P, 3, 3) with frames ``frames``), repaired
    where it is worse than the straight line ``line`` (n, 3): up to ``closure.repair_passes``
    times its worst region takes the straight line's code and is solved again, and the folds
    left are unfolded toward the straight line's shape. ``initial``: the position solve's
    candidate warm start, as in ``MeshClosure.solve``. The sizes of the repaired region and of
    the unfolded patches go into ``closure.last_report``."""
    measures = LineMeasures(closure.meter, line, f)
    line_code, tri_pull = None, np.zeros(closure.n_triangles)
    for _ in range(closure.repair_passes):  # a pass or two; most frames need none
        more, x_folded = repair_weights(closure, x, f, measures)
        if more is None:
            break
        x_folded = None  # x is solved again below
        tri_pull = np.maximum(tri_pull, more)  # regions only grow
        if line_code is None:
            line_code = RegionCode(closure, line, local)
        pull = np.maximum(tri_pull[closure.pairs[:, 0]], tri_pull[closure.pairs[:, 1]])
        # the region's code moves to the straight line's: its relative rotations and
        # its triangles' shapes
        sel = np.flatnonzero(pull > 0)
        line_rel, line_local = line_code.rows(sel, tri_pull > 0)
        rel_r = rel.copy()
        rel_r[sel] = fr.matrix_from_quat(anchor.slerp_rotations(
            fr.quat_from_matrix(rel[sel]), fr.quat_from_matrix(line_rel),
            pull[sel]))
        local_r = local + tri_pull[:, None, None] * (line_local - local)
        # a repaired hinge is trusted in full, sliver or not: folds sit in slivers
        weight_r = np.maximum(closure.pair_weight, pull)
        # the frames again on the region and its halo only; the positions integrate
        # them over the whole mesh (cheap, and held positions cost quality: the
        # elephant's rms at t = 0.5 went from 0.0116 to 0.0131 with 8 rings)
        frames = solve_frames_local(closure, rel_r, weight_r, frames,
                                    repair_domain(closure, tri_pull))
        x = closure.solve_positions(f, frames, local_r, initial, previous=x)
        closure.last_report["repaired_triangles"] = int(np.count_nonzero(tri_pull))
    if x_folded is None:
        x_folded = closure.meter.folded_triangles(x)
    if x_folded.any():  # else there is nothing to unfold (and no line to measure)
        x = unfold(closure, x, f, line, measures.folded, measures.worst, x_folded)
    return x


def repair_weights(closure, x, f, line):
    """Per triangle, how far its code moves to the straight line's (0..1), or None when
    ``x`` has nothing worse than the straight line (``line``: its ``LineMeasures``):
    edges off by more than ``REPAIR_EDGE`` and more than the straight line's, triangles
    folded where the straight line's are not. The region is grown by ``REPAIR_RINGS``
    rings (weight 1), then fades over one more ring (weight 0.5). The straight line is
    measured only where ``x`` has such an edge or a fold (most frames have neither).
    Returned with the folded triangles of ``x`` (T,), which ``unfold`` needs too."""
    dev, ok = closure.meter.edge_deviation(x, f)
    bad_edge = ok & (dev > REPAIR_EDGE)
    if bad_edge.any():
        bad_edge &= dev > line.dev
    x_folded = closure.meter.folded_triangles(x)
    folded = x_folded & ~line.folded if x_folded.any() else x_folded
    if not bad_edge.any() and not folded.any():
        return None, x_folded
    region = np.zeros(closure.n_vertices, dtype=bool)
    region[closure.meter.edges[bad_edge].reshape(-1)] = True
    region[closure.tris[folded].reshape(-1)] = True
    region = closure._grow_region(region, REPAIR_RINGS)
    inner = region[closure.tris].any(axis=1)
    outer = closure._grow_region(region, 1)[closure.tris].any(axis=1)
    return np.where(inner, 1.0, np.where(outer, 0.5, 0.0)), x_folded


def unfold(closure, x, f, line, line_folded, line_worst, x_folded=None):
    """``x`` with the folds the straight line does not have unfolded where that can be
    done without a worse edge (``UNFOLD_*``); the count of vertices moved goes into
    ``closure.last_report["unfolded_vertices"]``. ``x_folded``: the folds of ``x``
    (``meter.folded_triangles``) when measured already."""
    x_folded = closure.meter.folded_triangles(x) if x_folded is None else x_folded
    folded = x_folded & ~line_folded
    if not folded.any():
        return x
    best, best_count = x, int(np.count_nonzero(folded))
    best_worst = _worst_edge(closure, x, f)
    seen = folded
    moved = np.zeros(closure.n_vertices, dtype=bool)
    for rings in UNFOLD_RINGS:  # a few growing patches; most frames need none
        tried, patch = unfold_patch(closure, best, line, seen, rings)
        if tried is None:
            break
        now = closure.meter.folded_triangles(tried) & ~line_folded
        worst = _worst_edge(closure, tried, f)
        if (np.count_nonzero(now) < best_count
                and worst <= max(line_worst, best_worst) * (1.0 + tol.line_margin)):
            best, best_count, best_worst = tried, int(np.count_nonzero(now)), worst
            moved[patch] = True
        if best_count == 0:
            break
        seen = seen | now
    closure.last_report["unfolded_vertices"] = int(np.count_nonzero(moved))
    return best


def _shape_weight(closure):
    """Per triangle (T,) the square of its quality in the worse key over the median,
    clipped to [SLIVER_WEIGHT_MIN, 1] (as the pair weights of the frame solve): how much
    its edges count in the unfolding's rotation fits. Measured once."""
    if getattr(closure, "_shape_weights", None) is None:
        quality = np.minimum(marching.triangle_quality(closure.v0, closure.tris),
                             marching.triangle_quality(closure.v1, closure.tris))
        median = float(np.median(quality)) if quality.size else 1.0
        closure._shape_weights = np.clip(quality / max(median, 1e-300), SLIVER_WEIGHT_MIN,
                                         1.0) ** 2
    return closure._shape_weights


def _worst_edge(closure, x, f):
    """The largest relative edge deviation of ``x`` at blend value f."""
    dev, ok = closure.meter.edge_deviation(x, f)
    return float(dev[ok].max()) if ok.any() else 0.0


def unfold_patch(closure, x, line, folded, rings):
    """``x`` with the vertices of the ``folded`` triangles, grown by ``rings`` rings, moved
    as rigidly as possible toward the straight line's shape there (``line``, (n, 3)), the
    vertices around the patch (and the components' fixed vertices) held: per vertex a
    rotation fitted from the straight line's edges at it onto the current ones, then the
    least squares of the position solve's edge weights with each edge the straight
    line's, turned by the mean rotation of its two ends (``UNFOLD_ITERATIONS`` times).
    Per-vertex rotations fitted mostly from well-shaped triangles (``_shape_weight``),
    not per-triangle ones: a sliver then cannot turn on its own, its edges follow the
    rotations of the fatter triangles around its corners.
    Returns (positions, patch vertex indices), or (None, None) when the patch has more
    than ``UNFOLD_MAX_VERTICES`` vertices."""
    mask = np.zeros(closure.n_vertices, dtype=bool)
    mask[closure.tris[folded].reshape(-1)] = True
    mask = closure._grow_region(mask, rings) & ~closure._fixed_vert
    patch = np.flatnonzero(mask)
    m = patch.size
    if m == 0 or m > UNFOLD_MAX_VERTICES:
        return None, None
    a, b = closure._edge_a, closure._edge_b
    touch = mask[a] | mask[b]
    a, b, w = a[touch], b[touch], closure._edge_weight[touch]
    loc = np.full(closure.n_vertices, -1, dtype=np.int64)
    loc[patch] = np.arange(m)
    la, lb = loc[a], loc[b]
    # normal equations of sum w |x_b - x_a - d|^2 over the patch's vertices
    lap = np.zeros((m, m))
    for lo, hi in ((la, lb), (lb, la)):
        free = lo >= 0
        np.add.at(lap, (lo[free], lo[free]), w[free])
        both = free & (hi >= 0)
        np.add.at(lap, (lo[both], hi[both]), -w[both])
    lap_inv = np.linalg.inv(lap)  # SPD (the held vertices pin it); one inverse, many solves
    held_rhs = np.zeros((m, 3))
    for lo, hi, other in ((la, lb, b), (lb, la, a)):
        held = (lo >= 0) & (hi < 0)
        np.add.at(held_rhs, lo[held], w[held, None] * x[other[held]])
    ends = np.unique(np.r_[a, b])
    end_of = np.full(closure.n_vertices, -1, dtype=np.int64)
    end_of[ends] = np.arange(ends.size)
    ea, eb = end_of[a], end_of[b]
    src = line[b] - line[a]
    # the rotation at a vertex is fitted mostly from the well-shaped triangles at it: a
    # sliver's edges say little about how the surface there turns
    fit_w = w * _shape_weight(closure)[np.flatnonzero(touch) // 3]
    # start: the straight line's patch turned rigidly onto x's
    rot, _ = fr.rigid_fit(line[ends], x[ends])
    turns = np.broadcast_to(rot, (ends.size, 3, 3))
    out = x.copy()
    for step in range(UNFOLD_ITERATIONS + 1):  # loop over rotation fits
        d = 0.5 * np.einsum("eij,ej->ei", turns[ea] + turns[eb], src)
        rhs = held_rhs.copy()
        np.add.at(rhs, la[la >= 0], -w[la >= 0, None] * d[la >= 0])
        np.add.at(rhs, lb[lb >= 0], w[lb >= 0, None] * d[lb >= 0])
        out[patch] = lap_inv @ rhs
        if step == UNFOLD_ITERATIONS:
            break
        cov = fit_w[:, None, None] * src[:, :, None] * (out[b] - out[a])[:, None, :]
        h = np.zeros((ends.size, 3, 3))
        np.add.at(h, ea, cov)
        np.add.at(h, eb, cov)
        turns = proper_polar(h)
    return out, patch


def repair_domain(closure, tri_pull):
    """The triangles a repair pass solves the frames of again: those touching the
    vertices of the pulled triangles grown by ``REPAIR_HALO`` rings, anchors excluded.
    The others keep the previous pass's frames: the code changes only in the region and
    the halo takes up nearly all of the frames' response, at a fraction of a global
    solve's cost."""
    region = np.zeros(closure.n_vertices, dtype=bool)
    region[closure.tris[tri_pull > 0].reshape(-1)] = True
    region = closure._grow_region(region, REPAIR_HALO)
    return np.flatnonzero(region[closure.tris].any(axis=1) & ~closure._fixed_tri)


def solve_frames_local(closure, rel, weight, frames, free):
    """Frames (T, 3, 3) after re-solving the frame system with relative rotations ``rel``
    and pair weights ``weight`` (both (P, ...)) on the triangles ``free`` only, the others
    held at ``frames`` (their Dirichlet data). The same solve as ``MeshClosure.solve_frames`` (anchor
    gauge, two columns of G = F^T, Jacobi-multigrid-Jacobi) on the extracted subsystem,
    whose dual-Laplacian multigrid is built here (it is small). The global solve's
    frustrated patch (``MeshClosure._frame_patch``), restricted to this system, halves its PCG
    iterations (face, lion, elephant: 404 to 180 over their repaired frames) but its
    Chebyshev steps on a few thousand triangles cost as much as the iterations saved
    (numpy's per-call cost dominates there: 2.80 s against 2.84 s of CPU), in float32
    too: so not here."""
    m = free.size
    if m == 0:
        return frames
    n_tri = closure.n_triangles
    loc = np.full(n_tri, -1, dtype=np.int64)
    loc[free] = np.arange(m)
    k, l = closure.pairs[:, 0], closure.pairs[:, 1]
    touch = np.flatnonzero((loc[k] >= 0) | (loc[l] >= 0))
    k, l, w = k[touch], l[touch], weight[touch]
    blocks = rel[touch] * (-w)[:, None, None]  # A_kl = -w R_kl, A_lk its transpose
    lk, ll = loc[k], loc[l]
    degree = (np.bincount(lk[lk >= 0], w[lk >= 0], m)
              + np.bincount(ll[ll >= 0], w[ll >= 0], m))
    # in the anchors' gauge, as the global solve (G = F^T, first two columns)
    anchor_final = frames[closure.anchor_tris]
    g = np.swapaxes(frames, 1, 2) @ anchor_final[closure.tri_comp]
    g2 = np.ascontiguousarray(g[..., :2])
    # residual of the free rows: -(deg G_k + sum_l A_kl G_l) over every incident pair
    res = -degree[:, None, None] * g2[free]
    from_l = np.matmul(blocks, g2[l])  # row k's term from l
    from_k = np.matmul(np.swapaxes(blocks, 1, 2), g2[k])  # row l's term from k
    for rows, term in ((lk, from_l), (ll, from_k)):
        sel = rows >= 0
        flat = term[sel].reshape(-1, 6)
        for j in range(6):  # loop over the six entries of a 3 x 2 block
            res.reshape(m, 6)[:, j] -= np.bincount(rows[sel], flat[:, j], m)
    inner = np.flatnonzero((lk >= 0) & (ll >= 0))
    rows = np.r_[lk[inner], ll[inner]]
    cols = np.r_[ll[inner], lk[inner]]
    nbr, slot, row = sparse.BlockELLMatrix.slots(rows, cols, m)
    local_blocks = np.zeros((3, 3, nbr.shape[0], m))
    inner_blocks = np.transpose(blocks[inner], (1, 2, 0))
    local_blocks[:, :, slot, row] = np.concatenate(
        [inner_blocks, np.swapaxes(inner_blocks, 0, 1)], axis=2)
    matrix = sparse.ComponentBlockMatrix(degree, nbr, local_blocks)
    w_in = np.r_[w[inner], w[inner]]
    dual = sparse.CSRMatrix.from_coo(np.r_[rows, np.arange(m)], np.r_[cols, np.arange(m)],
                                     np.r_[-w_in, degree], (m, m))
    amg = sparse.AggregationAMG(dual, dtype=np.float64)
    gauge = np.ascontiguousarray(np.transpose(g[free], (1, 2, 0)))  # (3, 3, m)
    precond = closure._frame_precond(gauge, matrix.matvec, 1.0, degree, amg=amg)
    scale = max(np.sqrt(m * 2.0), 1.0)
    start_norm = float(np.sqrt(np.sum(res * res)))
    delta, info = sparse.pcg(matrix.matvec, np.ascontiguousarray(np.transpose(res, (2, 1, 0))),
                             precond=precond, tol=0.0, atol=closure.tol * scale,
                             maxiter=closure.frame_maxiter, rhs_first=True)
    closure._record("frames", info, start_norm, scale)
    out = frames.copy()
    solved = rotations_from_two_rows(np.swapaxes(g2[free] + np.transpose(delta, (2, 1, 0)),
                                                 1, 2))
    out[free] = np.matmul(anchor_final[closure.tri_comp[free]], solved)
    return out
