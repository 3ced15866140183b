"""The anchor frame (algorithm 19.3.2 step 3): where an in-between is placed.

An intrinsic code fixes a shape only up to a rigid motion (theorems 19.2.1 and 19.3.1); the
anchor - a start point P0 with its initial frame (X0, Z0) - fixes the placement. Engines
reconstruct the in-between in a canonical placement and then call :func:`place` here.

Modes (``ANCHOR_MODES``):

``"interpolate"``  P0 on the straight line between the keys' anchor points, the frame by
                   quaternion slerp between the keys' anchor frames (2-D: the frame angle by
                   the shorter signed difference).
``"source"``       P0 and the frame stay where they are in key 0.
``"target"``       P0 and the frame stay where they are in key 1.
``"fit"``          the least-squares proper rigid fit (Kabsch) of the in-between onto the
                   straight-line blend ``(1 - f) k0 + f k1`` of the keys; the result does not
                   depend on which vertex is the anchor.

Frames are rotation matrices whose columns are the frame axes: (3, 3) in 3-D, (2, 2) in 2-D
(columns X0 and its left normal).
"""

import numpy as np

from . import frames as fr
from .errors import MorphError
from .tolerances import tol

ANCHOR_MODES = ("interpolate", "source", "target", "fit")


def check_anchor_mode(mode):
    """Return the normalized mode name; MorphError for an unknown mode or one that is not a
    string (an array would compare element by element)."""
    if not isinstance(mode, str):
        raise MorphError(f"anchor: the mode must be one of {', '.join(ANCHOR_MODES)}, "
                         f"got {type(mode).__name__} {mode!r}")
    name = mode.strip().lower()
    if name not in ANCHOR_MODES:
        raise MorphError(f"anchor: unknown mode {mode!r}; use one of {', '.join(ANCHOR_MODES)}")
    return name


def rotation_2d(angle):
    """2x2 rotation matrices (..., 2, 2) of angles (...)."""
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def wrap_angle(a):
    """Angles wrapped to (-pi, pi]."""
    a = np.asarray(a, dtype=np.float64)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


#: Two rotations whose relative rotation has |cos(angle / 2)| at most this are half a turn
#: apart: both ways round are as short, and the quaternions' signs - rounding, which a rigid
#: motion of the keys changes - would choose. Far above rounding, far below a visible angle.
HALF_TURN_COS = 1e-9


def shorter_turn(rel):
    """Relative rotations (..., 4) as the quaternion of the shorter way (w >= 0).

    Half a turn (``|w| <= HALF_TURN_COS``) either way is as short; the way is then the
    turn about the axis whose first clearly nonzero coordinate (x, then y, then z, in the
    frame the rotation is relative to) is positive: a property of the rotation itself, so
    rigid motions of the keys (which leave relative rotations unchanged) keep the way.
    """
    rel = np.array(rel, dtype=np.float64)
    w, vec = rel[..., 0], rel[..., 1:]
    flip = w < 0.0
    tie = np.abs(w) <= HALF_TURN_COS
    if np.any(tie):
        first = np.argmax(np.abs(vec) > HALF_TURN_COS, axis=-1)
        lead = np.take_along_axis(vec, first[..., None], axis=-1)[..., 0]
        flip = np.where(tie, lead < 0.0, flip)
    return np.where(flip[..., None], -rel, rel)


def slerp_rotations(q0, q1, f):
    """Quaternion slerp from q0 to q1 (..., 4) at f (scalar, or (T,) against q of shape
    (4,)) the shorter way, half-turn ties by ``shorter_turn``. Exact at f = 0, q1 (up to
    sign and rounding) at f = 1."""
    q0 = fr.unit(q0)
    rel = shorter_turn(fr.quat_mul(fr.quat_conj(q0), fr.unit(q1)))
    vec_len = fr.row_norm(rel[..., 1:])
    half = np.arctan2(vec_len, rel[..., 0])
    axis = rel[..., 1:] / np.where(vec_len > 0.0, vec_len, 1.0)[..., None]
    f = np.asarray(f, dtype=np.float64)
    if f.ndim and half.ndim:  # one f per rotation pair
        f = f.reshape(half.shape)
    a = f * half  # (T,) for one pair and many f
    step = np.concatenate([np.cos(a)[..., None], np.sin(a)[..., None] * axis], axis=-1)
    return fr.unit(fr.quat_mul(q0, step))


