"""Curves through K >= 2 keys: Bezier splines with G1/G2 balancing, and curve objects.

Bezier splines (:class:`BezierKeysBlender`): as ``blend_bezier_spline`` with the
two-key weights (1 - f, f) replaced by the key weights of ``keyframes.KeyTimeline``. The
flattened control polygon (3k points) goes through ``polyline_keys.PolylineKeysBlender``
(in the keys' common plane when they have one, as the two-key engine does); then every
in-between is balanced: the joints G1 (G2) in every key are made exactly G1 (G2) from the
weighted combination of the keys' handle lengths, handle ratios and complementary-angle
points T, and the keys' own balancing shifts, weighted alike, are taken off again, so the
keys are reproduced wherever the interpolation meets them.

Curve objects (:class:`SplineKeysBlender`): K keys, each a list of ``curves.Spline`` matched
in order (same kinds, counts, cyclic flags). Bezier splines as above; poly and NURBS curves
through ``PolylineKeysBlender`` of their points; NURBS surfaces through ``grid_keys`` (open
nets) or ``mesh_keys`` (cyclic ones); radius, tilt and NURBS weights by the same key weights
(weights kept positive). With ``resample`` (as in ``blend_splines``) a spline whose
point count or kind differs between keys is sampled to one count in every key (19.6), each
cyclic key's start aligned to the previous key's (``resample.align_cyclic``), and blended as
a polygon; it comes out as a POLY spline or a Bezier spline fitted through the points.

Naming as for every K-key front door: ``closed`` is the spline's own closedness (the
two-key functions' ``cyclic``), ``cyclic`` the key sequence's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from . import bezier as bz
from . import frames as fr
from . import keyframes as kf
from . import resample as rs
from .blend_functions import check_unit_times
from .curves import (
    Resample,
    Spline,
    check_compatible,
    check_spline,
    resample_options,
    resampled_attribute,
    sample_key,
    surface_faces,
)
from .errors import MorphError
from .grid_keys import GridKeysBlender, SegmentedMeshKeys
from .polyline_keys import PolylineKeysBlender
from .tolerances import tol
from .types import BlendSpec, Points, Report, Shapes, Times

__all__ = ["BezierKeysBlender", "blend_bezier_keys", "SplineKeysBlender", "blend_spline_keys",
           "blend_bezier_spline", "blend_splines"]


class BezierKeysBlender:
    """A cubic Bezier spline through K >= 2 keys; ``.at(t)`` per frame, ``.report``.

    Parameters
    ----------
    keys : K arrays (k, 3, 3) of (handle_left, co, handle_right) per point, one k.
    times, interpolation, cyclic : the key sequence (``keyframes.KeyTimeline``).
    closed : the spline is cyclic (its last point joins its first).
    method : "msi" or "linear" (the straight lines of the control points).
    continuity : None, "G1" or "G2" (balancing at joints G1 / G2 in every key).
    closure, blend, angle_tol, curvature_tol : as in ``blend_bezier_spline``.

    ``.at(t)``: (k, 3, 3) for a number, (len(t), k, 3, 3) for an array. ``.report``: the
    joint classes balanced (``classes``, counts ``G2``, ``G1``, ``none``) and, measured on
    the latest result, ``max_angle`` (tangent angle, radians) and ``max_curvature_rel`` at
    the G2 joints.
    """

    def __init__(self, keys, *, times=None, interpolation="smooth", closed=False,
                 cyclic=False, method="msi", continuity=None, closure=True, blend="linear",
                 angle_tol=tol.g1_angle, curvature_tol=tol.g2_curvature):
        _check_bezier_options(method, continuity)
        arrays = kf.check_keys_sequence(keys, "keys")
        arrays = [bz.as_bezier_spline(a, f"key {i}") for i, a in enumerate(arrays)]
        if not isinstance(closed, (bool, np.bool_)):
            raise MorphError(f"closed must be True or False, got {closed!r}")
        self._prepare(arrays, times, interpolation, bool(closed), cyclic, method, continuity,
                      closure, blend, angle_tol, curvature_tol)

    @classmethod
    def _of_checked_keys(cls, arrays, **options):
        """The engine of keys and options its caller has checked already (the two-key
        front door, whose messages name its own arguments): nothing is checked twice."""
        engine = cls.__new__(cls)
        engine._prepare(arrays, **options)
        return engine

    def _prepare(self, arrays, times, interpolation, closed, cyclic, method, continuity,
                 closure, blend, angle_tol, curvature_tol):
        self.timeline = kf.KeyTimeline(len(arrays), times, interpolation, cyclic, blend)
        self.keys, self.closed, self.method = arrays, closed, method
        self.continuity = continuity
        shape = arrays[0].shape
        self._shape = shape
        joints = None
        if continuity is not None:
            joints = [bz.KeyJoints(s, self.closed, angle_tol, curvature_tol,
                                    g2=continuity == "G2") for s in arrays]
            cls = joints[0].classes
            for j in joints[1:]:
                cls = bz.combine_classes(cls, j.classes, continuity)
        else:
            k = shape[0]
            cls = np.where(bz.joint_mask(k, self.closed), bz.FREE, bz.END)
        self.classes = cls
        self._balance = (bz.JointBalancer(joints, cls, method)
                         if joints is not None and np.any(cls > bz.FREE) else None)
        self._plane = None
        self._polygon = None
        self._snap_delta = None
        if method == "msi":
            # only MSI needs the snap (its frames at nearly collinear handles); the straight
            # line blends the keys as they are
            if joints is not None:
                snapped = [j.snapped(s) for j, s in zip(joints, arrays)]
            else:
                snapped = [bz.snap_collinear(s, angle_tol) for s in arrays]
            # the snap (at most the G1 tolerance) is faded back in by the key weights
            self._snap_delta = np.stack([s[:, bz.CO] - q[:, bz.CO]
                                         for s, q in zip(arrays, snapped)])
            flat = [q.reshape(-1, 3) for q in snapped]
            # the joints' coordinate rows, at hand when balancing, are the cheaper read
            moments = (fr.scatter_rows([r for j in joints for r in j.snap_rows])
                       if joints is not None else fr.scatter(tuple(flat)))
            self._plane = fr.plane_of(*moments, lambda: np.concatenate(flat))
            pts = flat if self._plane is None else [(p - self._plane[0]) @ self._plane[1].T
                                                    for p in flat]
            self._polygon = PolylineKeysBlender(pts, times=times, interpolation=interpolation,
                                                closed=self.closed, cyclic=cyclic,
                                                closure=closure, blend=blend)
            self._stack = None
        elif self._balance is not None:
            # the straight line balanced: blended directly in the joints' coordinate rows
            self._stack = np.stack([j.rows for j in joints])
        else:
            self._stack = np.stack(arrays)
        self._latest, self._report = None, None

    def _class_counts(self):
        cls = self.classes
        return {"classes": cls, "joints": int(np.count_nonzero(cls != bz.END)),
                "G2": int(np.count_nonzero(cls == bz.G2)),
                "G1": int(np.count_nonzero(cls == bz.G1)),
                "none": int(np.count_nonzero(cls == bz.FREE))}

    def at(self, t):
        times, scalar = kf.as_times_array(t)
        weights = self.timeline.weights(times)
        W = weights[0]
        if self.method == "linear":
            # (K, k, 3, 3) keys, or their coordinate rows (K, 3, 3, k) when balanced
            out = np.einsum("tk,k...->t...", W, self._stack)
            if self._balance is not None:
                out = bz.from_rows(self._balance.at(out, W))
        else:
            flat = self._polygon.at_weights(times, weights)
            if self._plane is not None:
                flat = self._plane[0] + flat @ self._plane[1]
            out = flat.reshape((len(times),) + self._shape)
            out[:, :, bz.CO] += np.einsum("tk,kpi->tpi", W, self._snap_delta)
            if self._balance is not None:
                out = bz.from_rows(self._balance.at(bz.to_rows(out), W))
        self._latest, self._report = out, None
        return out[0] if scalar else out

    @property
    def report(self):
        """Measured when read (a front door that only wants the spline does not pay for
        the measurement)."""
        if self._report is None:
            report = self._class_counts()
            if self._latest is not None:
                angle, curv = bz.joint_continuity(self._latest, self.closed)
                joint = self.classes != bz.END
                report["max_angle"] = float(np.max(np.nan_to_num(angle[:, joint]), initial=0.0))
                g2 = self.classes == bz.G2
                report["max_curvature_rel"] = float(np.max(np.nan_to_num(curv[:, g2]),
                                                           initial=0.0))
            self._report = report
        return self._report


def _check_bezier_options(method, continuity):
    if continuity not in (None, "G1", "G2"):
        raise MorphError(f"continuity must be None, 'G1' or 'G2', got {continuity!r}")
    if method not in ("msi", "linear"):
        raise MorphError(f"method must be 'msi' or 'linear', got {method!r}")


def blend_bezier_keys(keys: Sequence[Points], t: Times, *, times: Points | None = None,
                      interpolation: str = "smooth", closed: bool = False, cyclic: bool = False,
                      **options) -> Shapes:
    """A Bezier spline through K >= 2 keys at time(s) t: ``BezierKeysBlender(...).at(t)``."""
    return BezierKeysBlender(keys, times=times, interpolation=interpolation, closed=closed,
                             cyclic=cyclic, **options).at(t)


class SplineKeysBlender:
    """A curve object (a list of ``curves.Spline``) through K >= 2 keys.

    Parameters
    ----------
    keys : K lists of Spline, matched in order: per spline the same kind, point count (or
        surface grid), cyclic flags and NURBS settings in every key.
    times, interpolation, cyclic : the key sequence (``keyframes.KeyTimeline``).
    method, closure, blend, continuity, resample : as in ``blend_splines``
        (``resample`` for splines whose point counts or kinds differ between keys).

    ``.at(t)``: a list of Spline for a number, a list of such lists for an array.
    ``.report``: ``splines`` (per spline: kind, resampled (with ``count``, and per key the
    ``shifts`` and ``reversed`` of its alignment), and for Bezier the balancing report of
    the latest result) and the totals ``G2``, ``G1``, ``none``.
    """

    def __init__(self, keys, *, times=None, interpolation="smooth", cyclic=False,
                 method="msi", closure=True, blend="linear", continuity=None, resample=None):
        if continuity not in (None, "G1", "G2"):
            raise MorphError(f"continuity must be None, 'G1' or 'G2', got {continuity!r}")
        if method not in ("msi", "linear"):
            raise MorphError(f"method must be 'msi' or 'linear', got {method!r}")
        if not isinstance(closure, (bool, np.bool_)):
            raise MorphError(f"closure must be True or False, got {closure!r}")
        try:
            key_lists = [list(k) for k in keys]
        except TypeError:
            raise MorphError("keys must be a sequence of lists of Spline") from None
        kf.check_key_count(len(key_lists))
        self.timeline = kf.KeyTimeline(len(key_lists), times, interpolation, cyclic, blend)
        first = key_lists[0]
        if not first:
            raise MorphError("keys: key 0 has no splines")
        resampling = resample_options(resample)
        self._resampled = {}
        for k, splines in enumerate(key_lists):
            if len(splines) != len(first):
                raise MorphError(f"keys: key {k} has {len(splines)} splines, key 0 has "
                                 f"{len(first)}; splines are matched in order")
            for i, b in enumerate(splines):
                check_spline(b, f"spline {i} of key {k}")
        for i in range(len(first)):  # loop over splines
            column = [splines[i] for splines in key_lists]
            if resampling is not None and _differ(column):
                self._resampled[i] = _resampled_column(column, resampling, i)
        key_lists = [[self._resampled[i][k] if i in self._resampled else sp
                      for i, sp in enumerate(splines)] for k, splines in enumerate(key_lists)]
        first = key_lists[0]
        for k, splines in enumerate(key_lists):
            for i, (a, b) in enumerate(zip(first, splines)):
                where = f"spline {i} of key {k}"
                if b.kind != a.kind:
                    raise MorphError(f"{where}: kind {b.kind} differs from key 0's {a.kind}")
                if b.count != a.count or b.grid != a.grid:
                    hint = "" if a.grid else "; turn resampling on to blend them anyway"
                    raise MorphError(f"{where}: {b.count} points differ from key 0's "
                                     f"{a.count}{hint}")
                if b.cyclic != a.cyclic or b.cyclic_v != a.cyclic_v:
                    raise MorphError(f"{where}: cyclic differs from key 0's")
                if a.kind == "NURBS" and (b.order_u, b.order_v, b.flags) != (
                        a.order_u, a.order_v, a.flags):
                    raise MorphError(f"{where}: NURBS order or flags differ from key 0's")
        self.keys = key_lists
        opts = dict(times=times, interpolation=interpolation, cyclic=cyclic)
        self._engines, self._planar = [], {}
        for i, a in enumerate(first):  # loop over splines
            pts = [np.asarray(keys_i[i].points, dtype=np.float64) for keys_i in key_lists]
            if a.kind == "BEZIER":
                eng = BezierKeysBlender(pts, closed=a.cyclic, method=method,
                                        continuity=continuity, closure=closure, blend=blend,
                                        **opts)
            elif a.grid is not None:
                eng = self._surface_engine(a, pts, method, closure, blend, opts)
            elif method == "linear":
                eng = None
            else:
                eng = PolylineKeysBlender(pts, closed=a.cyclic, closure=closure, blend=blend,
                                          **opts)
            if a.kind != "BEZIER" and a.grid is None and i not in self._resampled:
                # the polygon engine blends keys in one plane by the planar algorithm
                self._planar[i] = method == "msi" and fr.plane_of(
                    *fr.scatter(tuple(pts)), lambda pts=pts: np.concatenate(pts)) is not None
            self._engines.append(eng)
        self._attrs = [tuple(np.stack([getattr(keys_i[i], name)() for keys_i in key_lists])
                             for name in ("radius_or_default", "tilt_or_default",
                                          "weights_or_default"))
                       for i in range(len(first))]
        self._points = [np.stack([np.asarray(keys_i[i].points, float) for keys_i in key_lists])
                        for i in range(len(first))]
        self._reports, self._report = None, {}

    @staticmethod
    def _surface_engine(a, pts, method, closure, blend, opts):
        if method == "linear":
            return None
        cu, cv = a.grid
        if cu < 2 or cv < 2:
            raise MorphError(f"surface control net {cu} x {cv}: a quad grid needs 2 x 2 points")
        if a.cyclic or a.cyclic_v:  # the closed quad mesh, its wrapping quads included
            return SegmentedMeshKeys(pts, surface_faces(cu, cv, a.cyclic, a.cyclic_v),
                                     closure=closure, blend=blend, **opts)
        return _FlatGrid(GridKeysBlender([p.reshape(cv, cu, 3) for p in pts], closure=closure,
                                         blend=blend, **opts))

    def at(self, t):
        times, scalar = kf.as_times_array(t)
        W = self.timeline.weights(times)[0]
        per_spline, reports = [], []
        for i, a in enumerate(self.keys[0]):  # loop over splines
            eng = self._engines[i]
            if eng is None:
                pts = np.einsum("tk,k...->t...", W, self._points[i])
            else:
                pts = np.asarray(eng.at(times), dtype=np.float64)
            radius, tilt, weights = (np.einsum("tk,k...->t...", W, v) for v in self._attrs[i])
            rep = {"kind": a.kind, "resampled": i in self._resampled}
            if i in self._planar:
                rep["planar"] = self._planar[i]
            if i in self._resampled:  # the kind key 0 had
                rep.update(self._resampled[i].report, kind=self._resampled[i].template.kind)
            reports.append(rep)
            weights = np.maximum(weights, 1e-12) if a.kind == "NURBS" else None
            if i in self._resampled:
                per_spline.append([self._resampled[i].spline(pts[j], radius[j], tilt[j])
                                   for j in range(len(times))])
                continue
            per_spline.append([replace(a, points=pts[j], radius=radius[j], tilt=tilt[j],
                                       weights=None if weights is None else weights[j])
                               for j in range(len(times))])
        self._reports, self._report = reports, None
        frames = [list(row) for row in zip(*per_spline)]
        return frames[0] if scalar else frames

    @property
    def report(self):
        """Of the latest result; Bezier splines' continuity is measured when this is read."""
        if self._report is None:
            reports = [dict(r) for r in self._reports]
            for i, rep in enumerate(reports):
                eng = self._engines[i]
                if self.keys[0][i].kind == "BEZIER" and eng is not None:
                    rep.update({k: v for k, v in eng.report.items() if k != "classes"})
            self._report = {"splines": reports}
            for key in ("G2", "G1", "none"):
                self._report[key] = sum(r.get(key, 0) for r in reports)
        return self._report


