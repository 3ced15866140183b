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

Each key's joints are measured once (``KeyJoints``: the G1 snap, the classes, T and the
handle lengths share one pass over coordinate rows, block by block), and so are the keys'
ratios and their own balancing shifts (``JointBalancer``); an in-between then costs one pass.

Balancing never moves a key: the adjustment d(t) = balanced(t) - plain(t) is replaced by
``d(t) - (1-w) d(0) - w d(1)`` (w = f(t); d(0), d(1) measured on the keys; through K keys
the key weights of t take the place of (1 - w, w)), so at the keys
the result is the plain blend, which reproduces them. d(0) and d(1) are zero up to rounding
when the keys are exactly G1/G2 and
at most the tolerance a joint was accepted with otherwise, so the in-betweens are G1/G2 to
that accuracy.
"""

from __future__ import annotations

import numpy as np

from . import frames as fr
from .errors import MorphError
from .tolerances import tol
from .types import Points, Report

HANDLE_LEFT, CO, HANDLE_RIGHT = 0, 1, 2

#: Joint classes in reports: an end point of an open spline is not a joint.
END, FREE, G1, G2 = -1, 0, 1, 2

_TINY = 1e-300


# ----------------------------------------------------------------------------- helpers
def as_bezier_spline(s, name="spline"):
    """Validate a Bezier spline array: float64 (k, 3, 3), k >= 2, finite."""
    arr = fr.real_array(s, name)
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
    speed2 = np.maximum(fr.dot3(d, d), _TINY)
    kappa = (dd - (fr.dot3(dd, d) / speed2)[..., None] * d) / speed2[..., None]
    return kappa, d / np.sqrt(speed2)[..., None]


def _side_curvatures(pm2, pm1, p0, p1, p2):
    ku, tu = _perp_curvature(3.0 * (p0 - pm1), 6.0 * (p0 - 2.0 * pm1 + pm2))
    kv, tv = _perp_curvature(3.0 * (p1 - p0), 6.0 * (p2 - 2.0 * p1 + p0))
    return tu, tv, ku, kv


def _continuity(pm2, pm1, p0, p1, p2):
    """(angle, curvature_rel) from the joint points (see ``joint_continuity``)."""
    a, c = p0 - pm1, p1 - p0
    angle = np.arctan2(fr.row_norm(fr.cross3(a, c)), fr.dot3(a, c))
    _, _, ku, kv = _side_curvatures(pm2, pm1, p0, p1, p2)
    scale = np.maximum(fr.row_norm(ku), fr.row_norm(kv))
    rel = np.where(scale > 0, fr.row_norm(ku - kv) / np.maximum(scale, _TINY), 0.0)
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


# ----------------------------------------------------------------------------- rows
# The classification and the balancing work on coordinate rows: a spline (..., k, 3, 3)
# becomes (..., 3, 3, k) (handle_left / co / handle_right, coordinate, point), so that every
# product runs over contiguous rows of k values and no reduction over a length-3 axis is
# needed; a key's quantities are computed once and shared by the snap, the classes and the
# balancing.


#: Points per block of the row-wise passes: rows of this length stay in cache.
BLOCK = 8192


def to_rows(s):
    """(..., k, 3, 3) -> (..., 3, 3, k) contiguous coordinate rows (transposed block by block:
    several times faster than one strided copy)."""
    k = s.shape[-3]
    flat = s.reshape(-1, k, 9)
    out = np.empty((flat.shape[0], 9, k))
    for i in range(0, k, BLOCK):  # blocks, not points
        out[:, :, i:i + BLOCK] = flat[:, i:i + BLOCK].transpose(0, 2, 1)
    return out.reshape(s.shape[:-3] + (3, 3, k))


def from_rows(rows):
    """(..., 3, 3, k) coordinate rows -> (..., k, 3, 3)."""
    return np.ascontiguousarray(np.moveaxis(rows, -1, -3))


def _vdot(a, b):
    """Dot products of vectors as rows (..., 3, k) -> (..., k)."""
    return a[..., 0, :] * b[..., 0, :] + a[..., 1, :] * b[..., 1, :] + a[..., 2, :] * b[..., 2, :]


def _vnorm(a):
    return np.sqrt(_vdot(a, a))


def _vcross(a, b):
    ax, ay, az = a[..., 0, :], a[..., 1, :], a[..., 2, :]
    bx, by, bz = b[..., 0, :], b[..., 1, :], b[..., 2, :]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0, :] = ay * bz - az * by
    out[..., 1, :] = az * bx - ax * bz
    out[..., 2, :] = ax * by - ay * bx
    return out


def _scale(v, x):
    """v (..., k) times vectors x (..., 3, k)."""
    return v[..., None, :] * x


def _rows_size(rows):
    """Size of one spline given as rows (3, 3, k): the bounding-box diagonal of all its
    points (at least _TINY)."""
    extent = np.array([rows[:, i].max() - rows[:, i].min() for i in range(3)])  # 3 coordinates
    return max(float(np.linalg.norm(extent)), _TINY)


class KeyJoints:
    """What the blend needs from one key, computed once (coordinate rows, see ``to_rows``).

    ``rows`` (3, 3, k); ``prev_hr``, ``next_hl`` (3, k): P_-2 and P2 of every point;
    ``close`` (k,): handles collinear with co within the G1 tolerance (``snap_collinear``);
    ``classes`` (k,) END / FREE / G1 / G2 and ``t_point`` (3, k) (only with ``g2=True``);
    ``left``, ``right`` (k,): the handle lengths |co - handle_left|, |handle_right - co|.
    """

    def __init__(self, s, cyclic, angle_tol=tol.g1_angle, curvature_tol=tol.g2_curvature, g2=True):
        rows = to_rows(s)
        self.rows, self.cyclic = rows, cyclic
        hl, co, hr = rows
        k = rows.shape[-1]
        self.prev_hr, self.next_hl = np.roll(hr, 1, axis=-1), np.roll(hl, -1, axis=-1)
        self.left, self.right = np.empty(k), np.empty(k)
        self.close = np.empty(k, dtype=bool)
        self.classes = np.empty(k, dtype=np.int64)
        self.t_point = np.empty((3, k)) if g2 else None
        limits = (angle_tol, curvature_tol, tol.handle_length * _rows_size(rows))
        for i in range(0, k, BLOCK):  # blocks, not points: every quantity is per point
            self._measure(slice(i, i + BLOCK), limits, g2)
        self.classes[~joint_mask(k, cyclic)] = END
        self.snap_rows = self.snap_delta = None

    def _measure(self, cols, limits, g2):
        """Lengths, the snap mask, classes and T of the points ``cols`` (a slice)."""
        angle_tol, curvature_tol, length_min = limits
        hl, co, hr = self.rows[:, :, cols]
        a, c = co - hl, hr - co
        left, right = _vnorm(a), _vnorm(c)
        self.left[cols], self.right[cols] = left, right
        angle = np.arctan2(_vnorm(_vcross(a, c)), _vdot(a, c))
        close = (angle < angle_tol) & (left > length_min) & (right > length_min)
        self.close[cols] = close
        if not g2:
            self.classes[cols] = np.where(close, G1, FREE)
            return
        pm2, p2 = self.prev_hr[:, cols], self.next_hl[:, cols]
        # curvature vectors of both sides (as _side_curvatures)
        ku = _perp_curvature_rows(3.0 * a, 6.0 * (co - 2.0 * hl + pm2))
        kv = _perp_curvature_rows(3.0 * c, 6.0 * (p2 - 2.0 * hr + co))
        scale = np.maximum(_vnorm(ku), _vnorm(kv))
        curv = np.where(scale > 0, _vnorm(ku - kv) / np.maximum(scale, _TINY), 0.0)
        # T where the inner-handle lines meet, beyond both handles (see _key_joints)
        d1, d2 = hl - pm2, hr - p2
        x, y, self.t_point[:, cols], sin = _line_meet_rows(hl, d1, hr, d2)
        inner = (_vnorm(d1) > length_min) & (_vnorm(d2) > length_min)
        is_g2 = close & inner & (curv < curvature_tol) & (sin > tol.parallel_sin) & (x > 0) & (y > 0)
        self.classes[cols] = np.where(is_g2, G2, np.where(close, G1, FREE))

    def snapped(self, s):
        """``snap_collinear(s)`` from the shared data (s: the key, (k, 3, 3)); also keeps
        the snapped key's rows (``snap_rows``: handle_left, co, handle_right, each (3, k))
        and co - snapped co (``snap_delta``)."""
        hl, co, hr = self.rows
        d = hr - hl
        q = _vdot(co - hl, d) / np.maximum(_vdot(d, d), _TINY)
        snapped_co = np.where(self.close, hl + q * d, co)
        self.snap_rows = (hl, snapped_co, hr)
        self.snap_delta = co - snapped_co
        out = s.copy()
        out[:, CO] = snapped_co.T
        return out


def _perp_curvature_rows(d, dd):
    """``_perp_curvature``'s curvature vector dd_perp / |d|^2 for rows (3, k)."""
    speed2 = np.maximum(_vdot(d, d), _TINY)
    return (dd - _scale(_vdot(dd, d) / speed2, d)) / speed2


