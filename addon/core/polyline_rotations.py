"""The step rotations of polyline codes: Q(s) from (theta, phi), frames, prefix products.

A chain's frames obey F_{k+1} = F_k Q(s_k) (``polygon``'s module docstring has the whole
story); this module builds the Q(s_k) (osculating or transported frames, degenerate steps,
reversals) and multiplies them along a chain as complex quaternion pairs in blocks, with no
Python loop over points.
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
    q, degenerate = _step_rotations(theta, phi, twist, frame)
    return _quat_of_pairs(q), degenerate


def _hypot(x, y):
    """sqrt(x^2 + y^2) for components of unit vectors (nothing to overflow): several times
    faster than np.hypot, to rounding the same."""
    total = x * x
    total += y * y
    return np.sqrt(total, out=total)


def _step_vectors(theta, phi, frame):
    """s = (cos phi cos theta, cos phi sin theta, sin phi), |e1 x s| and the degeneracy
    decision: the one function encode and decode both decide by."""
    theta = np.asarray(theta, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    cp = np.cos(phi)
    sx, sy, sz = cp * np.cos(theta), cp * np.sin(theta), np.sin(phi)
    sin_turn = _hypot(sy, sz)
    degenerate = sin_turn <= FRAME_SIN
    if frame == "transport":
        degenerate &= sx < 0.0
    return sx, sy, sz, sin_turn, degenerate


def _quat_of_pairs(q):
    """Quaternions (..., 4) (w, x, y, z) from complex pairs (2, ...) (w + x i, y + z i)."""
    return np.stack([q[0].real, q[0].imag, q[1].real, q[1].imag], axis=-1)


def _step_rotations(theta, phi, twist=None, frame="osculating", out=None):
    """(q, degenerate): step_quaternions with q as complex pairs (2, ...): the quaternion
    w + x i + y j + z k is (w + x i) + (y + z i) j, so products need four complex products
    (``_quat_mul_pairs``). ``out``: a complex (2, ...) array to write q into."""
    sx, sy, sz, sin_turn, degenerate = _step_vectors(theta, phi, frame)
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


#: Longest block of ``_prefix_rotations`` (it uses about the cube root of the chain length):
#: long enough that the Python steps are few, short enough that the per-step rows of all
#: blocks stay in cache.
PREFIX_BLOCK = 64

#: Blocks per tile when ``_prefix_rotations`` transposes to and from its step-major layout.
_TILE = 256


def _quat_mul_pairs(a, c, out):
    """Quaternion products a * c of complex pairs (2, ...) into ``out`` (may be c):
    (a1 + a2 j)(c1 + c2 j) = (a1 c1 - a2 conj(c2)) + (a1 c2 + a2 conj(c1)) j."""
    a1, a2 = a
    c1, c2 = c
    first = a1 * c1 - a2 * np.conj(c2)
    out[1] = a1 * c2 + a2 * np.conj(c1)
    out[0] = first
    return out


def _normalize_pairs(q):
    """Scale quaternion pairs (2, ...) to unit length, in place."""
    w, x, y, z = q[0].real, q[0].imag, q[1].real, q[1].imag
    q /= np.sqrt(w * w + x * x + y * y + z * z)


def _prefix_rotations(q, block=None):
    """Inclusive prefix products along the last axis of quaternion pairs (2, T, n).

    The blocked scan of ``frames.quat_prefix_product`` on complex pairs (``_step_rotations``):
    the chains are cut into blocks of ``block`` steps (default: about the cube root of n, at
    most PREFIX_BLOCK) laid out step-major (2, block, T, blocks), all blocks are scanned at
    once, the block totals are scanned recursively, and each block row is multiplied by the
    product of the blocks before it and normalized while it is cached. Returns (2, T, n).
    """
    _, T, n = q.shape
    if block is None:
        block = int(min(PREFIX_BLOCK, max(2, round(n ** (1.0 / 3.0)))))
    nb = -(-n // block)
    if nb <= 1:
        scan = np.moveaxis(q, 2, 1).copy()  # (2, n, T)
    else:
        padded = np.empty((2, T, nb * block), dtype=np.complex128)
        padded[:, :, :n] = q
        padded[0, :, n:] = 1.0
        padded[1, :, n:] = 0.0
        blocks = padded.reshape(2, T, nb, block)
        scan = np.empty((2, block, T, nb), dtype=np.complex128)
        for j in range(0, nb, _TILE):  # tiles of blocks: a cache-friendly transpose
            scan[..., j:j + _TILE] = blocks[:, :, j:j + _TILE].transpose(0, 3, 1, 2)
    steps = scan.shape[1]
    for k in range(1, steps):
        _quat_mul_pairs(scan[:, k - 1], scan[:, k], out=scan[:, k])
    if nb > 1:
        before = np.empty((2, T, nb), dtype=np.complex128)
        before[0, :, 0], before[1, :, 0] = 1.0, 0.0
        before[:, :, 1:] = _prefix_rotations(scan[:, -1, :, :-1])
    for k in range(steps):  # step by step: the rows stay in cache
        row = scan[:, k]
        if nb > 1:
            _quat_mul_pairs(before, row, out=row)
        _normalize_pairs(row)
    if nb <= 1:
        return np.moveaxis(scan, 1, 2)
    for j in range(0, nb, _TILE):
        blocks[:, :, j:j + _TILE] = scan[..., j:j + _TILE].transpose(0, 2, 3, 1)
    return padded[:, :, :n]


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


def _frame_matrix(x, z):
    # z must be perpendicular to x to rounding: a normal of two nearly parallel edges is not
    z = fr.unit(z - np.sum(z * x, axis=-1, keepdims=True) * x)
    y = fr.cross3(z, x)
    return np.stack([x, y, z], axis=-1)


def _frames_3d(d, degenerate, twist, z0):
    """Osculating world frames F_2 .. F_{m+1} (m, 3, 3) of unit directions d (m, 3).

    Regular steps take the frame of definition 19.3.1 directly from the directions; a run
    of degenerate steps continues from the last regular frame by the same rotations the
    decoder applies, written in world coordinates: F_{k+1} = W_k F_k C_k with W_k the minimal
    world rotation from +-d_{k-1} onto d_k and C_k = [R_z(pi)] R_x(twist_k). Both products are
    evaluated as segmented prefix products (no loop over vertices).
    """
    m = len(d)
    frames = np.empty((m, 3, 3))
    frames[0] = _frame_matrix(d[0], z0)
    if m == 1:
        return frames
    # d_{k-1} x (d_k - d_{k-1}): relative accuracy also for nearly parallel edges
    normals = fr.unit(fr.cross3(d[:-1], d[1:] - d[:-1]))
    frames[1:] = _frame_matrix(d[1:], normals)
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
    frames[fill] = _frame_matrix(d[fill], _z_axis_of_quat(fr.unit(q)))
    return frames


def _start_normal(d, sin_turn, z0_hint, z0=None):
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


def _transport_frame_quats(d, reversal, twist, z0):
    """Transported frames F_2 .. F_{m+1} as quaternions (m, 4): F_{k+1} = W_k F_k C_k.

    W_k: minimal world rotation from d_{k-1} (-d_{k-1} at a reversal) onto d_k; C_k: the
    half turn about Z and the twist at reversals, 1 elsewhere. One prefix product.
    """
    f0 = _frame_matrix(d[0], z0)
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
