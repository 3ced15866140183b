"""Intrinsic codes of polylines: encode a chain into lengths and angles, decode it back.

``PolylineCode`` holds a chain's code (edge lengths, turning or spherical angles, twists);
``encode_polyline`` and ``decode_polyline`` are an exact round trip, ``reconstruct_chain``
rebuilds many in-betweens in one batch. See ``polygon``'s module docstring for the
definitions and the frame conventions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import anchor as anc
from . import frames as fr
from .errors import MorphError
from .polyline_rotations import (
    FRAME_KINDS,
    FRAME_SIN,
    frame_matrix,
    frames_3d,
    start_normal,
    step_rotation_pairs,
    step_vectors,
    transport_frame_quats,
)
from .tolerances import tol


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


def as_points(points, name, copy=True):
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


def check_counts(n, closed, name):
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


def angles_of_rows(x, y, z):
    """(theta, phi) of vectors given as coordinate rows: ``frames.to_spherical`` without rho."""
    theta = np.arctan2(y, x)
    theta[theta == -np.pi] = np.pi
    return theta, np.arctan2(z, fr.hypot_unit(x, y))


def decided_reversals(theta, phi, steps):
    """The decoder's degeneracy rule for transport frames (``step_vectors``: a reversal)
    on stored angles, evaluated only where it can hold: backward steps (s_x < 0) whose
    |e1 x s| is within twice FRAME_SIN (the angles reproduce the unit step to ~1e-16, far
    inside that margin). The same decision as on all steps. ``steps``: (sx, sy, sz) rows."""
    sx, sy, sz = steps
    decided = np.zeros(theta.shape, dtype=bool)
    back = np.flatnonzero(sx < 0.0)
    near = back[fr.hypot_unit(sy[back], sz[back]) <= 2.0 * FRAME_SIN]
    if near.size:
        decided[near] = step_vectors(theta[near], phi[near], "transport")[-1]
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
    start, free = start_normal(d, sin_turn, z0_hint, z0)
    first = frame_matrix(d[0], start)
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
        theta[i:e], phi[i:e] = angles_of_rows(cos_turn[i:e], by_, bz_)
        if i < frame_index <= e:  # the anchor frame F_j is built from the axis of step j - 1
            anchor_axis, anchor_turn = axis[:, frame_index - 1 - i].copy(), turn[frame_index - 1 - i]
        prev = axis[:, n - 1].copy()
    steps = (cos_turn, sy, sz)
    if decided_reversals(theta, phi, steps).any():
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
    start, free = start_normal(d, sin_turn, z0_hint, z0)
    for _ in range(8):
        if frame == "transport":
            # the minimal rotation is well conditioned: measure in the quaternion frames
            q = transport_frame_quats(d, degenerate, twist, start)
            s = _rotate(fr.quat_conj(q[:-1]), d[1:])
            first, anchor = frame_matrix(d[0], start), fr.matrix_from_quat(q[frame_index])
        else:
            frames = frames_3d(d, degenerate, twist, start)
            # s_k = F_k^T d_k, taken as e1 + F_k^T (d_k - X_k): the small components of a
            # nearly straight step then carry no rounding of the frame's orthogonality
            s = np.einsum("kji,kj->ki", frames[:-1], d[1:] - frames[:-1, :, 0])
            s[:, 0] += 1.0
            first, anchor = frames[0], frames[frame_index]
        _, theta, phi = fr.to_spherical(s)
        # the decoder's rule on the stored values decides; re-run until both agree
        decided = step_vectors(theta, phi, frame)[-1]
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
    pts = as_points(points, name, copy=False)  # read only here
    n, dim = pts.shape
    check_counts(n, closed, name)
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
                step_rotation_pairs(theta[:, cols], phi[:, cols], None if tw is None else
                                tw[:, cols], frame, out=q_steps[:, :, cols])
            q[:, :, 1:] = fr.prefix_product_pairs(q_steps)
        # d_k = F_k e1 (Q(s) e1 = s, so F_{k+1} e1 = F_k s_k): the frames' first columns
        w, x, y, z = q[0].real, q[0].imag, q[1].real, q[1].imag
        points = np.zeros((T, m + 1, 3))
        np.cumsum(rho * (1.0 - 2.0 * (y * y + z * z)), axis=1, out=points[:, 1:, 0])
        np.cumsum(rho * (2.0 * (x * y + w * z)), axis=1, out=points[:, 1:, 1])
        np.cumsum(rho * (2.0 * (x * z - w * y)), axis=1, out=points[:, 1:, 2])
        frames = fr.matrix_from_quat(fr.quat_from_pairs(q if frame_index is None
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
