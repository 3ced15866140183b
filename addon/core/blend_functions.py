"""Blend functions f(t) of (19.3.1): how the in-between moves from key 0 to key 1 over time.

Every blend function maps [0, 1] onto [0, 1] with f(0) = 0 and f(1) = 1. The intrinsic
variables are interpolated as ``(1 - f(t)) * v0 + f(t) * v1``.

Named functions:

===============  ==========================================================
``linear``       f(t) = t (the chapter's choice)
``smoothstep``   f(t) = 3 t^2 - 2 t^3 (zero slope at both ends)
``ease_in``      CSS ``ease-in``      = cubic-bezier(0.42, 0, 1, 1)
``ease_out``     CSS ``ease-out``     = cubic-bezier(0, 0, 0.58, 1)
``ease_in_out``  CSS ``ease-in-out``  = cubic-bezier(0.42, 0, 0.58, 1)
===============  ==========================================================

A user timing curve is a 4-tuple ``(x1, y1, x2, y2)``: the cubic Bezier through (0, 0),
(x1, y1), (x2, y2), (1, 1), read as y = f(x) (the CSS ``cubic-bezier`` convention). x1 and
x2 must lie in [0, 1] so that x(s) is monotone and f is a function; y1 and y2 are free
(values outside [0, 1] overshoot).
"""

from __future__ import annotations

import numbers
from typing import Callable

import numpy as np

from .errors import MorphError
from .tolerances import tol
from .types import BlendSpec, Times

#: Named curves that are cubic-Bezier timing curves (CSS Easing Functions Level 1).
CSS_CURVES = {
    "ease_in": (0.42, 0.0, 1.0, 1.0),
    "ease_out": (0.0, 0.0, 0.58, 1.0),
    "ease_in_out": (0.42, 0.0, 0.58, 1.0),
}

NAMES = ("linear", "smoothstep") + tuple(CSS_CURVES)

#: Largest |y1|, |y2| of a timing curve: CSS allows overshoot, but f far outside [0, 1]
#: extrapolates the keys into overflow (1e308 ended in an internal IndexError).
MAX_OVERSHOOT = 100.0


def _check_t(t):
    """t as a float64 array in [0, 1]; raises MorphError naming t for anything but real
    numbers (None, strings, complex), and for NaN or out-of-range times."""
    raw = None if t is None else np.asarray(t)
    if raw is None or raw.dtype.kind not in "iufb":
        raise MorphError(f"time t must be a real number or an array of them, got {t!r}")
    arr = raw.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise MorphError("blend function: time t must be finite (got NaN or inf)")
    if arr.size and (arr.min() < -tol.t_slack or arr.max() > 1.0 + tol.t_slack):
        raise MorphError(
            f"blend function: time t must lie in [0, 1], got values in "
            f"[{arr.min():.6g}, {arr.max():.6g}]"
        )
    return np.clip(arr, 0.0, 1.0)


def check_times(t, caller):
    """(times, scalar): t as a 1-D float64 array and whether it was a number. MorphError
    naming ``caller`` and t for non-real values (None, strings, complex) or more than one
    dimension (a 2-D t would be flattened silently); range and NaN are checked by the blend
    function itself."""
    raw = None if t is None else np.asarray(t)
    if raw is None or raw.dtype.kind not in "iufb":
        raise MorphError(f"{caller}: time t must be a real number or a 1-D array of them, "
                         f"got {t!r}")
    if raw.ndim > 1:
        raise MorphError(f"{caller}: time t must be a number or a 1-D array, got shape "
                         f"{raw.shape}")
    return np.atleast_1d(raw.astype(np.float64)), raw.ndim == 0


def check_unit_times(t, caller):
    """``check_times`` and the blend functions' own checks (finite, in [0, 1]): what a
    two-key front door accepts before it hands t to an engine, whose key timeline would
    clip an out-of-range time instead of refusing it."""
    times, scalar = check_times(t, caller)
    return _check_t(times), scalar


def _linear(t):
    return t


def _smoothstep(t):
    return t * t * (3.0 - 2.0 * t)


def _bezier_1d(s, p1, p2):
    """Cubic Bernstein polynomial with end values 0 and 1 and inner coefficients p1, p2."""
    u = 1.0 - s
    return 3.0 * u * u * s * p1 + 3.0 * u * s * s * p2 + s * s * s


def _bezier_1d_deriv(s, p1, p2):
    u = 1.0 - s
    return 3.0 * u * u * p1 + 6.0 * u * s * (p2 - p1) + 3.0 * s * s * (1.0 - p2)


