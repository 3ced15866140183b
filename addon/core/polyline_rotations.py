"""The step rotations of polyline codes: Q(s) from (theta, phi), frames, prefix products.

A chain's frames obey F_{k+1} = F_k Q(s_k) (``polygon``'s module docstring has the whole
story); this module builds the Q(s_k) (osculating or transported frames, degenerate steps,
reversals) and the world frames of a chain, with no Python loop over points; the products
along a chain are ``frames``' prefix scan.
"""

from __future__ import annotations

import numpy as np

from . import frames as fr
from .tolerances import tol

#: |sin| of the turn below which a frame counts as degenerate (see the module docstring).
#: Encode measures a step's small turn as F^T (d_k - X_k), against the exact previous edge,
#: so even turns just above this stay exact in the round trip.
FRAME_SIN = tol.collinear_sin

#: Frame conventions of the 3-D code: "osculating" is definition 19.3.1 (Z = normal of the
#: last two edges); "transport" carries the frame along by the minimal rotation from each
#: edge to the next (a rotation-minimizing, Bishop frame: no twist, no flip at inflections).
FRAME_KINDS = ("osculating", "transport")

_QUAT_ONE = np.array([1.0, 0.0, 0.0, 0.0])
_QUAT_HALF_TURN_Z = np.array([0.0, 0.0, 0.0, 1.0])


# --- the step rotations Q(s) --------------------------------------------------------------


def step_quaternions(theta, phi, twist=None, frame="osculating"):
    """Quaternions of the relative rotations Q(s) with F_{k+1} = F_k Q(s_k), batched.

    s = (cos phi cos theta, cos phi sin theta, sin phi). Regular steps: Q = R_x(beta) R_z(gamma)
    with gamma the angle from e1 to s and beta = atan2(s_z, s_y), i.e. columns
    [s, n x s, n], n = unit(e1 x s). Degenerate steps (|e1 x s| <= FRAME_SIN): the minimal
    rotation taking e1 (or -e1 after a half turn about Z, for a reversal) onto s, then the
    twist about X. With ``frame="transport"`` every step is the minimal rotation and only a
    reversal (s ~ -e1) is degenerate. Returns (q (..., 4), degenerate (...) bool).
    """
    q, degenerate = step_rotation_pairs(theta, phi, twist, frame)
    return fr.quat_from_pairs(q), degenerate


