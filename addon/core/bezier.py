"""Cubic Bezier splines: blending of the control polygon and G1/G2 balancing (section 19.7).

A spline is an array ``s`` of shape (k, 3, 3): ``s[i] = (handle_left, co, handle_right)`` of
point i, as Blender stores it. At the joint of point i the chapter's names are
``P_-1 = handle_left[i]``, ``P0 = co[i]``, ``P1 = handle_right[i]``, ``P_-2 = handle_right[i-1]``
and ``P2 = handle_left[i+1]`` (wrapping on cyclic splines); an open spline has joints at its
interior points only.

Blending (``blend_bezier_spline``) first blends the flattened control polygon (3k points) by
the straight line of (19.7.4) or by MSI (``polygon.blend_polyline``), then balances:

* G1 (algorithm 19.7.1): a joint G1 in both keys gets ``P0`` moved onto the segment
  ``P_-1 P1`` by (19.7.11), with beta1 from (19.7.9) and lambda from (19.7.12). For m = 3 that
  beta1 is the ratio of the blended handle lengths ``((1-w) c0 + w c1) / ((1-w) a0 + w a1)``.
* G2 (19.7.2, the complementary-angle polygon): at a G2 joint the lines through the inner
  handles of the two adjacent segments meet in a point ``T`` (the chapter's ``T21``), and
  ``P_-2 - P_-1 = alpha (P_-1 - T)``, ``P2 - P1 = gamma (P1 - T)``. The curvature vectors of
  both sides are equal exactly when ``|P0 - P_-1| : |P1 - P0| = sqrt(alpha) : sqrt(gamma)``
  (derivation in ``_g2_split``). A G2 spline is therefore the polygon of the ``T`` points,
  the positions of the inner handles on its edges (ratios r < s) and that split rule. All
  joints are rebuilt from that representation at once, so neighbouring joints, which share
  handles, agree by construction: ``T`` is blended (linearly, or for MSI in a frame carried
  by the blended polygon), the ratios linearly, and every G2 joint is exactly G2.

Balancing never moves a key: the adjustment d(t) = balanced(t) - plain(t) is replaced by
``d(t) - (1-w) d(0) - w d(1)`` (w = f(t); d(0), d(1) measured on the keys), so at the keys
the result is the plain blend, which reproduces them. d(0) and d(1) are zero up to rounding when the keys are exactly G1/G2 and
at most the tolerance a joint was accepted with otherwise, so the in-betweens are G1/G2 to
that accuracy.
"""

from __future__ import annotations

import numpy as np

from . import frames as fr
from .errors import MorphError

HANDLE_LEFT, CO, HANDLE_RIGHT = 0, 1, 2

#: Joint classes in reports: an end point of an open spline is not a joint.
END, FREE, G1, G2 = -1, 0, 1, 2
CLASS_NAMES = {END: "end", FREE: "none", G1: "G1", G2: "G2"}

#: Default acceptance of a key joint as G1 (tangent angle, radians) and G2 (relative
#: difference of the curvature vectors). Loose enough for Blender's float32 data; the
#: balanced in-betweens are exact whatever the tolerance (see the module docstring).
ANGLE_TOL = 1e-5
CURVATURE_TOL = 1e-4
#: Handles shorter than this fraction of the spline size count as zero (no tangent).
LENGTH_REL = 1e-9
#: Below this |sin| the two inner-handle lines of a G2 joint are parallel (zero curvature):
#: T is at infinity and the joint falls back to G1.
PARALLEL_SIN = 1e-6

_TINY = 1e-300