def _differ(column):
    """True when the splines of one index (one per key) differ in point count or kind (and
    are curves: surfaces are never resampled)."""
    a = column[0]
    return a.grid is None and all(sp.grid is None for sp in column) and any(
        sp.count != a.count or sp.kind != a.kind for sp in column)


class _ResampledColumn(list):
    """The splines of one index sampled to one count in every key (POLY splines of the
    samples), with what the in-betweens are written as (``spline``) and the ``report``."""

    def __init__(self, splines, output, template, report):
        super().__init__(splines)
        self.output, self.template, self.report = output, template, report

    def spline(self, points, radius, tilt):
        a = self.template
        if self.output == "BEZIER":
            points = rs.fit_bezier(points, cyclic=a.cyclic)
        return Spline(self.output, points, radius=radius, tilt=tilt, cyclic=a.cyclic,
                      resolution=a.resolution,
                      flags=dict(a.flags) if a.kind == self.output else {})


def _resampled_column(column, opts, index):
    """Every key's spline ``index`` sampled to one count, as ``blend_splines`` does
    for two keys: each cyclic key aligned to the previous (already aligned) key."""
    a = column[0]
    if any(sp.cyclic != a.cyclic for sp in column):
        raise MorphError(f"spline {index}: cyclic in some keys only")
    per = 1 if all(sp.kind == "POLY" for sp in column) else opts.per_point
    count = opts.count or per * max(sp.count for sp in column)
    out, shifts, flips = [], [0], [False]
    for k, sp in enumerate(column):  # loop over keys
        pts = sample_key(sp, count, opts.spacing)
        attrs = [resampled_attribute(v, count, sp.cyclic)
                 for v in (sp.radius_or_default(), sp.tilt_or_default())]
        if k and a.cyclic and opts.align:
            pts, shift, reverse = rs.align_cyclic(out[-1].points, pts,
                                                  allow_reverse=opts.allow_reverse)
            attrs = [np.roll(v[::-1] if reverse else v, -shift) for v in attrs]
            shifts.append(int(shift))
            flips.append(bool(reverse))
        elif k:
            shifts.append(0)
            flips.append(False)
        out.append(Spline("POLY", pts, radius=attrs[0], tilt=attrs[1], cyclic=a.cyclic,
                          resolution=a.resolution))
    report = {"count": count, "shifts": shifts, "reversed": flips}
    return _ResampledColumn(out, opts.output, a, report)


