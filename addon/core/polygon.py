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
(w + x i) + (y + z i) j (``frames.prefix_product_pairs``) and reads each edge off its frame's first
column. Long arrays are processed in blocks that stay in cache.

Repeated vertices (edges shorter than ``tol.coincident`` times the size): the
epsilon rule of 19.3.1 spreads a run P_i = .. = P_{i+k} along the chord from the previous
to the next edge. We use it for the *directions* of the repeated edges only and keep their
true (zero) lengths, so the keys are still reproduced exactly and the angles stay defined.

Closed polygons: the chain starts at a vertex chosen from both keys (``closed_chain_start``:
the smallest gap of the open in-between at f = 1/2 over a few candidate starts), not at the
anchor; the anchor only places the result, so the in-between's shape does not depend on it.

This module blends: :func:`blend_polyline` (the facade), :class:`PolylineBlender` (encode
once, blend at many times), :func:`closed_chain_start`. The parts it blends with:
``polyline_code`` (``encode_polyline``, ``decode_polyline``, ``reconstruct_chain``),
``polyline_rotations`` (the step rotations and their prefix products) and ``polyline_closure``
(``closure_correction``, the bounded closure).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import anchor as anc
from . import frames as fr
from .blend_functions import blend_function, check_times
from .errors import MorphError
from .marching import shortest_angle
from .polyline_closure import close_chains
from .polyline_code import (
    angles_of_rows,
    as_points,
    check_counts,
    decided_reversals,
    encode_polyline,
    reconstruct_chain,
)
from .polyline_rotations import FRAME_KINDS, FRAME_SIN
from .types import BlendSpec, Points, Shapes, Times

#: The bounded closure keeps each edge length within [CLOSURE_SHRINK min(l0, l1),
#: CLOSURE_GROW max(l0, l1)] of the keys' lengths of that edge.
CLOSURE_SHRINK = 0.5
CLOSURE_GROW = 2.0

# --- blending -----------------------------------------------------------------------------


def _interpolate_angle(a0, a1, f):
    """(1 - f) a0 + f a1 along the shorter signed difference, exact at both ends.

    Half a turn apart (a step that folds back in one key and goes straight on in the
    other: the reversal's theta is +-pi by the rounding of its tiny y component, which a
    rigid motion changes) both ways are as short: ``marching.shortest_angle`` picks the way
    by where it passes, as the mesh engines do."""
    delta = shortest_angle(a0, a1)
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


def pair_twists(c0, c1, frame="osculating"):
    """Twists that make a key's degenerate steps continue the in-between's frames.

    Near f = 0 the in-between step s(f) leaves the degenerate key-0 step along the direction
    b = atan2(dphi, cos(theta0) dtheta) in the (y, z) plane (near f = 1 key 1 likewise), and
    the regular rotation Q(s(f)) tends to a limit that depends on b: R_x(b) for osculating
    frames near +e1 (R_x(-b) after the half turn of a reversal), and the half turn about
    (0, -sin b, cos b) = R_z(pi) R_x(-2 b) for transport frames at a reversal.
    """
    dth = shortest_angle(c0.theta, c1.theta)  # the way the in-between turns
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


