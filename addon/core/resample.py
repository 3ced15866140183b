"""Free-form curves with different point counts (section 19.6).

19.6 approximates each key curve by a polygon of samples and blends the polygons; "how the
samples are taken matters a lot". Here both keys are sampled to the same count, uniformly in
arc length or in the curve parameter (the user chooses), the start of a cyclic sample is
rotated (and optionally reversed) to best match the other key, and the blended polygon can be
turned back into a smooth Bezier spline (``fit_bezier``).

Sampling functions return (count, 3) points; a cyclic result does not repeat its first
point at the end.
"""

from __future__ import annotations

import numbers

import numpy as np

from .errors import MorphError
from .nurbs import nurbs_basis, nurbs_knots
from .types import Points

SPACINGS = ("arc_length", "parameter")

#: Dense samples per Bezier/NURBS segment for the arc-length table.
ARC_TABLE_PER_SEGMENT = 64


def _check_spacing(spacing):
    if spacing not in SPACINGS:
        raise MorphError(f"spacing must be one of {SPACINGS}, got {spacing!r}")


def _check_count(count, cyclic):
    minimum = 3 if cyclic else 2
    if (isinstance(count, bool) or not isinstance(count, numbers.Real)
            or not np.isfinite(count) or int(count) != count or count < minimum):
        raise MorphError(f"resample count must be an integer >= {minimum}, got {count!r}")
    return int(count)


def _targets(total, count, cyclic):
    """Uniform positions in [0, total]: endpoints included when open, no repeat when cyclic."""
    if cyclic:
        return total * np.arange(count) / count
    return total * np.arange(count) / (count - 1)


def _invert_table(u_table, s_table, s):
    """Parameter values at arc lengths s from a monotone (u, s) table."""
    return np.interp(s, s_table, u_table)


def resample_polyline(points: Points, count: int, *, spacing: str = "arc_length",
                      cyclic: bool = False) -> np.ndarray:
    """Resample a polyline to ``count`` points.

    Parameters: ``points`` (n, d) vertices (d = 2 or 3); ``count`` the new number of points;
    ``spacing`` "arc_length" (equal distances along the polyline) or "parameter" (equal steps
    of the vertex index, the polyline's own parameter); ``cyclic`` the polyline is closed
    (its last vertex joins the first; the result then starts at vertex 0 and does not repeat
    it). Returns (count, d). Raises MorphError for fewer than 2 points, non-finite points, a
    zero-length polyline with arc-length spacing or a bad count/spacing.
    """
    _check_spacing(spacing)
    count = _check_count(count, cyclic)
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or len(pts) < 2:
        raise MorphError(f"resample_polyline needs an (n, d) array with n >= 2, got {pts.shape}")
    if not np.isfinite(pts).all():
        bad = int(np.argwhere(~np.isfinite(pts))[0, 0])
        raise MorphError(f"resample_polyline: point {bad} is not finite")
    chain = np.concatenate([pts, pts[:1]]) if cyclic else pts
    u_table = np.arange(len(chain), dtype=np.float64)
    if spacing == "parameter":
        u = _targets(u_table[-1], count, cyclic)
    else:
        s_table = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(chain, axis=0), axis=1))])
        if s_table[-1] <= 0:
            raise MorphError("resample_polyline: the polyline has zero length")
        u = _invert_table(u_table, s_table, _targets(s_table[-1], count, cyclic))
    return _polyline_at(chain, u)


def _polyline_at(chain, u):
    i = np.clip(np.floor(u).astype(np.int64), 0, len(chain) - 2)
    frac = (u - i)[:, None]
    return (1.0 - frac) * chain[i] + frac * chain[i + 1]


# ------------------------------------------------------------------ Bezier and NURBS curves
def bezier_segments(s, cyclic):
    """Segment control points (m, 4, 3) of a Bezier spline s (k, 3, 3)."""
    nxt = np.roll(s, -1, axis=0)
    seg = np.stack([s[:, 1], s[:, 2], nxt[:, 0], nxt[:, 1]], axis=1)
    return seg if cyclic else seg[:-1]


def _bezier_at(seg, u):
    """Points of the spline with segments seg (m, 4, 3) at global parameters u in [0, m]."""
    j = np.clip(np.floor(u).astype(np.int64), 0, len(seg) - 1)
    x = (u - j)[:, None]
    y = 1.0 - x
    b = seg[j]
    return y**3 * b[:, 0] + 3 * y * y * x * b[:, 1] + 3 * y * x * x * b[:, 2] + x**3 * b[:, 3]


def _sample_curve(evaluate, u0, u1, segments, count, spacing, cyclic):
    if spacing == "parameter":
        return evaluate(u0 + _targets(u1 - u0, count, cyclic))
    u_table = np.linspace(u0, u1, ARC_TABLE_PER_SEGMENT * segments + 1)
    dense = evaluate(u_table)
    s_table = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    if s_table[-1] <= 0:
        raise MorphError("the curve has zero length")
    return evaluate(_invert_table(u_table, s_table, _targets(s_table[-1], count, cyclic)))


