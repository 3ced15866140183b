"""Key sequences: the time line of K >= 2 keys and the weights that combine their codes.

Every K-key engine (``polyline_keys``, ``mesh_keys``) works in three steps: encode each key
once into its intrinsic code (lengths, angles, relative rotations), combine the codes with
weights for time t, decode. This module holds the middle step, which knows nothing about
shapes: where t falls among the key times, the weights of the keys there, angle unwrapping
along the key sequence, combined lengths kept positive, and a C1 spline of rotations.

Interpolation (``INTERPOLATIONS``), for key times t_0 < .. < t_{K-1}:

``"linear"``   piecewise: in segment [t_i, t_{i+1}] the weights are (1 - f, f) of keys i and
               i + 1 with f = blend(u), u the position in the segment. Two keys give exactly
               the two-key blend.
``"smooth"``   a C1 cubic Hermite curve through the keys (Catmull-Rom): the tangent at an
               interior key is the slope of the parabola through it and its two neighbours
               (correct for uneven times). End keys of an open sequence take the chord's
               slope, so two keys give the straight blend and the curve does not overshoot
               past an end key. Keys are met exactly.
``"bspline"``  the cubic B-spline with a knot at every key time and the codes as control
               points: C2, approximating (interior keys are not met; the curve passes near
               them, smoothing out jitter between poses). An open sequence is ended by
               mirrored knots and control points, so it starts at the first key and ends at
               the last, with zero curvature there.

``cyclic=True``: the last key runs back into the first (a walk cycle), one period being 1:
key times in [0, 1) (default k / K), the closing segment from t_{K-1} to t_0 + 1, and t taken
modulo 1. Open sequences default to k / (K - 1); t before the first key gives the first key,
after the last key the last one.

``blend`` (the f of the two-key engines) reshapes u inside every segment. For "smooth" and
"bspline" that keeps C1 at the keys only for functions with equal slopes at both ends
(linear, smoothstep, the ease-in-out family, which all stop at each key); the default is
"linear".
"""

import numbers

import numpy as np

from . import anchor as anc
from . import frames as fr
from .blend_functions import blend_function, check_times
from .errors import MorphError
from .marching import shortest_angle

INTERPOLATIONS = ("linear", "smooth", "bspline")


def check_interpolation(interpolation):
    """The interpolation name; MorphError naming the argument for an unknown one."""
    if interpolation not in INTERPOLATIONS:
        raise MorphError(f"interpolation: unknown value {interpolation!r}; use one of "
                         f"{', '.join(INTERPOLATIONS)}")
    return interpolation


def check_key_count(count, what="keys"):
    if count < 2:
        raise MorphError(f"{what}: at least 2 keys are needed, got {count}")


