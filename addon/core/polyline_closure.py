"""Closing polygons: the least-squares length correction of (19.3.2)-(19.3.6), bounded.

``closure_correction`` is the chapter's correction derived again (errata 1, 2); the bounded
form keeps every length within bounds and never refuses; ``close_chains`` applies either
to rebuilt chains.
"""

from __future__ import annotations

import numpy as np

from . import frames as fr
from .tolerances import tol

#: Rounds of turning the edges where lengths within the bounds cannot close a chain (each
#: removes the gap to about its square relative to the chain's length).
CLOSURE_TURN_ROUNDS = 8

#: A bounded closure whose gap is above this fraction of the chain's length did not close
#: by lengths: it is solved again in penalised form (``bounded_closure``).
CLOSURE_CLOSED_REL = 1e-10

#: The penalised form's weight of the gap: its multiplier term is this times the largest
#: eigenvalue of sum l_i^2 d_i d_i^T (condition number at most 1 / CLOSURE_PENALTY).
CLOSURE_PENALTY = 1e-6

#: Weight of the edges held at a bound in the Newton matrix of the bounded closure.
CLOSURE_HELD_WEIGHT = 1e-3

#: Newton steps of the bounded closure's dual (the active set settles in a few; a pair
#: whose lengths cannot close within the bounds stops here and closes by its directions).
CLOSURE_MAX_ITER = 60

# --- closure ------------------------------------------------------------------------------