def _line_meet_rows(p, d, q, e):
    """Closest points of the lines p + x d and q + y e (rows (3, k)): returns (x, y,
    their midpoint (3, k), |sin| of the angle between the lines)."""
    dd, ee, de = _vdot(d, d), _vdot(e, e), _vdot(d, e)
    w = p - q
    we, wd = _vdot(w, e), _vdot(w, d)
    det = dd * ee - de * de
    safe = np.where(np.abs(det) > _TINY, det, 1.0)
    x = (de * we - ee * wd) / safe
    y = (dd * we - de * wd) / safe
    mid = 0.5 * ((p + x * d) + (q + y * e))
    sin = np.sqrt(np.maximum(det, 0.0) / np.maximum(dd * ee, _TINY))
    return x, y, mid, sin


def _key_joints(s, cyclic, angle_tol, curvature_tol):
    """Classes (k,) of the points of one key (END, FREE, G1, G2) and their T points (k, 3).

    A joint is G1 when its handles are collinear with co within angle_tol (and not too
    short), G2 when in addition the curvature vectors agree within curvature_tol and the
    complementary-angle point T exists: the inner-handle lines P_-2 P_-1 and P2 P1 meet in
    T = P_-1 + x (P_-1 - P_-2) = P1 + y (P1 - P2) with x = 1 / alpha > 0 and y = 1 / gamma > 0
    (see _g2_split).
    """
    joints = KeyJoints(s, cyclic, angle_tol, curvature_tol)
    return joints.classes, joints.t_point.T