def wrap(angle):
    """Angles wrapped to (-pi, pi]."""
    a = np.mod(np.asarray(angle, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(a == -np.pi, np.pi, a)


def _wrapped_difference(a0, a1):
    return wrap(a1 - a0)


def unwrap_sequence(angles, cyclic=False, half_turns=False):
    """Angles (K, ...) of K keys made continuous along the sequence: each key's angle moves
    by a multiple of 2 pi to lie within pi of the previous key's (the shorter arc between
    consecutive keys). ``half_turns``: where two keys are half a turn apart, both arcs as
    short and rounding would pick one, take ``marching.shortest_angle``'s rule, as the
    two-key polyline engine does (a polyline step that folds back in one key and goes
    straight on in the next). Returns (unwrapped (K, ...), period_offset (...)): for a
    cyclic sequence the multiple of 2 pi by which key 0 comes back after the closing
    segment (zero for an open one)."""
    step = shortest_angle if half_turns else _wrapped_difference
    a = np.asarray(angles, dtype=np.float64)
    out = np.empty_like(a)
    out[0] = a[0]
    for k in range(1, a.shape[0]):  # loop over keys
        out[k] = out[k - 1] + step(out[k - 1], a[k])
    if not cyclic:
        return out, np.zeros(a.shape[1:])
    back = out[-1] + step(out[-1], a[0])
    return out, back - a[0]


class KeyTimeline:
    """Where t falls among K key times and the weights of the keys there.

    Parameters
    ----------
    count : number of keys K (>= 2).
    times : (K,) increasing key times in [0, 1] (cyclic: [0, 1) spanning less than one
        period); None spaces them evenly.
    interpolation : one of ``INTERPOLATIONS``.
    cyclic : bool, the last key runs back into the first.
    blend : the blend function inside each segment (``blend_functions.blend_function``).

    Raises MorphError naming ``times``, ``interpolation``, ``cyclic`` or ``keys``.
    """

    def __init__(self, count, times=None, interpolation="smooth", cyclic=False,
                 blend="linear"):
        check_key_count(count)
        self.count = int(count)
        self.interpolation = check_interpolation(interpolation)
        if not isinstance(cyclic, (bool, np.bool_)):
            raise MorphError(f"cyclic must be True or False, got {cyclic!r}")
        self.cyclic = bool(cyclic)
        self.f_of_u = blend_function(blend)
        self.times = self._check_times(times)
        k = self.count
        self.segments = k if self.cyclic else k - 1
        # times of the extended index range -2 .. K + 2 (a cyclic one's next periods, an open
        # one's mirror images): the stencils and knots near the ends look them up
        self._ext_lo = -3
        self._ext_times = np.array([self._ext_time(j) for j in range(-3, k + 4)])

    def _check_times(self, times):
        k = self.count
        if times is None:
            return np.arange(k) / (k if self.cyclic else k - 1)
        try:
            arr = np.asarray(times, dtype=np.float64)
        except (TypeError, ValueError):
            raise MorphError(f"times must be numbers, got {times!r}") from None
        if arr.shape != (k,):
            raise MorphError(f"times must hold one time per key ({k}), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise MorphError("times must be finite")
        steps = np.diff(arr)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise MorphError(f"times must be increasing: key {i + 1} at {arr[i + 1]:.6g} "
                             f"is not after key {i} at {arr[i]:.6g}")
        if arr[0] < 0.0 or arr[-1] > 1.0:
            raise MorphError(f"times must lie in [0, 1], got {arr[0]:.6g} .. {arr[-1]:.6g}")
        if self.cyclic and arr[-1] - arr[0] >= 1.0:
            raise MorphError("times of a cyclic sequence must span less than one period "
                             f"(1): the last key at {arr[-1]:.6g} meets the first again at "
                             f"{arr[0] + 1.0:.6g}")
        return arr

    def _ext_time(self, j):
        t, k = self.times, self.count
        if self.cyclic:
            return t[j % k] + (j // k)
        if j < 0:
            return 2.0 * t[0] - self._ext_time(-j)
        if j > k - 1:
            return 2.0 * t[-1] - self._ext_time(2 * (k - 1) - j)
        return t[j]

    def ext_time(self, j):
        """Times (array) of extended key indices j (array)."""
        return self._ext_times[np.asarray(j) - self._ext_lo]

    # -- where t falls ----------------------------------------------------------------------

    def locate(self, t):
        """(segment (T,) int, u (T,) in [0, 1]) of times t (T,): key i at u = 0 of segment i;
        the last key of an open sequence at u = 1 of the last segment."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(t)):
            raise MorphError("t must be finite")
        times = self.times
        if self.cyclic:
            t = times[0] + np.mod(t - times[0], 1.0)
            bounds = np.r_[times, times[0] + 1.0]
        else:
            t = np.clip(t, times[0], times[-1])
            bounds = times
        seg = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, self.segments - 1)
        lo, hi = bounds[seg], bounds[seg + 1]
        u = np.clip((t - lo) / (hi - lo), 0.0, 1.0)
        return seg, u

    def weights(self, t):
        """Key weights at times t: (W (T, K), omega (T,), segment (T,), u (T,), f (T,)).

        The combined code is ``W @ codes + omega * period_offset`` (``unwrap_sequence``:
        omega counts how many periods the weighted keys lie ahead, for angles of a cyclic
        sequence). f is blend(u), the linear weight of the segment's second key.
        """
        seg, u = self.locate(t)
        f = np.asarray(self.f_of_u(u), dtype=np.float64).reshape(-1)
        T, k = seg.size, self.count
        if self.interpolation == "linear":
            # a segment's two keys are distinct columns (never mirrored): set, not summed
            rows, nxt = np.arange(T), seg + 1
            W = np.zeros((T, k))
            W[rows, seg] = 1.0 - f
            W[rows, nxt % k] = f
            omega = f * (nxt // k) if self.cyclic else np.zeros(T)
            return W, omega, seg, u, f
        if self.interpolation == "smooth":
            ext, w = self._hermite(seg, f)
        else:
            ext, w = self._bspline(seg, f)
        W = np.zeros((T, k))
        omega = np.zeros(T)
        rows = np.repeat(np.arange(T), ext.shape[1])
        if self.cyclic:
            np.add.at(W, (rows, (ext % k).reshape(-1)), w.reshape(-1))
            omega = np.sum(w * (ext // k), axis=1)
        else:
            # mirrored control points of the open ends: c_-1 = 2 c_0 - c_1, c_K likewise
            idx, wt = ext.reshape(-1), w.reshape(-1)
            low, high = idx < 0, idx > k - 1
            mirror = np.where(low, -idx, np.where(high, 2 * (k - 1) - idx, idx))
            end = np.where(low, 0, k - 1)
            inside = ~(low | high)
            np.add.at(W, (rows[inside], idx[inside]), wt[inside])
            out = ~inside
            np.add.at(W, (rows[out], end[out]), 2.0 * wt[out])
            np.add.at(W, (rows[out], mirror[out]), -wt[out])
        return W, omega, seg, u, f

    def stencil_weights(self, seg, f):
        """"smooth" weights (T, 4) of the extended keys seg - 1 .. seg + 2 at blend values f
        (T,) of segments seg (T,), position by position: ``weights`` sums them per key, which
        for a cycle of fewer than four keys adds two positions into one key."""
        return self._hermite(np.asarray(seg), np.asarray(f, dtype=np.float64))[1]

    def _tangent_stencil(self, key):
        """Coefficients (T, 3) on extended keys (key - 1, key, key + 1) of the tangent at
        ``key`` (T,): the slope of the parabola through the three (open ends: the chord)."""
        t_prev, t_key, t_next = (self.ext_time(key + d) for d in (-1, 0, 1))
        h0, h1 = t_key - t_prev, t_next - t_key
        a = -h1 / (h0 * (h0 + h1))
        c = h0 / (h1 * (h0 + h1))
        st = np.stack([a, -(a + c), c], axis=1)
        if not self.cyclic:
            first, last = key == 0, key == self.count - 1
            st[first] = np.stack([np.zeros(first.sum()), -1.0 / h1[first], 1.0 / h1[first]], 1)
            st[last] = np.stack([-1.0 / h0[last], 1.0 / h0[last], np.zeros(last.sum())], 1)
        return st

    def _hermite(self, seg, u):
        """Catmull-Rom weights on extended keys (seg - 1 .. seg + 2)."""
        h = self.ext_time(seg + 1) - self.ext_time(seg)
        u2, u3 = u * u, u * u * u
        h00 = 2 * u3 - 3 * u2 + 1
        h10 = (u3 - 2 * u2 + u) * h
        h01 = -2 * u3 + 3 * u2
        h11 = (u3 - u2) * h
        m0, m1 = self._tangent_stencil(seg), self._tangent_stencil(seg + 1)
        w = np.empty((seg.size, 4))
        w[:, 0] = h10 * m0[:, 0]
        w[:, 1] = h00 + h10 * m0[:, 1] + h11 * m1[:, 0]
        w[:, 2] = h01 + h10 * m0[:, 2] + h11 * m1[:, 1]
        w[:, 3] = h11 * m1[:, 2]
        # at the keys exactly one weight (no rounding of the others into the key's code)
        w[u == 0.0] = (0.0, 1.0, 0.0, 0.0)
        w[u == 1.0] = (0.0, 0.0, 1.0, 0.0)
        ext = seg[:, None] + np.arange(-1, 3)
        return ext, w

    def _bspline(self, seg, u):
        """Cubic B-spline basis (Cox-de Boor, knots at the key times) on control points
        (seg - 1 .. seg + 2)."""
        knots = self.ext_time(seg[:, None] + np.arange(-2, 4))  # t_{i-2} .. t_{i+3}
        x = knots[:, 2] + u * (knots[:, 3] - knots[:, 2])
        # Piegl-Tiller BasisFuns for span [t_i, t_{i+1}], degree 3
        n = np.zeros((seg.size, 4))
        n[:, 0] = 1.0
        left = np.zeros((seg.size, 4))
        right = np.zeros((seg.size, 4))
        for j in range(1, 4):  # degrees
            left[:, j] = x - knots[:, 3 - j]
            right[:, j] = knots[:, 2 + j] - x
            saved = np.zeros(seg.size)
            for r in range(j):
                temp = n[:, r] / (right[:, r + 1] + left[:, j - r])
                n[:, r] = saved + right[:, r + 1] * temp
                saved = left[:, j - r] * temp
            n[:, j] = saved
        ext = seg[:, None] + np.arange(-1, 3)
        return ext, n


# --- lengths -------------------------------------------------------------------------------

#: A combined length is bent up below this fraction of the shortest length the keys give it
#: (``positive_lengths``); the fraction the bounded polygon closure lets an edge shrink to
#: (``polygon.CLOSURE_SHRINK``).
LENGTH_KNEE = 0.5


def positive_lengths(lengths, knee):
    """Lengths combined with weights (..., any shape), kept positive: unchanged at or above
    ``knee`` (broadcast against them, >= 0); below it bent up towards knee / 2 (reached only
    far below zero): knee (1 + exp(2 (x / knee - 1))) / 2, whose value and slope at the
    knee are the length's own (C1), so a C1 code stays C1. Where the knee is zero they are
    clipped at zero.

    "smooth" and open "bspline" weights reach below zero and above one, so a side that is
    short in one key and long in its neighbours can come out negative; clipped to zero it
    has no direction, and a decoder that turns a neighbour about it would take the turn
    from rounding, which a rigid motion of the keys changes. A knee of ``LENGTH_KNEE``
    times the shortest of the keys' own lengths (one for all times, so the code stays
    continuous wherever the weights are) leaves every key's length, and all others above
    it, as they were."""
    x = np.asarray(lengths, dtype=np.float64)
    knee = np.broadcast_to(np.asarray(knee, dtype=np.float64), x.shape)
    bent = x < knee
    if not bent.any():
        return x
    safe = np.where(knee > 0.0, knee, 1.0)
    soft = 0.5 * knee * (1.0 + np.exp(2.0 * (np.minimum(x, knee) / safe - 1.0)))
    return np.where(bent, soft, np.maximum(x, 0.0))


# --- rotations -----------------------------------------------------------------------------


def quat_log(q):
    """Rotation vectors (..., 3) of unit quaternions (..., 4) (angle times axis, |angle| <= pi)."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = fr.row_norm(v)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    scale = np.where(s > 1e-300, angle / np.where(s > 1e-300, s, 1.0), 2.0)
    return v * scale[..., None]


def quat_exp(r):
    """Unit quaternions (..., 4) of rotation vectors (..., 3)."""
    r = np.asarray(r, dtype=np.float64)
    angle = fr.row_norm(r)
    half = 0.5 * angle
    # sin(half) / angle, well defined at 0 (np.sinc(x) = sin(pi x) / (pi x))
    k = 0.5 * np.sinc(half / np.pi)
    return np.concatenate([np.cos(half)[..., None], r * k[..., None]], axis=-1)


def _smoothstep(u):
    return u * u * (3.0 - 2.0 * u)


def blend_rotations(quats, W, seg, u, count, cyclic):
    """Rotations (T, 4) combining key rotations with weights, C1 wherever the weights are.

    ``quats``: (K, 4) key rotations or (T, K, 4) (rotations that change with t, such as the
    fits of a shape onto each key). In segment i the weighted mean of the rotations is taken
    in the tangent space at key i (A_i = Q_i exp(sum_j W_j log(Q_i^-1 Q_j))) and at key i + 1
    (A_{i+1}), and the two are slerped by smoothstep(u): at a key the result and its angular
    velocity are those of the chart at that key, which both segments meeting there use, so
    the rotation is C1 (the log map's distortion away from a chart's centre would otherwise
    break C1). With one-hot weights (at a key) it is that key's rotation; with linear weights
    it is the slerp of the segment's keys.
    """
    T = W.shape[0]
    q = _signs_along_keys(np.asarray(quats, dtype=np.float64))
    q = np.broadcast_to(q, (T,) + q.shape[-2:])
    rows = np.arange(T)
    nxt = (seg + 1) % count if cyclic else seg + 1

    def chart(base):
        qb = q[rows, base]  # (T, 4)
        rel = fr.quat_mul(fr.quat_conj(qb)[:, None, :], q)  # (T, K, 4)
        # a key half a turn from the chart's key keeps the way the key sequence gave it
        # (quat_log would take the sign of a w of rounding size): charts at both ends of
        # a segment then see one path between its keys, and it moves with the keys
        w = rel[..., 0]
        rel[..., 0] = np.where(np.abs(w) <= anc.HALF_TURN_COS, np.abs(w), w)
        mean = np.einsum("tk,tki->ti", W, quat_log(rel))
        return fr.quat_mul(qb, quat_exp(mean))

    a, b = chart(seg), chart(nxt)
    return fr.quat_slerp(a, b, _smoothstep(u))


def _signs_along_keys(q):
    """Key rotations (..., K, 4) with each quaternion's sign taken so that it is the shorter
    way on from the previous key's (half-turn ties by ``anchor.shorter_turn`` of the
    relative rotation, a property of the keys' shapes): the key sequence's path, the same
    in any placement of the keys. Only signs change (exactly)."""
    q = np.array(q, dtype=np.float64, copy=True)
    for k in range(1, q.shape[-2]):  # loop over keys
        rel = fr.quat_mul(fr.quat_conj(q[..., k - 1, :]), q[..., k, :])
        way = anc.shorter_turn(rel)
        flip = np.einsum("...i,...i->...", way, rel) < 0.0
        q[..., k, :] = np.where(flip[..., None], -q[..., k, :], q[..., k, :])
    return q


def check_keys_sequence(keys, what="keys"):
    """A list of K >= 2 arrays of one shape (float64); MorphError naming the bad key."""
    if isinstance(keys, np.ndarray) and keys.ndim >= 2:
        keys = list(keys)
    try:
        items = list(keys)
    except TypeError:
        raise MorphError(f"{what} must be a sequence of arrays, got {type(keys).__name__}") \
            from None
    check_key_count(len(items), what)
    out = []
    for i, key in enumerate(items):
        raw = np.asarray(key)
        if raw.dtype.kind not in "iuf":
            raise MorphError(f"{what}: key {i} must hold real numbers, got dtype {raw.dtype}")
        arr = raw.astype(np.float64)
        if out and arr.shape != out[0].shape:
            raise MorphError(f"{what}: key {i} has shape {arr.shape}, key 0 has "
                             f"{out[0].shape}; all keys must have the same shape")
        if not np.all(np.isfinite(arr)):
            raise MorphError(f"{what}: key {i} has a non-finite coordinate")
        out.append(arr)
    return out


def as_times_array(t):
    """(times (T,), scalar?) of t; MorphError naming t for more than one dimension and for
    anything but real numbers (strings, complex, None), as the two-key engines
    (``blend_functions.check_times``)."""
    return check_times(t, "through K keys")


def is_real(x):
    return isinstance(x, numbers.Real) and not isinstance(x, bool)