def sample_bezier(s, count, *, spacing="arc_length", cyclic=False):
    """Sample a Bezier spline s (k, 3, 3) at ``count`` points on the curve.

    ``spacing="parameter"``: equal steps of the spline parameter (one unit per segment, as
    Blender's resolution does); ``"arc_length"``: equal arc lengths (from a dense table of
    the curve, then evaluated exactly on the curve). Returns (count, 3).
    """
    _check_spacing(spacing)
    count = _check_count(count, cyclic)
    seg = bezier_segments(np.asarray(s, dtype=np.float64), cyclic)
    return _sample_curve(lambda u: _bezier_at(seg, u), 0.0, float(len(seg)), len(seg), count,
                         spacing, cyclic)


def sample_nurbs(points, count, *, weights=None, order=4, cyclic=False, endpoint=False,
                 bezier=False, spacing="arc_length"):
    """Sample a NURBS curve with Blender's knot vector at ``count`` points.

    ``points`` (n, 3) control points, ``weights`` (n,) (default 1), ``order`` = degree + 1 and
    the spline flags. Uses ``nurbs.nurbs_knots`` (Blender's convention). Returns (count, 3).
    """
    _check_spacing(spacing)
    count = _check_count(count, cyclic)
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    order = int(min(order, n))
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    homog = np.concatenate([pts * w[:, None], w[:, None]], axis=1)
    if cyclic:
        homog = np.concatenate([homog, homog[: order - 1]])
    knots = nurbs_knots(n, order, endpoint=endpoint, bezier=bezier, cyclic=cyclic)
    u0 = knots[order - 1]
    u1 = knots[n + order - 1] if cyclic else knots[n]
    if not u1 > u0:
        raise MorphError(f"NURBS curve with {n} points and order {order} has an empty domain")

    def evaluate(u):
        h = nurbs_basis(knots, order, u) @ homog
        return h[:, :3] / h[:, 3:]

    spans = max(int(round(u1 - u0)), 1)  # Blender knots are whole numbers: table nodes hit them
    return _sample_curve(evaluate, float(u0), float(u1), spans, count, spacing, cyclic)


# ------------------------------------------------------------------------ start alignment
def _circular_scores(ref, pts):
    """sum_i <ref_i, pts_{i+shift}> for every shift, by FFT cross-correlation: (n,)."""
    fr = np.fft.rfft(ref, axis=0)
    fp = np.fft.rfft(pts, axis=0)
    return np.fft.irfft(np.conj(fr) * fp, n=len(ref), axis=0).sum(axis=1)


def align_cyclic(reference, points, *, allow_reverse=True):
    """Rotate (and optionally reverse) the order of a cyclic sample to match a reference.

    Minimizes ``sum_i |(ref_i - mean(ref)) - (p_sigma(i) - mean(p))|^2`` over the cyclic
    shifts sigma (and their reversals), i.e. maximizes the cross-correlation, in
    O(n log n) by FFT. Parameters: ``reference`` and ``points`` (n, d), same n. Returns
    ``(aligned (n, d), shift, reversed)`` with ``aligned = roll(p or p[::-1], -shift)``.
    """
    ref = np.asarray(reference, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    if ref.shape != pts.shape:
        raise MorphError(f"align_cyclic: shapes differ ({ref.shape} vs {pts.shape})")
    ref_c, pts_c = ref - ref.mean(axis=0), pts - pts.mean(axis=0)
    best = None
    for reverse in (False, True) if allow_reverse else (False,):
        cand = pts_c[::-1] if reverse else pts_c
        scores = _circular_scores(ref_c, cand)
        shift = int(np.argmax(scores))
        if best is None or scores[shift] > best[0] + 1e-12 * abs(best[0]):
            best = (scores[shift], shift, reverse)
    _, shift, reverse = best
    src = pts[::-1] if reverse else pts
    return np.roll(src, -shift, axis=0), shift, reverse


# ------------------------------------------------------------------------- Bezier fitting
def fit_bezier(points, *, cyclic=False):
    """A smooth Bezier spline through points (n, 3): Catmull-Rom handles, (n, 3, 3).

    Tangent at point i: (P_{i+1} - P_{i-1}) / 2 (one-sided at the ends of an open spline);
    handles at co -+ tangent / 3, so the spline is C1 (hence G1) and passes through every
    point.
    """
    pts = np.asarray(points, dtype=np.float64)
    if cyclic:
        tangent = 0.5 * (np.roll(pts, -1, axis=0) - np.roll(pts, 1, axis=0))
    else:
        tangent = np.empty_like(pts)
        tangent[1:-1] = 0.5 * (pts[2:] - pts[:-2])
        tangent[0] = pts[1] - pts[0]
        tangent[-1] = pts[-1] - pts[-2]
    return np.stack([pts - tangent / 3.0, pts, pts + tangent / 3.0], axis=1)