def solve_bezier_x(x, x1, x2, tol=1e-14, max_iter=100):
    """Parameter s in [0, 1] with x(s) = x for the timing curve's x-polynomial (vectorized).

    Newton's method inside a shrinking bracket [lo, hi]; a step that leaves the bracket (or
    meets a zero slope) is replaced by bisection, so the iteration always converges because
    x(s) is monotone for x1, x2 in [0, 1]. Accurate to about 1e-14 in x.

    Each x stops iterating as soon as it has converged, so its s does not depend on the other
    times in the array: a time alone and the same time in a batch give the same s bit for bit
    (iterating a converged time further until the slowest one is done would move it by
    rounding, which the mesh closure magnifies).
    """
    x = np.asarray(x, dtype=np.float64)
    lo = np.zeros_like(x)
    hi = np.ones_like(x)
    s = x.copy()  # x(s) ~ s is a good start
    active = np.ones(x.shape, dtype=bool)
    for _ in range(max_iter):
        err = _bezier_1d(s, x1, x2) - x
        active &= ~(np.abs(err) <= tol)
        if not np.any(active):
            break
        # keep the bracket: x(s) is non-decreasing
        lo = np.where(active & (err < 0.0), s, lo)
        hi = np.where(active & (err > 0.0), s, hi)
        slope = _bezier_1d_deriv(s, x1, x2)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = s - err / slope
        ok = np.isfinite(newton) & (newton > lo) & (newton < hi)
        step = np.where(ok, newton, 0.5 * (lo + hi))
        s = np.where(~active | (err == 0.0), s, step)
    return s


def _validate_bezier(spec):
    if len(spec) != 4:
        raise MorphError(
            f"blend: a timing curve is a 4-tuple (x1, y1, x2, y2), got {len(spec)} values"
        )
    values = []
    for name, v in zip(("x1", "y1", "x2", "y2"), spec):
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise MorphError(f"blend: timing curve {name} must be a number, got {v!r}")
        v = float(v)
        if not np.isfinite(v):
            raise MorphError(f"blend: timing curve {name} must be finite, got {v}")
        values.append(v)
    x1, y1, x2, y2 = values
    for name, v in (("y1", y1), ("y2", y2)):
        if abs(v) > MAX_OVERSHOOT:
            raise MorphError(f"blend: timing curve {name} = {v:g} must lie in "
                             f"[-{MAX_OVERSHOOT:g}, {MAX_OVERSHOOT:g}] (an overshoot of that "
                             f"much extrapolates the keys beyond any shape)")
    for name, v in (("x1", x1), ("x2", x2)):
        if not 0.0 <= v <= 1.0:
            raise MorphError(
                f"blend: timing curve {name} = {v} must lie in [0, 1] "
                "(otherwise the curve is not a function of time)"
            )
    return x1, y1, x2, y2


def cubic_bezier(x1, y1, x2, y2):
    """The CSS ``cubic-bezier(x1, y1, x2, y2)`` timing function as a vectorized f(t).

    Raises MorphError if x1 or x2 is outside [0, 1] or any value is not finite.
    """
    x1, y1, x2, y2 = _validate_bezier((x1, y1, x2, y2))

    def f(t):
        s = solve_bezier_x(t, x1, x2)
        return _bezier_1d(s, y1, y2)

    return f


def blend_function(spec: BlendSpec = "linear") -> Callable[[Times], np.ndarray | float]:
    """Return the blend function f(t) named by ``spec``.

    Parameters
    ----------
    spec : str, tuple of 4 floats, or callable
        One of ``"linear"``, ``"smoothstep"``, ``"ease_in"``, ``"ease_out"``,
        ``"ease_in_out"`` (hyphens are accepted too: ``"ease-in"``), or ``(x1, y1, x2, y2)``
        for the CSS cubic-Bezier timing curve through (0, 0) and (1, 1) with control points
        (x1, y1), (x2, y2). A callable is wrapped (its values must be finite); it is the
        caller's duty that it maps 0 to 0 and 1 to 1.

    Returns
    -------
    callable
        ``f(t)`` accepting a scalar or an array of times in [0, 1] (values up to 1e-9 outside
        are clipped) and returning float64 of the same shape (a Python float for a scalar).

    Raises
    ------
    MorphError
        For an unknown name, a malformed tuple, x1 or x2 outside [0, 1]; the returned f raises
        MorphError for NaN or out-of-range times.
    """
    if callable(spec):
        user = spec
        base = lambda t: np.asarray(user(t), dtype=np.float64)  # noqa: E731
    elif isinstance(spec, str):
        name = spec.strip().lower().replace("-", "_")
        if name == "linear":
            base = _linear
        elif name == "smoothstep":
            base = _smoothstep
        elif name in CSS_CURVES:
            base = cubic_bezier(*CSS_CURVES[name])
        else:
            raise MorphError(
                f"blend: unknown blend function {spec!r}; use one of {', '.join(NAMES)} "
                "or a tuple (x1, y1, x2, y2)"
            )
    elif isinstance(spec, (tuple, list, np.ndarray)):
        base = cubic_bezier(*_validate_bezier(tuple(np.asarray(spec, dtype=object).ravel())))
    else:
        raise MorphError(
            f"blend: expected a name or a tuple (x1, y1, x2, y2), got {type(spec).__name__}"
        )

    def f(t):
        arr = _check_t(t)
        out = np.asarray(base(arr), dtype=np.float64)
        if out.shape != arr.shape:
            raise MorphError(f"blend function returned shape {out.shape} for times of shape "
                             f"{arr.shape}; it must return one value per time")
        if not np.all(np.isfinite(out)):
            raise MorphError("blend function returned a non-finite value")
        if np.ndim(t) == 0:
            return float(out)
        return out

    f.spec = spec
    return f


def blend_values(spec, t):
    """f(t) of the blend function ``spec`` (``blend_function``) as a float64 array."""
    return np.asarray(blend_function(spec)(t), dtype=np.float64)