def combine_classes(c0, c1, continuity):
    cls = np.minimum(c0, c1)
    if continuity == "G1":
        cls = np.where(cls == G2, G1, cls)
    return cls


def _classify(s0, s1, cyclic, continuity, angle_tol, curvature_tol):
    (c0, t0), (c1, t1) = (_key_joints(s, cyclic, angle_tol, curvature_tol) for s in (s0, s1))
    return combine_classes(c0, c1, continuity), (t0, t1)


def classify_joints(s0, s1, cyclic=False, continuity="G2", *, angle_tol=tol.g1_angle,
                    curvature_tol=tol.g2_curvature):
    """Joint classes for balancing two keys: (k,) ints END, FREE, G1 or G2.

    A joint gets G2 when it is G2 in both keys (and ``continuity == "G2"``), G1 when it is
    at least G1 in both keys, FREE (left alone) otherwise. G2 also needs a proper
    complementary-angle point T in both keys (curvature not zero, T beyond both handles);
    other G2 joints fall back to G1.
    """
    return _classify(s0, s1, cyclic, continuity, angle_tol, curvature_tol)[0]


def bezier_continuity_report(s0: Points, s1: Points | None = None, *, cyclic: bool = False,
                             continuity: str = "G2", angle_tol: float = tol.g1_angle,
                             curvature_tol: float = tol.g2_curvature) -> Report:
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
        s1 = check_second_key(s0, s1)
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


def check_second_key(s0, s1):
    """Key 1 as a Bezier spline with as many points as key 0 (``s0``, already checked)."""
    s1 = as_bezier_spline(s1, "key 1")
    if len(s0) != len(s1):
        raise MorphError(
            f"Bezier keys differ in point count ({len(s0)} vs {len(s1)}); "
            "resample them to a common count first"
        )
    return s1


