"""Blender curve and NURBS-surface objects <-> lists of ``core.curves.Spline``.

The API the operators use (all geometry lives in ``core.curves``):

``read_splines(obj, world=True, key_block=None) -> list[Spline]``
    The splines of a curve or surface object, in world space by default. With ``key_block``
    the coordinates (co, handles, radius, tilt) come from that shape key instead.
``check_compatible(splines0, splines1, resample=None)``
    ``core.curves.check_compatible``: raises MorphError naming the spline.
``write_curve_shape_keys(obj, per_time_splines, names, world=True, free_handles=True) -> dict``
    One shape key per in-between (a "Basis" key is added first if there is none). Bezier
    handles are set to FREE so that Blender does not recompute our handles; the returned
    report counts them (``free_handles``) and the NURBS points whose blended weight a shape
    key cannot hold (``weights_not_keyed``: bake per-frame objects to animate weights).
``new_curve_data(name, splines, template=None, world_matrix=None) -> bpy.types.Curve``
    A curve datablock for one frame (per-frame objects). With ``template`` (a Curve of the
    same structure, e.g. the key's) the copy keeps its settings, materials and bevel;
    surfaces need a template (Blender cannot shape a surface grid through the Python API).

Shape-key data of curves is one flat list over all splines in order: ``ShapeKeyBezierPoint``
(co, handle_left, handle_right, radius, tilt) for Bezier points and ``ShapeKeyCurvePoint``
(co, radius, tilt) for the others. ``foreach_get/set`` works on the whole list for co, radius
and tilt; handles only when every spline is Bezier (mixed curves write handles point by point).
"""

from __future__ import annotations

import bpy
import numpy as np

from ..core.curves import Spline
from ..core.curves import check_compatible as _core_check
from ..core.errors import MorphError

#: Weight changes smaller than this are not reported as lost in shape keys.
WEIGHT_TOL = 1e-6


def _get(collection, attr, count, width):
    buf = np.empty(count * width, dtype=np.float32)
    collection.foreach_get(attr, buf)
    return buf.reshape(count, width).astype(np.float64) if width > 1 else buf.astype(np.float64)


def _set(collection, attr, values):
    collection.foreach_set(attr, np.ascontiguousarray(values, dtype=np.float32).ravel())


def _matrix(obj, world):
    if not world:
        return np.eye(4)
    return np.array(obj.matrix_world, dtype=np.float64)


def _apply(points, m):
    return points @ m[:3, :3].T + m[:3, 3]


def _curve_data(obj):
    if obj is None or obj.type not in {"CURVE", "SURFACE"}:
        kind = None if obj is None else obj.type
        raise MorphError(f"object {getattr(obj, 'name', None)!r} is not a curve or surface ({kind})")
    return obj.data


def _spline_flags(sp, surface):
    flags = {"use_endpoint_u": sp.use_endpoint_u, "use_bezier_u": sp.use_bezier_u,
             "use_smooth": sp.use_smooth}
    if surface:
        flags.update(use_endpoint_v=sp.use_endpoint_v, use_bezier_v=sp.use_bezier_v)
    return flags


def _offsets(curve):
    """Start of each spline in the flat shape-key data, and the spline point counts."""
    counts = [len(sp.bezier_points) if sp.type == "BEZIER" else len(sp.points)
              for sp in curve.splines]
    return np.concatenate([[0], np.cumsum(counts)]).astype(int), counts


