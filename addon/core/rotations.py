"""Batched rotations for the mesh closure: quaternion slerp on a chosen branch, matrices and
quaternions on contiguous component rows, the rotation log and exp, and the nearest rotation
to a first-two-rows estimate or a covariance (numpy only).

They run for every triangle or every pair of adjacent triangles at every in-between, so they
work on component rows and closed forms rather than per-matrix calls; ``frames`` holds the
general quaternion and frame conventions they follow.
"""

import numpy as np

from . import anchor
from . import frames as fr


def slerp_near(q0, q1, way, f):
    """Slerps (m, 4) from q0 to q1 at f the way round whose relative turn q0^-1 q1 is the
    branch nearer ``way`` (m, 4), a turn in the same coordinates (the keys' own): longer
    than half a turn where the in-between's fits have passed it; ``anchor.shorter_turn``
    where both branches are as near (the relative turn half a turn from ``way``).
    Exact at f = 0, q1 (up to sign and rounding) at f = 1."""
    q0 = fr.unit(q0)
    rel = fr.quat_mul(fr.quat_conj(q0), fr.unit(q1))
    near = np.einsum("mi,mi->m", rel, way)
    tie = np.abs(near) <= anchor.HALF_TURN_COS
    rel = np.where((near < 0.0)[:, None], -rel, rel)
    if tie.any():
        rel[tie] = anchor.shorter_turn(rel[tie])
    vec_len = fr.row_norm(rel[:, 1:])
    half = np.arctan2(vec_len, rel[:, 0])
    axis = rel[:, 1:] / np.where(vec_len > 0.0, vec_len, 1.0)[:, None]
    step = np.concatenate([np.cos(f * half)[:, None], np.sin(f * half)[:, None] * axis], axis=1)
    return fr.unit(fr.quat_mul(q0, step))


def unit_quat_to_matrix(q):
    """Rotation matrices (P, 3, 3) of quaternions (P, 4) (w, x, y, z), renormalized.

    As ``frames.matrix_from_quat``, computed on contiguous component rows (it runs for every
    pair of adjacent triangles at every in-between).
    """
    q = np.asarray(q, dtype=np.float64)
    m = rotation_rows(np.ascontiguousarray(q.T)).reshape(9, -1)
    return np.ascontiguousarray(m.T).reshape(-1, 3, 3)


def rotation_rows(q):
    """Rotation matrices of quaternions given as component rows q (4, T) (w, x, y, z;
    renormalized), as entry rows (3, 3, T): ``out[a, b, t]`` is entry (a, b) of rotation t.
    ``out[:2]`` are then the first two rows of every matrix, contiguous: the vectors of the
    frame solve's component-major layout."""
    w, x, y, z = q / np.sqrt(np.einsum("it,it->t", q, q))
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.empty((3, 3, q.shape[1]))
    m[0, 0], m[0, 1], m[0, 2] = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    m[1, 0], m[1, 1], m[1, 2] = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    m[2, 0], m[2, 1], m[2, 2] = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    return m


def quat_rows_from_matrix(m):
    """Quaternions (4, P) (component rows w, x, y, z; unit, sign free) of rotations
    m (P, 3, 3): Shepperd's method as ``frames.quat_from_matrix`` (per matrix the formula of
    the largest pivot, accurate at every angle), on contiguous component rows."""
    return quat_rows_from_entries(np.ascontiguousarray(m.reshape(-1, 9).T))


def quat_rows_from_entries(entries):
    """``quat_rows_from_matrix`` of rotations given as entry rows (9, P) (row-major entries
    m00, m01, ..., m22 of each matrix)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = entries
    pivots = np.stack([1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22,
                       1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22])
    best = np.argmax(pivots, axis=0)
    a, b, c = m21 - m12, m02 - m20, m10 - m01
    d, e, g = m01 + m10, m02 + m20, m12 + m21
    q = np.stack([np.choose(best, (pivots[0], a, b, c)), np.choose(best, (a, pivots[1], d, e)),
                  np.choose(best, (b, d, pivots[2], g)), np.choose(best, (c, e, g, pivots[3]))])
    q /= np.sqrt(np.einsum("ip,ip->p", q, q))
    return q


def quat_conj_rows(q):
    """Conjugates (4, k) of quaternions given as component rows (4, k)."""
    out = -q
    out[0] = q[0]
    return out


def quat_mul_rows(a, b):
    """Hamilton products a * b of quaternions given as component rows (4, k)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def rotations_from_two_rows(rows):
    """Nearest rotations (T, 3, 3) to first-two-rows estimates rows (T, 2, 3).

    The two rows are replaced by their polar factor (the nearest orthonormal pair,
    M (M^T M)^-1/2 with a closed-form 2 x 2 inverse square root), the third row is their
    cross product. Degenerate estimates (rank < 2) fall back to the identity.
    """
    out = rotation_rows_from_two_rows(np.transpose(rows, (1, 2, 0)))
    return np.ascontiguousarray(np.moveaxis(out, 2, 0))


