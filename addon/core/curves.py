"""Whole curve objects: lists of splines blended spline by spline.

Splines are matched in order. ``blend_splines`` is the two-key front door of
``spline_keys.SplineKeysBlender`` (``interpolation="linear"``), which keeps each kind's rules:

* POLY: the points, by the polygon engine (MSI in 3-D, the planar algorithm when the keys
  lie in one plane), closure on cyclic splines.
* NURBS curves: the control points the same way, weights linearly; order, resolution and the
  endpoint/bezier flags must match.
* NURBS surfaces (``grid`` set): the control net is a quad grid (``grid_keys.GridKeysBlender``,
  as ``grid_keys.blend_grid``; a net cyclic in u or v: the closed quad mesh); weights linearly.
* BEZIER: ``spline_keys.BezierKeysBlender`` (``spline_keys.blend_bezier_spline``) with optional
  G1/G2 balancing.

Radius and tilt are blended linearly with f(t). Splines whose point counts (or kinds) differ
are an error unless ``resample`` is given: both keys are then sampled to a common count
(19.6), cyclic starts aligned, and the polygons blended; the result is a POLY spline or a
Bezier spline fitted through the blended points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import frames as fr
from . import resample as rs
from .errors import MorphError

KINDS = ("POLY", "NURBS", "BEZIER")


@dataclass
class Spline:
    """One spline of a curve object, in the object's (or world) coordinates.

    ``points``: (k, 3), or (k, 3, 3) of (handle_left, co, handle_right) for BEZIER; for a
    NURBS surface (``grid = (count_u, count_v)``) the control net flattened u-fastest as
    Blender stores it (k = count_u * count_v). ``weights``: (k,) NURBS weights (None = 1).
    ``radius`` / ``tilt``: (k,) (None = 1 / 0). ``cyclic`` (u) and ``cyclic_v``, ``order_u`` /
    ``order_v``, ``resolution`` (u) / ``resolution_v`` and ``flags`` (a dict of Blender's
    boolean spline settings, e.g. use_endpoint_u, use_bezier_u, use_smooth) as in Blender.
    """

    kind: str
    points: np.ndarray
    weights: np.ndarray | None = None
    radius: np.ndarray | None = None
    tilt: np.ndarray | None = None
    cyclic: bool = False
    order_u: int = 4
    resolution: int = 12
    flags: dict = field(default_factory=dict)
    grid: tuple | None = None
    cyclic_v: bool = False
    order_v: int = 4
    resolution_v: int = 12

    @property
    def count(self):
        """Number of points (control points of a surface)."""
        return len(self.points)

    def radius_or_default(self):
        return np.ones(self.count) if self.radius is None else np.asarray(self.radius, float)

    def tilt_or_default(self):
        return np.zeros(self.count) if self.tilt is None else np.asarray(self.tilt, float)

    def weights_or_default(self):
        return np.ones(self.count) if self.weights is None else np.asarray(self.weights, float)


@dataclass
class Resample:
    """Options for splines whose point counts differ (19.6).

    ``count``: points after resampling (None: the larger key's point count, times
    ``per_point`` for Bezier/NURBS curves). ``spacing``: "arc_length" or "parameter".
    ``align``: rotate the start of cyclic splines to match key 0; ``allow_reverse``: also try
    the reversed direction. ``output``: "POLY" or "BEZIER" (fitted through the points).
    """

    count: int | None = None
    spacing: str = "arc_length"
    align: bool = True
    allow_reverse: bool = True
    output: str = "POLY"
    per_point: int = 4


def resample_options(resample):
    if resample is None or resample is False:
        return None
    if resample is True:
        return Resample()
    if isinstance(resample, Resample):
        opts = resample
    elif isinstance(resample, dict):
        opts = Resample(**resample)
    else:
        raise MorphError(f"resample must be None, True, a dict or a Resample, got {resample!r}")
    if opts.output not in ("POLY", "BEZIER"):
        raise MorphError(f"resample output must be 'POLY' or 'BEZIER', got {opts.output!r}")
    if opts.spacing not in rs.SPACINGS:
        raise MorphError(f"resample spacing must be one of {rs.SPACINGS}, got {opts.spacing!r}")
    return opts


def _shape_of(sp):
    return (sp.count, 3, 3) if sp.kind == "BEZIER" else (sp.count, 3)


def check_spline(sp, where):
    if not isinstance(sp, Spline):
        raise MorphError(f"{where}: expected a Spline, got {type(sp).__name__}")
    if sp.kind not in KINDS:
        raise MorphError(f"{where}: kind must be one of {KINDS}, got {sp.kind!r}")
    pts = fr.real_array(sp.points, f"{where}: points")
    if pts.shape != _shape_of(sp) or sp.count < (1 if sp.grid else 2):
        raise MorphError(f"{where}: {sp.kind} points must have shape {_shape_of(sp)[1:]} per "
                         f"point and at least 2 points, got {pts.shape}")
    if not np.isfinite(pts).all():
        raise MorphError(f"{where}: point {int(np.argwhere(~np.isfinite(pts))[0, 0])} is not finite")
    # the order means something for NURBS only (Blender keeps 0 on some Bezier splines)
    checked = ("order_u", "order_v") if sp.kind == "NURBS" else ()
    for name in checked + ("resolution", "resolution_v"):
        value = getattr(sp, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise MorphError(f"{where}: {name} must be a positive integer, got {value!r}")
    if sp.grid is not None and int(np.prod(sp.grid)) != sp.count:
        raise MorphError(f"{where}: surface grid {sp.grid} does not match {sp.count} points")
    for name in ("weights", "radius", "tilt"):
        value = getattr(sp, name)
        if value is None:
            continue
        if np.shape(value) != (sp.count,):
            raise MorphError(f"{where}: {name} must have shape ({sp.count},), got {np.shape(value)}")
        arr = np.asarray(value)
        if arr.dtype.kind not in "iuf":
            raise MorphError(f"{where}: {name} must hold real numbers, got dtype {arr.dtype}")
        bad = np.flatnonzero(~np.isfinite(arr.astype(np.float64)))
        if bad.size:
            raise MorphError(f"{where}: {name} of point {int(bad[0])} is not finite")
        if name == "weights" and np.any(arr <= 0):
            raise MorphError(f"{where}: weight of point {int(np.flatnonzero(arr <= 0)[0])} "
                             "must be positive")


def check_compatible(splines0, splines1, resample=None):
    """Raise MorphError (naming the spline) unless the two keys can be blended.

    Same number of splines; per spline the same kind, cyclic flag and (NURBS) order,
    resolution, flags and surface shape; the same point count unless ``resample`` is on
    (surfaces are never resampled).
    """
    opts = resample_options(resample)
    for name, keys in (("splines0", splines0), ("splines1", splines1)):
        if not isinstance(keys, (list, tuple)) or not all(isinstance(s, Spline) for s in keys):
            raise MorphError(f"{name} must be a list of Spline, got {type(keys).__name__}")
    if len(splines0) != len(splines1):
        raise MorphError(f"the keys have different numbers of splines ({len(splines0)} vs "
                         f"{len(splines1)}); splines are matched in order")
    if not splines0:
        raise MorphError("the keys have no splines")
    for i, (a, b) in enumerate(zip(splines0, splines1)):
        check_spline(a, f"spline {i} of key 0")
        check_spline(b, f"spline {i} of key 1")
        where = f"spline {i}"
        if a.cyclic != b.cyclic or a.cyclic_v != b.cyclic_v:
            raise MorphError(f"{where}: cyclic in one key only")
        if (a.grid is None) != (b.grid is None):
            raise MorphError(f"{where}: a surface in one key only")
        same_count = a.count == b.count and a.grid == b.grid
        resampled = opts is not None and a.grid is None and (not same_count or a.kind != b.kind)
        if resampled:
            continue
        if a.kind != b.kind:
            raise MorphError(f"{where}: spline types differ ({a.kind} vs {b.kind}); "
                             "turn resampling on to blend them as polygons")
        if not same_count:
            what = f"grid {a.grid} vs {b.grid}" if a.grid else f"{a.count} vs {b.count} points"
            hint = "" if a.grid else "; turn resampling on to blend them anyway"
            raise MorphError(f"{where}: point counts differ ({what}){hint}")
        if a.kind == "NURBS":
            for name in ("order_u", "order_v", "resolution", "resolution_v"):
                if getattr(a, name) != getattr(b, name):
                    raise MorphError(f"{where}: NURBS {name} differs ({getattr(a, name)} vs "
                                     f"{getattr(b, name)})")
            if a.flags != b.flags:
                diff = sorted(k for k in set(a.flags) | set(b.flags)
                              if a.flags.get(k) != b.flags.get(k))
                raise MorphError(f"{where}: NURBS flags differ ({', '.join(diff)})")
    return opts


def surface_faces(count_u, count_v, cyclic_u=False, cyclic_v=False):
    """Quads (F, 4) of a control net stored u-fastest (node v * count_u + u).

    A cyclic direction adds the quads that wrap from the last row/column to the first.
    """
    iu = np.arange(count_u if cyclic_u else count_u - 1)
    iv = np.arange(count_v if cyclic_v else count_v - 1)
    u, v = np.meshgrid(iu, iv)
    u1, v1 = (u + 1) % count_u, (v + 1) % count_v
    quads = np.stack([v * count_u + u, v * count_u + u1, v1 * count_u + u1, v1 * count_u + u], -1)
    return quads.reshape(-1, 4)


def sample_key(sp, count, spacing):
    """A resampled key: (points (count, 3), parameter position in [0, 1] of each sample)."""
    if sp.kind == "BEZIER":
        pts = rs.sample_bezier(sp.points, count, spacing=spacing, cyclic=sp.cyclic)
    elif sp.kind == "NURBS":
        pts = rs.sample_nurbs(sp.points, count, weights=sp.weights, order=sp.order_u,
                              cyclic=sp.cyclic, endpoint=bool(sp.flags.get("use_endpoint_u")),
                              bezier=bool(sp.flags.get("use_bezier_u")), spacing=spacing)
    else:
        pts = rs.resample_polyline(sp.points, count, spacing=spacing, cyclic=sp.cyclic)
    return pts


def resampled_attribute(values, count, cyclic):
    """Radius or tilt carried to ``count`` samples, evenly over the point order."""
    values = np.asarray(values, float)
    return rs.resample_polyline(values[:, None], count, spacing="parameter", cyclic=cyclic)[:, 0]