def interpolate_frames(r0, r1, f):
    """Frames between r0 and r1 (d, d) at blend values f (T,) -> (T, d, d).

    3-D: quaternion slerp along the shorter arc; 2-D: the angle by the shorter signed
    difference (half-turn ties: ``slerp_rotations``, counterclockwise in 2-D). Exact at
    f = 0 and (up to rounding) f = 1.
    """
    r0 = np.asarray(r0, dtype=np.float64)
    r1 = np.asarray(r1, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64).reshape(-1)
    if r0.shape == (2, 2):
        a0 = np.arctan2(r0[1, 0], r0[0, 0])
        a1 = np.arctan2(r1[1, 0], r1[0, 0])
        delta = wrap_angle(a1 - a0)
        # half a turn: always counterclockwise (rounding of the angles, which a rotation of
        # the keys changes, would choose otherwise)
        delta = np.where(np.abs(delta) > np.pi - HALF_TURN_COS, np.pi, delta)
        # symmetric form: exact at both ends
        angle = np.where(f < 0.5, a0 + f * delta, a1 - (1.0 - f) * delta)
        return rotation_2d(angle)
    q0 = fr.quat_from_matrix(r0)
    q1 = fr.quat_from_matrix(r1)
    return fr.matrix_from_quat(slerp_rotations(q0, q1, f))


def anchor_targets(mode, p0, r0, p1, r1, f):
    """Anchor point (T, d) and frame (T, d, d) at blend values f (T,) for a non-fit mode."""
    mode = check_anchor_mode(mode)
    f = np.asarray(f, dtype=np.float64).reshape(-1)
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    if mode == "interpolate":
        point = (1.0 - f)[:, None] * p0 + f[:, None] * p1
        frame = interpolate_frames(r0, r1, f)
    elif mode == "source":
        point = np.broadcast_to(p0, (len(f),) + p0.shape)
        frame = np.broadcast_to(r0, (len(f),) + np.shape(r0))
    elif mode == "target":
        point = np.broadcast_to(p1, (len(f),) + p1.shape)
        frame = np.broadcast_to(r1, (len(f),) + np.shape(r1))
    else:
        raise MorphError("anchor: 'fit' has no anchor targets; use fit_to_linear_blend")
    return point, frame


def move_rigidly(points, from_point, from_frame, to_point, to_frame):
    """Apply per time the rigid motion taking (from_point, from_frame) to (to_point, to_frame).

    points (T, n, d); points (T, d); frames (T, d, d). Returns (T, n, d).
    """
    rot = to_frame @ np.swapaxes(from_frame, -1, -2)
    return np.einsum("tij,tnj->tni", rot, points - from_point[:, None, :]) + to_point[:, None, :]


