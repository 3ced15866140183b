"""Intrinsic blending of polylines: planar (section 19.2) and space polygons (19.3, MSI).

A chain P_0 .. P_m has edges d_k (unit, k = 1..m) of lengths rho_k. Its intrinsic code:

* 2-D (definition 19.2.1): rho_k and the signed turning angles theta_k (k = 2..m) from edge
  k-1 to edge k, counter-clockwise positive (errata 5: the chapter's row-vector rotation).
* 3-D (definition 19.3.1): rho_k and the spherical coordinates (theta_k, phi_k) of edge k in
  the moving frame F_k = <P_{k-3}, P_{k-2}, P_{k-1}> (X = d_{k-1}, Z = unit(d_{k-2} x
  d_{k-1})). The first frame F_2 = [X0, Z0 x X0, Z0] is the anchor frame: X0 = d_1, Z0 the
  normal of P_0 P_1 P_2, so phi_2 = 0 up to rounding and theta_2 is the planar angle of
  algorithm 19.3.1 step 1. With s_k = F_k^T d_k the frames obey F_{k+1} = F_k Q(s_k), Q
  depending on (theta_k, phi_k) only, so a chain is rebuilt by a prefix product of
  quaternions (``frames.quat_prefix_product``) and a cumulative sum, without a Python loop.

Degenerate frames (collinear P_{k-2}, P_{k-1}, P_k: |e1 x s_k| <= ``FRAME_SIN``): the chapter
reuses the previous frame. We keep its normal and turn it minimally onto the new edge (a
half turn about Z for a reversal), then apply a ``twist`` about the edge (0 for a single
key). When one key is collinear at a vertex and the other is not, ``blend_polyline`` gives
the collinear key the twist the in-between approaches, so nothing jumps next to that key.
Encode and decode decide degeneracy by the same function of (theta_k, phi_k), so the round
trip is exact to rounding.

Transport frames (``frame="transport"``, the default of :func:`blend_polyline`): the same
code and algorithms, but F_{k+1} = F_k R_min(e1 -> s_k), the minimal rotation taking the
last edge onto the next (a rotation-minimizing frame; Z0 as above). The osculating normal of
a nearly straight step is decided by noise, and MSI interpolates in those frames, so
densely sampled curves blend badly with definition 19.3.1; transported frames do not flip or
twist, and a planar chain keeps Z = its normal (MSI then equals the planar algorithm).
``frame="osculating"`` gives the chapter's definition verbatim.

Encoding transport frames needs no frames at all (``_encode_transport_rows``): the minimal
rotation of a step turns about b_k = unit(d_k x d_{k+1}), which therefore has the same
coordinates (0, cos beta_k, sin beta_k) in the frames before and after it, so
s_k = (cos gamma_k, sin gamma_k sin beta_k, -sin gamma_k cos beta_k) with beta_{k+1} - beta_k
the angle from b_k to b_{k+1} about d_{k+1} (the discrete torsion): a running product of unit
complex numbers instead of a prefix product of quaternions. Steps turning by less than
FRAME_SIN (whose axis is rounding noise) keep the last axis and are measured against it. The
result is the same code to rounding, more exact than the quaternion frames (a 3 * 10^5 point
key decodes to ~1e-13 of its size instead of ~1e-11); chains with a reversal or without any
turn take the general path. Decoding composes the step rotations as complex pairs
(w + x i) + (y + z i) j (``_prefix_rotations``) and reads each edge off its frame's first
column. Long arrays are processed in blocks that stay in cache.

Repeated vertices (edges shorter than ``tol.coincident`` times the size): the
epsilon rule of 19.3.1 spreads a run P_i = .. = P_{i+k} along the chord from the previous
to the next edge. We use it for the *directions* of the repeated edges only and keep their
true (zero) lengths, so the keys are still reproduced exactly and the angles stay defined.

Closed polygons: the chain starts at a vertex chosen from both keys (``closed_chain_start``:
the smallest gap of the open in-between at f = 1/2 over a few candidate starts), not at the
anchor; the anchor only places the result, so the in-between's shape does not depend on it.

Public: :func:`blend_polyline` (the facade), :class:`PolylineBlender` (encode once, blend
at many times), :func:`encode_polyline`, :func:`decode_polyline`, :func:`reconstruct_chain`,
:func:`closure_correction`, :func:`closed_chain_start`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import anchor as anc
from . import frames as fr
from .blend_functions import blend_function, check_times
from .errors import MorphError
from .tolerances import tol
from .types import BlendSpec, Points, Shapes, Times

#: |sin| of the turn below which a frame counts as degenerate (see the module docstring).
#: Encode measures a step's small turn as F^T (d_k - X_k), against the exact previous edge,
#: so even turns just above this stay exact in the round trip.
FRAME_SIN = tol.collinear_sin

#: The bounded closure keeps each edge length within [CLOSURE_SHRINK min(l0, l1),
#: CLOSURE_GROW max(l0, l1)] of the keys' lengths of that edge.
CLOSURE_SHRINK = 0.5
CLOSURE_GROW = 2.0

#: Rounds of turning the edges where lengths within the bounds cannot close a chain (each
#: removes the gap to about its square relative to the chain's length).
CLOSURE_TURN_ROUNDS = 8

#: A bounded closure whose gap is above this fraction of the chain's length did not close
#: by lengths: it is solved again in penalised form (``bounded_closure``).
CLOSURE_CLOSED_REL = 1e-10

#: The penalised form's weight of the gap: its multiplier term is this times the largest
#: eigenvalue of sum l_i^2 d_i d_i^T (condition number at most 1 / CLOSURE_PENALTY).
CLOSURE_PENALTY = 1e-6

#: Weight of the edges held at a bound in the Newton matrix of the bounded closure.
CLOSURE_HELD_WEIGHT = 1e-3

#: Newton steps of the bounded closure's dual (the active set settles in a few; a pair
#: whose lengths cannot close within the bounds stops here and closes by its directions).
CLOSURE_MAX_ITER = 60

#: Frame conventions of the 3-D code: "osculating" is definition 19.3.1 (Z = normal of the
#: last two edges); "transport" carries the frame along by the minimal rotation from each
#: edge to the next (a rotation-minimizing, Bishop frame: no twist, no flip at inflections).
FRAME_KINDS = ("osculating", "transport")

_QUAT_ONE = np.array([1.0, 0.0, 0.0, 0.0])
_QUAT_HALF_TURN_Z = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass(frozen=True)
class PolylineCode:
    """The intrinsic code of one key polyline (see the module docstring).

    Attributes
    ----------
    dim : 2 or 3.
    closed : bool; a closed polygon's chain repeats its start point at the end.
    order : (m + 1,) int, the original vertex index of each chain point.
    rho : (m,) edge lengths.
    theta : (m - 1,) turning angles (2-D) or spherical longitudes (3-D), in (-pi, pi].
    phi : (m - 1,) spherical latitudes (3-D; None in 2-D).
    twist : (m - 1,) twist at degenerate steps (3-D; None in 2-D).
    degenerate : (m - 1,) bool, collinear steps (3-D; all False in 2-D).
    start_point : (d,) P_0 of the chain in world space.
    start_frame : (d, d) F_2 in world space (2-D: the rotation of X0).
    anchor_vertex : chain index of the anchor point.
    anchor_frame_index : index j of the anchor frame in the chain's frames F_{j+2}.
    anchor_point, anchor_frame : the anchor in world space.
    free : bool, 3-D chain without any non-degenerate turn (Z0 arbitrary).
    size : bounding-box diagonal of the key.
    frame : "osculating" (definition 19.3.1) or "transport" (see ``FRAME_KINDS``).
    steps : optional (sx, sy, sz) rows (m - 1,) of the step vectors s_k = F_k^T d_k the
        angles were taken from (kept by the direct transport encode so that pairing the
        keys need not rebuild them from the angles); None otherwise.
    """

    dim: int
    closed: bool
    order: np.ndarray
    rho: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    twist: np.ndarray
    degenerate: np.ndarray
    start_point: np.ndarray
    start_frame: np.ndarray
    anchor_vertex: int
    anchor_frame_index: int
    anchor_point: np.ndarray
    anchor_frame: np.ndarray
    free: bool
    size: float
    frame: str = "transport"
    steps: tuple = field(default=None, compare=False, repr=False)


# --- input checks -------------------------------------------------------------------------


def _as_points(points, name, copy=True):
    """The points as a float64 (n, 2) or (n, 3) array (a copy unless ``copy=False``)."""
    arr = fr.real_array(points, f"{name}: points")
    if copy and arr is points:
        arr = arr.copy()
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise MorphError(f"{name}: points must have shape (n, 2) or (n, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        bad = ~np.all(np.isfinite(arr), axis=1)
        raise MorphError(f"{name}: point {int(np.argmax(bad))} is not finite (NaN or inf)")
    return arr


def _check_index(index, n, what):
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise MorphError(f"{what} must be an integer, got {index!r}")
    if not -n <= index < n:
        raise MorphError(f"{what} {index} is out of range for {n} points")
    return int(index) % n


def _chain_order(n, closed, anchor_index, start=None):
    """Chain order (indices into the points) and the anchor's chain index.

    A closed chain starts (and ends) at vertex ``start`` (default: the anchor); an open
    chain always starts at vertex 0.
    """
    a = _check_index(anchor_index, n, "anchor_index")
    if closed:
        s = a if start is None else _check_index(start, n, "start")
        order = np.concatenate([np.roll(np.arange(n), -s), [s]])
        return order, (a - s) % n
    return np.arange(n), a


def _check_counts(n, closed, name):
    if closed and n < 3:
        raise MorphError(f"{name}: a closed polygon needs at least 3 points, got {n}")
    if n < 2:
        raise MorphError(f"{name}: a polyline needs at least 2 points, got {n}")


# --- edges and repeated vertices ----------------------------------------------------------


def chain_edges(chain, closed, size, name="polyline"):
    """Edge lengths (m,) and unit directions (m, d) of a chain, repeated vertices resolved.

    A repeated edge (shorter than tol.coincident * size) takes the direction of the chord
    P'_i -> P'_{i+k} of the 19.3.1 spreading rule, i.e. of (previous edge + next edge); its
    length stays as it is. Raises MorphError if every edge is repeated (a zero-length key).
    """
    edges = np.diff(chain, axis=0)
    rho = fr.row_norm(edges)
    real = rho > tol.coincident * size
    if not real.any():
        raise MorphError(f"{name}: zero-length key (all points coincide)")
    m = len(edges)
    if real.all():  # every rho > 0: unit(edges) is this quotient
        return rho, edges / rho[:, None]
    dirs = fr.unit(edges)
    reps = 3 if closed else 1  # a cyclic chain finds neighbours across its seam
    idx = np.arange(m * reps)
    ok = np.tile(real, reps)
    prev = np.maximum.accumulate(np.where(ok, idx, -1))
    nxt = np.minimum.accumulate(np.where(ok, idx, m * reps)[::-1])[::-1]
    if closed:
        prev, nxt = prev[m:2 * m], nxt[m:2 * m]
    has_prev = prev >= 0
    has_next = nxt < m * reps
    a_prev = np.where(has_prev[:, None], edges[np.where(has_prev, prev, 0) % m], 0.0)
    a_next = np.where(has_next[:, None], edges[np.where(has_next, nxt, 0) % m], 0.0)
    chord = a_prev + a_next
    fallback = fr.unit(np.where(has_prev[:, None], a_prev, a_next))
    chord_len = fr.row_norm(chord)
    scale = fr.row_norm(a_prev) + fr.row_norm(a_next)
    chord_dir = np.where((chord_len > 1e-12 * scale)[:, None], fr.unit(chord), fallback)
    dirs = np.where(real[:, None], dirs, chord_dir)
    return rho, dirs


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


def _angles_of_rows(x, y, z):
    """(theta, phi) of vectors given as coordinate rows: ``frames.to_spherical`` without rho."""
    theta = np.arctan2(y, x)
    theta[theta == -np.pi] = np.pi
    return theta, np.arctan2(z, _hypot(x, y))


def _decided_reversals(theta, phi, steps):
    """The decoder's degeneracy rule for transport frames (``_step_vectors``: a reversal)
    on stored angles, evaluated only where it can hold: backward steps (s_x < 0) whose
    |e1 x s| is within twice FRAME_SIN (the angles reproduce the unit step to ~1e-16, far
    inside that margin). The same decision as on all steps. ``steps``: (sx, sy, sz) rows."""
    sx, sy, sz = steps
    decided = np.zeros(theta.shape, dtype=bool)
    back = np.flatnonzero(sx < 0.0)
    near = back[_hypot(sy[back], sz[back]) <= 2.0 * FRAME_SIN]
    if near.size:
        decided[near] = _step_vectors(theta[near], phi[near], "transport")[-1]
    return decided


#: Steps per block of the direct transport encode: rows of this length stay in cache.
ENCODE_BLOCK = 16384


def _edge_rows(chain, size):
    """(rho (m,), unit directions as coordinate rows (3, m)) of a 3-D chain (m + 1, 3), or
    None if an edge is a repeated vertex (``chain_edges`` then resolves it). The same values
    as ``chain_edges``, computed block by block."""
    m = len(chain) - 1
    rho, rows = np.empty(m), np.empty((3, m))
    edges = np.empty((3, min(m, ENCODE_BLOCK)))
    for i in range(0, m, ENCODE_BLOCK):  # blocks, not points
        e = min(i + ENCODE_BLOCK, m)
        pts = chain[i:e + 1].T
        ed = edges[:, :e - i]
        np.subtract(pts[:, 1:], pts[:, :-1], out=ed)
        ex, ey, ez = ed
        r = rho[i:e]
        np.sqrt(ex * ex + ey * ey + ez * ez, out=r)
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(ed, r, out=rows[:, i:e])
    if not (rho > tol.coincident * size).all():
        return None
    return rho, rows


def _encode_transport_rows(rows, z0_hint=None, z0=None, frame_index=0):
    """Transport code of unit directions as rows (3, m) without building the frames.

    Returns (theta, phi, degenerate, first, anchor, free, steps) like ``_encode_dirs_3d``, or
    None where the general path is needed (a reversal, a chain without any turn, a single
    edge). The minimal rotation of step k turns about b_k = unit(d_k x d_{k+1}), so b_k has
    the same coordinates (0, cos beta_k, sin beta_k) in F_k and in F_{k+1}, the step is
    s_k = (cos gamma_k, sin gamma_k sin beta_k, -sin gamma_k cos beta_k), and
    beta_{k+1} - beta_k is the angle from b_k to b_{k+1} about d_{k+1} (the discrete
    torsion): the frames' whole history is a running product of unit complex numbers
    e^{i beta}, not of quaternions.

    The axis of a step turning by less than FRAME_SIN is rounding noise (not even
    perpendicular to the edges), so such a step keeps the axis b of the last step before it
    (the first one's for leading steps; the rotation it skips moves that axis by far less
    than rounding once projected), and its turn is measured in the frame that axis gives:
    with Y = cos beta b - sin beta n, Z = sin beta b + cos beta n (n = d_k x b) and
    n . (d_{k+1} - d_k) = -b . (d_k x d_{k+1}), s_y = cos beta (b . delta) + sin beta (b . c),
    s_z = sin beta (b . delta) - cos beta (b . c) (delta = d_{k+1} - d_k, c = d_k x d_{k+1};
    for a regular step these are the formulas above). Everything runs in blocks of
    ENCODE_BLOCK steps, the carried axis and the running product passed from block to block.
    """
    steps_count = rows.shape[1] - 1
    if steps_count < 1:
        return None
    block = ENCODE_BLOCK
    cross_rows = np.empty((3, steps_count))
    sin_turn, cos_turn = np.empty(steps_count), np.empty(steps_count)
    for i in range(0, steps_count, block):  # d_k x d_{k+1}, |.|, d_k . d_{k+1}
        e = min(i + block, steps_count)
        ax, ay, az = rows[:, i:e]
        bx, by, bz = rows[:, i + 1:e + 1]
        cx, cy, cz = cross_rows[:, i:e]
        np.subtract(ay * bz, az * by, out=cx)
        np.subtract(az * bx, ax * bz, out=cy)
        np.subtract(ax * by, ay * bx, out=cz)
        np.sqrt(cx * cx + cy * cy + cz * cz, out=sin_turn[i:e])
        np.add(ax * bx + ay * by, az * bz, out=cos_turn[i:e])
    turning = sin_turn > FRAME_SIN
    if not turning.any() or (~turning & (cos_turn < 0.0)).any():
        return None
    d = rows.T
    start, free = _start_normal(d, sin_turn, z0_hint, z0)
    first = _frame_matrix(d[0], start)
    theta, phi = np.empty(steps_count), np.empty(steps_count)
    sy, sz = np.empty(steps_count), np.empty(steps_count)
    j = int(np.argmax(turning))
    prev = cross_rows[:, j] / sin_turn[j]  # the axis before the block (leading: the first one)
    ext = np.empty((3, min(block, steps_count) + 1))  # [previous axis, the block's axes]
    carry = 1.0 + 0.0j  # e^{i beta} at the end of the previous block
    anchor_axis = anchor_turn = None
    for i in range(0, steps_count, block):
        e = min(i + block, steps_count)
        n = e - i
        ext[:, 0] = prev
        axis = ext[:, 1:n + 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(cross_rows[:, i:e], sin_turn[i:e], out=axis)
        small = np.flatnonzero(~turning[i:e])
        if small.size:  # carry the last axis over the small steps
            src = np.where(turning[i:e], np.arange(n), -1)
            np.maximum.accumulate(src, out=src)
            src = src[small]
            carried = np.take(axis, np.maximum(src, 0), axis=1)
            carried[:, src < 0] = prev[:, None]
            axis[:, small] = carried
        ux, uy, uz = ext[:, :n]
        vx, vy, vz = axis
        xx, xy, xz = rows[:, i:e]
        turn = np.empty(n, dtype=np.complex128)  # e^{i (beta_k - beta_{k-1})}
        turn.real = ux * vx + uy * vy + uz * vz
        turn.imag = (xx * (uy * vz - uz * vy) + xy * (uz * vx - ux * vz)
                     + xz * (ux * vy - uy * vx))
        if i == 0:  # e^{i beta_0}: the first axis in F_2
            turn[0] = complex(axis[:, 0] @ first[:, 1], axis[:, 0] @ first[:, 2])
        turn /= np.abs(turn)
        np.cumprod(turn, out=turn)
        turn *= carry
        turn /= np.abs(turn)  # the product drifts in length only
        carry = turn[-1]
        cos_beta, sin_beta = turn.real, turn.imag
        st = sin_turn[i:e]
        by_, bz_ = sy[i:e], sz[i:e]
        np.multiply(st, sin_beta, out=by_)
        np.multiply(st, cos_beta, out=bz_)
        np.negative(bz_, out=bz_)
        if small.size:
            b = np.take(axis, small, axis=1)
            pts = rows[:, i:e + 1]
            along = fr.dot_rows(b, np.take(pts, small + 1, axis=1) - np.take(pts, small, axis=1))
            across = fr.dot_rows(b, np.take(cross_rows[:, i:e], small, axis=1))
            cb, sb = cos_beta[small], sin_beta[small]
            by_[small] = cb * along + sb * across
            bz_[small] = sb * along - cb * across
        theta[i:e], phi[i:e] = _angles_of_rows(cos_turn[i:e], by_, bz_)
        if i < frame_index <= e:  # the anchor frame F_j is built from the axis of step j - 1
            anchor_axis, anchor_turn = axis[:, frame_index - 1 - i].copy(), turn[frame_index - 1 - i]
        prev = axis[:, n - 1].copy()
    steps = (cos_turn, sy, sz)
    if _decided_reversals(theta, phi, steps).any():
        return None
    anchor = first
    if frame_index > 0:
        y_j, z_j = _frame_yz(rows[:, frame_index:frame_index + 1], anchor_axis[:, None],
                             np.array([anchor_turn.real]), np.array([anchor_turn.imag]))
        anchor = np.stack([rows[:, frame_index], y_j[:, 0], z_j[:, 0]], axis=-1)
    return theta, phi, np.zeros(steps_count, dtype=bool), first, anchor, free, steps


def _frame_yz(x, axis, cos_beta, sin_beta):
    """Y and Z rows (3, n) of the frames with X = x (3, n) that see the turn axis ``axis``
    (3, n) at the angle beta: axis = cos beta Y + sin beta Z (made perpendicular to x)."""
    b = axis - fr.dot_rows(axis, x) * x
    b /= np.sqrt(fr.dot_rows(b, b))
    n = np.stack([x[1] * b[2] - x[2] * b[1], x[2] * b[0] - x[0] * b[2],
                  x[0] * b[1] - x[1] * b[0]])
    return cos_beta * b - sin_beta * n, sin_beta * b + cos_beta * n


def _encode_dirs_3d(d, twist=None, z0_hint=None, z0=None, frame="osculating", frame_index=0):
    """Code of unit directions d (m, 3): theta, phi, degenerate, F_2 and the anchor frame
    F_{frame_index + 2} (world matrices), the free flag and None (no step rows kept).
    Transport chains go through ``_encode_transport_rows`` first (see ``encode_polyline``)."""
    m = len(d)
    twist = np.zeros(m - 1) if twist is None else np.asarray(twist, dtype=np.float64)
    sin_turn = fr.row_norm(fr.cross3(d[:-1], d[1:]))
    degenerate = sin_turn <= FRAME_SIN
    if frame == "transport":
        degenerate &= np.sum(d[:-1] * d[1:], axis=1) < 0.0
    start, free = _start_normal(d, sin_turn, z0_hint, z0)
    for _ in range(8):
        if frame == "transport":
            # the minimal rotation is well conditioned: measure in the quaternion frames
            q = _transport_frame_quats(d, degenerate, twist, start)
            s = _rotate(fr.quat_conj(q[:-1]), d[1:])
            first, anchor = _frame_matrix(d[0], start), fr.matrix_from_quat(q[frame_index])
        else:
            frames = _frames_3d(d, degenerate, twist, start)
            # s_k = F_k^T d_k, taken as e1 + F_k^T (d_k - X_k): the small components of a
            # nearly straight step then carry no rounding of the frame's orthogonality
            s = np.einsum("kji,kj->ki", frames[:-1], d[1:] - frames[:-1, :, 0])
            s[:, 0] += 1.0
            first, anchor = frames[0], frames[frame_index]
        _, theta, phi = fr.to_spherical(s)
        # the decoder's rule on the stored values decides; re-run until both agree
        decided = _step_vectors(theta, phi, frame)[-1]
        if np.array_equal(decided, degenerate):
            break
        degenerate = decided
    return theta, phi, degenerate, first, anchor, free, None


# --- encode / decode ----------------------------------------------------------------------


def encode_polyline(points, *, closed=False, anchor_index=0, frame="transport", twist=None,
                    z0_hint=None, z0=None, start=None, name="polyline"):
    """Intrinsic code of one polyline (algorithm 19.3.2 step 1).

    Parameters
    ----------
    points : (n, 2) or (n, 3) array
        The vertices; a closed polygon without repeating its first point.
    closed : bool
        Closed polygon: the chain runs P_s, P_{s+1}, .., P_{s-1}, P_s (closing edge included;
        s = ``start``).
    anchor_index : int
        The anchor vertex a: the anchor is P_a with the frame at P_a, for chain index j of a:
        open chains F_{j+1} (X = the edge arriving at P_a; F_2 for j = 0), closed polygons
        F_{j+2} (X = the edge leaving P_a). The code does not depend on a, only the anchor
        does.
    start : int, optional
        Closed polygons: the vertex the chain starts (and ends) at, i.e. the cyclic order is
        rotated to start there (default: the anchor vertex). Open chains start at vertex 0.
    frame : "transport" (default) or "osculating"
        3-D frame convention (``FRAME_KINDS``): rotation-minimizing, or definition 19.3.1
        (see :func:`blend_polyline`).
    twist : (m - 1,) array, optional
        Twist at degenerate steps (3-D; default 0). ``blend_polyline`` sets it.
    z0_hint : (3,) array, optional
        Z0 for a chain without any non-degenerate turn (3-D; default: any perpendicular).
    z0 : (3,) array, optional
        Z0 for any chain (3-D; projected perpendicular to X0). Default: the normal of the
        first non-degenerate turn.

    Returns
    -------
    PolylineCode

    Raises
    ------
    MorphError
        Bad shapes, NaN, too few points, zero-length key, bad anchor index.
    """
    if frame not in FRAME_KINDS:
        raise MorphError(f"{name}: unknown frame {frame!r}; use one of {', '.join(FRAME_KINDS)}")
    pts = _as_points(points, name, copy=False)  # read only here
    n, dim = pts.shape
    _check_counts(n, closed, name)
    order, anchor_vertex = _chain_order(n, closed, anchor_index, start)
    chain = pts[order] if closed else pts  # an open chain's order is 0 .. n - 1
    size = fr.bbox_diagonal(pts)
    if size == 0.0:
        raise MorphError(f"{name}: zero-length key (all points coincide)")
    # the anchor frame's X: a closed chain's edge leaving the anchor (any start gives the
    # same edge); an open chain's edge arriving at it (leaving it at vertex 0)
    frame_index = anchor_vertex if closed else max(anchor_vertex - 1, 0)
    direct = None
    if dim == 3 and frame == "transport":
        edge_rows = _edge_rows(chain, size)
        if edge_rows is not None:
            rho, d_rows = edge_rows
            direct = _encode_transport_rows(d_rows, z0_hint, z0, frame_index)
            d = d_rows.T
    if direct is None:
        rho, d = chain_edges(chain, closed, size, name)
    m = len(rho)
    if twist is not None and dim == 3 and np.shape(twist) != (m - 1,):
        raise MorphError(f"{name}: twist must have shape ({m - 1},)")
    if direct is not None:
        theta, phi, degenerate, first, anchor, free, steps = direct
        twist_arr = np.zeros(m - 1) if twist is None else np.asarray(twist, float)
    elif dim == 2:
        alpha = np.arctan2(d[:, 1], d[:, 0])
        theta = anc.wrap_angle(np.diff(alpha))
        first, anchor = anc.rotation_2d(alpha[0]), anc.rotation_2d(alpha[frame_index])
        phi = twist_arr = steps = None
        degenerate = np.zeros(m - 1, dtype=bool)
        free = False
    else:
        theta, phi, degenerate, first, anchor, free, steps = _encode_dirs_3d(
            d, twist, z0_hint, z0, frame, frame_index)
        twist_arr = np.zeros(m - 1) if twist is None else np.asarray(twist, float)
    return PolylineCode(
        dim=dim, closed=bool(closed), order=order, rho=rho, theta=theta, phi=phi,
        twist=twist_arr, degenerate=degenerate, start_point=chain[0].copy(),
        start_frame=first, anchor_vertex=anchor_vertex, anchor_frame_index=frame_index,
        anchor_point=chain[anchor_vertex].copy(), anchor_frame=anchor,
        free=free, size=size, frame=frame, steps=steps,
    )


def _rotate(q, v):
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * fr.cross3(u, v)
    return v + w * t + fr.cross3(u, t)


def reconstruct_chain(rho, theta, phi=None, twist=None, frame="transport", frame_index=None):
    """Chains from intrinsic variables in the canonical placement (algorithm 19.3.1).

    P_0 = 0 and F_2 = identity (2-D: X0 = +x). Batched over times.

    Parameters
    ----------
    rho : (T, m) or (m,)
    theta, phi, twist : (T, m - 1) or (m - 1,); phi None selects the planar algorithm.
    frame : the 3-D frame convention the code was made with.
    frame_index : int, optional
        Return only the frame F_{frame_index + 2} (saves building all m matrices).

    Returns
    -------
    points : (T, m + 1, d) (or (m + 1, d) for 1-D input)
    frames : (T, m, d, d): F_2 .. F_{m+1} (2-D: the rotations of the edge directions);
        (T, d, d) if ``frame_index`` is given
    """
    rho = np.asarray(rho, dtype=np.float64)
    single = rho.ndim == 1
    rho = np.atleast_2d(rho)
    theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
    T, m = rho.shape
    if phi is None:
        alpha = np.concatenate([np.zeros((T, 1)), np.cumsum(theta, axis=1)], axis=1)
        d = np.stack([np.cos(alpha), np.sin(alpha)], axis=-1)
        frames = anc.rotation_2d(alpha if frame_index is None else alpha[:, frame_index])
    else:
        phi = np.atleast_2d(np.asarray(phi, dtype=np.float64))
        tw = None if twist is None else np.atleast_2d(np.asarray(twist, dtype=np.float64))
        q = np.empty((2, T, m), dtype=np.complex128)  # F_2 .. F_{m+1}; F_2 = identity
        q[0, :, 0], q[1, :, 0] = 1.0, 0.0
        if m > 1:
            q_steps = q[:, :, 1:]  # (2, T, m - 1) complex pairs, written block by block
            for i in range(0, m - 1, ENCODE_BLOCK):  # blocks, not points
                cols = slice(i, i + ENCODE_BLOCK)
                _step_rotations(theta[:, cols], phi[:, cols], None if tw is None else
                                tw[:, cols], frame, out=q_steps[:, :, cols])
            q[:, :, 1:] = _prefix_rotations(q_steps)
        # d_k = F_k e1 (Q(s) e1 = s, so F_{k+1} e1 = F_k s_k): the frames' first columns
        w, x, y, z = q[0].real, q[0].imag, q[1].real, q[1].imag
        points = np.zeros((T, m + 1, 3))
        np.cumsum(rho * (1.0 - 2.0 * (y * y + z * z)), axis=1, out=points[:, 1:, 0])
        np.cumsum(rho * (2.0 * (x * y + w * z)), axis=1, out=points[:, 1:, 1])
        np.cumsum(rho * (2.0 * (x * z - w * y)), axis=1, out=points[:, 1:, 2])
        frames = fr.matrix_from_quat(_quat_of_pairs(q if frame_index is None
                                                    else q[:, :, frame_index]))
        if single:
            return points[0], frames[0]
        return points, frames
    points = np.zeros((T, m + 1, d.shape[-1]))
    np.cumsum(rho[..., None] * d, axis=1, out=points[:, 1:])
    if single:
        return points[0], frames[0]
    return points, frames


def decode_polyline(code):
    """The key polyline (n, d) back from its code, in the original vertex order.

    Round trip of :func:`encode_polyline` (exact to rounding).
    """
    chain, frames = reconstruct_chain(code.rho, code.theta, code.phi, code.twist, code.frame)
    # canonical -> world: P_0 and F_2 go to the key's start point and start frame
    world = chain @ code.start_frame.T + code.start_point
    n = len(code.order) - 1 if code.closed else len(code.order)
    out = np.empty((n, code.dim))
    out[code.order[:n]] = world[:n]
    return out


# --- closure ------------------------------------------------------------------------------


def closure_correction(lengths, directions):
    """Edge-length adjustments s (T, m) that close polygons (19.3.2)-(19.3.5), re-derived.

    Minimises sum s_i^2 / l_i^2 subject to sum (l_i + s_i) d_i = 0. Lagrange: s_i =
    -(l_i^2 / 2) lambda . d_i with M lambda = 2 sum l_i d_i, M = sum l_i^2 d_i d_i^T (errata
    1, 2). M is solved by a pseudo-inverse (eigenvalues below tol.closure_rcond times the largest
    are dropped), so planar and near-planar polygons work in 3-D; 2-D is the same in 2 dims.

    Parameters
    ----------
    lengths : (T, m) edge lengths l_i >= 0
    directions : (T, m, d) unit edge directions (zero rows for zero-length edges)

    Returns
    -------
    s : (T, m)
    remainder : (T, d), the part of the gap the adjustment cannot remove (~0 unless the
        polygon is flat in a direction along which the gap points).
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    l2 = lengths * lengths
    mat = np.einsum("tm,tmi,tmj->tij", l2, directions, directions)
    gap = np.einsum("tm,tmi->ti", lengths, directions)
    evals, evecs = np.linalg.eigh(mat)
    cutoff = tol.closure_rcond * np.max(evals, axis=-1, keepdims=True)
    inv = np.where(evals > cutoff, 1.0 / np.where(evals > cutoff, evals, 1.0), 0.0)
    lam = 2.0 * np.einsum("tij,tj,tkj,tk->ti", evecs, inv, evecs, gap)
    s = -0.5 * l2 * np.einsum("tmi,ti->tm", directions, lam)
    remainder = gap + np.einsum("tm,tmi->ti", s, directions)
    return s, remainder


