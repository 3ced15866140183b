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
from .lie_step import PAIR_CHUNK, averaging_turns, clearly_lower
from .mesh_measures import SLIVER_WEIGHT_MIN, in_frame_edges, pair_rotations, triangle_frames
from .rotations import (
    proper_polar,
    quat_rows_exp,
    quat_rows_from_matrix,
    rotation_log_rows,
    rotations_from_two_rows,
    unit_quat_to_matrix,
)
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
#: A repair pass's frame solve on at least this many triangles starts from the Lie step of
#: the held frames where that is clearly better (``_lie_turns``). Smaller ones start from
#: the held frames: their iterations cost little, and there the step's rounding moves
#: where PCG stops within its tolerance (a rigid motion of the keys of a 19-triangle strip
#: then moved its in-between by 3e-6 of its size; without the step, by 1e-15).
LIE_STEP_MIN_TRIANGLES = 500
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
    edges of the pulled triangles, each triangle measured once and when first asked for,
    and kept in arrays of the measured triangles only (a repair's region is a few hundred
    of the mesh's triangles; the whole code cost the elephant 80 ms a repaired frame).
    Every row is the whole code's, bit for bit: a row
    depends on its own triangles (and a degenerate one's host) alone. Where a degenerate
    triangle without a host (``degenerate_frames.frames_without_host``, which looks across its
    component) is involved, the whole code is measured instead."""

    def __init__(self, closure, line):
        self.closure, self.line = closure, line
        # row of each measured triangle in ``frames`` and ``local`` (-1: not measured)
        self.row_of = np.full(closure.n_triangles, -1, dtype=np.intp)
        self.frames = np.zeros((0, 3, 3))
        self.local = np.zeros((0, 2, 3))
        self.whole = None

    def rows(self, pair_index, tri_index):
        """(relative rotations (len(pair_index), 3, 3) of those pairs, in-frame edges
        (len(tri_index), 2, 3) of those triangles), the straight line's."""
        c = self.closure
        if self.whole is None:
            need = np.zeros(c.n_triangles, dtype=bool)
            need[c.pairs[pair_index].reshape(-1)] = True
            need[tri_index] = True
            if c._degenerate.size:
                deg = np.zeros(c.n_triangles, dtype=bool)
                deg[c._degenerate] = True
                if np.any(need & deg & (c.frame_host == np.arange(c.n_triangles))):
                    self.whole = c.intrinsic_code(self.line)
            if self.whole is None:
                self._measure(np.flatnonzero(need & (self.row_of < 0)))
        if self.whole is not None:
            rel, local = self.whole
            return rel[pair_index], local[tri_index]
        pairs = self.row_of[c.pairs[pair_index]]
        rel = pair_rotations(self.frames, pairs) if pairs.size else np.zeros((0, 3, 3))
        return rel, self.local[self.row_of[tri_index]]

    def _measure(self, new):
        """Frames and in-frame edges of the triangles ``new`` (as ``MeshClosure.intrinsic_code``)."""
        if new.size == 0:
            return
        c = self.closure
        source = new
        if c._degenerate.size:  # a degenerate triangle takes its host's frame
            source = c.frame_host[new]
        frames = triangle_frames(self.line, c.tris[source])
        self.row_of[new] = self.frames.shape[0] + np.arange(new.size)
        self.frames = np.concatenate([self.frames, frames])
        self.local = np.concatenate([self.local, in_frame_edges(self.line, c.tris[new], frames)])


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
    the unfolded patches go into ``closure.last_report``. ``frames`` is overwritten (the
    repaired frames go into it: one array of frames less at the repair's memory peak);
    ``local`` and ``rel`` are only read."""
    measures = LineMeasures(closure.meter, line, f)
    line_code, tri_pull = None, np.zeros(closure.n_triangles)
    for _ in range(closure.repair_passes):  # a pass or two; most frames need none
        more, x_folded = repair_weights(closure, x, f, measures)
        if more is None:
            break
        more = np.maximum(tri_pull, more)  # regions only grow
        if line_code is not None and np.array_equal(more, tri_pull):
            break  # the same code again: the pass would only re-solve what it solved
        tri_pull = more
        x_folded = None  # x is solved again below
        if line_code is None:
            line_code = RegionCode(closure, line)
        pull = np.maximum(tri_pull[closure.pairs[:, 0]], tri_pull[closure.pairs[:, 1]])
        # the region's code moves to the straight line's: its relative rotations and
        # its triangles' shapes (rows of the region only; the rest is the solve's own)
        sel = np.flatnonzero(pull > 0)
        pulled = np.flatnonzero(tri_pull)
        line_rel, line_local = line_code.rows(sel, pulled)
        sel_rel = fr.matrix_from_quat(anchor.slerp_rotations(
            fr.quat_from_matrix(rel[sel]), fr.quat_from_matrix(line_rel), pull[sel]))

        def pair_code(index, sel=sel, sel_rel=sel_rel, pull=pull):
            """The repaired code of the pairs ``index`` (sorted): relative rotations, the
            region's moved toward the straight line's, and weights (a repaired hinge is
            trusted in full, sliver or not: folds sit in slivers)."""
            rel_rows = rel[index]
            at = np.minimum(np.searchsorted(index, sel), max(index.size - 1, 0))
            hit = index[at] == sel if index.size else np.zeros(sel.size, dtype=bool)
            rel_rows[at[hit]] = sel_rel[hit]
            return rel_rows, np.maximum(closure.pair_weight[index], pull[index])

        # the frames again on the region and its halo only; the positions integrate
        # them over the whole mesh (cheap, and held positions cost quality: the
        # elephant's rms at t = 0.5 went from 0.0116 to 0.0131 with 8 rings)
        frames = solve_frames_local(closure, pair_code, frames,
                                    repair_domain(closure, tri_pull), in_place=True)
        local_r = local.copy()
        local_r[pulled] += tri_pull[pulled, None, None] * (line_local - local[pulled])
        x = closure.solve_positions(f, frames, local_r, initial, previous=x)
        del local_r
        closure.last_report["repaired_triangles"] = int(pulled.size)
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


def solve_frames_local(closure, pair_code, frames, free, in_place=False):
    """Frames (T, 3, 3) after re-solving the frame system on the triangles ``free`` only, the
    others held at ``frames`` (their Dirichlet data). ``pair_code(index)``: the relative
    rotations (len(index), 3, 3) and pair weights (len(index),) of the pairs ``index`` (sorted;
    the pairs touching ``free``, the only ones the solve reads), fresh arrays this function
    may overwrite. ``in_place``: the solved frames go into ``frames`` itself (else a copy).
    The same solve as ``MeshClosure.solve_frames`` (anchor gauge, two columns of G = F^T,
    Jacobi-multigrid-Jacobi) on the extracted subsystem (``_local_frame_system``), whose
    dual-Laplacian multigrid is built here (it is small). The global solve's
    frustrated patch (``MeshClosure._frame_patch``), restricted to this system, halves its PCG
    iterations (face, lion, elephant: 404 to 180 over their repaired frames) but its
    Chebyshev steps on a few thousand triangles cost as much as the iterations saved
    (numpy's per-call cost dominates there: 2.80 s against 2.84 s of CPU), in float32
    too: so not here."""
    out = frames if in_place else frames.copy()
    m = free.size
    if m == 0:
        return out
    anchor_final = frames[closure.anchor_tris]
    matrix, amg, gauge, res, start_norm = _local_frame_system(closure, pair_code, frames, free,
                                                              anchor_final)
    precond = closure._frame_precond(gauge, matrix.matvec, 1.0, matrix.diag, amg=amg)
    scale = max(np.sqrt(m * 2.0), 1.0)
    delta, info = sparse.pcg(matrix.matvec, res, precond=precond, tol=0.0,
                             atol=closure.tol * scale, maxiter=closure.frame_maxiter,
                             rhs_first=True, overwrite_b=True)
    closure._record("frames", info, start_norm, scale)
    start = np.transpose(gauge[:, :2], (2, 0, 1))  # the warm start's two columns, (m, 3, 2)
    solved = rotations_from_two_rows(np.swapaxes(start + np.transpose(delta, (2, 1, 0)), 1, 2))
    out[free] = np.matmul(anchor_final[closure.tri_comp[free]], solved)
    return out


def _local_frame_system(closure, pair_code, frames, free, anchor_final):
    """The frame system of ``solve_frames_local`` on the triangles ``free`` (m,), the other
    frames held: (its matrix (``sparse.ComponentBlockMatrix`` of the free triangles), the
    multigrid of its dual Laplacian, the warm start's gauge G = F^T A of the free triangles
    (3, 3, m) (A: ``anchor_final`` of their components; F the held frames or their Lie step,
    ``_lie_turns``), the residual of G on its two solved columns (2, 3, m) and that
    residual's norm). Every array is of the free triangles, their pairs and the triangles
    those reach (the temporaries end here, before the solve's own vectors)."""
    m, n_tri = free.size, closure.n_triangles
    loc = np.full(n_tri, -1, dtype=np.intp)
    loc[free] = np.arange(m)
    k, l = closure.pairs[:, 0], closure.pairs[:, 1]
    touch = np.flatnonzero((loc[k] >= 0) | (loc[l] >= 0))
    k, l = k[touch], l[touch]
    blocks, w = pair_code(touch)  # the relative rotations, scaled into blocks below
    lk, ll = loc[k], loc[l]
    degree = (np.bincount(lk[lk >= 0], w[lk >= 0], m)
              + np.bincount(ll[ll >= 0], w[ll >= 0], m))
    # the pairs between free triangles: the matrix's off-diagonal blocks, and the dual
    # Laplacian's multigrid (built first: its set-up is the largest of the temporaries)
    inner = np.flatnonzero((lk >= 0) & (ll >= 0))
    rows = np.r_[lk[inner], ll[inner]]
    cols = np.r_[ll[inner], lk[inner]]
    w_in = np.r_[w[inner], w[inner]]
    dual = sparse.CSRMatrix.from_coo(np.r_[rows, np.arange(m)], np.r_[cols, np.arange(m)],
                                     np.r_[-w_in, degree], (m, m))
    amg = sparse.AggregationAMG(dual, dtype=np.float64)
    del w_in
    # in the anchors' gauge, as the global solve (G = F^T, first two columns), on the free
    # triangles and the held ones their pairs reach
    near = np.zeros(n_tri, dtype=bool)
    near[k] = near[l] = True
    near[free] = True
    near = np.flatnonzero(near)
    at = np.full(n_tri, -1, dtype=np.intp)
    at[near] = np.arange(near.size)
    g = np.swapaxes(frames[near], 1, 2) @ anchor_final[closure.tri_comp[near]]
    turns = (_lie_turns(g, blocks, w, at[k], at[l], lk, ll, dual, amg)
             if m >= LIE_STEP_MIN_TRIANGLES else None)
    del dual
    blocks *= (-w)[:, None, None]  # A_kl = -w R_kl, A_lk its transpose

    def residual(g):
        """-(deg G_k + sum_l A_kl G_l) on the free rows, over every incident pair."""
        g2 = np.ascontiguousarray(g[..., :2])
        res = -degree[:, None, None] * g2[at[free]]
        for side, other, transposed in ((lk, l, False), (ll, k, True)):
            sel = np.flatnonzero(side >= 0)
            block = np.swapaxes(blocks[sel], 1, 2) if transposed else blocks[sel]  # A_lk, A_kl
            term = np.matmul(block, g2[at[other[sel]]]).reshape(-1, 6)  # row's from other
            for j in range(6):  # loop over the six entries of a 3 x 2 block
                res.reshape(m, 6)[:, j] -= np.bincount(side[sel], term[:, j], m)
        return res

    # the warm start: the held frames, or their Lie step where its residual is clearly
    # lower (the rule of ``MeshClosure.solve_frames``)
    res = residual(g)
    start_norm = float(np.sqrt(np.sum(res * res)))
    if turns is not None:
        held = g[at[free]]
        g[at[free]] = held @ np.swapaxes(turns, 1, 2)  # F <- exp(u) F, G = F^T
        res_turned = residual(g)
        turned_norm = float(np.sqrt(np.sum(res_turned * res_turned)))
        scale = max(np.sqrt(m * 2.0), 1.0)
        if clearly_lower(turned_norm, start_norm, scale):
            res, start_norm = res_turned, turned_norm
        else:
            g[at[free]] = held
        del res_turned, held
    gauge = np.ascontiguousarray(np.transpose(g[at[free]], (1, 2, 0)))  # (3, 3, m)
    del g
    nbr, slot, row = sparse.BlockELLMatrix.slots(rows, cols, m)
    local_blocks = np.zeros((3, 3, nbr.shape[0], m))
    half = inner.size  # A_kl in the first half of the slots, A_lk = A_kl^T in the second
    for i in range(3):  # loop over the nine entries of a block
        for j in range(3):
            entry = blocks[inner, i, j]
            local_blocks[i, j, slot[:half], row[:half]] = entry
            local_blocks[j, i, slot[half:], row[half:]] = entry
    matrix = sparse.ComponentBlockMatrix(degree, nbr, local_blocks)
    return matrix, amg, gauge, np.ascontiguousarray(np.transpose(res, (2, 1, 0))), start_norm


def _lie_turns(g, rel, w, at_k, at_l, lk, ll, dual, amg):
    """Turns (m, 3, 3) of the free triangles: one linearized step of rotation averaging
    from the frames in the anchors' gauge, ``MeshClosure._lie_step`` on the local system.
    Each pair's disagreement C_kl = F_k R_kl F_l^T (F = G^T, ``g`` (N, 3, 3) of the
    triangles ``at_k``, ``at_l`` index, ``rel`` the pairs' relative rotations) as a rotation
    vector c_kl, clipped to ``LIE_STEP_CLIP`` radians, then u minimizing sum w_kl
    |u_l - u_k - c_kl|^2 with the held triangles' u = 0: the local dual Laplacian ``dual``
    with its multigrid ``amg`` (``lk``, ``ll``: the pairs' free rows, -1 if held), solved
    as loosely as the global step. Measured over the repaired frames: 22 + 15 PCG
    iterations of the elephant's frames at t = 0.5 became 15 + 11, the lion's 53 + 18
    became 36 + 16, the face's at t = 0.5 25 became 14."""
    m = dual.shape[0]
    c = np.empty((3, rel.shape[0]))
    for lo in range(0, rel.shape[0], PAIR_CHUNK):  # loop over blocks: bounded temporaries
        hi = lo + PAIR_CHUNK
        disagreement = np.matmul(np.swapaxes(g[at_k[lo:hi]], 1, 2) @ rel[lo:hi], g[at_l[lo:hi]])
        c[:, lo:hi] = rotation_log_rows(quat_rows_from_matrix(disagreement))
    u, _ = averaging_turns(c, w, lk, ll, m, dual.matvec_columns, amg.apply_rows)
    return unit_quat_to_matrix(quat_rows_exp(u).T)
