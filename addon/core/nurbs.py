"""Blender's NURBS conventions: knot vectors and B-spline basis functions.

Shared by the surfaces (``surfaces.sample_surface("nurbs", ...)``, NURBS surface objects) and
the resampling of NURBS curves (``resample``), so both evaluate splines exactly as Blender
does.
"""

import numpy as np


def nurbs_knots(count, order, *, endpoint=False, bezier=False, cyclic=False):
    """Knot vector Blender uses for a NURBS direction (``curves::nurbs::calculate_knots``).

    ``count`` control points, ``order`` = degree + 1, and the spline flags ``use_endpoint``,
    ``use_bezier``, ``use_cyclic``. Inner knots repeat once (``order - 1`` times with bezier);
    endpoint repeats the end knots ``order`` times; cyclic knots continue the spacing of the
    first ones. Returns ``count + order`` knots (``count + 2 order - 1`` when cyclic).
    """
    total = count + order + (order - 1 if cyclic else 0)
    repeat_inner = order - 1 if bezier else 1
    if endpoint:
        head = order - (1 if cyclic else 0)
    else:
        head = min(2, repeat_inner) if bezier else 1
    tail = 2 * order - 1 if cyclic else (order if endpoint else 0)
    knots = np.zeros(total)
    offset = 1 if (endpoint and cyclic) else 0
    current = 0.0
    if offset:
        knots[0] = current
        current += 1.0
    remaining = head
    for i in range(offset, total - tail):  # loop over knots, not vertices
        knots[i] = current
        remaining -= 1
        if remaining == 0:
            current += 1.0
            remaining = repeat_inner
    for i in range(tail):  # sequential: with a long tail it reads knots it has just written
        knots[total - tail + i] = current + (knots[i] - knots[0])
    return knots


def nurbs_basis(knots, order, t):
    """B-spline basis functions (Cox-de Boor) at parameters ``t``: (len(t), len(knots) - order).

    A parameter on the last knot of the domain uses the last non-empty span (so the end of an
    endpoint spline is its last control point).
    """
    knots = np.asarray(knots, dtype=float)
    t = np.asarray(t, dtype=float).reshape(-1)
    count = len(knots) - order
    lo, hi = knots[order - 1], knots[count]
    span = np.searchsorted(knots, t, side="right") - 1
    last = np.nonzero(knots[:count] < hi)[0][-1]  # last span with positive length in the domain
    span = np.clip(span, order - 1, last)
    basis = np.zeros((len(t), len(knots) - 1))
    basis[np.arange(len(t)), span] = 1.0
    tt = np.clip(t, lo, hi)[:, None]
    for degree in range(1, order):  # loop over degrees
        k0 = knots[: len(knots) - degree - 1]
        k1 = knots[degree: len(knots) - 1]
        k2 = knots[1: len(knots) - degree]
        k3 = knots[degree + 1:]
        left = _safe_ratio(tt - k0, k1 - k0) * basis[:, :-1]
        right = _safe_ratio(k3 - tt, k3 - k2) * basis[:, 1:]
        basis = left + right
    return basis


def _safe_ratio(num, den):
    safe = np.where(den > 0, den, 1.0)
    return np.where(den > 0, num / safe, 0.0)