def bounded_closure(lengths, directions, lower, upper, max_iter=None):
    """New edge lengths x (T, m) that close polygons as ``closure_correction`` does, with
    every length kept within [lower, upper] (m,) or (T, m).

    Minimises sum (x_i - l_i)^2 / l_i^2 subject to sum x_i d_i = 0 and lower <= x <= upper.
    Its dual has one multiplier per coordinate (2 or 3): x_i(lam) = clip(l_i - l_i^2
    lam . d_i, lower_i, upper_i), and lam solves sum x_i(lam) d_i = 0, a piecewise linear
    equation. Semi-smooth Newton on lam (the Jacobian sums l_i^2 d_i d_i^T over the edges
    off their bounds; pseudo-inverse as in ``closure_correction``), with a backtracking
    line search on the gap: O(m) per step, a few steps. The first step is the unbounded
    solution, so where no bound is active the result is ``closure_correction``'s.

    Returns (x (T, m), remainder (T, d)): the gap sum x_i d_i left where the lengths alone
    cannot close within the bounds (or along a direction the polygon is flat in); the
    caller spreads it over the edges, i.e. turns them.

    Where no lengths within the bounds close the chain (the dual is unbounded, and where
    its iteration stops would depend on the blend value: a random closed pair jumped by
    0.13 of its size between f = 0.5 - 1e-9 and 0.5) the penalised problem is solved
    instead: the gap is weighed against the lengths, a strongly concave dual with one
    solution that moves continuously with the input.
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    lower = np.broadcast_to(lower, lengths.shape)
    upper = np.broadcast_to(upper, lengths.shape)
    max_iter = CLOSURE_MAX_ITER if max_iter is None else max_iter
    l2 = lengths * lengths
    x = np.empty_like(lengths)
    remainder = np.empty(lengths.shape[:1] + directions.shape[2:])
    for t in range(lengths.shape[0]):  # times; each step below is O(m)
        d, l, w, lo, hi = directions[t], lengths[t], l2[t], lower[t], upper[t]
        gap_tol = 1e-14 * max(float(l.sum()), 1e-300)
        inv_w = np.where(w > 0.0, 1.0 / np.where(w > 0.0, w, 1.0), 0.0)

        def at(lam):
            """(x, free, g, dual value) at multipliers lam."""
            raw = l - w * (d @ lam)
            x_l = np.clip(raw, lo, hi)
            g_l = d.T @ x_l
            dual = 0.5 * np.sum((x_l - l) ** 2 * inv_w) + lam @ g_l
            return x_l, (raw > lo) & (raw < hi), g_l, dual

        full = np.einsum("m,mi,mj->ij", w, d, d)
        evals, evecs = np.linalg.eigh(full)
        full_top = float(evals.max(initial=0.0))
        span = evecs[:, evals > tol.closure_rcond * full_top]
        full_rank = span.shape[1]

        def solve(penalty):
            """Newton on the dual; ``penalty`` p > 0 solves the penalised problem instead
            (sum (x - l)^2 / l^2 + |sum x_i d_i|^2 / p on the box, its dual strongly
            concave on the span of the edges: one solution, continuous in the input)."""
            # the blended lengths lie within the keys' (the bounds are wider): lam = 0 is
            # the open chain, every edge free, and the first exact step is the unbounded
            # closure
            lam = np.zeros(d.shape[1])
            xt, free, g, dual = at(lam)
            for it in range(max_iter):
                grad = g - penalty * lam
                if np.linalg.norm(grad) <= gap_tol:
                    break
                # the Jacobian of g (free edges); where the free ones span fewer directions
                # than all edges (none free, one in 2-D) the held ones join at a small
                # weight, so the step still moves toward releasing some
                jac = np.einsum("m,mi,mj->ij", w * free, d, d)
                if _rank(jac, full_top) < full_rank:
                    jac += CLOSURE_HELD_WEIGHT * np.einsum("m,mi,mj->ij", w * ~free, d, d)
                jac += penalty * (span @ span.T)
                # (by pseudo-inverse, as closure_correction: a direction no edge spans, off
                # the plane of a flat polygon, moves no length: left to the caller's turning)
                step = _pinv_solve(jac, grad)
                slope = float(step @ grad)  # the dual is concave, grad its gradient: ascend
                if not slope > 0.0:
                    break
                alpha = 1.0
                while True:
                    x_new, free_new, g_new, dual_new = at(lam + alpha * step)
                    lam_new = lam + alpha * step
                    value = dual - 0.5 * penalty * (lam @ lam)
                    value_new = dual_new - 0.5 * penalty * (lam_new @ lam_new)
                    # ascent (Armijo), or near the solution, where the dual's change drowns
                    # in its rounding, a smaller gradient
                    if (value_new >= value + 1e-4 * alpha * slope or alpha < 1e-10
                            or np.linalg.norm(g_new - penalty * lam_new)
                            < 0.5 * np.linalg.norm(grad)):
                        break
                    alpha *= 0.5
                moved = np.max(np.abs(x_new - xt))
                lam, xt, free, g, dual = lam_new, x_new, free_new, g_new, dual_new
                if moved <= gap_tol and it > 0:
                    break  # lengths settled
            return xt, g

        xt, g = solve(0.0)
        if np.linalg.norm(g) > CLOSURE_CLOSED_REL * float(l.sum()):
            # no lengths within the bounds close it (or not found): the penalised problem,
            # whose lengths do not jump between nearby blend values; its gap is turned away
            xt, g = solve(CLOSURE_PENALTY * full_top)
        x[t] = xt
        remainder[t] = g
    return x, remainder


def _rank(mat, top):
    """Eigenvalues of the symmetric ``mat`` above tol.closure_rcond times ``top``."""
    return int(np.count_nonzero(np.linalg.eigvalsh(mat) > tol.closure_rcond * top))


def _pinv_solve(mat, rhs):
    """mat^+ rhs for a small symmetric positive semi-definite mat (eigenvalues below
    tol.closure_rcond of the largest dropped: planar polygons in 3-D)."""
    evals, evecs = np.linalg.eigh(mat)
    top = float(evals.max(initial=0.0))
    if top <= 0.0:
        return np.zeros_like(rhs)
    keep = evals > tol.closure_rcond * top
    return evecs[:, keep] @ ((evecs[:, keep].T @ rhs) / evals[keep])


def _close_chains(points, size, times, order=None, bounds=None):
    """Close chains (T, m + 1, d) whose last point should be P_0; never refuses.

    ``bounds`` (lower, upper), each (m,): the edge lengths allowed (``bounded_closure``;
    default: non-negative). Where lengths within the bounds cannot close a chain the
    remaining gap is spread over the edge vectors by length, which turns them a little: the
    result closes to rounding. ``size``, ``times`` and ``order`` are kept for callers.
    """
    edges = np.diff(points, axis=1)
    lengths = fr.row_norm(edges)
    dirs = fr.unit(edges)
    lower, upper = (0.0, np.inf) if bounds is None else bounds
    new_len, remainder = bounded_closure(lengths, dirs, lower, upper)
    for _ in range(CLOSURE_TURN_ROUNDS):
        # lengths within the bounds cannot close: turn the edges too. Each edge moves
        # perpendicular to itself by new_len_i P_i v (P_i = I - d_i d_i^T) with
        # sum new_len_i P_i v = remainder, which keeps lengths to first order; then the
        # lengths are fitted again to the turned directions
        open_t = np.flatnonzero(fr.row_norm(remainder) > 1e-12 * np.sum(lengths, axis=1))
        if not open_t.size:
            break
        d, x, r = dirs[open_t], new_len[open_t], remainder[open_t]
        proj = np.eye(d.shape[-1]) - d[..., :, None] * d[..., None, :]
        mat = np.einsum("tm,tmij->tij", x, proj)
        v = np.stack([_pinv_solve(a, b) for a, b in zip(mat, r)])
        turned = x[..., None] * (d - np.einsum("tmij,tj->tmi", proj, v))
        dirs[open_t] = fr.unit(turned)
        x_new, r_new = bounded_closure(lengths[open_t], dirs[open_t],
                                       *(np.broadcast_to(b, lengths.shape)[open_t]
                                         for b in (lower, upper)))
        new_len[open_t], remainder[open_t] = x_new, r_new
    new_edges = new_len[..., None] * dirs
    # the remainder (bounds, or a flat polygon with its gap off its plane) spread by length
    weight = new_len / np.maximum(np.sum(new_len, axis=1, keepdims=True), 1e-300)
    new_edges -= weight[..., None] * remainder[:, None, :]
    out = np.empty_like(points)
    out[:, 0] = points[:, 0]
    np.cumsum(new_edges, axis=1, out=out[:, 1:])
    out[:, 1:] += points[:, :1]
    return out


# --- blending -----------------------------------------------------------------------------


def _interpolate_angle(a0, a1, f):
    """(1 - f) a0 + f a1 along the shorter signed difference, exact at both ends."""
    delta = anc.wrap_angle(a1 - a0)
    f = np.asarray(f, dtype=np.float64)
    if f.ndim == 2 and f.shape[1] == 1:  # one blend value per row: one formula per row
        out = np.empty(f.shape[:1] + delta.shape)
        for row, fi in zip(out, f[:, 0]):  # times, not points
            if fi < 0.5:
                np.add(a0, fi * delta, out=row)
            else:
                np.subtract(a1, (1.0 - fi) * delta, out=row)
        return out
    return np.where(f < 0.5, a0 + f * delta, a1 - (1.0 - f) * delta)


def _pair_twists(c0, c1, frame="osculating"):
    """Twists that make a key's degenerate steps continue the in-between's frames.

    Near f = 0 the in-between step s(f) leaves the degenerate key-0 step along the direction
    b = atan2(dphi, cos(theta0) dtheta) in the (y, z) plane (near f = 1 key 1 likewise), and
    the regular rotation Q(s(f)) tends to a limit that depends on b: R_x(b) for osculating
    frames near +e1 (R_x(-b) after the half turn of a reversal), and the half turn about
    (0, -sin b, cos b) = R_z(pi) R_x(-2 b) for transport frames at a reversal.
    """
    dth = anc.wrap_angle(c1.theta - c0.theta)
    dph = c1.phi - c0.phi
    only0 = c0.degenerate & ~c1.degenerate
    only1 = c1.degenerate & ~c0.degenerate
    cos0 = np.cos(c0.theta)
    cos1 = np.cos(c1.theta)
    beta0 = np.arctan2(dph, np.sign(cos0) * dth)
    beta1 = np.arctan2(-dph, -np.sign(cos1) * dth)
    if frame == "transport":
        return np.where(only0, -2.0 * beta0, 0.0), np.where(only1, -2.0 * beta1, 0.0)
    tw0 = np.where(only0, np.where(cos0 > 0, beta0, -beta0), 0.0)
    tw1 = np.where(only1, np.where(cos1 > 0, beta1, -beta1), 0.0)
    return tw0, tw1


def _encode_pair(p0, p1, closed, anchor_index, frame="transport", start=None):
    """Codes of both keys, made compatible where the code leaves a choice (3-D).

    * At a step degenerate in one key only (collinear with osculating frames, a reversal
      with transport frames) that key gets the twist the in-between approaches
      (``_pair_twists``), so nothing jumps next to that key.
    * Transport frames: Z0 of key 1 is turned about X0 so that its turn vectors best match
      key 0's (a 2-D Procrustes fit of the (s_y, s_z) parts; it also settles the mirror
      ambiguity of planar keys). Depends only on the two codes: rigid-motion invariant.
    * A straight key (no turn at all) turns about its axis like the other key's anchor frame.
    """
    enc = dict(closed=closed, anchor_index=anchor_index, frame=frame, start=start)
    c0 = encode_polyline(p0, name="key 0", **enc)
    c1 = encode_polyline(p1, name="key 1", **enc)
    if c0.dim == 2:
        return c0, c1
    plane = (fr.common_plane(np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64))
             if frame == "transport" else None)
    z0_0 = z0_1 = None
    if plane is not None:
        # Both keys in one plane: Z0 is its normal in both, so turns keep their sense (a
        # left turn blending into a right one stays in the plane, as in 19.2) and straight
        # keys turn within it
        z0_0 = z0_1 = np.cross(plane[1][0], plane[1][1])
        c0 = encode_polyline(p0, z0=z0_0, name="key 0", **enc)
        c1 = encode_polyline(p1, z0=z0_1, name="key 1", **enc)
    elif frame == "transport" and not (c0.free or c1.free):
        s1 = _step_rows(c1)
        _, a_y, a_z = s1
        _, b_y, b_z = _step_rows(c0)
        cross = np.dot(a_y, b_z) - np.dot(a_z, b_y)
        dot = np.dot(a_y, b_y) + np.dot(a_z, b_z)
        if abs(cross) + abs(dot) > 0.0:
            # half the turn on each key, so that swapping the keys (psi -> -psi) gives the
            # same pair of codes: blend(p1, p0, 1 - t) = blend(p0, p1, t)
            psi = -np.arctan2(cross, dot)
            s0 = _step_rows(c0)
            z0s = []
            for code, half in ((c0, -0.5 * psi), (c1, 0.5 * psi)):
                y0, z0 = code.start_frame[:, 1], code.start_frame[:, 2]
                z0s.append(np.cos(half) * z0 - np.sin(half) * y0)
            z0_0, z0_1 = z0s
            turned = _turn_transport_code(c0, -0.5 * psi, s0)
            c0 = turned if turned is not None else encode_polyline(p0, z0=z0_0, name="key 0",
                                                                   **enc)
            turned = _turn_transport_code(c1, 0.5 * psi, s1)
            c1 = turned if turned is not None else encode_polyline(p1, z0=z0_1, name="key 1",
                                                                   **enc)
    if c0.degenerate.any() or c1.degenerate.any():
        tw0, tw1 = _pair_twists(c0, c1, frame)
    else:  # no step is degenerate in only one key: no twists (what _pair_twists returns)
        tw0 = tw1 = np.zeros(len(c0.degenerate))
    if tw0.any():
        c0 = encode_polyline(p0, twist=tw0, z0=z0_0, name="key 0", **enc)
    if tw1.any():
        c1 = encode_polyline(p1, twist=tw1, z0=z0_1, name="key 1", **enc)
    if plane is not None:
        return c0, c1
    if c0.free and c1.free:
        # two straight keys off one plane: the normal of their directions is the one axis
        # both define (any_perpendicular would depend on the world axes)
        z = np.cross(c0.start_frame[:, 0], c1.start_frame[:, 0])
        if np.linalg.norm(z) > FRAME_SIN:
            c0 = encode_polyline(p0, twist=tw0, z0_hint=z, name="key 0", **enc)
            c1 = encode_polyline(p1, twist=tw1, z0_hint=z, name="key 1", **enc)
    elif c0.free and not c1.free:
        c0 = encode_polyline(p0, twist=tw0, z0_hint=_start_hint(c0, c1.anchor_frame[:, 2]),
                             name="key 0", **enc)
    elif c1.free and not c0.free:
        c1 = encode_polyline(p1, twist=tw1, z0_hint=_start_hint(c1, c0.anchor_frame[:, 2]),
                             name="key 1", **enc)
    return c0, c1


def _interpolate_codes(c0, c1, f):
    """Intrinsic variables (rho, theta, phi, twist) of the in-betweens at blend values f (T,)."""
    fc = np.asarray(f, dtype=np.float64)[:, None]
    rho = (1.0 - fc) * c0.rho + fc * c1.rho
    theta = _interpolate_angle(c0.theta, c1.theta, fc)
    if c0.dim == 2:
        return rho, theta, None, None
    phi = (1.0 - fc) * c0.phi + fc * c1.phi
    # a degenerate step's twist jumps from key 0's to key 1's at f = 0.5; exactly there the
    # mean of the two, so that swapping the keys (f -> 1 - f) gives the same in-between
    twist = np.where(fc < 0.5, c0.twist,
                     np.where(fc > 0.5, c1.twist, 0.5 * (c0.twist + c1.twist)))
    return rho, theta, phi, twist


#: Closed polygons: how many evenly spaced chain starts ``closed_chain_start`` tries.
START_CANDIDATES = 8

#: ``closed_chain_start`` judges the starts of longer polygons on every k-th vertex, at most
#: this many (the gap of a densely sampled curve's in-between barely depends on the density).
START_SAMPLE = 2048

#: Gaps within this fraction of the smallest count as equal (the first one wins), so that
#: rounding or noise (a rigid motion, float32 keys) cannot flip the choice between near ties.
START_GAP_TIE = 0.05


def closed_chain_start(p0, p1, frame="transport", candidates=START_CANDIDATES,
                       sample=START_SAMPLE):
    """The vertex a closed pair's chain starts at: the one whose open in-between closes best.

    A closed polygon is coded as an open chain from a start vertex around to itself, and
    the in-between of the codes leaves a gap that closure removes by changing edge lengths.
    That gap depends on the start: the step at the start vertex is not in the code, and
    with transport frames a non-planar key's frames do not return to themselves around the
    loop (holonomy), so the relative twist of the keys' frames is split at the start. A
    large gap needs large corrections, which can make an edge negative. We try
    ``candidates`` evenly spaced starts (vertices floor(i n / k)), reconstruct all their
    in-betweens at f = 1/2 in one batch, and take the start of the smallest gap (ties within
    ``START_GAP_TIE``: the first). Polygons of more than ``sample`` points are judged on
    every k-th vertex (k = ceil(n / sample)), the candidates among those. The choice depends
    only on the keys and the vertex numbering (rigid motions of the keys do not change it),
    never on the anchor.
    """
    n = len(p0)
    stride = -(-n // sample)
    if stride > 1:
        idx = np.arange(0, n, stride)
        try:
            return int(idx[closed_chain_start(p0[idx], p1[idx], frame, candidates, sample)])
        except MorphError:  # the sample is degenerate (e.g. repeated points): judge all
            pass
    k = min(candidates, n)
    starts = np.unique(np.arange(k) * n // k)
    codes = [_encode_pair(p0, p1, True, 0, frame, start=int(s)) for s in starts]
    if len(codes) == 1:
        return int(starts[0])
    half = np.array([0.5])
    parts = [_interpolate_codes(c0, c1, half) for c0, c1 in codes]
    rho, theta, phi, twist = (None if parts[0][i] is None else
                              np.concatenate([p[i] for p in parts]) for i in range(4))
    chains, _ = reconstruct_chain(rho, theta, phi, twist, frame, frame_index=0)
    gaps = fr.row_norm(chains[:, -1] - chains[:, 0])
    return int(starts[np.flatnonzero(gaps <= gaps.min() * (1.0 + START_GAP_TIE))[0]])


def _step_rows(code):
    """The unit step vectors of a 3-D code as coordinate rows (sx, sy, sz), each (m - 1,)."""
    if code.steps is not None:
        return code.steps
    cp = np.cos(code.phi)
    return cp * np.cos(code.theta), cp * np.sin(code.theta), np.sin(code.phi)


def _turn_transport_code(code, psi, steps=None):
    """The transport code after turning F_2 by psi about X0, without encoding again.

    Transported frames all turn by psi about their X, so every step vector s turns by -psi
    about e1. Returns None where that is not exact (half turns at reversals flip the sense)
    or where the turned values would fall on the other side of a degeneracy decision.
    ``steps``: the code's step vectors as rows (``_step_rows``), if already at hand.
    """
    if code.degenerate.any():
        return None
    sx, sy, sz = _step_rows(code) if steps is None else steps
    c, sn = np.cos(psi), np.sin(psi)
    turned = (sx, c * sy + sn * sz, -sn * sy + c * sz)
    theta, phi = _angles_of_rows(*turned)
    if _decided_reversals(theta, phi, turned).any():
        return None
    rot = np.array([[1.0, 0.0, 0.0], [0.0, c, -sn], [0.0, sn, c]])
    return replace(code, theta=theta, phi=phi, start_frame=code.start_frame @ rot,
                   anchor_frame=code.anchor_frame @ rot, steps=turned)


def _start_hint(code, anchor_z):
    """Z0 of a free chain such that its anchor frame's Z turns (about X) onto anchor_z.

    All steps of a free chain are degenerate, and a turn of F_2 by psi about its X turns
    every later frame by psi about its own X, so psi is read off at the anchor frame.
    """
    ya, za = code.anchor_frame[:, 1], code.anchor_frame[:, 2]
    psi = np.arctan2(-np.dot(anchor_z, ya), np.dot(anchor_z, za))
    y0, z0 = code.start_frame[:, 1], code.start_frame[:, 2]
    return np.cos(psi) * z0 - np.sin(psi) * y0


def blend_polyline(p0: Points, p1: Points, t: Times, *, closed: bool = False,
                   closure: bool = True, blend: BlendSpec = "linear", anchor: str = "interpolate",
                   anchor_index: int = 0, frame: str = "transport") -> Shapes:
    """In-between polylines by intrinsic blending (algorithm 19.3.2; 19.2 in 2-D).

    Parameters
    ----------
    p0, p1 : (n, 2) or (n, 3) arrays
        The key polylines, same shape. 2-D keys use the planar algorithm of 19.2 and return
        2-D points; 3-D keys use MSI. A closed polygon is passed without repeating its first
        point.
    t : float or 1-D array of floats in [0, 1]
        Time(s); f(t) of ``blend`` weights the keys.
    closed : bool
        The keys are closed polygons (the closing edge P_{n-1} -> P_0 is part of the code).
    closure : bool
        For closed polygons: adjust edge lengths so the in-between closes (19.3.2-19.3.6, by
        least squares; errata 1, 2). False returns the open reconstruction, whose last
        vertex's edge to P_0 leaves a gap. Open polylines are never closed.
    blend : str or (x1, y1, x2, y2)
        The blend function (``blend_functions.blend_function``): "linear", "smoothstep",
        "ease_in", "ease_out", "ease_in_out" or a CSS cubic-Bezier timing curve.
    anchor : str
        Placement (``anchor.ANCHOR_MODES``): "interpolate" (anchor point on the straight line,
        frame by slerp), "source", "target" (the anchor of key 0 / key 1), "fit" (least-squares
        rigid fit onto the straight-line blend of the keys; independent of anchor_index).
    anchor_index : int
        The anchor vertex (default 0; negative counts from the end). It only places the
        result: a closed polygon's chain starts at the vertex ``closed_chain_start`` picks
        from both keys (the smallest open gap), so its in-between's shape does not depend on
        the anchor (with ``anchor="fit"`` neither does its placement).
    frame : "transport" (default) or "osculating"
        3-D only. "osculating" is MSI exactly as in the chapter (definition 19.3.1: each
        frame's Z is the normal of the last two edges). "transport" carries the frame along
        the chain by minimal rotations (rotation-minimizing frames; X is still the last
        edge): the same exactness and rigid invariance, but no frame flip where a turn
        changes sense and no twist noise on nearly straight runs. The osculating normal of
        a nearly straight step is decided by noise, so on densely sampled curves (a 10^4
        point ring with 1e-6 relative noise) osculating in-betweens wander off and cannot
        be closed, while transport ones stay put; planar keys given in 3-D blend exactly as
        by the planar algorithm of 19.2 with "transport" only.

    Returns
    -------
    (n, d) array for a scalar t, (len(t), n, d) for an array.

    Raises
    ------
    MorphError
        Different point counts or dimensions, NaN, fewer than 3 points of a closed polygon (2
        of an open one), a zero-length key, bad blend / anchor / anchor_index / t, or a
        closure correction that fails (a negative edge length).

    Angles: theta is interpolated by the shorter signed difference (170 and -170 degrees meet
    at 180, not at 0); phi linearly; lengths linearly (open chains keep exactly
    (1 - f) rho0 + f rho1).
    """
    return PolylineBlender(p0, p1, closed=closed, closure=closure, blend=blend, anchor=anchor,
                           anchor_index=anchor_index, frame=frame, _copy=False).at(t)


class PolylineBlender:
    """Blend two key polylines at many times: encodes once, then ``.at(t)`` per frame.

    Same parameters as :func:`blend_polyline` (which is ``PolylineBlender(...).at(t)``);
    bad input raises MorphError here, before any time is asked for. The blender keeps copies
    of the keys (``_copy=False`` is for ``blend_polyline``, whose keys cannot change before
    its one ``.at``).
    """

    def __init__(self, p0: Points, p1: Points, *, closed: bool = False, closure: bool = True,
                 blend: BlendSpec = "linear", anchor: str = "interpolate", anchor_index: int = 0,
                 frame: str = "transport", _copy: bool = True) -> None:
        a0 = _as_points(p0, "key 0", copy=_copy)
        a1 = _as_points(p1, "key 1", copy=_copy)
        if a0.shape != a1.shape:
            raise MorphError(
                f"blend_polyline: the keys differ in shape: key 0 has {a0.shape[0]} points of "
                f"dimension {a0.shape[1]}, key 1 has {a1.shape[0]} of dimension {a1.shape[1]}"
            )
        if not isinstance(closed, (bool, np.bool_)):
            raise MorphError(f"blend_polyline: closed must be True or False, got {closed!r}")
        if frame not in FRAME_KINDS:
            raise MorphError(f"blend_polyline: unknown frame {frame!r}; use one of "
                             f"{', '.join(FRAME_KINDS)}")
        self.mode = anc.check_anchor_mode(anchor)
        self.f_of_t = blend_function(blend)
        if not isinstance(closure, (bool, np.bool_)):  # 'no' would read as True
            raise MorphError(f"blend_polyline: closure must be True or False, got {closure!r}")
        # keys of extreme size (1e200) are scaled by a power of two (exact) into range
        self._unit = fr.power_of_two_unit(a0, a1)
        if self._unit != 1.0:
            a0, a1 = a0 / self._unit, a1 / self._unit
        self.closed, self.closure, self.frame = bool(closed), bool(closure), frame
        self.keys = (a0, a1)
        # closed: the chain start is chosen from the keys, the anchor only places the result
        _check_counts(a0.shape[0], self.closed, "key 0")
        self.start = closed_chain_start(a0, a1, frame) if self.closed else 0
        self.codes = _encode_pair(a0, a1, self.closed, anchor_index, frame, start=self.start)

    def at(self, t: Times) -> Shapes:
        """In-between(s) at time t (a number -> (n, d); a 1-D array -> (len(t), n, d))."""
        times, scalar = check_times(t, "blend_polyline")
        f = np.atleast_1d(np.asarray(self.f_of_t(times), dtype=np.float64))
        c0, c1 = self.codes
        a0, a1 = self.keys
        rho, theta, phi, twist = _interpolate_codes(c0, c1, f)
        chains, anchor_frame = reconstruct_chain(rho, theta, phi, twist, self.frame,
                                                 frame_index=c0.anchor_frame_index)
        if self.closed and self.closure:
            lo = CLOSURE_SHRINK * np.minimum(c0.rho, c1.rho)
            hi = CLOSURE_GROW * np.maximum(c0.rho, c1.rho)
            chains = _close_chains(chains, max(c0.size, c1.size), times, c0.order, (lo, hi))
        n = a0.shape[0]
        chains = chains[:, :n]  # a closed chain repeats its start point at the end
        order = c0.order[:n]
        canon_point = chains[:, c0.anchor_vertex]
        if self.mode == "fit":
            placed = anc.place(
                chains, self.mode, f, canon_point=canon_point, canon_frame=anchor_frame,
                key0=(c0.anchor_point, c0.anchor_frame, a0[order]),
                key1=(c1.anchor_point, c1.anchor_frame, a1[order]),
            )
        else:  # anc.place's rigid motion, as one matrix product per time
            to_point, to_frame = anc.anchor_targets(self.mode, c0.anchor_point, c0.anchor_frame,
                                                    c1.anchor_point, c1.anchor_frame, f)
            rot = to_frame @ np.swapaxes(anchor_frame, -1, -2)
            shift = to_point - np.einsum("tij,tj->ti", rot, canon_point)
            placed = chains @ np.swapaxes(rot, -1, -2) + shift[:, None, :]
        if self._unit != 1.0:
            placed = placed * self._unit
        if not self.closed:  # an open chain is in vertex order already
            return placed[0] if scalar else placed
        out = np.empty((len(f), n, a0.shape[1]))
        out[:, order] = placed
        return out[0] if scalar else out