# ----------------------------------------------------------------------------- blending
def snap_collinear(s, angle_tol=tol.g1_angle):
    """``s`` with co moved onto its handle line wherever the angle there is below angle_tol.

    MSI measures each edge in the frame of the two edges before it; at a G1 point
    (handle_left, co, handle_right collinear) that frame is undefined, and when the three
    are collinear only to ~1e-7 (float32 data) the frame's normal is set by rounding noise,
    which scrambles the in-betweens. Exactly collinear points take the polygon engine's
    degenerate-frame rule instead.
    """
    s = np.asarray(s, dtype=np.float64)
    return KeyJoints(s, False, angle_tol, g2=False).snapped(s)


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


def _frames_rows(rows):
    """Per-joint frame of splines as rows (..., 3, 3, k): origin co, X along the handles, Y
    toward the neighbours' handles, Z; each (..., 3, k), and the handle span (..., k)."""
    hl, co, hr = rows[..., 0, :, :], rows[..., 1, :, :], rows[..., 2, :, :]
    span = hr - hl
    length = np.maximum(_vnorm(span), _TINY)
    x = span / length[..., None, :]
    m = 0.5 * (np.roll(hr, 1, axis=-1) + np.roll(hl, -1, axis=-1)) - co
    m = m - _scale(_vdot(m, x), x)
    y = m / np.maximum(_vnorm(m), _TINY)[..., None, :]
    return co, x, y, _vcross(x, y), length