def step_vectors(theta, phi, frame):
    """s = (cos phi cos theta, cos phi sin theta, sin phi), |e1 x s| and the degeneracy
    decision: the one function encode and decode both decide by."""
    theta = np.asarray(theta, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    cp = np.cos(phi)
    sx, sy, sz = cp * np.cos(theta), cp * np.sin(theta), np.sin(phi)
    sin_turn = fr.hypot_unit(sy, sz)
    degenerate = sin_turn <= FRAME_SIN
    if frame == "transport":
        degenerate &= sx < 0.0
    return sx, sy, sz, sin_turn, degenerate


def step_rotation_pairs(theta, phi, twist=None, frame="osculating", out=None):
    """(q, degenerate): step_quaternions with q as complex pairs (2, ...): the quaternion
    w + x i + y j + z k is (w + x i) + (y + z i) j, so products need four complex products
    (``frames.quat_mul_pairs``). ``out``: a complex (2, ...) array to write q into."""
    sx, sy, sz, sin_turn, degenerate = step_vectors(theta, phi, frame)
    q = np.empty((2,) + sx.shape, dtype=np.complex128) if out is None else out
    if frame == "transport":
        # minimal rotation e1 -> s: (1 + sx, 0, -sz, sy) / sqrt(2 (1 + sx)); 1 + sx taken as
        # sin^2 / (1 - sx) for backward steps, where 1 + sx would cancel
        with np.errstate(divide="ignore", invalid="ignore"):
            one_plus = np.where(sx >= 0.0, 1.0 + sx, sin_turn * sin_turn / (1.0 - sx))
            scale = 1.0 / np.sqrt(2.0 * one_plus)
        q[0].real = one_plus * scale
        q[0].imag = 0.0
        np.multiply(sz, scale, out=q[1].real)
        np.negative(q[1].real, out=q[1].real)
        np.multiply(sy, scale, out=q[1].imag)
    else:
        half_beta = 0.5 * np.arctan2(sz, sy)
        half_gamma = 0.5 * np.arctan2(sin_turn, sx)
        cb, sb = np.cos(half_beta), np.sin(half_beta)
        cg, sg = np.cos(half_gamma), np.sin(half_gamma)
        q[0].real = cb * cg
        q[0].imag = sb * cg
        q[1].real = -sb * sg
        q[1].imag = cb * sg
    if degenerate.any():
        # [R_z(pi) if reversal] * minimal(e1 -> u) * R_x(twist), only where needed
        tw = np.zeros(degenerate.sum()) if twist is None else np.broadcast_to(
            np.asarray(twist, dtype=np.float64), sx.shape)[degenerate]
        dx, dy, dz = sx[degenerate], sy[degenerate], sz[degenerate]
        flip = dx < 0.0
        ux = np.where(flip, -dx, dx)
        uy = np.where(flip, -dy, dy)
        minimal = fr.unit(np.stack([1.0 + ux, np.zeros_like(ux), -dz, uy], axis=-1))
        twist_q = np.stack([np.cos(0.5 * tw), np.sin(0.5 * tw),
                            np.zeros_like(tw), np.zeros_like(tw)], axis=-1)
        deg_q = fr.quat_mul(minimal, twist_q)
        deg_q = np.where(flip[:, None], fr.quat_mul(_QUAT_HALF_TURN_Z, deg_q), deg_q)
        q[0][degenerate] = deg_q[:, 0] + 1j * deg_q[:, 1]
        q[1][degenerate] = deg_q[:, 2] + 1j * deg_q[:, 3]
    return q, degenerate


def _min_rotation_quat(a, b):
    """Quaternion of the minimal rotation taking unit a onto unit b (a . b > -1).

    (1 + a.b, a x b) / sqrt(2 (1 + a.b)); 1 + a.b is taken as |a x b|^2 / (1 - a.b) when
    a.b < 0, so nearly opposite vectors lose no precision.
    """
    dot = np.einsum("...i,...i->...", a, b)
    axis = fr.cross3(a, b)
    sin2 = np.einsum("...i,...i->...", axis, axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(dot >= 0.0, 1.0 + dot, sin2 / (1.0 - dot))
        scale = 1.0 / np.sqrt(2.0 * w)
    q = np.empty(dot.shape + (4,))
    q[..., 0] = w * scale
    q[..., 1:] = axis * scale[..., None]
    return q


def _z_axis_of_quat(q):
    """Third column of the rotation matrix of unit quaternions (..., 4)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)


def frame_matrix(x, z):
    # z must be perpendicular to x to rounding: a normal of two nearly parallel edges is not
    z = fr.unit(z - np.sum(z * x, axis=-1, keepdims=True) * x)
    y = fr.cross3(z, x)
    return np.stack([x, y, z], axis=-1)


def frames_3d(d, degenerate, twist, z0):
    """Osculating world frames F_2 .. F_{m+1} (m, 3, 3) of unit directions d (m, 3).

    Regular steps take the frame of definition 19.3.1 directly from the directions; a run
    of degenerate steps continues from the last regular frame by the same rotations the
    decoder applies, written in world coordinates: F_{k+1} = W_k F_k C_k with W_k the minimal
    world rotation from +-d_{k-1} onto d_k and C_k = [R_z(pi)] R_x(twist_k). Both products are
    evaluated as segmented prefix products (no loop over vertices).
    """
    m = len(d)
    frames = np.empty((m, 3, 3))
    frames[0] = frame_matrix(d[0], z0)
    if m == 1:
        return frames
    # d_{k-1} x (d_k - d_{k-1}): relative accuracy also for nearly parallel edges
    normals = fr.unit(fr.cross3(d[:-1], d[1:] - d[:-1]))
    frames[1:] = frame_matrix(d[1:], normals)
    if not degenerate.any():
        return frames
    flip = np.sum(d[:-1] * d[1:], axis=1) < 0.0
    # segmented products over the runs of degenerate steps (step i maps frame i to i + 1)
    sign = np.where(flip, -1.0, 1.0)[:, None]
    w = _min_rotation_quat(sign * d[:-1], d[1:])
    c = np.stack([np.cos(0.5 * twist), np.sin(0.5 * twist),
                  np.zeros_like(twist), np.zeros_like(twist)], axis=-1)
    c = np.where(flip[:, None], fr.quat_mul(_QUAT_HALF_TURN_Z, c), c)
    w = np.where(degenerate[:, None], w, _QUAT_ONE)
    c = np.where(degenerate[:, None], c, _QUAT_ONE)
    # A_k = conj(w_0) .. conj(w_{k-1}), B_k = c_0 .. c_{k-1}  (A_0 = B_0 = 1)
    a = np.vstack([_QUAT_ONE, fr.quat_prefix_product(fr.quat_conj(w))])
    is_base = np.concatenate([[True], ~degenerate])
    base = np.maximum.accumulate(np.where(is_base, np.arange(m), 0))
    fill = np.flatnonzero(~is_base)
    bi = base[fill]
    bases, which = np.unique(bi, return_inverse=True)  # few bases, many filled frames
    q_base = fr.quat_from_matrix(frames[bases])[which]
    # F_k = conj(A_k) A_b F_b conj(B_b) B_k
    q = fr.quat_mul(fr.quat_conj(a[fill]), fr.quat_mul(a[bi], q_base))
    if np.any(c != _QUAT_ONE):  # twists or half turns (else B = 1)
        b = np.vstack([_QUAT_ONE, fr.quat_prefix_product(c)])
        q = fr.quat_mul(q, fr.quat_mul(fr.quat_conj(b[bi]), b[fill]))
    # X is d_k up to rounding: make it exact, so that the regular step after the run
    # measures its (maybe tiny) turn against the same axis the decoder turns about
    frames[fill] = frame_matrix(d[fill], _z_axis_of_quat(fr.unit(q)))
    return frames


def start_normal(d, sin_turn, z0_hint, z0=None):
    """Z0: the normal of the first regular turn (back-filled over a collinear start).

    ``z0`` overrides the rule (projected perpendicular to X0); ``z0_hint`` is used only when
    the chain has no regular turn.
    """
    regular = np.flatnonzero(sin_turn > FRAME_SIN)
    free = not regular.size
    if z0 is not None:
        z = np.asarray(z0, dtype=np.float64)
    elif regular.size:
        i = regular[0]
        z = np.cross(d[i], d[i + 1])
    else:
        z = fr.any_perpendicular(d[0]) if z0_hint is None else np.asarray(z0_hint, float)
    z = z - np.dot(z, d[0]) * d[0]
    if np.linalg.norm(z) <= 1e-12:
        z = fr.any_perpendicular(d[0])
    return fr.unit(z), free


def transport_frame_quats(d, reversal, twist, z0):
    """Transported frames F_2 .. F_{m+1} as quaternions (m, 4): F_{k+1} = W_k F_k C_k.

    W_k: minimal world rotation from d_{k-1} (-d_{k-1} at a reversal) onto d_k; C_k: the
    half turn about Z and the twist at reversals, 1 elsewhere. One prefix product.
    """
    f0 = frame_matrix(d[0], z0)
    q0 = fr.quat_from_matrix(f0)
    if len(d) == 1:
        return q0[None]
    sign = np.where(reversal, -1.0, 1.0)[:, None]
    w = _min_rotation_quat(sign * d[:-1], d[1:])
    q = fr.quat_mul(fr.quat_conj(fr.quat_prefix_product(fr.quat_conj(w))), q0)
    if reversal.any():
        tw = np.where(reversal, twist, 0.0)
        c = np.stack([np.cos(0.5 * tw), np.sin(0.5 * tw), np.zeros_like(tw),
                      np.zeros_like(tw)], axis=-1)
        c = np.where(reversal[:, None], fr.quat_mul(_QUAT_HALF_TURN_Z, c), c)
        q = fr.quat_mul(q, fr.quat_prefix_product(c))
    return np.vstack([q0, q])