def encode_pair(p0, p1, closed, anchor_index, frame="transport", start=None):
    """Codes of both keys, made compatible where the code leaves a choice (3-D).

    * At a step degenerate in one key only (collinear with osculating frames, a reversal
      with transport frames) that key gets the twist the in-between approaches
      (``pair_twists``), so nothing jumps next to that key.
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
        s1 = step_rows(c1)
        _, a_y, a_z = s1
        _, b_y, b_z = step_rows(c0)
        cross = fr.long_dot(a_y, b_z) - fr.long_dot(a_z, b_y)
        dot = fr.long_dot(a_y, b_y) + fr.long_dot(a_z, b_z)
        if abs(cross) + abs(dot) > 0.0:
            # half the turn on each key, so that swapping the keys (psi -> -psi) gives the
            # same pair of codes: blend(p1, p0, 1 - t) = blend(p0, p1, t)
            psi = -np.arctan2(cross, dot)
            s0 = step_rows(c0)
            z0s = []
            for code, half in ((c0, -0.5 * psi), (c1, 0.5 * psi)):
                y0, z0 = code.start_frame[:, 1], code.start_frame[:, 2]
                z0s.append(np.cos(half) * z0 - np.sin(half) * y0)
            z0_0, z0_1 = z0s
            turned = turn_transport_code(c0, -0.5 * psi, s0)
            c0 = turned if turned is not None else encode_polyline(p0, z0=z0_0, name="key 0",
                                                                   **enc)
            turned = turn_transport_code(c1, 0.5 * psi, s1)
            c1 = turned if turned is not None else encode_polyline(p1, z0=z0_1, name="key 1",
                                                                   **enc)
    if c0.degenerate.any() or c1.degenerate.any():
        tw0, tw1 = pair_twists(c0, c1, frame)
    else:  # no step is degenerate in only one key: no twists (what pair_twists returns)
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
        z = straight_keys_normal([c0.start_frame[:, 0], c1.start_frame[:, 0]])
        if z is not None:
            c0 = encode_polyline(p0, twist=tw0, z0_hint=z, name="key 0", **enc)
            c1 = encode_polyline(p1, twist=tw1, z0_hint=z, name="key 1", **enc)
    elif c0.free and not c1.free:
        c0 = encode_polyline(p0, twist=tw0, z0_hint=start_hint(c0, c1.anchor_frame[:, 2]),
                             name="key 0", **enc)
    elif c1.free and not c0.free:
        c1 = encode_polyline(p1, twist=tw1, z0_hint=start_hint(c1, c0.anchor_frame[:, 2]),
                             name="key 1", **enc)
    return c0, c1


def interpolate_codes(c0, c1, f):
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
    codes = [encode_pair(p0, p1, True, 0, frame, start=int(s)) for s in starts]
    if len(codes) == 1:
        return int(starts[0])
    half = np.array([0.5])
    parts = [interpolate_codes(c0, c1, half) for c0, c1 in codes]
    rho, theta, phi, twist = (None if parts[0][i] is None else
                              np.concatenate([p[i] for p in parts]) for i in range(4))
    chains, _ = reconstruct_chain(rho, theta, phi, twist, frame, frame_index=0)
    gaps = fr.row_norm(chains[:, -1] - chains[:, 0])
    return int(starts[np.flatnonzero(gaps <= gaps.min() * (1.0 + START_GAP_TIE))[0]])


def step_rows(code):
    """The unit step vectors of a 3-D code as coordinate rows (sx, sy, sz), each (m - 1,)."""
    if code.steps is not None:
        return code.steps
    cp = np.cos(code.phi)
    return cp * np.cos(code.theta), cp * np.sin(code.theta), np.sin(code.phi)


def turn_transport_code(code, psi, steps=None):
    """The transport code after turning F_2 by psi about X0, without encoding again.

    Transported frames all turn by psi about their X, so every step vector s turns by -psi
    about e1. Returns None where that is not exact (half turns at reversals flip the sense)
    or where the turned values would fall on the other side of a degeneracy decision.
    ``steps``: the code's step vectors as rows (``step_rows``), if already at hand.
    """
    if code.degenerate.any():
        return None
    sx, sy, sz = step_rows(code) if steps is None else steps
    c, sn = np.cos(psi), np.sin(psi)
    turned = (sx, c * sy + sn * sz, -sn * sy + c * sz)
    theta, phi = angles_of_rows(*turned)
    if decided_reversals(theta, phi, turned).any():
        return None
    rot = np.array([[1.0, 0.0, 0.0], [0.0, c, -sn], [0.0, sn, c]])
    return replace(code, theta=theta, phi=phi, start_frame=code.start_frame @ rot,
                   anchor_frame=code.anchor_frame @ rot, steps=turned)


def straight_keys_normal(directions):
    """The normal (3,), not unit, of the first two directions (3,) of the list that are not
    parallel (to ``FRAME_SIN``), in list order; None if all are: the one axis that straight
    keys off one plane define (any_perpendicular would depend on the world axes)."""
    for k, a in enumerate(directions):
        for b in directions[k + 1:]:
            z = np.cross(a, b)
            if np.linalg.norm(z) > FRAME_SIN:
                return z
    return None


def start_hint(code, anchor_z):
    """Z0 of a free chain such that its anchor frame's Z turns (about X) onto anchor_z.

    All steps of a free chain are degenerate, and a turn of F_2 by psi about its X turns
    the whole chain of frames by psi about the chain's line (the encode commutes with that
    world rotation, twists included), so psi is read off at the anchor frame. Its X runs
    along X0 or against it (a polygon folded onto its line runs back along the closing
    edge): against it, the world turn about X0 is the anchor frame's turn about its own X
    reversed, and without that sign the result kept part of the start frame's arbitrary
    turn (which a rigid motion of the keys changes).
    """
    ya, za = code.anchor_frame[:, 1], code.anchor_frame[:, 2]
    along = np.sign(np.dot(code.start_frame[:, 0], code.anchor_frame[:, 0]))
    psi = along * np.arctan2(-np.dot(anchor_z, ya), np.dot(anchor_z, za))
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
        a0 = as_points(p0, "key 0", copy=_copy)
        a1 = as_points(p1, "key 1", copy=_copy)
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
        check_counts(a0.shape[0], self.closed, "key 0")
        self.start = closed_chain_start(a0, a1, frame) if self.closed else 0
        self.codes = encode_pair(a0, a1, self.closed, anchor_index, frame, start=self.start)

    def at(self, t: Times) -> Shapes:
        """In-between(s) at time t (a number -> (n, d); a 1-D array -> (len(t), n, d))."""
        times, scalar = check_times(t, "blend_polyline")
        f = np.atleast_1d(np.asarray(self.f_of_t(times), dtype=np.float64))
        c0, c1 = self.codes
        a0, a1 = self.keys
        rho, theta, phi, twist = interpolate_codes(c0, c1, f)
        chains, anchor_frame = reconstruct_chain(rho, theta, phi, twist, self.frame,
                                                 frame_index=c0.anchor_frame_index)
        if self.closed and self.closure:
            lo = CLOSURE_SHRINK * np.minimum(c0.rho, c1.rho)
            hi = CLOSURE_GROW * np.maximum(c0.rho, c1.rho)
            chains = close_chains(chains, max(c0.size, c1.size), times, c0.order, (lo, hi))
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
            placed = fr.rotate_points(chains, rot) + shift[:, None, :]
        if self._unit != 1.0:
            placed = placed * self._unit
        if not self.closed:  # an open chain is in vertex order already
            return placed[0] if scalar else placed
        out = np.empty((len(f), n, a0.shape[1]))
        out[:, order] = placed
        return out[0] if scalar else out