# ----------------------------------------------------------------------------- helpers
def as_bezier_spline(s, name="spline"):
    """Validate a Bezier spline array: float64 (k, 3, 3), k >= 2, finite."""
    arr = np.asarray(s, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (3, 3):
        raise MorphError(
            f"{name}: a Bezier spline is an array of shape (k, 3, 3) "
            f"(handle_left, co, handle_right per point), got shape {arr.shape}"
        )
    if len(arr) < 2:
        raise MorphError(f"{name}: a Bezier spline needs at least 2 points, got {len(arr)}")
    bad = ~np.isfinite(arr).all(axis=(1, 2))
    if bad.any():
        raise MorphError(f"{name}: point {int(np.flatnonzero(bad)[0])} is not finite")
    return arr


def _norm(v):
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _size(*splines):
    pts = np.concatenate([np.asarray(s).reshape(-1, 3) for s in splines])
    return max(fr.bbox_diagonal(pts), _TINY)


def joint_points(s, cyclic):
    """(P_-2, P_-1, P0, P1, P2) of every point of ``s`` (..., k, 3, 3), each (..., k, 3).

    At the end points of an open spline P_-2 / P2 wrap around and mean nothing: use
    ``joint_mask``.
    """
    hl, co, hr = s[..., HANDLE_LEFT, :], s[..., CO, :], s[..., HANDLE_RIGHT, :]
    return np.roll(hr, 1, axis=-2), hl, co, hr, np.roll(hl, -1, axis=-2)


def joint_mask(k, cyclic):
    """(k,) bool: which points are joints (all on a cyclic spline, interior ones otherwise)."""
    mask = np.ones(k, dtype=bool)
    if not cyclic:
        mask[[0, -1]] = False
    return mask


def _perp_curvature(d, dd):
    """Curvature vector dd_perp / |d|^2 (= (d x dd) x d / |d|^4) and unit tangent."""
    speed2 = np.maximum(_dot(d, d), _TINY)
    kappa = (dd - (_dot(dd, d) / speed2)[..., None] * d) / speed2[..., None]
    return kappa, d / np.sqrt(speed2)[..., None]


def _side_curvatures(pm2, pm1, p0, p1, p2):
    ku, tu = _perp_curvature(3.0 * (p0 - pm1), 6.0 * (p0 - 2.0 * pm1 + pm2))
    kv, tv = _perp_curvature(3.0 * (p1 - p0), 6.0 * (p2 - 2.0 * p1 + p0))
    return tu, tv, ku, kv


def curvature_vectors(s, cyclic):
    """Tangents and curvature vectors on both sides of every joint.

    Returns ``(tangent_left, tangent_right, kappa_left, kappa_right)``, each (..., k, 3):
    unit tangents u'(1)/|u'(1)|, v'(0)/|v'(0)| and curvature vectors
    ``(x' x x'') x x' / |x'|^4`` of the left segment u at its end and the right segment v at
    its start, from the beta-constraint derivatives u'(1) = 3 (P0 - P_-1),
    u''(1) = 6 (P0 - 2 P_-1 + P_-2), v'(0) = 3 (P1 - P0), v''(0) = 6 (P2 - 2 P1 + P0).
    """
    return _side_curvatures(*joint_points(s, cyclic))


def _continuity(pm2, pm1, p0, p1, p2):
    """(angle, curvature_rel) from the joint points (see ``joint_continuity``)."""
    a, c = p0 - pm1, p1 - p0
    angle = np.arctan2(_norm(fr.cross3(a, c)), _dot(a, c))
    _, _, ku, kv = _side_curvatures(pm2, pm1, p0, p1, p2)
    scale = np.maximum(_norm(ku), _norm(kv))
    rel = np.where(scale > 0, _norm(ku - kv) / np.maximum(scale, _TINY), 0.0)
    return angle, rel


def joint_continuity(s, cyclic=False):
    """Measured continuity at every joint of a spline.

    Parameters: ``s`` (k, 3, 3) or (n, k, 3, 3). Returns ``(angle, curvature_rel)``, arrays of
    shape (..., k): the angle (radians) between the tangents of both sides, and
    ``|kappa_l - kappa_r| / max(|kappa_l|, |kappa_r|)`` (0 where both vanish). End points of
    open splines are NaN.
    """
    s = np.asarray(s, dtype=np.float64)
    angle, rel = _continuity(*joint_points(s, cyclic))
    mask = joint_mask(s.shape[-3], cyclic)
    return np.where(mask, angle, np.nan), np.where(mask, rel, np.nan)


def _line_meet(p, d, q, e):
    """Closest points of the lines p + x d and q + y e: returns (x, y, midpoint, |sin|)."""
    dd, ee, de = _dot(d, d), _dot(e, e), _dot(d, e)
    w = p - q
    det = dd * ee - de * de
    safe = np.where(np.abs(det) > _TINY, det, 1.0)
    x = (de * _dot(w, e) - ee * _dot(w, d)) / safe
    y = (dd * _dot(w, e) - de * _dot(w, d)) / safe
    mid = 0.5 * ((p + x[..., None] * d) + (q + y[..., None] * e))
    sin = np.sqrt(np.maximum(det, 0.0) / np.maximum(dd * ee, _TINY))
    return x, y, mid, sin


def _key_joints(s, cyclic, angle_tol, curvature_tol):
    """Classes (k,) of the points of one key (END, FREE, G1, G2) and their T points (k, 3)."""
    size = _size(s)
    pm2, pm1, p0, p1, p2 = joint_points(s, cyclic)
    angle, curv = _continuity(pm2, pm1, p0, p1, p2)
    mask = joint_mask(len(s), cyclic)
    long = (_norm(p0 - pm1) > LENGTH_REL * size) & (_norm(p1 - p0) > LENGTH_REL * size)
    is_g1 = mask & long & (angle < angle_tol)
    # The G2 construction needs the point T where the inner-handle lines P_-2 P_-1 and
    # P2 P1 meet, beyond both handles: T = P_-1 + x (P_-1 - P_-2) = P1 + y (P1 - P2) with
    # x = 1 / alpha > 0 and y = 1 / gamma > 0 (see _g2_split).
    d1, d2 = pm1 - pm2, p1 - p2
    x, y, t_point, sin = _line_meet(pm1, d1, p1, d2)
    inner = (_norm(d1) > LENGTH_REL * size) & (_norm(d2) > LENGTH_REL * size)
    is_g2 = is_g1 & inner & (curv < curvature_tol) & (sin > PARALLEL_SIN) & (x > 0) & (y > 0)
    cls = np.where(is_g2, G2, np.where(is_g1, G1, FREE))
    return np.where(mask, cls, END), t_point


def _classify(s0, s1, cyclic, continuity, angle_tol, curvature_tol):
    (c0, t0), (c1, t1) = (_key_joints(s, cyclic, angle_tol, curvature_tol) for s in (s0, s1))
    cls = np.minimum(c0, c1)
    if continuity == "G1":
        cls = np.where(cls == G2, G1, cls)
    return cls, (t0, t1)


def classify_joints(s0, s1, cyclic=False, continuity="G2", *, angle_tol=ANGLE_TOL,
                    curvature_tol=CURVATURE_TOL):
    """Joint classes for balancing two keys: (k,) ints END, FREE, G1 or G2.

    A joint gets G2 when it is G2 in both keys (and ``continuity == "G2"``), G1 when it is
    at least G1 in both keys, FREE (left alone) otherwise. G2 also needs a proper
    complementary-angle point T in both keys (curvature not zero, T beyond both handles);
    other G2 joints fall back to G1.
    """
    return _classify(s0, s1, cyclic, continuity, angle_tol, curvature_tol)[0]


def bezier_continuity_report(s0, s1=None, *, cyclic=False, continuity="G2",
                             angle_tol=ANGLE_TOL, curvature_tol=CURVATURE_TOL):
    """Per-joint continuity report.

    With two keys ``s0, s1`` ((k, 3, 3) each): what balancing with ``continuity`` does at
    each joint. With one spline: its measured continuity. Returns a dict with ``joints``
    (number of joints), ``G2``, ``G1``, ``none`` (counts; with two keys ``G1`` counts the
    joints kept G1, including G2-requested joints that fell back), ``classes`` ((k,) array
    of END=-1, FREE=0, G1=1, G2=2), and for one spline ``max_angle`` / ``max_curvature_rel``.
    Raises MorphError for malformed or mismatched splines.
    """
    if continuity not in (None, "G1", "G2"):
        raise MorphError(f"continuity must be None, 'G1' or 'G2', got {continuity!r}")
    s0 = as_bezier_spline(s0, "key 0")
    report = {}
    if s1 is None:
        cls, _ = _key_joints(s0, cyclic, angle_tol, curvature_tol)
        angle, curv = joint_continuity(s0, cyclic)
        mask = joint_mask(len(s0), cyclic)
        report["max_angle"] = float(np.max(angle[mask], initial=0.0))
        report["max_curvature_rel"] = float(np.max(np.where(cls == G2, curv, 0.0), initial=0.0))
    else:
        s1 = _check_pair(s0, s1)
        cls = classify_joints(s0, s1, cyclic, continuity or "G2", angle_tol=angle_tol,
                              curvature_tol=curvature_tol)
        if continuity is None:
            cls = np.where(cls == END, END, FREE)
    report.update(
        joints=int(np.count_nonzero(cls != END)),
        G2=int(np.count_nonzero(cls == G2)),
        G1=int(np.count_nonzero(cls == G1)),
        none=int(np.count_nonzero(cls == FREE)),
        classes=cls,
    )
    return report


def _check_pair(s0, s1):
    s1 = as_bezier_spline(s1, "key 1")
    if len(s0) != len(s1):
        raise MorphError(
            f"Bezier keys differ in point count ({len(s0)} vs {len(s1)}); "
            "resample them to a common count first"
        )
    return s1


# ----------------------------------------------------------------------------- blending
def _blend_values(blend, t):
    from .blend_functions import blend_function

    return np.asarray(blend_function(blend)(t), dtype=np.float64)


#: Both keys within this distance (relative to their size) of one plane count as coplanar.
PLANAR_REL = 1e-9


def common_plane(p0, p1):
    """(origin (3,), axes (2, 3)) of a plane holding both point sets (n, 3), or None."""
    pts = np.concatenate([p0, p1])
    origin = pts.mean(axis=0)
    centred = pts - origin
    # cheap early out for clearly non-planar keys: the eigenvalues of the 3 x 3 scatter
    # matrix are the squared singular values up to ~1e-16 of the largest, so a ratio above
    # 1e-8 means sv[2] / sv[0] > ~1e-4, far above PLANAR_REL (same decision, no SVD)
    ev = np.linalg.eigvalsh(centred.T @ centred)
    if ev[0] > 1e-8 * max(float(ev[2]), _TINY):
        return None
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    size = max(float(sv[0]), _TINY)  # singular values: rms spread along each axis
    if sv[2] > PLANAR_REL * size or sv[1] <= PLANAR_REL * size:
        return None  # not planar, or collinear (no unique plane)
    return origin, vt[:2]


def blend_points(p0, p1, t, *, closed=False, method="msi", closure=True, blend="linear"):
    """Blend two polylines (n, 3): ((len(t), n, 3), f (len(t),)) for times t.

    ``method="linear"``: the straight line (1 - f) p0 + f p1. ``"msi"``: the polygon engine
    (``polygon.blend_polyline``), in 2-D (the planar algorithm of 19.2) when both keys lie in
    one plane, mapped back to that plane, else MSI in 3-D.
    """
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    f = np.atleast_1d(_blend_values(blend, t))
    if method == "linear":
        w = f[:, None, None]
        return (1.0 - w) * p0 + w * p1, f
    if method != "msi":
        raise MorphError(f"method must be 'msi' or 'linear', got {method!r}")
    from .polygon import blend_polyline

    plane = common_plane(p0, p1)
    if plane is not None:
        origin, axes = plane
        flat = blend_polyline((p0 - origin) @ axes.T, (p1 - origin) @ axes.T, t, closed=closed,
                              closure=closure, blend=blend)
        out = origin + np.asarray(flat, dtype=np.float64) @ axes
    else:
        out = np.asarray(blend_polyline(p0, p1, t, closed=closed, closure=closure, blend=blend),
                         dtype=np.float64)
    return out.reshape(len(t), *p0.shape), f


def snap_collinear(s, angle_tol=ANGLE_TOL):
    """``s`` with co moved onto its handle line wherever the angle there is below angle_tol.

    MSI measures each edge in the frame of the two edges before it; at a G1 point
    (handle_left, co, handle_right collinear) that frame is undefined, and when the three
    are collinear only to ~1e-7 (float32 data) the frame's normal is set by rounding noise,
    which scrambles the in-betweens. Exactly collinear points take the polygon engine's
    degenerate-frame rule instead.
    """
    hl, co, hr = s[:, HANDLE_LEFT], s[:, CO], s[:, HANDLE_RIGHT]
    a, c = co - hl, hr - co
    angle = np.arctan2(_norm(fr.cross3(a, c)), _dot(a, c))
    size = _size(s)
    close = (angle < angle_tol) & (_norm(a) > LENGTH_REL * size) & (_norm(c) > LENGTH_REL * size)
    d = hr - hl
    q = _dot(co - hl, d) / np.maximum(_dot(d, d), _TINY)
    out = s.copy()
    out[:, CO] = np.where(close[:, None], hl + q[:, None] * d, co)
    return out


def plain_blend(s0, s1, t, *, cyclic=False, method="msi", closure=True, blend="linear",
                angle_tol=ANGLE_TOL):
    """The unbalanced blend of the control polygons: ((n, k, 3, 3), f (n,)) for times t (n,).

    For MSI the keys are first made exactly collinear at their (nearly) G1 points
    (``snap_collinear``); the snap, at most the G1 tolerance, is faded back in linearly so
    the keys are still reproduced.
    """
    if method != "msi":
        flat, f = blend_points(s0.reshape(-1, 3), s1.reshape(-1, 3), t, closed=cyclic,
                               method=method, closure=closure, blend=blend)
        return flat.reshape(len(f), *s0.shape), f
    k0, k1 = snap_collinear(s0, angle_tol), snap_collinear(s1, angle_tol)
    flat, f = blend_points(k0.reshape(-1, 3), k1.reshape(-1, 3), t, closed=cyclic,
                           method=method, closure=closure, blend=blend)
    w = f[:, None, None, None]
    out = flat.reshape(len(f), *s0.shape) + (1.0 - w) * (s0 - k0) + w * (s1 - k1)
    return out, f


def _local_frames(s, cyclic):
    """Per-joint frame (origin co, X along the handles, Y toward the neighbours' handles)."""
    pm2, pm1, p0, p1, p2 = joint_points(s, cyclic)
    span = p1 - pm1
    length = np.maximum(_norm(span), _TINY)
    x = span / length[..., None]
    m = 0.5 * (pm2 + p2) - p0
    m = m - _dot(m, x)[..., None] * x
    y = m / np.maximum(_norm(m), _TINY)[..., None]
    return p0, x, y, fr.cross3(x, y), length


def _blend_t_points(t0, t1, key0, key1, plain, w, cyclic, method):
    """The complementary-angle points T at the blend times: (n, k, 3)."""
    wv = w[:, None, None]
    if method == "linear":
        return (1.0 - wv) * t0 + wv * t1
    # MSI: T in a frame carried by the blended polygon, so T turns with the shape.
    def local(tp, s):
        o, x, y, z, length = _local_frames(s, cyclic)
        d = tp - o
        return np.stack([_dot(d, x), _dot(d, y), _dot(d, z)], axis=-1) / length[..., None]

    coords = (1.0 - wv) * local(t0, key0) + wv * local(t1, key1)
    o, x, y, z, length = _local_frames(plain, cyclic)
    coords = coords * length[..., None]
    return o + coords[..., 0:1] * x + coords[..., 1:2] * y + coords[..., 2:3] * z


def _segment_ends(s, t_point, cls):
    """Ends of each segment's handle line (segment j runs from point j to j+1, mod k).

    E_s = T_j when joint j is G2, else handle_right[j]; E_e = T_{j+1} when joint j+1 is G2,
    else handle_left[j+1]. ``s`` (..., k, 3, 3), ``t_point`` (..., k, 3).
    """
    start_g2 = cls == G2
    end_g2 = np.roll(start_g2, -1)
    hr = s[..., :, HANDLE_RIGHT, :]
    hl_next = np.roll(s[..., :, HANDLE_LEFT, :], -1, axis=-2)
    e_s = np.where(start_g2[:, None], t_point, hr)
    e_e = np.where(end_g2[:, None], np.roll(t_point, -1, axis=-2), hl_next)
    return e_s, e_e, start_g2, end_g2


def _segment_ratios(s, t_point, cls):
    """Positions of the inner handles on each segment's line, for one key: r, s (k,).

    handle_right[j] = E_s + r (E_e - E_s), handle_left[j+1] = E_s + s (E_e - E_s); r = 0
    and s = 1 at a non-G2 end (the handle is the end of the line).
    """
    e_s, e_e, start_g2, end_g2 = _segment_ends(s, t_point, cls)
    hr = s[:, HANDLE_RIGHT]
    hl_next = np.roll(s[:, HANDLE_LEFT], -1, axis=0)
    d = e_e - e_s
    dd = np.maximum(_dot(d, d), _TINY)
    r = np.where(start_g2, _dot(hr - e_s, d) / dd, 0.0)
    s_ratio = np.where(end_g2, _dot(hl_next - e_s, d) / dd, 1.0)
    return r, s_ratio


def _g2_split(r, s_ratio):
    """Where P0 goes on P_-1 P1 at each joint for equal curvature vectors: q (..., k).

    With P_-2 - P_-1 = alpha (P_-1 - T) and P2 - P1 = gamma (P1 - T), the parts of both
    vectors normal to the tangent are alpha n and gamma n (the same n, since P1 - P_-1 is
    tangent), so kappa_l = (2/3) alpha n / a^2 and kappa_r = (2/3) gamma n / c^2
    (a = |P0 - P_-1|, c = |P1 - P0|): equal iff a : c = sqrt(alpha) : sqrt(gamma).
    From the ratios of the segments on both sides: alpha = (s - r) / (1 - s) of the left
    segment, gamma = (s - r) / r of the right one. Returns q with P0 = P_-1 + q (P1 - P_-1).
    """
    r_left, s_left = np.roll(r, 1, axis=-1), np.roll(s_ratio, 1, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = (s_left - r_left) / (1.0 - s_left)
        gamma = (s_ratio - r) / r
        ra, rg = np.sqrt(np.abs(alpha)), np.sqrt(np.abs(gamma))
        return ra / (ra + rg)  # NaN only at joints that are not G2 (not used there)


def _handle_lengths(s, cyclic):
    pm2, pm1, p0, p1, p2 = joint_points(s, cyclic)
    return _norm(p0 - pm1), _norm(p1 - p0)


def _key_data(keys, cls, cyclic, t_points):
    """What balancing needs from the keys, computed once: T points, segment ratios, handle lengths."""
    data = {"keys": keys}
    if np.any(cls == G2):
        data["t_points"] = t_points
        data["ratios"] = [_segment_ratios(key, tp, cls) for key, tp in zip(keys, data["t_points"])]
    if np.any(cls == G1):
        data["lengths"] = [_handle_lengths(key, cyclic) for key in keys]
    return data


def _balanced(data, plain, w, cls, cyclic, method):
    """The balanced splines for blended polygons ``plain`` (n, k, 3, 3) at weights w (n,)."""
    key0, key1 = data["keys"]
    out = plain.copy()
    g2, g1 = cls == G2, cls == G1
    wv = w[:, None]
    if g2.any():
        tps = data["t_points"]
        (r0, s0), (r1, s1) = data["ratios"]
        tp_t = _blend_t_points(tps[0], tps[1], key0, key1, plain, w, cyclic, method)
        r_t, s_t = (1.0 - wv) * r0 + wv * r1, (1.0 - wv) * s0 + wv * s1
        e_s, e_e, start_g2, end_g2 = _segment_ends(plain, tp_t, cls)
        d = e_e - e_s
        touched = (start_g2 | end_g2)[:, None]  # segments with a G2 end get new handles
        out[:, :, HANDLE_RIGHT] = np.where(touched, e_s + r_t[..., None] * d, plain[:, :, HANDLE_RIGHT])
        hl_new = np.roll(e_s + s_t[..., None] * d, 1, axis=-2)
        out[:, :, HANDLE_LEFT] = np.where(np.roll(touched, 1, axis=0), hl_new, plain[:, :, HANDLE_LEFT])
        q = _g2_split(r_t, s_t)
        hl, hr = out[:, :, HANDLE_LEFT], out[:, :, HANDLE_RIGHT]
        out[:, :, CO] = np.where(g2[:, None], hl + q[..., None] * (hr - hl), out[:, :, CO])
    if g1.any():
        # (19.7.9) with (19.7.12), m = m_bar = 3: beta1 = ratio of blended handle lengths.
        (a0, c0), (a1, c1) = data["lengths"]
        beta = ((1.0 - wv) * c0 + wv * c1) / np.maximum((1.0 - wv) * a0 + wv * a1, _TINY)
        hl, hr = out[:, :, HANDLE_LEFT], out[:, :, HANDLE_RIGHT]
        p0 = (beta[..., None] * hl + hr) / (1.0 + beta[..., None])  # (19.7.11)
        out[:, :, CO] = np.where(g1[:, None], p0, out[:, :, CO])
    return out


def blend_bezier_spline(s0, s1, t, *, cyclic=False, method="msi", continuity=None,
                        closure=True, blend="linear", angle_tol=ANGLE_TOL,
                        curvature_tol=CURVATURE_TOL):
    """Blend two Bezier splines with optional G1/G2 balancing (section 19.7).

    Parameters
    ----------
    s0, s1 : (k, 3, 3) arrays of (handle_left, co, handle_right) per point, same k.
    t : float or (n,) array of times in [0, 1].
    cyclic : the spline is closed (its last point joins its first).
    method : "msi" (the flattened control polygon blended by ``polygon.blend_polyline``) or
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
    if continuity not in (None, "G1", "G2"):
        raise MorphError(f"continuity must be None, 'G1' or 'G2', got {continuity!r}")
    s0 = as_bezier_spline(s0, "key 0")
    s1 = _check_pair(s0, s1)
    scalar = np.ndim(t) == 0
    plain, w = plain_blend(s0, s1, t, cyclic=cyclic, method=method, closure=closure,
                           blend=blend, angle_tol=angle_tol)
    if continuity is not None:
        cls, t_points = _classify(s0, s1, cyclic, continuity, angle_tol, curvature_tol)
        if np.any(cls > FREE):
            # Balancing adds d(t) - (1 - w) d(0) - w d(1), d = balanced - plain, with d(0),
            # d(1) taken on the keys (the plain blend's ends): nothing is added at the keys.
            data = _key_data((s0, s1), cls, cyclic, t_points)
            n = len(w)
            both = np.concatenate([plain, np.stack([s0, s1])])  # the keys ride along
            shift = _balanced(data, both, np.concatenate([w, [0.0, 1.0]]), cls, cyclic,
                              method) - both
            wv = w[:, None, None, None]
            plain = plain + shift[:n] - (1.0 - wv) * shift[n] - wv * shift[n + 1]
    return plain[0] if scalar else plain