class _FlatGrid:
    """A grid engine answering in flattened points (a surface's u-fastest net)."""

    def __init__(self, grid):
        self.grid = grid

    def at(self, t):
        out = np.asarray(self.grid.at(t))
        return out.reshape(out.shape[:-3] + (-1, 3))


def blend_spline_keys(keys: Sequence[Sequence[Spline]], t: Times, *,
                      times: Points | None = None, interpolation: str = "smooth",
                      cyclic: bool = False, **options) -> list:
    """A curve object through K >= 2 keys at time(s) t: ``SplineKeysBlender(...).at(t)``.

    ``keys``: K lists of ``curves.Spline``; ``options``: ``method``, ``closure``, ``blend``,
    ``continuity``, ``resample``. Returns a list of Spline (a number t) or a list of lists.
    """
    return SplineKeysBlender(keys, times=times, interpolation=interpolation, cyclic=cyclic,
                             **options).at(t)


# --- the two-key front doors ---------------------------------------------------------


def blend_bezier_spline(s0: Points, s1: Points, t: Times, *, cyclic: bool = False,
                        method: str = "msi", continuity: str | None = None, closure: bool = True,
                        blend: BlendSpec = "linear", angle_tol: float = tol.g1_angle,
                        curvature_tol: float = tol.g2_curvature) -> Shapes:
    """Blend two Bezier splines with optional G1/G2 balancing (section 19.7): the two-key
    front door of ``BezierKeysBlender`` (``interpolation="linear"``, ``closed``
    = ``cyclic``).

    Parameters
    ----------
    s0, s1 : (k, 3, 3) arrays of (handle_left, co, handle_right) per point, same k.
    t : float or (n,) array of times in [0, 1].
    cyclic : the spline is closed (its last point joins its first).
    method : "msi" (the flattened control polygon blended by the polygon engine) or
        "linear" (the straight line of (19.7.4), as in the chapter).
    continuity : None (plain blend), "G1" (algorithm 19.7.1 at every joint G1 in both keys)
        or "G2" (19.7.2 at every joint G2 in both keys, G1 where only G1 holds).
    closure : closure correction of the MSI polygon of a cyclic spline.
    blend : the blend function f(t) (``blend_functions.blend_function`` spec).
    angle_tol, curvature_tol : when a key joint counts as G1 / G2 (see
        ``bezier_continuity_report``, which reports the classes).

    Returns (k, 3, 3) for a scalar t, else (n, k, 3, 3). The keys are reproduced at f = 0
    and 1 (balancing adds nothing there). Raises MorphError for malformed or mismatched keys
    or unknown options.
    """
    # the arguments this function names differently from the engine are checked here, so
    # the messages name them as the caller wrote them
    _check_bezier_options(method, continuity)
    for name, flag in (("cyclic", cyclic), ("closure", closure)):
        if not isinstance(flag, (bool, np.bool_)):
            raise MorphError(f"blend_bezier_spline: {name} must be True or False, got {flag!r}")
    s0 = bz.as_bezier_spline(s0, "key 0")
    s1 = bz.check_second_key(s0, s1)
    t, scalar = check_unit_times(t, "blend_bezier_spline")
    out = BezierKeysBlender._of_checked_keys(
        [s0, s1], times=None, interpolation="linear", closed=bool(cyclic), cyclic=False,
        method=method, continuity=continuity, closure=bool(closure), blend=blend,
        angle_tol=angle_tol, curvature_tol=curvature_tol).at(t)
    return out[0] if scalar else out