def closure_correction(lengths, directions):
    """Edge-length adjustments s (T, m) that close polygons (19.3.2)-(19.3.5), re-derived.

    Minimises sum s_i^2 / l_i^2 subject to sum (l_i + s_i) d_i = 0. Lagrange: s_i =
    -(l_i^2 / 2) lambda . d_i with M lambda = 2 sum l_i d_i, M = sum l_i^2 d_i d_i^T (errata
    1, 2). M is solved by a pseudo-inverse (eigenvalues below tol.closure_rcond times the largest
    are dropped), so planar and near-planar polygons work in 3-D; 2-D is the same in 2 dims.

    Parameters
    ----------
    lengths : (T, m) edge lengths l_i >= 0
    directions : (T, m, d) unit edge directions (zero rows for zero-length edges)

    Returns
    -------
    s : (T, m)
    remainder : (T, d), the part of the gap the adjustment cannot remove (~0 unless the
        polygon is flat in a direction along which the gap points).
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    l2 = lengths * lengths
    mat = np.einsum("tm,tmi,tmj->tij", l2, directions, directions)
    gap = np.einsum("tm,tmi->ti", lengths, directions)
    evals, evecs = np.linalg.eigh(mat)
    cutoff = tol.closure_rcond * np.max(evals, axis=-1, keepdims=True)
    inv = np.where(evals > cutoff, 1.0 / np.where(evals > cutoff, evals, 1.0), 0.0)
    lam = 2.0 * np.einsum("tij,tj,tkj,tk->ti", evecs, inv, evecs, gap)
    s = -0.5 * l2 * np.einsum("tmi,ti->tm", directions, lam)
    remainder = gap + np.einsum("tm,tmi->ti", s, directions)
    return s, remainder


def bounded_closure(lengths, directions, lower, upper, max_iter=None):
    """New edge lengths x (T, m) that close polygons as ``closure_correction`` does, with
    every length kept within [lower, upper] (m,) or (T, m).

    Minimises sum (x_i - l_i)^2 / l_i^2 subject to sum x_i d_i = 0 and lower <= x <= upper.
    Its dual has one multiplier per coordinate (2 or 3): x_i(lam) = clip(l_i - l_i^2
    lam . d_i, lower_i, upper_i), and lam solves sum x_i(lam) d_i = 0, a piecewise linear
    equation. Semi-smooth Newton on lam (the Jacobian sums l_i^2 d_i d_i^T over the edges
    off their bounds; pseudo-inverse as in ``closure_correction``), with a backtracking
    line search on the gap: O(m) per step, a few steps. The first step is the unbounded
    solution, so where no bound is active the result is ``closure_correction``'s.

    Returns (x (T, m), remainder (T, d)): the gap sum x_i d_i left where the lengths alone
    cannot close within the bounds (or along a direction the polygon is flat in); the
    caller spreads it over the edges, i.e. turns them.

    Where no lengths within the bounds close the chain (the dual is unbounded, and where
    its iteration stops would depend on the blend value: a random closed pair jumped by
    0.13 of its size between f = 0.5 - 1e-9 and 0.5) the penalised problem is solved
    instead: the gap is weighed against the lengths, a strongly concave dual with one
    solution that moves continuously with the input.
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    lower = np.broadcast_to(lower, lengths.shape)
    upper = np.broadcast_to(upper, lengths.shape)
    max_iter = CLOSURE_MAX_ITER if max_iter is None else max_iter
    l2 = lengths * lengths
    x = np.empty_like(lengths)
    remainder = np.empty(lengths.shape[:1] + directions.shape[2:])
    for t in range(lengths.shape[0]):  # times; each step below is O(m)
        d, l, w, lo, hi = directions[t], lengths[t], l2[t], lower[t], upper[t]
        gap_tol = 1e-14 * max(float(l.sum()), 1e-300)
        inv_w = np.where(w > 0.0, 1.0 / np.where(w > 0.0, w, 1.0), 0.0)

        def at(lam):
            """(x, free, g, dual value) at multipliers lam."""
            raw = l - w * (d @ lam)
            x_l = np.clip(raw, lo, hi)
            g_l = d.T @ x_l
            dual = 0.5 * np.sum((x_l - l) ** 2 * inv_w) + lam @ g_l
            return x_l, (raw > lo) & (raw < hi), g_l, dual

        full = np.einsum("m,mi,mj->ij", w, d, d)
        evals, evecs = np.linalg.eigh(full)
        full_top = float(evals.max(initial=0.0))
        span = evecs[:, evals > tol.closure_rcond * full_top]
        full_rank = span.shape[1]

        def solve(penalty):
            """Newton on the dual; ``penalty`` p > 0 solves the penalised problem instead
            (sum (x - l)^2 / l^2 + |sum x_i d_i|^2 / p on the box, its dual strongly
            concave on the span of the edges: one solution, continuous in the input)."""
            # the blended lengths lie within the keys' (the bounds are wider): lam = 0 is
            # the open chain, every edge free, and the first exact step is the unbounded
            # closure
            lam = np.zeros(d.shape[1])
            xt, free, g, dual = at(lam)
            for it in range(max_iter):
                grad = g - penalty * lam
                if np.linalg.norm(grad) <= gap_tol:
                    break
                # the Jacobian of g (free edges); where the free ones span fewer directions
                # than all edges (none free, one in 2-D) the held ones join at a small
                # weight, so the step still moves toward releasing some
                jac = np.einsum("m,mi,mj->ij", w * free, d, d)
                if _rank(jac, full_top) < full_rank:
                    jac += CLOSURE_HELD_WEIGHT * np.einsum("m,mi,mj->ij", w * ~free, d, d)
                jac += penalty * (span @ span.T)
                # (by pseudo-inverse, as closure_correction: a direction no edge spans, off
                # the plane of a flat polygon, moves no length: left to the caller's turning)
                step = _pinv_solve(jac, grad)
                slope = float(step @ grad)  # the dual is concave, grad its gradient: ascend
                if not slope > 0.0:
                    break
                alpha = 1.0
                while True:
                    x_new, free_new, g_new, dual_new = at(lam + alpha * step)
                    lam_new = lam + alpha * step
                    value = dual - 0.5 * penalty * (lam @ lam)
                    value_new = dual_new - 0.5 * penalty * (lam_new @ lam_new)
                    # ascent (Armijo), or near the solution, where the dual's change drowns
                    # in its rounding, a smaller gradient
                    if (value_new >= value + 1e-4 * alpha * slope or alpha < 1e-10
                            or np.linalg.norm(g_new - penalty * lam_new)
                            < 0.5 * np.linalg.norm(grad)):
                        break
                    alpha *= 0.5
                moved = np.max(np.abs(x_new - xt))
                lam, xt, free, g, dual = lam_new, x_new, free_new, g_new, dual_new
                if moved <= gap_tol and it > 0:
                    break  # lengths settled
            return xt, g

        xt, g = solve(0.0)
        if np.linalg.norm(g) > CLOSURE_CLOSED_REL * float(l.sum()):
            # no lengths within the bounds close it (or not found): the penalised problem,
            # whose lengths do not jump between nearby blend values; its gap is turned away
            xt, g = solve(CLOSURE_PENALTY * full_top)
        x[t] = xt
        remainder[t] = g
    return x, remainder