def rotation_rows_from_two_rows(x):
    """``rotations_from_two_rows`` in the frame solve's component-major layout: estimates
    x (2, 3, T), ``x[a, i, t]`` entry (a, i) of estimate t, to rotations as entry rows
    (3, 3, T) (``rotation_rows``' layout), elementwise on contiguous rows."""
    r0, r1 = x[0], x[1]
    a = np.einsum("it,it->t", r0, r0)
    b = np.einsum("it,it->t", r0, r1)
    c = np.einsum("it,it->t", r1, r1)
    det = a * c - b * b
    ok = det > 1e-24 * np.maximum(a * c, 1e-300)
    sdet = np.sqrt(np.where(ok, det, 1.0))
    # sqrt(S) = (S + sqrt(det) I) / sqrt(tr S + 2 sqrt(det)) for S = [[a, b], [b, c]]
    tau = np.sqrt(np.where(ok, a + c + 2.0 * sdet, 1.0))
    sa, sb, sc = (a + sdet) / tau, b / tau, (c + sdet) / tau
    sdet_root = sa * sc - sb * sb  # det of sqrt(S)
    ia, ib, ic = sc / sdet_root, -sb / sdet_root, sa / sdet_root  # S^-1/2
    out = np.empty((3,) + x.shape[1:])
    q0, q1 = out[0], out[1]
    np.multiply(ia, r0, out=q0)
    q0 += ib * r1
    np.multiply(ib, r0, out=q1)
    q1 += ic * r1
    out[2, 0] = q0[1] * q1[2] - q0[2] * q1[1]
    out[2, 1] = q0[2] * q1[0] - q0[0] * q1[2]
    out[2, 2] = q0[0] * q1[1] - q0[1] * q1[0]
    if not ok.all():
        out[:, :, ~ok] = np.eye(3)[:, :, None]
    return out


def rz(c, s):
    """Rotations (..., 3, 3) about the z axis by the angles with cosines c and sines s."""
    out = np.zeros(np.shape(c) + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


def wrap_angle(angle):
    """Angles wrapped to [-pi, pi)."""
    return np.mod(angle + np.pi, 2.0 * np.pi) - np.pi


def rotation_log_rows(q):
    """Rotation vectors (3, k) (axis times angle in [0, pi]) of quaternions given as
    component rows q (4, k) (unit, sign free): the vector part, turned to the half with
    w >= 0, scaled by angle / |vector part|, which is accurate from zero to half a turn
    (unlike the skew part and trace of the matrix, which lose the axis near half a turn).
    Half a turn either way (|w| at most ``anchor.HALF_TURN_COS``) is the way
    ``anchor.shorter_turn`` takes: a property of the rotation, not of w's rounding, which a
    rigid motion of the keys changes."""
    vec_norm = np.sqrt(np.einsum("it,it->t", q[1:], q[1:]))
    half = np.arctan2(vec_norm, np.abs(q[0]))
    scale = 2.0 * half / np.where(vec_norm > 0, vec_norm, 1.0)  # 0 where the turn is
    flip = q[0] < 0
    tie = np.flatnonzero(np.abs(q[0]) <= anchor.HALF_TURN_COS)
    if tie.size:
        vec = q[1:, tie]
        first = np.argmax(np.abs(vec) > anchor.HALF_TURN_COS, axis=0)
        flip[tie] = vec[first, np.arange(tie.size)] < 0
    return q[1:] * np.where(flip, -scale, scale)


def quat_rows_exp(u):
    """Unit quaternions (4, k) (component rows) of rotation vectors u (3, k)."""
    angle = np.sqrt(np.einsum("it,it->t", u, u))
    s = np.sin(0.5 * angle) / np.where(angle > 0, angle, 1.0)
    return np.concatenate([np.cos(0.5 * angle)[None], u * s], axis=0)


def proper_polar(cov):
    """Rotations (m, 3, 3) R maximizing tr(R^T sum dst src^T) for covariances
    cov = sum src dst^T (m, 3, 3): the Kabsch solution, reflections excluded."""
    u, _, vt = np.linalg.svd(cov)
    v, ut = np.swapaxes(vt, 1, 2), np.swapaxes(u, 1, 2)
    d = np.sign(np.linalg.det(v @ ut))
    corr = np.ones((cov.shape[0], 3))
    corr[:, 2] = np.where(d == 0, 1.0, d)
    return v @ (corr[:, :, None] * ut)