def blend_splines(splines0: Sequence[Spline], splines1: Sequence[Spline], t: Times, *,
                  method: str = "msi", closure: bool = True, blend: BlendSpec = "linear",
                  continuity: str | None = None, resample: Resample | dict | bool | None = None,
                  ) -> tuple[list[list[Spline]], Report]:
    """Blend two curve keys, each a list of ``Spline``, matched in order.

    Parameters: ``t`` a float or (n,) times; ``method`` "msi" or "linear" (straight line);
    ``closure`` closure correction of cyclic splines; ``blend`` the f(t) spec;
    ``continuity`` None, "G1" or "G2" (Bezier splines, 19.7); ``resample`` None, True, a dict
    or a ``Resample`` (for splines whose point counts or kinds differ).

    Returns ``(frames, report)``: ``frames[i]`` is the list of Splines at ``t[i]`` (one list
    when t is a float), ``report`` the engine's (``SplineKeysBlender.report``): ``splines``
    (a dict per spline: kind, resampled (then ``count`` and per key ``shifts`` and
    ``reversed`` of the cyclic alignment), ``planar`` for POLY and NURBS curves, for Bezier
    the joint counts ``joints``, ``G2``, ``G1``, ``none`` and the measured ``max_angle``,
    ``max_curvature_rel``) and the totals ``G2``, ``G1``, ``none``. Raises MorphError naming
    the spline when the keys do not match (see ``check_compatible``); nothing is returned
    half-done.
    """
    check_compatible(splines0, splines1, resample)  # the messages name the pair's splines
    t_arr, scalar = check_unit_times(t, "blend_splines")
    engine = SplineKeysBlender([splines0, splines1], interpolation="linear", method=method,
                               closure=closure, blend=blend, continuity=continuity,
                               resample=resample)
    frames = engine.at(t_arr)
    return (frames[0] if scalar else frames), engine.report