def _rank(mat, top):
    """Eigenvalues of the symmetric ``mat`` above tol.closure_rcond times ``top``."""
    return int(np.count_nonzero(np.linalg.eigvalsh(mat) > tol.closure_rcond * top))


def _pinv_solve(mat, rhs):
    """mat^+ rhs for a small symmetric positive semi-definite mat (eigenvalues below
    tol.closure_rcond of the largest dropped: planar polygons in 3-D)."""
    evals, evecs = np.linalg.eigh(mat)
    top = float(evals.max(initial=0.0))
    if top <= 0.0:
        return np.zeros_like(rhs)
    keep = evals > tol.closure_rcond * top
    return evecs[:, keep] @ ((evecs[:, keep].T @ rhs) / evals[keep])


def close_chains(points, size, times, order=None, bounds=None):
    """Close chains (T, m + 1, d) whose last point should be P_0; never refuses.

    ``bounds`` (lower, upper), each (m,): the edge lengths allowed (``bounded_closure``;
    default: non-negative). Where lengths within the bounds cannot close a chain the
    remaining gap is spread over the edge vectors by length, which turns them a little: the
    result closes to rounding. ``size``, ``times`` and ``order`` are kept for callers.
    """
    edges = np.diff(points, axis=1)
    lengths = fr.row_norm(edges)
    dirs = fr.unit(edges)
    lower, upper = (0.0, np.inf) if bounds is None else bounds
    new_len, remainder = bounded_closure(lengths, dirs, lower, upper)
    for _ in range(CLOSURE_TURN_ROUNDS):
        # lengths within the bounds cannot close: turn the edges too. Each edge moves
        # perpendicular to itself by new_len_i P_i v (P_i = I - d_i d_i^T) with
        # sum new_len_i P_i v = remainder, which keeps lengths to first order; then the
        # lengths are fitted again to the turned directions
        open_t = np.flatnonzero(fr.row_norm(remainder) > 1e-12 * np.sum(lengths, axis=1))
        if not open_t.size:
            break
        d, x, r = dirs[open_t], new_len[open_t], remainder[open_t]
        proj = np.eye(d.shape[-1]) - d[..., :, None] * d[..., None, :]
        mat = np.einsum("tm,tmij->tij", x, proj)
        v = np.stack([_pinv_solve(a, b) for a, b in zip(mat, r)])
        turned = x[..., None] * (d - np.einsum("tmij,tj->tmi", proj, v))
        dirs[open_t] = fr.unit(turned)
        x_new, r_new = bounded_closure(lengths[open_t], dirs[open_t],
                                       *(np.broadcast_to(b, lengths.shape)[open_t]
                                         for b in (lower, upper)))
        new_len[open_t], remainder[open_t] = x_new, r_new
    new_edges = new_len[..., None] * dirs
    # the remainder (bounds, or a flat polygon with its gap off its plane) spread by length
    weight = new_len / np.maximum(np.sum(new_len, axis=1, keepdims=True), 1e-300)
    new_edges -= weight[..., None] * remainder[:, None, :]
    out = np.empty_like(points)
    out[:, 0] = points[:, 0]
    np.cumsum(new_edges, axis=1, out=out[:, 1:])
    out[:, 1:] += points[:, :1]
    return out