class JointBalancer:
    """G1/G2 balancing of in-betweens of K >= 2 keys (``KeyJoints`` each) for the joint
    classes ``cls``, the in-betweens given by their key weights (two keys: (1 - f, f)).

    G2: segment j runs from point j to j + 1; its handle line ends at E_s = T_j when joint j
    is G2 (else handle_right[j]) and at E_e = T_{j+1} when joint j+1 is G2 (else
    handle_left[j+1]); the inner handles sit at the ratios r, s on it (r = 0, s = 1 at a
    non-G2 end). The keys' ratios, handle lengths, T coordinates (MSI) and their own
    balancing shifts d(k) are computed here, once; an in-between combines them with its
    weights.
    """

    def __init__(self, joints, cls, method):
        self.method = method
        self.g2, self.g1 = cls == G2, cls == G1
        self.any_g2, self.any_g1 = bool(self.g2.any()), bool(self.g1.any())
        self.end_g2 = np.roll(self.g2, -1)
        touched = self.g2 | self.end_g2  # segments with a G2 end get new handles
        self.touched, self.touched_left = touched, np.roll(touched, 1)
        # the keys' ratios and own adjustments d(k) (subtracted again at every time, so
        # that balancing never moves a key)
        terms = [self._key_terms(j) for j in joints]
        self.shifts = np.stack([shift for _, shift in terms])  # (K, 3, 3, k)
        if self.any_g2:
            self.r = np.stack([r for (r, _), _ in terms])  # (K, k)
            self.s = np.stack([s for (_, s), _ in terms])
            self.t_points = np.stack([j.t_point for j in joints])  # (K, 3, k)
            if method == "msi":  # T in the key's joint frames, in handle spans
                coords = []
                for j in joints:  # loop over keys
                    o, x, y, z, length = _frames_rows(j.rows)
                    d = j.t_point - o
                    coords.append(np.stack([_vdot(d, x), _vdot(d, y), _vdot(d, z)]) / length)
                self.coords = np.stack(coords)  # (K, 3, 3, k)
        self.left = np.stack([j.left for j in joints])  # (K, k)
        self.right = np.stack([j.right for j in joints])

    def _ends(self, rows, t_point, next_hl):
        e_s = np.where(self.g2, t_point, rows[..., 2, :, :])
        e_e = np.where(self.end_g2, np.roll(t_point, -1, axis=-1), next_hl)
        return e_s, e_e

    def _key_terms(self, joints):
        """((r, s), shift) of one key: the positions r, s (k,) of its inner handles on its
        segments' handle lines and what ``_balanced`` would move (3, 3, k): the handles onto
        those lines (their offsets from them), then co by the G2 split or (19.7.11)."""
        hl, co, hr = joints.rows
        shift = np.zeros(joints.rows.shape)
        ratios = (None, None)
        hl_new, hr_new = hl, hr
        if self.any_g2:
            hl_next = joints.next_hl
            e_s, e_e = self._ends(joints.rows, joints.t_point, hl_next)
            d = e_e - e_s
            dd = np.maximum(_vdot(d, d), _TINY)
            off_r, off_s = hr - e_s, hl_next - e_s
            r = np.where(self.g2, _vdot(off_r, d) / dd, 0.0)
            s = np.where(self.end_g2, _vdot(off_s, d) / dd, 1.0)
            ratios = (r, s)
            shift[2] = np.where(self.touched, _scale(r, d) - off_r, 0.0)
            shift[0] = np.roll(np.where(self.touched, _scale(s, d) - off_s, 0.0), 1, axis=-1)
            hl_new, hr_new = hl + shift[0], hr + shift[2]
            q = _g2_split(r, s)
            shift[1] = np.where(self.g2, hl_new + _scale(q, hr_new - hl_new) - co, 0.0)
        if self.any_g1:
            beta = joints.right / np.maximum(joints.left, _TINY)
            p0 = (_scale(beta, hl_new) + hr_new) / (1.0 + beta)  # (19.7.11)
            shift[1] = np.where(self.g1, p0 - co, shift[1])
        return ratios, shift

    def _balanced(self, rows, t_point, r, s, beta):
        """Balanced splines (..., 3, 3, k) from plain ones, given T, the ratios and beta1."""
        out = rows.copy()
        if self.any_g2:
            next_hl = np.roll(rows[..., 0, :, :], -1, axis=-1)
            e_s, e_e = self._ends(rows, t_point, next_hl)
            d = e_e - e_s
            out[..., 2, :, :] = np.where(self.touched, e_s + _scale(r, d), rows[..., 2, :, :])
            hl_new = np.roll(e_s + _scale(s, d), 1, axis=-1)
            out[..., 0, :, :] = np.where(self.touched_left, hl_new, rows[..., 0, :, :])
            q = _g2_split(r, s)
            hl, hr = out[..., 0, :, :], out[..., 2, :, :]
            out[..., 1, :, :] = np.where(self.g2, hl + _scale(q, hr - hl), rows[..., 1, :, :])
        if self.any_g1:
            # (19.7.9) with (19.7.12), m = m_bar = 3: beta1 = ratio of blended handle lengths.
            hl, hr = out[..., 0, :, :], out[..., 2, :, :]
            p0 = (_scale(beta, hl) + hr) / (1.0 + beta)[..., None, :]  # (19.7.11)
            out[..., 1, :, :] = np.where(self.g1, p0, out[..., 1, :, :])
        return out

    def at(self, plain_rows, weights):
        """Balanced in-betweens (n, 3, 3, k) of the plain blends (n, 3, 3, k) whose key
        weights are ``weights`` (n, K)."""
        W = np.asarray(weights, dtype=np.float64)
        t_point = r = s = beta = None
        if self.any_g2:
            if self.method == "linear":
                t_point = np.einsum("tk,kij->tij", W, self.t_points)
            else:  # MSI: T in a frame carried by the blended polygon, so T turns with the shape
                coords = np.einsum("tk,kij->tij", W, self.coords)
                o, x, y, z, length = _frames_rows(plain_rows)
                coords = coords * length[:, None, :]
                t_point = (o + _scale(coords[:, 0], x) + _scale(coords[:, 1], y)
                           + _scale(coords[:, 2], z))
            r, s = (np.einsum("tk,k...->t...", W, v) for v in (self.r, self.s))
        if self.any_g1:
            beta = (np.einsum("tk,k...->t...", W, self.right)
                    / np.maximum(np.einsum("tk,k...->t...", W, self.left), _TINY))
        out = self._balanced(plain_rows, t_point, r, s, beta)
        # Balancing adds d(t) - sum_k W_k d(k), d = balanced - plain, with the d(k) taken on
        # the keys: nothing is added at the keys.
        out -= np.einsum("tk,kabc->tabc", W, self.shifts)
        return out