def read_splines(obj, world=True, key_block=None):
    """Splines of a curve or surface object as ``Spline`` (float64, world space by default).

    Raises MorphError if ``obj`` is not a curve/surface object or has no splines.
    """
    curve = _curve_data(obj)
    if len(curve.splines) == 0:
        raise MorphError(f"curve {obj.name!r} has no splines")
    m = _matrix(obj, world)
    surface = obj.type == "SURFACE"
    offsets, counts = _offsets(curve)
    key = None
    if key_block is not None:
        n = int(offsets[-1])
        key = {"co": _get(key_block.data, "co", n, 3), "radius": _get(key_block.data, "radius", n, 1),
               "tilt": _get(key_block.data, "tilt", n, 1)}
        if _all_bezier(curve):  # one foreach for all handles (mixed curves: per point)
            key["handle_left"] = _get(key_block.data, "handle_left", n, 3)
            key["handle_right"] = _get(key_block.data, "handle_right", n, 3)
    out = []
    for i, sp in enumerate(curve.splines):  # loop over splines, not points
        k, lo = counts[i], offsets[i]
        common = dict(cyclic=bool(sp.use_cyclic_u), order_u=int(sp.order_u),
                      resolution=int(sp.resolution_u))
        if sp.type == "BEZIER":
            pts = sp.bezier_points
            arrays = [_get(pts, name, k, 3) for name in ("handle_left", "co", "handle_right")]
            radius, tilt = _get(pts, "radius", k, 1), _get(pts, "tilt", k, 1)
            if key is not None:
                arrays = _key_handles(key, key_block, lo, k)
                radius, tilt = key["radius"][lo:lo + k], key["tilt"][lo:lo + k]
            points = _apply(np.stack(arrays, axis=1), m)
            out.append(Spline("BEZIER", points, radius=radius, tilt=tilt, flags={}, **common))
            continue
        co4 = _get(sp.points, "co", k, 4)
        xyz, weights = co4[:, :3], co4[:, 3]
        radius, tilt = _get(sp.points, "radius", k, 1), _get(sp.points, "tilt", k, 1)
        if key is not None:
            xyz = key["co"][lo:lo + k]
            radius, tilt = key["radius"][lo:lo + k], key["tilt"][lo:lo + k]
        extra = {}
        if surface:
            extra = dict(grid=(int(sp.point_count_u), int(sp.point_count_v)),
                         cyclic_v=bool(sp.use_cyclic_v), order_v=int(sp.order_v),
                         resolution_v=int(sp.resolution_v))
        out.append(Spline(sp.type if sp.type in ("POLY", "NURBS") else "POLY", _apply(xyz, m),
                          weights=weights if sp.type == "NURBS" else None, radius=radius,
                          tilt=tilt, flags=_spline_flags(sp, surface) if sp.type == "NURBS" else {},
                          **common, **extra))
    return out


def _all_bezier(curve):
    return all(sp.type == "BEZIER" for sp in curve.splines)


def _key_handles(key, key_block, lo, k):
    """(handle_left, co, handle_right) of the Bezier spline at ``lo:lo+k`` of a shape key."""
    co = key["co"][lo:lo + k]
    if "handle_left" in key:
        return [key["handle_left"][lo:lo + k], co, key["handle_right"][lo:lo + k]]
    # mixed spline types: the flat collection has no common handle attribute
    hl = np.array([key_block.data[lo + j].handle_left[:] for j in range(k)], dtype=np.float64)
    hr = np.array([key_block.data[lo + j].handle_right[:] for j in range(k)], dtype=np.float64)
    return [hl, co, hr]


def check_compatible(splines0, splines1, resample=None):
    """Raise MorphError naming the first spline that cannot be blended (see core.curves)."""
    return _core_check(splines0, splines1, resample)


def _check_structure(curve, splines, what):
    if len(splines) != len(curve.splines):
        raise MorphError(f"{what}: {len(splines)} splines for a curve with {len(curve.splines)}")
    for i, (sp, s) in enumerate(zip(curve.splines, splines)):
        kind = sp.type if sp.type in ("POLY", "NURBS", "BEZIER") else "POLY"
        k = len(sp.bezier_points) if sp.type == "BEZIER" else len(sp.points)
        if s.kind != kind or s.count != k:
            raise MorphError(f"{what}, spline {i}: {s.kind} with {s.count} points does not fit "
                             f"the curve's {kind} spline with {k} points")


def _free_value():
    return bpy.types.BezierSplinePoint.bl_rna.properties["handle_left_type"].enum_items["FREE"].value


def set_free_handles(curve):
    """Set every Bezier handle of ``curve`` to FREE; returns how many handles changed."""
    changed = 0
    for sp in curve.splines:  # loop over splines; the points go through foreach
        if sp.type != "BEZIER":
            continue
        k = len(sp.bezier_points)
        for attr in ("handle_left_type", "handle_right_type"):
            types = np.empty(k, dtype=np.int32)
            sp.bezier_points.foreach_get(attr, types)
            free = _free_value()
            changed += int(np.count_nonzero(types != free))
            sp.bezier_points.foreach_set(attr, np.full(k, free, dtype=np.int32))
    return changed


