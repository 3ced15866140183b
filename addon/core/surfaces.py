"""Parametric surfaces sampled on matching quad grids (section 19.1).

Two keys modelled separately rarely share a topology. For the simple surfaces solids are made
of, 19.1 parametrizes each key, samples both on the same ``(m+1) x (n+1)`` parameter grid, and
the vertex correspondence reduces to choosing the start vertex (``shift_grid``) and the
direction of each parameter (``flip_grid``).

Grid convention: ``grid[i, j] = F(u_i, v_j)``, ``i = 0..m`` along u, ``j = 0..n`` along v, as
``P_ij`` of section 19.4. The quad ``(i, j), (i+1, j), (i+1, j+1), (i, j+1)`` has its normal
``dF/du x dF/dv`` pointing outwards for every closed kind below.

Closed directions (the seam). A direction that wraps (cylinder's u, both of the torus) is
sampled in one of two ways, chosen by ``seam``:

- ``"duplicate"`` (default): ``u_i = u0 + (u1 - u0) i / m``, so line ``m`` repeats line ``0``:
  an open grid whose first and last lines coincide. Use it whenever the two keys differ in
  which directions close, or when the grid algorithm needs an open grid.
- ``"cyclic"``: ``u_i = u0 + (u1 - u0) i / (m + 1)``: ``m + 1`` distinct lines, the last
  one followed by the first (the grid is cyclic in that direction).

Functions on grids take ``cyclic=(bool, bool)`` to say which directions are stored the
second way; a direction whose first and last lines coincide is closed with a duplicated
seam. Poles (the ellipsoid's, the cone's apex) are lines of coincident points, not seams;
``pole_offset`` replaces them by tiny rings for the mesh blending.

``blend_surface_grids`` blends two matching grids with their common seams welded, so the
in-betweens cannot crack there (the plain grid algorithm treats a duplicated seam as two
free boundary lines). Blender's NURBS conventions (knots, basis) are in ``nurbs``, shared with
``resample.sample_nurbs``.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .arguments import cyclic_pair
from .errors import MorphError
from .grid_keys import blend_grid
from .nurbs import nurbs_basis, nurbs_knots
from .tolerances import tol
from .types import Points

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class Surface:
    """A parametric surface: ``evaluate(u, v)`` broadcasts two arrays to points (..., 3)."""

    evaluate: Callable[[np.ndarray, np.ndarray], np.ndarray]
    u_range: tuple[float, float]
    v_range: tuple[float, float]
    closed: tuple[bool, bool]


# --------------------------------------------------------------------------- validation


def _fail(kind, message):
    raise MorphError(f"sample_surface({kind!r}): {message}")


def _positive(kind, name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        _fail(kind, f"{name} must be a number, got {value!r}")
    if not np.isfinite(value) or value <= 0.0:
        _fail(kind, f"{name} must be positive, got {value!r}")
    return value


def _positive_vector(kind, name, value, size):
    arr = np.asarray(value, dtype=float).reshape(-1) if np.ndim(value) else None
    if arr is None or arr.shape != (size,):
        _fail(kind, f"{name} must be {size} numbers, got {value!r}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        _fail(kind, f"{name} must be positive, got {tuple(arr.tolist())}")
    return arr


def _count(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise MorphError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise MorphError(f"{name} must be an integer >= {minimum}, got {value}")
    return int(value)


def _point_array(kind, name, value, dims=(3,), min_count=2, ndim=2):
    arr = np.asarray(value, dtype=float)
    if arr.ndim != ndim or arr.shape[-1] not in dims:
        want = " or ".join(str(d) for d in dims)
        _fail(kind, f"{name} must be an array of shape ({'k, ' * (ndim - 1)}{want}), "
                    f"got shape {arr.shape}")
    if any(s < min_count for s in arr.shape[:-1]):
        _fail(kind, f"{name} needs at least {min_count} points per direction, got {arr.shape[:-1]}")
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0][:-1])
        _fail(kind, f"{name} has a non-finite coordinate at point {bad}")
    return arr


# --------------------------------------------------------------------------- curves


def _curve(kind, name, value, closed, dims=(3,)):
    """A curve ``t in [0, 1] -> (..., 3)`` from points (polyline, uniform in index) or a callable.

    2-D points (r, z) become (r, 0, z). A closed polyline gets the segment last -> first.
    """
    if callable(value):
        def evaluate(t):
            t = np.asarray(t, dtype=float)
            pts = np.asarray(value(t.reshape(-1)), dtype=float)
            if pts.ndim != 2 or pts.shape[0] != t.size or pts.shape[1] not in dims:
                _fail(kind, f"{name}(t) must return an array of shape (len(t), "
                            f"{' or '.join(map(str, dims))}), got shape {pts.shape}")
            if pts.shape[1] == 2:
                pts = np.stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]], axis=1)
            return pts.reshape(t.shape + (3,))
        return evaluate
    pts = _point_array(kind, name, value, dims=dims, min_count=2 if not closed else 3)
    if pts.shape[1] == 2:
        pts = np.stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]], axis=1)
    if closed:
        pts = np.concatenate([pts, pts[:1]])
    segments = len(pts) - 1

    def evaluate(t):
        x = np.asarray(t, dtype=float) * segments
        k = np.clip(np.floor(x).astype(int), 0, segments - 1)
        f = (x - k)[..., None]
        return (1.0 - f) * pts[k] + f * pts[k + 1]
    return evaluate


def gourd_profile(count=97, height=2.0):
    """Profile (r, z) of a gourd (calabash) for ``sample_surface("revolution", ...)``.

    The shell of colour plate 19.6.1: a large lower bulb (radius about 0.33 height at 32 % of
    the height), a waist (0.12 height at 62 %) and a smaller upper bulb (0.18 height at 75 %),
    on the z axis from ``-height/2`` (r = 0, south pole) to ``+height/2`` (north pole). With
    ``zeta = -cos(s)`` for ``s in [0, pi]`` the profile is ``z = zeta height/2``,
    ``r = sin(s) q(zeta) height/2`` with a smooth positive width ``q`` (two Gaussian bulbs on
    a base), so the surface is smooth at both poles and the points crowd near them.

    Parameters: ``count`` (int >= 3) points, ``height`` (> 0). Returns (count, 2) float64,
    ordered from the south pole up (so revolving it gives outward normals).
    Example: ``sample_surface("revolution", 32, 32, profile=gourd_profile())``.
    """
    count = _count("count", count, 3)
    height = _positive("gourd_profile", "height", height)
    s = np.linspace(0.0, np.pi, count)
    zeta = -np.cos(s)
    width = (0.10 + 0.62 * np.exp(-(((zeta + 0.40) / 0.45) ** 2))
             + 0.32 * np.exp(-(((zeta - 0.55) / 0.25) ** 2)))
    r = np.sin(s) * width * height / 2.0
    r[[0, -1]] = 0.0
    return np.stack([r, -np.cos(s) * height / 2.0], axis=1)


def tyre_profile(count=96, major_radius=1.0, minor_radius=0.35, grooves=8, depth=0.04):
    """Closed cross-section (r, z) of a tyre with circular grooves, for ``revolution``.

    A circle of radius ``minor_radius`` around (major_radius, 0) whose radius is modulated by
    ``depth cos(2 grooves s)`` on the outer half (the tread), so revolving it gives a ring
    surface with circular grooves (the target of colour plate 19.6.1). Use it with
    ``closed=True``. The first point is on the inner equator (nearest the axis) and the
    profile runs down, out, up and back (counter-clockwise in the (r, z) plane, so the
    normals point outwards). That start matches ``gourd_profile``: the gourd's axis, where
    its meridians begin and end, opens into the tyre's hole, which blends far better than
    any other start (try ``shift_grid`` along v to see). Returns (count, 2) float64 (the
    closing point is not repeated).
    """
    count = _count("count", count, 3)
    major = _positive("tyre_profile", "major_radius", major_radius)
    minor = _positive("tyre_profile", "minor_radius", minor_radius)
    if minor >= major:
        _fail("tyre_profile", f"minor_radius {minor} must be smaller than major_radius {major}")
    grooves = _count("grooves", grooves, 0)
    depth = float(depth)
    s = np.pi + np.arange(count) * (TWO_PI / count)
    tread = np.clip(np.cos(s), 0.0, None) ** 2  # grooves only where the tyre meets the road
    radius = minor * (1.0 + depth * tread * np.cos(grooves * s * 2.0))
    return np.stack([major + radius * np.cos(s), radius * np.sin(s)], axis=1)


# --------------------------------------------------------------------------- NURBS


def _nurbs_direction(kind, axis, count, order, endpoint, bezier, cyclic):
    order = _count(f"order_{axis}", order, 2)
    if order > count:
        _fail(kind, f"order_{axis} = {order} exceeds the {count} control points along {axis}")
    # Blender's own validity rule for Bezier knots (BKE_nurb_valid_message): it draws nothing
    # for these, so we refuse them rather than invent a surface Blender would not show.
    needed = 0
    if bezier and cyclic:
        needed = (order - 1 - count % (order - 1)) % (order - 1)
    elif bezier and not endpoint and count <= order:
        needed = order + 1 - count
    if needed:
        _fail(kind, f"{needed} more control point(s) along {axis} needed for Bezier knots "
                    f"(order_{axis} = {order}, {count} points, cyclic={bool(cyclic)})")
    knots = nurbs_knots(count, order, endpoint=endpoint, bezier=bezier, cyclic=cyclic)
    end = knots[count + order - 1] if cyclic else knots[count]
    if not end > knots[order - 1]:
        _fail(kind, f"the {axis} knot vector has an empty domain "
                    f"(order_{axis} = {order}, {count} points, flags "
                    f"endpoint={endpoint}, bezier={bezier}, cyclic={cyclic})")
    return order, knots, (float(knots[order - 1]), float(end))


def _nurbs(points, weights=None, order_u=4, order_v=4, endpoint_u=False, endpoint_v=False,
           bezier_u=False, bezier_v=False, cyclic_u=False, cyclic_v=False, kind="nurbs"):
    net = _point_array(kind, "points", points, dims=(3, 4), ndim=3)
    if net.shape[-1] == 4:
        if weights is not None:
            _fail(kind, "give weights either as the 4th coordinate of points or as weights")
        net, weights = net[..., :3], net[..., 3]
    cu, cv = net.shape[:2]
    w = np.ones((cu, cv)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (cu, cv):
        _fail(kind, f"weights must have shape {(cu, cv)}, got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        bad = tuple(int(i) for i in np.argwhere(~(w > 0))[0]) if np.any(~(w > 0)) else "?"
        _fail(kind, f"weights must be positive (control point {bad})")
    ou, ku, u_range = _nurbs_direction(kind, "u", cu, order_u, endpoint_u, bezier_u, cyclic_u)
    ov, kv, v_range = _nurbs_direction(kind, "v", cv, order_v, endpoint_v, bezier_v, cyclic_v)
    homog = np.concatenate([net * w[..., None], w[..., None]], axis=-1)
    if cyclic_u:  # Blender wraps the first order-1 control points around
        homog = np.concatenate([homog, homog[: ou - 1]], axis=0)
    if cyclic_v:
        homog = np.concatenate([homog, homog[:, : ov - 1]], axis=1)

    def evaluate(u, v):
        u, v = np.asarray(u, float), np.asarray(v, float)
        if u.ndim == 2 and v.ndim == 2 and u.shape[1] == 1 and v.shape[0] == 1:
            # a tensor grid u (M, 1) x v (1, N): basis once per line, two contractions
            h = np.einsum("mi,ijc->mjc", nurbs_basis(ku, ou, u[:, 0]), homog)
            h = np.einsum("mjc,nj->mnc", h, nurbs_basis(kv, ov, v[0]))
            return h[..., :3] / h[..., 3:]
        u, v = np.broadcast_arrays(u, v)
        bu = nurbs_basis(ku, ou, u.reshape(-1))
        bv = nurbs_basis(kv, ov, v.reshape(-1))
        # sum_ij Nu_i Nv_j H_ij, pointwise over the flattened parameters
        h = np.einsum("pi,ijc,pj->pc", bu, homog, bv)
        return (h[:, :3] / h[:, 3:]).reshape(u.shape + (3,))
    return Surface(evaluate, u_range, v_range, (bool(cyclic_u), bool(cyclic_v)))


def _bezier(points, weights=None):
    net = _point_array("bezier", "points", points, dims=(3, 4), ndim=3)
    cu, cv = net.shape[:2]
    # A Bezier patch is the NURBS of order = point count with end knots repeated: domain [0, 1].
    return _nurbs(net, weights, order_u=cu, order_v=cv, endpoint_u=True, endpoint_v=True,
                  kind="bezier")


# --------------------------------------------------------------------------- analytic kinds


def _polar(radius, u):
    return np.stack([radius * np.cos(u), radius * np.sin(u)], axis=-1)


def _cylinder(radius=1.0, height=2.0, caps=False):
    r = _positive("cylinder", "radius", radius)
    h = _positive("cylinder", "height", height)

    def evaluate(u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        if not caps:
            return np.concatenate([_polar(r, u), v[..., None]], axis=-1)
        # v in [0, 3]: bottom disk centre -> rim, side bottom -> top, top disk rim -> centre
        scale = np.clip(np.minimum(v, 3.0 - v), 0.0, 1.0)
        z = np.clip(v - 1.0, 0.0, 1.0) * h - h / 2.0
        return np.concatenate([_polar(r * scale, u), z[..., None]], axis=-1)
    v_range = (0.0, 3.0) if caps else (-h / 2.0, h / 2.0)
    return Surface(evaluate, (0.0, TWO_PI), v_range, (True, False))


def _rim_surface(kind, rim, height, caps, apex):
    """A lateral surface from a closed rim curve at z = -h/2 (to an apex or straight up)."""

    def evaluate(u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        ring = rim(u)
        if caps:  # v in [0, 2]: base disk centre -> rim, then the lateral part
            base = np.clip(v, 0.0, 1.0)
            up = np.clip(v - 1.0, 0.0, 1.0)
        else:
            base, up = np.ones_like(v), v
        scale = base * (1.0 - up) if apex else base
        z = up * height - height / 2.0
        return np.concatenate([ring * scale[..., None], z[..., None]], axis=-1)
    return Surface(evaluate, (0.0, TWO_PI), (0.0, 2.0) if caps else (0.0, 1.0), (True, False))


def _cone(radius=1.0, height=2.0, caps=False):
    r = _positive("cone", "radius", radius)
    h = _positive("cone", "height", height)
    return _rim_surface("cone", lambda u: _polar(r, u), h, caps, apex=True)


def _polygon_rim(corners):
    """u in [0, 2 pi) -> point on the closed polygon, linear between corners at 2 pi k / K."""
    k_count = len(corners)
    ring = np.concatenate([corners, corners[:1]])

    def rim(u):
        x = np.mod(u, TWO_PI) * (k_count / TWO_PI)
        k = np.clip(np.floor(x).astype(int), 0, k_count - 1)
        f = (x - k)[..., None]
        return (1.0 - f) * ring[k] + f * ring[k + 1]
    return rim


def _pyramid(radius=1.0, height=2.0, sides=4, caps=False):
    r = _positive("pyramid", "radius", radius)
    h = _positive("pyramid", "height", height)
    sides = _count("sides", sides, 3)
    corners = _polar(r, np.arange(sides) * (TWO_PI / sides))
    return _rim_surface("pyramid", _polygon_rim(corners), h, caps, apex=True)


def _box(size=(2.0, 2.0, 2.0)):
    sx, sy, sz = _positive_vector("box", "size", size, 3) / 2.0
    # Rim: start at the middle of the +x face; corners at u = pi/4 + k pi/2.
    rim_points = np.array([[sx, 0.0], [sx, sy], [0.0, sy], [-sx, sy], [-sx, 0.0],
                           [-sx, -sy], [0.0, -sy], [sx, -sy]])
    surf = _rim_surface("box", _polygon_rim(rim_points), 2.0 * sz, True, apex=False)

    def evaluate(u, v):  # v in [0, 3]: bottom face, sides, top face (rim -> centre)
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        low = surf.evaluate(u, np.minimum(v, 2.0))
        top_scale = np.clip(3.0 - v, 0.0, 1.0)[..., None]
        return np.concatenate([low[..., :2] * top_scale, low[..., 2:]], axis=-1)
    return Surface(evaluate, (0.0, TWO_PI), (0.0, 3.0), (True, False))


def _ellipsoid(a=1.0, b=1.0, c=1.0):
    a = _positive("ellipsoid", "a", a)
    b = _positive("ellipsoid", "b", b)
    c = _positive("ellipsoid", "c", c)

    def evaluate(u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        cv = np.cos(v)
        return np.stack([a * cv * np.cos(u), b * cv * np.sin(u), c * np.sin(v)], axis=-1)
    return Surface(evaluate, (0.0, TWO_PI), (-np.pi / 2.0, np.pi / 2.0), (True, False))


def _sphere(radius=1.0):
    r = _positive("sphere", "radius", radius)
    return _ellipsoid(r, r, r)


def _torus(major_radius=1.0, minor_radius=0.25):
    big = _positive("torus", "major_radius", major_radius)
    small = _positive("torus", "minor_radius", minor_radius)
    if small >= big:
        _fail("torus", f"minor_radius {small} must be smaller than major_radius {big} "
                       "(the torus would cross itself)")

    def evaluate(u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        ring = big + small * np.cos(v)
        return np.stack([ring * np.cos(u), ring * np.sin(u), small * np.sin(v)], axis=-1)
    return Surface(evaluate, (0.0, TWO_PI), (0.0, TWO_PI), (True, True))


def _hyperbolic_paraboloid(a=1.0, b=1.0, size=(2.0, 2.0)):
    a = _positive("hyperbolic_paraboloid", "a", a)
    b = _positive("hyperbolic_paraboloid", "b", b)
    sx, sy = _positive_vector("hyperbolic_paraboloid", "size", size, 2) / 2.0

    def evaluate(u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        return np.stack([u, v, (u / a) ** 2 - (v / b) ** 2], axis=-1)
    return Surface(evaluate, (-sx, sx), (-sy, sy), (False, False))


def _ruled(curve0, curve1, closed=False):
    c0 = _curve("ruled", "curve0", curve0, closed)
    c1 = _curve("ruled", "curve1", curve1, closed)

    def evaluate(u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        return (1.0 - v[..., None]) * c0(u) + v[..., None] * c1(u)
    return Surface(evaluate, (0.0, 1.0), (0.0, 1.0), (bool(closed), False))


def _revolution(profile, closed=False):
    curve = _curve("revolution", "profile", profile, closed, dims=(2, 3))

    def evaluate(u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        p = curve(v)
        cu, su = np.cos(u), np.sin(u)
        return np.stack([cu * p[..., 0] - su * p[..., 1], su * p[..., 0] + cu * p[..., 1],
                         p[..., 2]], axis=-1)
    return Surface(evaluate, (0.0, TWO_PI), (0.0, 1.0), (True, bool(closed)))


_KINDS = {
    "cylinder": _cylinder,
    "cone": _cone,
    "ellipsoid": _ellipsoid,
    "sphere": _sphere,
    "torus": _torus,
    "box": _box,
    "pyramid": _pyramid,
    "hyperbolic_paraboloid": _hyperbolic_paraboloid,
    "ruled": _ruled,
    "revolution": _revolution,
    "bezier": _bezier,
    "nurbs": _nurbs,
}

SURFACE_KINDS = tuple(_KINDS)


def make_surface(kind, **params):
    """The ``Surface`` (evaluator, parameter ranges, closed directions) of a kind.

    Raises ``MorphError`` for an unknown kind, an unknown parameter or a bad value.
    """
    builder = _KINDS.get(kind)
    if builder is None:
        raise MorphError(f"unknown surface kind {kind!r}; known kinds: {', '.join(SURFACE_KINDS)}")
    accepted = [p for p in inspect.signature(builder).parameters if p != "kind"]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        _fail(kind, f"unknown parameter {unknown[0]!r} (expected: {', '.join(accepted)})")
    missing = [p for p, spec in inspect.signature(builder).parameters.items()
               if spec.default is inspect.Parameter.empty and p not in params]
    if missing:
        _fail(kind, f"missing parameter {missing[0]!r}")
    return builder(**params)


def closed_directions(kind, **params):
    """Which of (u, v) wrap around for this kind and these parameters: (bool, bool)."""
    return make_surface(kind, **params).closed


# --------------------------------------------------------------------------- sampling


def _parameters(surf, axis, count, spacing, cyclic):
    """``count`` parameter values along ``axis`` (0 = u, 1 = v)."""
    lo, hi = (surf.u_range, surf.v_range)[axis]
    s = np.arange(count) / (count if cyclic else count - 1)
    if spacing == "uniform":
        return lo + (hi - lo) * s
    # Arc length: chord lengths on a dense sample, averaged over iso-lines of the other
    # direction (so the grid stays a tensor product and seams stay aligned), then inverted.
    dense = np.linspace(lo, hi, max(64, 16 * count) + 1)
    olo, ohi = (surf.v_range, surf.u_range)[axis]
    other = np.linspace(olo, ohi, 17)
    pts = surf.evaluate(dense[:, None], other[None, :]) if axis == 0 else \
        surf.evaluate(other[None, :], dense[:, None])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=-1).mean(axis=1)
    length = np.concatenate([[0.0], np.cumsum(seg)])
    if not length[-1] > 0.0:
        return lo + (hi - lo) * s
    return np.interp(s * length[-1], length, dense)


def sample_surface(kind: str, m: int, n: int, *, spacing: str = "uniform",
                   seam: str = "duplicate", pole_offset: float = 0.0, **params) -> np.ndarray:
    """Sample a parametric surface on an (m+1) x (n+1) grid: ``grid[i, j] = F(u_i, v_j)``.

    Parameters
    ----------
    kind : str
        One of the kinds below. All are centred at the origin with the axis along z.
    m, n : int >= 2
        Number of intervals along u and v.
    spacing : ``"uniform"`` (equal parameter steps) or ``"arc_length"`` (equal steps of the
        arc length along each direction, averaged over the iso-lines of the other one).
    seam : ``"duplicate"`` (closed directions repeat the first line as the last one: an
        open grid) or ``"cyclic"`` (m+1 distinct lines around a closed direction).
    pole_offset : float in [0, 0.5)
        A first or last line that is a single point (a pole: the ellipsoid's, the apex of a
        cone, the ends of the gourd) is moved inwards by this fraction of its parameter step,
        so the grid has a tiny ring there instead of coincident vertices (whose zero-area
        faces give the marching frames nothing to stand on). 0 keeps exact poles.
    **params
        The kind's parameters (lengths in scene units):

        ================  ================================  ===========  =============
        kind              parameters (defaults)             u, v ranges  closed
        ================  ================================  ===========  =============
        cylinder          radius=1, height=2, caps=False    [0, 2pi) x   u
                                                            [-h/2, h/2]
                          caps=True: v in [0, 3]: bottom disk centre -> rim, side, top
                          rim -> centre (n divisible by 3 puts the rims on grid lines)
        cone              radius=1, height=2, caps=False    [0, 2pi) x   u
                          base at z=-h/2, apex at +h/2      [0, 1]
                          caps=True: v in [0, 2]: base disk, then rim -> apex
        pyramid           radius=1 (base circumradius),     as cone      u
                          height=2, sides=4, caps=False     (corners at u = 2 pi k/sides)
        box               size=(2, 2, 2)                    [0, 2pi) x   u
                          v in [0, 3]: bottom face centre -> rim, sides, top face rim ->
                          centre; u=0 at the middle of the +x face, corners at u = pi/4 +
                          k pi/2 (m divisible by 8 and n by 3 put the edges on grid lines)
        ellipsoid         a=1, b=1, c=1 (semi-axes x, y, z) [0, 2pi) x   u (poles at
                          u longitude, v latitude           [-pi/2,pi/2] j = 0, n)
        sphere            radius=1                          as ellipsoid u
        torus             major_radius=1, minor_radius=.25  [0, 2pi)^2   u and v
                          v = 0 on the outer equator
        hyperbolic_       a=1, b=1, size=(2, 2):            [-x/2, x/2]  none
        paraboloid        z = (x/a)^2 - (y/b)^2             x [-y/2,y/2]
        ruled             curve0, curve1, closed=False:     [0, 1]^2     u if closed
                          (1-v) C0(u) + v C1(u)
        revolution        profile, closed=False: profile    [0, 2pi) x   u (and v if
                          rotated about z                   [0, 1]       closed)
        bezier            points (p+1, q+1, 3|4), weights   [0, 1]^2     none
        nurbs             points (cu, cv, 3|4), weights,    knot domain  u if cyclic_u,
                          order_u/v=4, endpoint_u/v,                     v if cyclic_v
                          bezier_u/v, cyclic_u/v=False
        ================  ================================  ===========  =============

        Curves (curve0, curve1, profile) are point arrays (k, 3) - or (k, 2) as (r, z) for a
        profile - interpolated linearly and uniformly in the point index, or callables
        ``t (N,) in [0, 1] -> (N, 3)``; ``closed=True`` joins the last point to the first (a
        callable must then satisfy C(0) = C(1)). ``nurbs`` follows Blender's SURFACE splines:
        ``points[i, j]`` is Blender's point ``j * point_count_u + i``, ``co.w`` the weight,
        knots as ``nurbs_knots`` (Blender's ``use_endpoint``, ``use_bezier``, ``use_cyclic``).
        Blender's evaluated mesh samples ``point_count * resolution`` points per direction,
        evenly over the knot domain: uniform spacing with ``m = point_count_u *
        resolution_u - 1`` (open u) or ``m = point_count_u * resolution_u`` (cyclic u, seam
        duplicated) gives exactly its vertices.

    Returns
    -------
    (m+1, n+1, 3) float64 array.

    Raises
    ------
    MorphError
        Unknown kind or parameter, a non-positive length, m or n below 2, bad spacing/seam.
    """
    m = _count("m", m, 2)
    n = _count("n", n, 2)
    if spacing not in ("uniform", "arc_length"):
        raise MorphError(f"spacing must be 'uniform' or 'arc_length', got {spacing!r}")
    if seam not in ("duplicate", "cyclic"):
        raise MorphError(f"seam must be 'duplicate' or 'cyclic', got {seam!r}")
    try:
        pole_offset = float(pole_offset)
    except (TypeError, ValueError):
        pole_offset = float("nan")
    if not 0.0 <= pole_offset < 0.5:
        raise MorphError(f"pole_offset must be in [0, 0.5), got {pole_offset!r}")
    surf = make_surface(kind, **params)
    cyclic = tuple(c and seam == "cyclic" for c in surf.closed)
    u = _parameters(surf, 0, m + 1, spacing, cyclic[0])
    v = _parameters(surf, 1, n + 1, spacing, cyclic[1])
    grid = surf.evaluate(u[:, None], v[None, :])
    if pole_offset > 0.0:
        u, v = _offset_poles(grid, surf.closed, (u, v), pole_offset)
        grid = surf.evaluate(u[:, None], v[None, :])
    if seam == "duplicate":  # make duplicated seams exact copies, not merely close
        if surf.closed[0]:
            grid[-1] = grid[0]
        if surf.closed[1]:
            grid[:, -1] = grid[:, 0]
    return np.ascontiguousarray(grid, dtype=np.float64)


def _offset_poles(grid, closed, params, fraction):
    """Parameters with the end lines that are single points moved inwards by a fraction."""
    size = max(float(np.ptp(grid.reshape(-1, 3), axis=0).max()), 1e-300)
    params = [p.copy() for p in params]
    for axis in (0, 1):
        if closed[axis]:
            continue
        p = params[axis]
        for end, inner in ((0, 1), (-1, -2)):
            line = np.take(grid, end, axis=axis)
            if float(np.ptp(line, axis=0).max()) <= tol.seam * size:
                p[end] = p[end] + fraction * (p[inner] - p[end])
    return params


# --------------------------------------------------------------------------- correspondence


def _as_grid(grid):
    arr = np.asarray(grid, dtype=float)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 2 or arr.shape[1] < 2:
        raise MorphError(f"a grid must have shape (m+1, n+1, 3) with m, n >= 1, got {arr.shape}")
    return arr


def _ends_coincide(arr, axis):
    """(first and last lines along axis coincide, the first line is more than one point)."""
    first, last = np.take(arr, 0, axis=axis), np.take(arr, -1, axis=axis)
    size = max(float(np.ptp(arr.reshape(-1, 3), axis=0).max()), 1e-300)
    gap = float(np.abs(first - last).max())
    spread = float(np.ptp(first, axis=0).max())
    return gap <= tol.seam * size, spread > tol.seam * size


def seam_duplicated(grid, axis):
    """True when the first and last lines of the grid along ``axis`` coincide (a seam).

    Two lines that are both one repeated point (the poles of a closed surface) are not a seam.
    """
    coincide, spread = _ends_coincide(_as_grid(grid), axis)
    return coincide and spread


def shift_grid(grid: Points, du: int = 0, dv: int = 0, *,
               cyclic: tuple[bool, bool] = (False, False)) -> np.ndarray:
    """Move the start vertex by (du, dv) steps along closed directions.

    The result's line ``i`` is the input's line ``i + du`` (modulo the number of distinct
    lines), likewise for v: the same points with the same neighbours, only the numbering (and
    so the correspondence with another grid) changes. A direction is closed if it is stored
    cyclically (``cyclic``) or its first and last lines coincide (a duplicated seam, which
    the result keeps). Raises ``MorphError`` for a nonzero shift along an open direction.
    """
    arr = _as_grid(grid)
    cyclic = cyclic_pair(cyclic)
    out = arr.copy()
    for axis, (name, step) in enumerate((("du", du), ("dv", dv))):
        step = int(step)
        if step == 0:
            continue
        if cyclic[axis]:
            out = np.roll(out, -step, axis=axis)
        elif seam_duplicated(out, axis):
            body = np.take(out, np.arange(out.shape[axis] - 1), axis=axis)
            body = np.roll(body, -step, axis=axis)
            out = np.concatenate([body, np.take(body, [0], axis=axis)], axis=axis)
        else:
            raise MorphError(f"shift_grid: {name}={step} but direction {'uv'[axis]} is open "
                             f"(its first and last lines differ and it is not cyclic)")
    return out


def flip_grid(grid: Points, axis: str | int, *,
              cyclic: tuple[bool, bool] = (False, False)) -> np.ndarray:
    """Reverse direction ``axis`` (0 = u, 1 = v, or "u" / "v") of a grid.

    Open directions are reversed end to end. Closed directions (cyclic or with a duplicated
    seam) keep their start line and run the other way round, so flip and shift are
    independent controls. Only the numbering changes: same points, same neighbours.
    """
    arr = _as_grid(grid)
    cyclic = cyclic_pair(cyclic)
    axis = {"u": 0, "v": 1}.get(axis, axis)
    if axis not in (0, 1):
        raise MorphError(f"flip_grid: axis must be 0, 1, 'u' or 'v', got {axis!r}")
    size = arr.shape[axis]
    if cyclic[axis]:
        order = (-np.arange(size)) % size
    else:  # open, or duplicated seam: reversed, and line 0 stays line 0 (= old line m)
        order = np.arange(size)[::-1]
    return np.take(arr, order, axis=axis)


def grid_faces(rows, cols, *, wrap=(False, False)):
    """Quads of a rows x cols vertex grid (vertex ``i * cols + j``): (F, 4) int64.

    ``wrap`` adds the quads between the last and first line of a cyclic direction. Quad
    ``(i, j), (i+1, j), (i+1, j+1), (i, j+1)``: normal dF/du x dF/dv.
    """
    wrap = cyclic_pair(wrap)
    i = np.arange(rows if wrap[0] else rows - 1)
    j = np.arange(cols if wrap[1] else cols - 1)
    ii, jj = np.meshgrid(i, j, indexing="ij")
    i1, j1 = (ii + 1) % rows, (jj + 1) % cols
    quads = np.stack([ii * cols + jj, i1 * cols + jj, i1 * cols + j1, ii * cols + j1], axis=-1)
    return quads.reshape(-1, 4).astype(np.int64)


def grid_mesh(grid, *, weld=(False, False), cyclic=(False, False)):
    """Vertices (N, 3) and quads (F, 4) of a grid, for a mesh object.

    ``cyclic`` says which directions are stored cyclically (their wrap-around quads are
    added). ``weld`` joins a duplicated seam into shared vertices (the last line is dropped
    and the quads wrap); welding a direction whose first and last lines differ raises
    ``MorphError``. Without weld, a duplicated seam stays two coincident vertex lines.
    """
    arr = _as_grid(grid)
    weld, cyclic = cyclic_pair(weld), cyclic_pair(cyclic)
    wrap = list(cyclic)
    for axis in (0, 1):
        if weld[axis] and not cyclic[axis]:
            if not _ends_coincide(arr, axis)[0]:
                raise MorphError(f"grid_mesh: cannot weld direction {'uv'[axis]}: its first "
                                 "and last lines do not coincide")
            arr = np.take(arr, np.arange(arr.shape[axis] - 1), axis=axis)
            wrap[axis] = True
    rows, cols = arr.shape[:2]
    return arr.reshape(-1, 3).copy(), grid_faces(rows, cols, wrap=tuple(wrap))


def common_seams(grid0, grid1, *, cyclic=(False, False)):
    """Directions closed in both grids (cyclic storage or a duplicated seam in each)."""
    cyclic = cyclic_pair(cyclic)
    return tuple(bool(cyclic[a] or (seam_duplicated(grid0, a) and seam_duplicated(grid1, a)))
                 for a in (0, 1))


def blend_surface_grids(grid0, grid1, t, *, cyclic=(False, False), **options):
    """In-between grids of two matching grids, with seams that cannot crack.

    ``grid_keys.blend_grid`` with ``cyclic`` and its seam detection (``seams="weld"``): seams
    closed in both grids are blended as shared vertices of one welded quad mesh (marching
    plus closure over all edges), so in every in-between the first and last lines along a
    common seam coincide (exactly, when they do in the keys). A seam closed in one key only
    is an open boundary and may open in between (the shapes differ in topology there).

    ``options`` go to ``blend_grid`` (method, closure, blend, anchor, anchor_index: a flat
    grid index i * (n+1) + j). Returns (m+1, n+1, 3) for a scalar t, else
    (len(t), m+1, n+1, 3).
    """
    g0, g1 = _as_grid(grid0), _as_grid(grid1)
    if g0.shape != g1.shape:
        raise MorphError(f"the grids must have the same shape, got {g0.shape} and {g1.shape}")
    return blend_grid(g0, g1, t, cyclic=cyclic_pair(cyclic), seams="weld", **options)