def settle_free_fits(rot, shapes, target, reference):
    """Rigid fits ``rot`` (m, 3, 3) of ``shapes`` (m, n, 3) onto ``target`` ((n, 3) or
    (m, n, 3)), made unique where the fit is free to turn about one axis: where the
    cross-covariance of shape and target has rank one (the target is one line - a 3 x 3
    torus grid is four collinear points - or the shape's second direction is square to the
    target's), any turn about the target's matched direction b fits as well, and the fit's
    own choice is rounding that a rigid motion of the keys changes. There each fit is
    turned about b to the rotation nearest ``reference`` (m, 3, 3), the fit onto the other
    key; unchanged elsewhere.

    Nearest in the Frobenius norm: with R(phi) the turn by phi about b, trace(R(phi)^T M),
    M = reference rot^T, is b.M.b + cos(phi) (tr M - b.M.b) + sin(phi) s with s the pairing
    of M's antisymmetric part with b: phi = atan2(s, tr M - b.M.b).
    """
    shapes = np.asarray(shapes, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    src = shapes - shapes.mean(axis=-2, keepdims=True)
    dst = target - target.mean(axis=-2, keepdims=True)  # once for one target
    cov = np.swapaxes(src, -1, -2) @ dst  # (m, 3, 3); fits maximise trace(R cov): R u = v
    _, sing, vt = np.linalg.svd(cov)
    free = (sing[:, 0] > 0.0) & (sing[:, 1] <= tol.collinear_sin * sing[:, 0])
    if not free.any():
        return rot
    rot = np.array(rot, dtype=np.float64, copy=True)
    b = vt[free, 0]  # (k, 3) the target side of the one matched direction
    m = reference[free] @ np.swapaxes(rot[free], -1, -2)
    bmb = np.einsum("ki,kij,kj->k", b, m, b)
    cos_part = np.trace(m, axis1=-2, axis2=-1) - bmb
    sin_part = (b[:, 0] * (m[:, 2, 1] - m[:, 1, 2]) + b[:, 1] * (m[:, 0, 2] - m[:, 2, 0])
                + b[:, 2] * (m[:, 1, 0] - m[:, 0, 1]))
    phi = np.arctan2(sin_part, cos_part)
    zero = np.zeros(b.shape[0])
    cross = np.stack([np.stack([zero, -b[:, 2], b[:, 1]], -1),
                      np.stack([b[:, 2], zero, -b[:, 0]], -1),
                      np.stack([-b[:, 1], b[:, 0], zero], -1)], -2)
    bb = np.einsum("ki,kj->kij", b, b)
    c, s = np.cos(phi)[:, None, None], np.sin(phi)[:, None, None]
    rot[free] = (bb + c * (np.eye(3) - bb) + s * cross) @ rot[free]
    return rot


def frame_from_nodes(origin, nodes, floor):
    """A frame (3, 3) at ``origin`` (3,) built from the geometry of ``nodes`` (k, 3), for a
    root triangle that has none (its corners coincide or are collinear): X towards the first
    node farther than ``floor`` from the origin, Z the normal of X and the first node after
    it that is off that line (by more than ``tol.collinear_sin`` of its distance and the
    floor). Taken in a fixed (topological) order of the nodes, it turns along with any rigid
    motion of them, where the degenerate triangle's own frame would be rounding noise.

    Returns (frame, first): ``first`` the index of the X node, -1 (and the world axes) if
    every node is within the floor of the origin. Nodes all on one line: Z is any
    perpendicular (``frames.any_perpendicular``); such a key is the same under every turn
    about X, so the choice changes no distance or angle measured in it.
    """
    d = np.asarray(nodes, dtype=np.float64) - origin
    length = np.linalg.norm(d, axis=1)
    far = np.flatnonzero(length > floor)
    if far.size == 0:
        return np.eye(3), -1
    first = int(far[0])
    x = d[first] / length[first]
    off = np.cross(x, d)
    off_len = np.linalg.norm(off, axis=1)
    side = np.flatnonzero(off_len > np.maximum(tol.collinear_sin * length, floor))
    if side.size == 0:
        z = fr.any_perpendicular(x[None])[0]
    else:
        z = off[side[0]] / off_len[side[0]]
    return np.stack([x, np.cross(z, x), z], axis=-1), first


#: An anchor triangle of at most this quality (``anchor_quality``) in a key has
#: no frame (its corners coincide or are collinear to rounding): placements fall back to
#: the rigid fit.
ANCHOR_FRAMELESS = 1e-9


def anchor_quality(points, tri):
    """Shape quality (as ``marching.triangle_quality``: 1 equilateral, 0 degenerate) of the
    triangle ``tri`` (3,) of ``points`` (n, 3), its area from the cross product: accurate to
    rounding of the edges' product, where the product form's cancellation leaves ~1e-8 on a
    collinear triangle, above ``ANCHOR_FRAMELESS``."""
    a, b, c = (np.asarray(points, dtype=np.float64)[k] for k in tri)
    u, v = b - a, c - a
    squares = 2.0 * (u @ u + v @ v - u @ v)
    if squares <= 0.0:
        return 0.0
    return float(2.0 * np.sqrt(3.0) * np.linalg.norm(np.cross(u, v)) / squares)


def frameless_fallback(mode, key0, key1, qualities):
    """The placement for an anchor triangle of ``qualities`` (one per key): unchanged
    (mode, key0, key1, None) while it has a frame in both keys; otherwise the rigid fit,
    whose frame is the whole shape's: onto the straight line ("interpolate"), or onto the
    key the mode names ("source", "target"; that key's anchor in both slots, and both
    keys' points as ``line_reference`` for ``place``). key0, key1: ``place``'s tuples."""
    if mode == "fit" or min(qualities) > ANCHOR_FRAMELESS:
        return mode, key0, key1, None
    if mode == "source":
        return "fit", key0, key0, (key0[2], key1[2])
    if mode == "target":
        return "fit", key1, key1, (key0[2], key1[2])
    return "fit", key0, key1, None


def fit_to_linear_blend(points, k0, k1, f, line_reference=None):
    """Rigidly place each in-between (T, n, d) onto the straight-line blend of keys k0, k1.

    ``line_reference`` (both keys' points (n, d), in order, or per time (T, n, d)), with k0
    and k1 the same key: where the fit onto that key is free to turn about an axis
    (``settle_free_fits``: the key is one line, say), the turn is the one nearest the fit
    onto the straight line of the two references, not rounding."""
    f = np.asarray(f, dtype=np.float64).reshape(-1)
    target = (1.0 - f)[:, None, None] * k0[None] + f[:, None, None] * k1[None]
    rot, trans = fr.rigid_fit(points, target)
    if line_reference is not None and points.shape[-1] == 3:
        a, b = line_reference
        straight = (1.0 - f)[:, None, None] * a + f[:, None, None] * b
        rot = settle_free_fits(rot, points, target, fr.rigid_fit(points, straight)[0])
        trans = target.mean(axis=1) - np.einsum("tij,tj->ti", rot, points.mean(axis=1))
    return np.einsum("tij,tnj->tni", rot, points) + trans[:, None, :]


def place(points, mode, f, *, canon_point, canon_frame, key0=None, key1=None,
          line_reference=None):
    """Place canonical in-betweens by an anchor mode.

    Parameters
    ----------
    points : (T, n, d)
        In-betweens in any placement.
    mode : str
        One of ``ANCHOR_MODES``.
    f : (T,)
        Blend values f(t).
    canon_point, canon_frame : (T, d), (T, d, d)
        Where the anchor point and anchor frame are in ``points``.
    key0, key1 : tuple (anchor_point (d,), anchor_frame (d, d), all_points (n, d))
        The keys' anchors in world space and their points (the points are used by "fit").
    line_reference : ((n, d), (n, d)), optional
        "fit" onto one key (key0 and key1 the same): both keys' points, whose straight line
        decides the turn where that fit is free about an axis (``fit_to_linear_blend``).

    Returns
    -------
    (T, n, d) array.
    """
    mode = check_anchor_mode(mode)
    if mode == "fit":
        return fit_to_linear_blend(points, key0[2], key1[2], f, line_reference)
    to_point, to_frame = anchor_targets(mode, key0[0], key0[1], key1[0], key1[1], f)
    return move_rigidly(points, canon_point, canon_frame, to_point, to_frame)