def write_curve_shape_keys(obj, per_time_splines, names, world=True, free_handles=True):
    """Add one shape key per entry of ``per_time_splines`` (lists of Spline) named ``names``.

    Coordinates are in world space when ``world`` (converted to the object's local space).
    Everything is checked before the object is touched. Returns a dict with ``keys`` (the new
    key blocks' names), ``free_handles`` (handles switched to FREE) and
    ``weights_not_keyed`` (NURBS points whose blended weight differs from the curve's).
    """
    curve = _curve_data(obj)
    if len(per_time_splines) != len(names):
        raise MorphError(f"{len(per_time_splines)} frames but {len(names)} shape key names")
    for j, splines in enumerate(per_time_splines):
        _check_structure(curve, splines, f"frame {j} ({names[j]!r})")
    inv = np.linalg.inv(_matrix(obj, world))
    offsets, counts = _offsets(curve)
    n = int(offsets[-1])
    current_w = [_get(sp.points, "co", len(sp.points), 4)[:, 3] if sp.type == "NURBS" else None
                 for sp in curve.splines]
    lost = 0
    for splines in per_time_splines:
        for s, w in zip(splines, current_w):
            if w is not None and s.weights is not None:
                lost += int(np.count_nonzero(np.abs(np.asarray(s.weights) - w) > WEIGHT_TOL))
    changed = set_free_handles(curve) if free_handles else 0
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    made = []
    bezier_only = _all_bezier(curve)
    for splines, name in zip(per_time_splines, names):
        kb = obj.shape_key_add(name=name, from_mix=False)
        co, radius, tilt = np.empty((n, 3)), np.empty(n), np.empty(n)
        hl, hr = np.empty((n, 3)), np.empty((n, 3))
        for s, lo, k in zip(splines, offsets, counts):
            pts = _apply(np.asarray(s.points, dtype=np.float64), inv)
            if s.kind == "BEZIER":
                hl[lo:lo + k], co[lo:lo + k], hr[lo:lo + k] = pts[:, 0], pts[:, 1], pts[:, 2]
            else:
                co[lo:lo + k] = pts
            radius[lo:lo + k], tilt[lo:lo + k] = s.radius_or_default(), s.tilt_or_default()
        _set(kb.data, "co", co)
        _set(kb.data, "radius", radius)
        _set(kb.data, "tilt", tilt)
        if bezier_only:
            _set(kb.data, "handle_left", hl)
            _set(kb.data, "handle_right", hr)
        else:  # mixed curve: handles point by point, Bezier points only
            for s, lo, k in zip(splines, offsets, counts):
                if s.kind == "BEZIER":
                    for j in range(k):
                        kb.data[lo + j].handle_left = hl[lo + j]
                        kb.data[lo + j].handle_right = hr[lo + j]
        made.append(kb.name)
    return {"keys": made, "free_handles": changed, "weights_not_keyed": lost}


def _write_points(curve, splines, inv):
    for sp, s in zip(curve.splines, splines):
        pts = _apply(np.asarray(s.points, dtype=np.float64), inv)
        if sp.type == "BEZIER":
            bp = sp.bezier_points
            free = np.full(len(bp), _free_value(), dtype=np.int32)  # our handles, not Blender's
            bp.foreach_set("handle_left_type", free)
            bp.foreach_set("handle_right_type", free)
            _set(bp, "handle_left", pts[:, 0])
            _set(bp, "co", pts[:, 1])
            _set(bp, "handle_right", pts[:, 2])
            target = bp
        else:
            w = s.weights_or_default()
            _set(sp.points, "co", np.concatenate([pts, w[:, None]], axis=1))
            target = sp.points
        _set(target, "radius", s.radius_or_default())
        _set(target, "tilt", s.tilt_or_default())


def new_curve_data(name, splines, template=None, world_matrix=None):
    """A new Curve datablock holding ``splines`` (one frame of a per-frame bake).

    ``world_matrix``: the 4x4 matrix of the object that will show it (splines are in world
    space; None = they are already local). With ``template`` the datablock is a copy of it
    (same structure required, checked first); otherwise it is built spline by spline.
    Raises MorphError for a structure mismatch or a surface without template.
    """
    inv = np.eye(4) if world_matrix is None else np.linalg.inv(np.array(world_matrix, dtype=np.float64))
    if template is not None:
        _check_structure(template, splines, f"curve {name!r}")
        curve = template.copy()
        curve.name = name
        if curve.shape_keys is not None:  # keys would override the points we write
            holder = bpy.data.objects.new(f"{name}.keys", curve)
            holder.shape_key_clear()
            bpy.data.objects.remove(holder)
        _write_points(curve, splines, inv)
        return curve
    if any(s.grid is not None for s in splines):
        raise MorphError(f"curve {name!r}: a NURBS surface needs a template surface to copy")
    for i, s in enumerate(splines):
        if s.count < 1 or s.kind not in ("POLY", "NURBS", "BEZIER"):
            raise MorphError(f"curve {name!r}, spline {i}: cannot build a {s.kind} spline "
                             f"with {s.count} points")
    curve = bpy.data.curves.new(name, "CURVE")
    curve.dimensions = "3D"
    for s in splines:
        sp = curve.splines.new(s.kind)
        if s.kind == "BEZIER":
            sp.bezier_points.add(s.count - 1)
        else:
            sp.points.add(s.count - 1)
            sp.order_u = min(int(s.order_u), s.count) if s.kind == "NURBS" else sp.order_u
        sp.use_cyclic_u = bool(s.cyclic)
        sp.resolution_u = int(s.resolution)
        for flag, value in s.flags.items():
            if hasattr(sp, flag):
                setattr(sp, flag, bool(value))
    _write_points(curve, splines, inv)
    return curve
