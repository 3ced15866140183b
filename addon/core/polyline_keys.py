"""Polylines through K >= 2 keys: :func:`blend_polyline_keys` and :class:`PolylineKeysBlender`.

Each key is encoded once (``plc.encode_polyline``: edge lengths rho, turning angles
theta, 3-D latitudes phi) in one gauge for the whole sequence, the codes are combined with
the weights of ``keyframes.KeyTimeline`` for time t, and the result is decoded (and closed,
for closed polygons) as by the two-key engine.

One gauge along the sequence (3-D, transport frames): a code depends on the start normal Z0
of its chain; the keys' Z0 are turned about X0 so that each key's turn vectors best match
the previous (non-straight) key's (in a cyclic sequence the first key's the last's too, the
misfit round the cycle shared by all pairs), and the common turn left is centred on the keys
(each key turned by its fitted angle less the mean of all: ``_gauge_turns``), the K-key form of
``polygon.encode_pair``'s "each key takes half the fit". Keys in one common plane all
take its normal. A step that is degenerate in a key but not in its neighbour gets the twist
the in-between approaches. With transport frames that is the twist for the curve's tangent
at the key (``_tangent_twists``): the twist towards the next key turned the chain after
such a step by 5-6 % of the size just before and after the key, and made a reversed
sequence differ. Osculating frames keep the twist towards the next key (towards the
previous one for the last key), except with "smooth": their limits on the two sides of the
key differ (R_x(b) against R_x(b + pi), ``polygon.pair_twists``), so no one twist continues
both, and such a key has two codes, one per side of its time (``_osculating_sides``). A
straight key (no turn at all) turns like its nearest non-straight neighbour. Angles theta
are unwrapped along the sequence (each within pi of the previous key's: the shorter way
between consecutive keys).

"linear" blends each segment's own two-key codes instead (``polygon.encode_pair`` of its
two keys, with the sequence's closed chain start) and closes with those two keys' bounds:
every segment is the two-key blend of its keys, so two keys give ``blend_polyline`` to the
last bit and a reversed sequence gives the same in-betweens. Linear is only C0 at a key,
where both segments' codes decode to the key itself.

Closure (closed polygons): ``plz.close_chains`` with every edge kept within
[CLOSURE_SHRINK min_k rho_k, CLOSURE_GROW max_k rho_k] over the keys the in-between combines:
a linear segment's two; all keys for "smooth" and "bspline", whose weights reach past the
segment (bounds that changed from segment to segment would jump where a key's weight
leaves them).

Placement (``anchor``): "interpolate" puts the anchor point on the weighted combination of
the keys' anchor points and turns the anchor frame by ``keyframes.blend_rotations`` (C1 for
"smooth"; the slerp of the segment's keys for "linear"); "source" and "target" keep the
first and the last key's anchor (for "linear" its frame carried into each segment's gauge:
``PolylineKeysBlender._carried_anchor``); "fit" fits each in-between onto the same weighted
combination of the keys' points. A 3-D "source" / "target" key that is one line has no
anchor frame: the in-between is then fitted rigidly onto that key, its free turn about the
line settled by the fit onto the weighted keys (``anchor.frameless_fallback``, as for K-key
meshes). Keys that are all one line share the normal of the first two non-parallel ones.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import anchor as anc
from . import frames as fr
from . import keyframes as kf
from . import polygon as pg
from . import polyline_closure as plz
from . import polyline_code as plc
from . import polyline_rotations as plr
from .errors import MorphError
from .marching import shortest_angle
from .types import Points, Shapes, Times


def _encode_sequence(keys, closed, anchor_index, frame, start, timeline=None):
    """Codes of all keys in one gauge (see the module docstring and ``_gauge_turns``); two
    keys give ``polygon.encode_pair``'s codes (to rounding)."""
    enc = dict(closed=closed, anchor_index=anchor_index, frame=frame, start=start)
    cyclic = timeline is not None and timeline.cyclic
    names = [f"key {k}" for k in range(len(keys))]
    codes = [plc.encode_polyline(p, name=nm, **enc) for p, nm in zip(keys, names)]
    if codes[0].dim == 2:
        return codes
    count = len(keys)
    z0s = [None] * count
    plane = (fr.plane_of(*fr.scatter(tuple(keys)), lambda: np.concatenate(keys))
             if frame == "transport" else None)
    if plane is not None:
        normal = np.cross(plane[1][0], plane[1][1])
        z0s = [normal] * count
        codes = [plc.encode_polyline(p, z0=normal, name=nm, **enc) for p, nm in zip(keys, names)]
    elif frame == "transport":
        z0s = _gauge_turns(keys, codes, names, enc, cyclic)
    # twists at steps degenerate in one key of a consecutive pair: towards the next key
    # where that pair asks for one, else towards the previous key (in a cyclic sequence the
    # first key follows the last)
    twists = [np.zeros(len(c.degenerate)) for c in codes]
    if any(c.degenerate.any() for c in codes):
        pairs = [(k, k + 1) for k in range(count - 1)] + ([(count - 1, 0)] if cyclic else [])
        for a, b in pairs:  # loop over keys
            ca, cb = codes[a], codes[b]
            if not (ca.degenerate.any() or cb.degenerate.any()):
                continue
            ta, tb = pg.pair_twists(ca, cb, frame)
            twists[a] = np.where(ta != 0.0, ta, twists[a])
            # the first key already holds its twists towards key 1
            twists[b] = tb if b else np.where(twists[b] != 0.0, twists[b], tb)
        if (frame == "transport" and timeline is not None
                and timeline.interpolation != "linear"):
            for k in range(count):  # loop over keys
                if codes[k].degenerate.any():
                    twists[k] = _tangent_twists(codes, k, timeline)
    for k in range(count):
        if twists[k].any():
            codes[k] = plc.encode_polyline(keys[k], twist=twists[k], z0=z0s[k],
                                          name=names[k], **enc)
    if plane is not None:
        return codes
    solid = [k for k in range(count) if not codes[k].free]
    if not solid:
        # every key is one line: the one axis they define, as for two straight keys
        normal = pg.straight_keys_normal([c.start_frame[:, 0] for c in codes])
        if normal is not None:
            normal = normal / np.linalg.norm(normal)
            codes = [plc.encode_polyline(p, twist=tw, z0_hint=normal, name=nm, **enc)
                     for p, tw, nm in zip(keys, twists, names)]
    else:
        for k in range(count):
            if codes[k].free:
                near = min(solid, key=lambda j: (_key_distance(j, k, count, cyclic), j < k))
                hint = pg.start_hint(codes[k], codes[near].anchor_frame[:, 2])
                codes[k] = plc.encode_polyline(keys[k], twist=twists[k], z0_hint=hint,
                                              name=names[k], **enc)
    return codes


def _key_distance(j, k, count, cyclic):
    """How many keys apart j and k are along the sequence (round the cycle if cyclic)."""
    d = abs(j - k)
    return min(d, count - d) if cyclic else d


#: "linear" with "source" / "target" anchors: two end keys' changes of gauge within this
#: (in matrix entries) are one rotation, rounding apart (``_carried_anchor``).
CARRY_SAME = 1e-12


def _fit_angle(code, ref):
    """The turn about X0 that best fits ``code``'s turn vectors onto ``ref``'s (the 2-D
    Procrustes fit of their (s_y, s_z) parts, as in ``polygon.encode_pair``); None where
    it is undefined (no turn vector of one is off X in the other's sense)."""
    _, a_y, a_z = pg.step_rows(code)
    _, b_y, b_z = pg.step_rows(ref)
    cross = fr.long_dot(a_y, b_z) - fr.long_dot(a_z, b_y)
    dot = fr.long_dot(a_y, b_y) + fr.long_dot(a_z, b_z)
    if not abs(cross) + abs(dot) > 0.0:
        return None
    return -np.arctan2(cross, dot)


def _gauge_turns(keys, codes, names, enc, cyclic=False):
    """Turn every non-straight key's code about X0 into the sequence's gauge, in place;
    returns the keys' start normals Z0 (None where a code was left as encoded).

    Consecutive non-straight keys are fitted pairwise (``_fit_angle``, each key's own code
    onto the previous one's), which fixes the keys' gauges relative to each other: the
    angles a_k, summed along the sequence, so that every consecutive pair is as close as
    its shapes allow. That leaves one common turn c of all codes, and it is not free: the
    code (theta, phi) is a chart of the step directions about Z, so turning all keys alike
    changes their in-betweens. c is the mean of the a_k, every key turned by a_k - c:

    * for two keys it is ``polygon.encode_pair``'s rule (each key takes half the fit), and
      like it depends only on differences of fitted angles, so a rigid motion of any key
      changes nothing, and reversing the key sequence gives the same codes;
    * it is one constant per key: the codes are combined with the timeline's weights
      unchanged, so keys stay exact and "smooth" stays C1. A gauge that moved with t (the
      weighted a_k at t, or the mean of the current segment's keys) would re-chart the keys
      at every t: a step near the chart's pole turns its theta fast, the unwrapping between
      consecutive keys can flip (a jump), and the derivative of a code means a different
      shape change on either side of a key (a corner in "smooth").

    A cyclic sequence fits its closing pair too (the first key onto the last). Round the
    cycle the fits add up to a turn h (wrapped to (-pi, pi]: turns that differ by 2 pi are
    one gauge) that the keys cannot all honour; every pair gives up h / N of its fit (N
    pairs), and c is the circular mean (the a_k are then angles on the circle, defined up
    to 2 pi). So no pair is favoured: the same cycle started at another key, or run
    backwards, gets the same codes.

    "linear" does not blend these codes but each segment's two-key codes (the module
    docstring).
    """
    count = len(codes)
    z0s = [None] * count
    solid = [k for k in range(count) if not codes[k].free]
    fits = [_fit_angle(codes[k], codes[j]) for j, k in zip(solid[:-1], solid[1:])]
    closing = None
    if cyclic and len(solid) > 1:
        closing = _fit_angle(codes[solid[0]], codes[solid[-1]])
        fits.append(closing)
    if all(psi is None for psi in fits):
        return z0s
    fits = [0.0 if psi is None else psi for psi in fits]
    share = float(kf.wrap(sum(fits))) / len(fits) if closing is not None else 0.0
    angle = dict(zip(solid, np.concatenate([[0.0], np.cumsum(np.subtract(fits, share))])))
    if closing is not None:
        centre = float(np.angle(np.mean(np.exp(1j * np.array([angle[k] for k in solid])))))
    else:
        centre = float(np.mean([angle[k] for k in solid]))
    for k in solid:  # loop over keys
        c = codes[k]
        turn = angle[k] - centre
        y0, z0 = c.start_frame[:, 1], c.start_frame[:, 2]
        z0s[k] = np.cos(turn) * z0 - np.sin(turn) * y0
        turned = pg.turn_transport_code(c, turn)
        codes[k] = turned if turned is not None else plc.encode_polyline(
            keys[k], z0=z0s[k], name=names[k], **enc)
    return z0s


def _tangent_twists(codes, k, timeline):
    """Twists of key k's degenerate steps for "smooth" with transport frames.

    Near its key the smooth curve of codes runs along its tangent there (the Catmull-Rom
    stencil on keys k - 1, k, k + 1), from both sides, so the twist that continues the
    in-between's frames through a reversal is ``polygon.pair_twists``' formula for that
    direction (b = atan2(dphi, sign(cos theta) dtheta)), not for the direction to either
    neighbour. Coming from the other side reverses the direction, b + pi, which gives the
    same half turn (-2 b mod 2 pi): one twist serves both sides. At an end key the tangent
    is the chord to its neighbour, the pair's own rule. "bspline" takes the same stencil:
    its curve does not meet interior keys but passes them along nearly that direction, and
    the stencil, unlike "towards the next key", does not depend on the direction of the
    sequence (a reversed sequence gets the same twists).
    """
    c = codes[k]
    dth, dph = _tangent_direction(codes, k, timeline)
    beta = np.arctan2(dph, np.sign(np.cos(c.theta)) * dth)
    return np.where(c.degenerate & ((dth != 0.0) | (dph != 0.0)), -2.0 * beta, 0.0)


def _tangent_direction(codes, k, timeline):
    """The curve of codes' tangent (dtheta, dphi) per step at key k (``_tangent_twists``'
    stencil: keys k - 1, k, k + 1, the chord at an open end)."""
    count = len(codes)
    c = codes[k]
    stencil = timeline._tangent_stencil(np.array([k]))[0]
    dth = np.zeros_like(c.theta)
    dph = np.zeros_like(c.phi)
    for d, w in zip((-1, 1), (stencil[0], stencil[2])):
        j = k + d
        if w == 0.0 or not (timeline.cyclic or 0 <= j < count):
            continue
        other = codes[j % count]
        dth = dth + w * shortest_angle(c.theta, other.theta)
        dph = dph + w * (other.phi - c.phi)
    return dth, dph


def _osculating_twist(code, dth, dph):
    """``polygon.pair_twists``' osculating twist at code's degenerate steps for an
    in-between that lies off the key in the direction (dth, dph) of the codes."""
    cos = np.cos(code.theta)
    beta = np.arctan2(dph, np.sign(cos) * dth)
    moving = code.degenerate & ((dth != 0.0) | (dph != 0.0))
    return np.where(moving, np.where(cos > 0, beta, -beta), 0.0)


def _osculating_sides(keys, codes, timeline, enc):
    """Codes of keys with a degenerate step for the two sides of their time ("smooth" with
    osculating frames), in place: ``codes[k]`` continues the in-between
    after key k; the returned {k: code} continues it before.

    The smooth curve of codes passes a key along its tangent, leaving it in the tangent's
    direction after the key and in the opposite one before it. The osculating frame of an
    in-between step near a step degenerate in the key tends to R_x(b) on one side and
    R_x(b + pi) on the other (``polygon.pair_twists``), so no one twist of the key's code
    continues both sides: with the twist towards the next key the chain after a straight
    run jumped by a quarter to two thirds of the size just before and after the key. A
    key's code at its own time decodes to the key with any twist, so each side takes its
    own: segments before the key combine the "before" code, segments from the key on the
    "after" code (``PolylineKeysBlender._side_stacks``).
    """
    before = {}
    for k, c in enumerate(codes):  # loop over keys
        if c.free or not c.degenerate.any():
            continue
        dth, dph = _tangent_direction(codes, k, timeline)
        after_twist = _osculating_twist(c, dth, dph)
        before_twist = _osculating_twist(c, -dth, -dph)
        if not (after_twist.any() or before_twist.any()):
            continue
        name = f"key {k}"
        codes[k] = plc.encode_polyline(keys[k], twist=after_twist, name=name, **enc)
        before[k] = plc.encode_polyline(keys[k], twist=before_twist, name=name, **enc)
    return before


def _closed_start(keys, frame, cyclic=False):
    """The chain start of closed keys: ``polygon.closed_chain_start`` for two keys; for
    more, among the starts it picks for the consecutive pairs (a cyclic sequence's closing
    pair too), the one whose worst pair leaves the smallest open gap at the middle of its
    segment (the gap of the "linear" in-between there, whose segments are these pairs'
    two-key blends)."""
    if len(keys) == 2:
        return pg.closed_chain_start(keys[0], keys[1], frame)
    pairs = list(zip(keys, keys[1:] + (keys[:1] if cyclic else [])))
    starts = sorted({pg.closed_chain_start(a, b, frame) for a, b in pairs})
    if len(starts) == 1:
        return starts[0]
    half = np.array([0.5])
    worst = []
    for s in starts:  # a few candidate starts
        gaps = []
        for a, b in pairs:  # loop over keys
            c0, c1 = pg.encode_pair(a, b, True, 0, frame, start=s)
            rho, theta, phi, twist = pg.interpolate_codes(c0, c1, half)
            chain, _ = plc.reconstruct_chain(rho, theta, phi, twist, frame, frame_index=0)
            gaps.append(float(fr.row_norm(chain[:, -1] - chain[:, 0])[0]))
        worst.append(max(gaps))
    worst = np.asarray(worst)
    return int(starts[np.flatnonzero(worst <= worst.min() * (1.0 + pg.START_GAP_TIE))[0]])


class PolylineKeysBlender:
    """Polylines through K >= 2 keys: encodes every key once, then ``.at(t)`` per frame.

    Parameters
    ----------
    keys : sequence of K (n, 2) or (n, 3) arrays, one shape (a closed polygon without
        repeating its first point).
    times : (K,) increasing key times in [0, 1] (``keyframes.KeyTimeline``); evenly spaced
        when None (k / (K - 1); cyclic k / K).
    interpolation : "linear", "smooth" (default; C1 Catmull-Rom through the keys) or
        "bspline" (C2, approximating).
    closed : bool, the keys are closed polygons (closure as in ``blend_polyline``).
    cyclic : bool, the last key runs back into the first.
    closure, blend, anchor, anchor_index, frame : as in ``polygon.blend_polyline``; "source"
        and "target" anchors mean the first and the last key; ``blend`` reshapes time within
        each segment.

    ``.at(t)``: (n, d) for a number, (len(t), n, d) for a 1-D array. ``.report``: the figures
    of the latest ``.at``, one entry per time: ``segment``, ``u``, ``f``, ``weights`` (T, K),
    and ``edge_rms`` / ``edge_max``, the relative deviation of the result's edge lengths from
    the combined code's (zero but for the closure of closed polygons). ``.codes``: the keys'
    codes.

    Raises
    ------
    MorphError
        Fewer than 2 keys, keys of different shapes, times not increasing or outside
        [0, 1], an unknown interpolation, and whatever ``blend_polyline`` rejects.
    """

    def __init__(self, keys, *, times=None, interpolation="smooth", closed=False,
                 cyclic=False, closure=True, blend="linear", anchor="interpolate",
                 anchor_index=0, frame="transport"):
        arrays = kf.check_keys_sequence(keys, "keys")
        arrays = [plc.as_points(a, f"key {k}") for k, a in enumerate(arrays)]
        self.timeline = kf.KeyTimeline(len(arrays), times, interpolation, cyclic, blend)
        if not isinstance(closed, (bool, np.bool_)):
            raise MorphError(f"closed must be True or False, got {closed!r}")
        if not isinstance(closure, (bool, np.bool_)):
            raise MorphError(f"closure must be True or False, got {closure!r}")
        if frame not in plr.FRAME_KINDS:
            raise MorphError(f"frame: unknown value {frame!r}; use one of "
                             f"{', '.join(plr.FRAME_KINDS)}")
        self.mode = anc.check_anchor_mode(anchor)
        self._unit = fr.power_of_two_unit(*arrays)
        if self._unit != 1.0:
            arrays = [a / self._unit for a in arrays]
        self.closed, self.closure, self.frame = bool(closed), bool(closure), frame
        self.keys = arrays
        plc.check_counts(arrays[0].shape[0], self.closed, "key 0")
        self.start = _closed_start(arrays, frame, self.timeline.cyclic) if self.closed else 0
        self._segments = None
        if self.timeline.interpolation == "linear":
            # each segment blended by the two-key rules of its own keys (module docstring)
            ends = range(len(arrays) if self.timeline.cyclic else len(arrays) - 1)
            self._segments = [pg.encode_pair(arrays[s], arrays[(s + 1) % len(arrays)],
                                              self.closed, anchor_index, frame,
                                              start=self.start) for s in ends]
        if self._segments is not None and len(self._segments) == 1:
            # one segment: its pair is the whole sequence, in its own gauge (what the
            # two-key front doors ask for, encoded once)
            self.codes = list(self._segments[0])
        else:
            self.codes = _encode_sequence(arrays, self.closed, anchor_index, frame,
                                          self.start, self.timeline)
        c0 = self.codes[0]
        self._sides = None
        if self._segments is None:
            # the weighted keys' codes ("linear" blends each segment's own pair instead)
            cyc = self.timeline.cyclic
            if (frame == "osculating" and c0.dim == 3 and self.timeline.interpolation == "smooth"):
                # only where the curve meets its keys: "bspline" passes them at a distance,
                # where a change of code would be a jump
                enc = dict(closed=self.closed, anchor_index=anchor_index, frame=frame,
                           start=self.start)
                before = _osculating_sides(arrays, self.codes, self.timeline, enc)
                self._sides = self._side_stacks(before) if before else None
            self._rho = np.stack([c.rho for c in self.codes])
            self._theta, self._theta_period = kf.unwrap_sequence(
                np.stack([c.theta for c in self.codes]), cyc, half_turns=True)
            self._phi = None if c0.dim == 2 else np.stack([c.phi for c in self.codes])
            self._anchor_points = np.stack([c.anchor_point for c in self.codes])
            if c0.dim == 2:
                alpha = np.array([np.arctan2(c.anchor_frame[1, 0], c.anchor_frame[0, 0])
                                  for c in self.codes])
                self._anchor_angles = kf.unwrap_sequence(alpha, cyc)
            else:
                self._anchor_quats = fr.quat_from_matrix(np.stack([c.anchor_frame
                                                                   for c in self.codes]))
        self._size = max(c.size for c in self.codes)
        n = arrays[0].shape[0]
        self._order = c0.order[:n]
        # the keys in chain order, which "fit" reads, and "source" / "target" where the
        # mode's key has no anchor frame (``_frameless_place``)
        self._ordered_keys = np.stack([a[self._order] for a in arrays])
        self._report, self._latest = {}, None

    @property
    def count(self):
        return len(self.codes)

    @property
    def report(self):
        """Of the latest result: segment, u, f, weights per time and how far its edges are
        from the combined code's (closure moves them), measured when read."""
        if self._report is None:
            seg, u, f, W, rho, chains = self._latest
            scale = np.maximum(np.mean(rho, axis=1, keepdims=True), 1e-300)
            deviation = np.abs(fr.row_norm(np.diff(chains, axis=1)) - rho) / scale
            self._report = {"segment": seg, "u": u, "f": f, "weights": W,
                            "edge_rms": np.sqrt(np.mean(deviation * deviation, axis=1)),
                            "edge_max": deviation.max(axis=1)}
        return self._report

    def _side_stacks(self, before):
        """Per segment s the keys' theta (unwrapped, with its period), phi, twist and anchor
        rotation, key k taking its "before" code (``before[k]``) in the segments that run
        towards it and its own in those from it on (``_osculating_sides``): arrays
        (S, K, ...), (S, m) for the period."""
        count, timeline = self.count, self.timeline
        parts = {"theta": [], "period": [], "phi": [], "twist": [], "quats": []}
        # a cycle of fewer than four keys has a key at two positions of a segment's stencil
        # (seg - 1 .. seg + 2), behind the segment and ahead of it: its two codes then enter
        # per position (``_position_codes``), so that neither side's is wrong in either
        by_position = timeline.cyclic and count < 4
        if by_position:
            parts.update(theta_at=[], phi_at=[])
        for s in range(timeline.segments):  # loop over segments
            if timeline.cyclic:
                # key k at the stencil position seg - 1 .. seg + 2 it has (the first of two
                # ahead of the segment, where a cycle of fewer than four keys has two)
                ahead = [(k - s) % count in (1, 2) for k in range(count)]
            else:
                ahead = [k > s for k in range(count)]
            codes = [before[k] if ahead[k] and k in before else c
                     for k, c in enumerate(self.codes)]
            theta, period = kf.unwrap_sequence(np.stack([c.theta for c in codes]),
                                               timeline.cyclic, half_turns=True)
            parts["theta"].append(theta)
            parts["period"].append(period)
            parts["phi"].append(np.stack([c.phi for c in codes]))
            if by_position:
                theta_at, phi_at = self._position_codes(s, codes, theta, period, before)
                parts["theta_at"].append(theta_at)
                parts["phi_at"].append(phi_at)
            parts["twist"].append(np.stack([c.twist for c in codes]))
            parts["quats"].append(fr.quat_from_matrix(np.stack([c.anchor_frame
                                                                for c in codes])))
        return {name: np.stack(v) for name, v in parts.items()}

    def _position_codes(self, s, codes, theta, period, before):
        """theta (4, m) (unwrapped, whole periods of the cycle added) and phi (4, m) of the
        keys at the stencil positions seg - 1 .. seg + 2 of segment ``s`` of a cycle of fewer
        than four keys: behind the segment (seg - 1, seg) a key's own code, which continues
        the in-between after it, ahead (seg + 1, seg + 2) its "before" code. ``codes``,
        ``theta`` and ``period``: the segment's per-key choice (``_side_stacks``); a position
        whose side is the other code's takes that one, unwrapped next to the chosen one."""
        count = self.count
        theta_at, phi_at = [], []
        for j, e in enumerate(range(s - 1, s + 3)):  # the four positions
            k = e % count
            wanted = before[k] if j >= 2 and k in before else self.codes[k]
            th = theta[k] + (e // count) * period
            if wanted is not codes[k]:
                th = th + kf.wrap(wanted.theta - codes[k].theta)
            theta_at.append(th)
            phi_at.append(wanted.phi)
        return np.stack(theta_at), np.stack(phi_at)

    def _pair(self, seg):
        """The two-key codes of segment ``seg`` ("linear")."""
        return self._segments[seg]

    def _closure_bounds(self, seg):
        """Edge-length bounds (T, m) for the closure at times in segments ``seg``."""
        if self._segments is None:
            lo = pg.CLOSURE_SHRINK * self._rho.min(axis=0)
            hi = pg.CLOSURE_GROW * self._rho.max(axis=0)
            return (np.broadcast_to(lo, (len(seg),) + lo.shape),
                    np.broadcast_to(hi, (len(seg),) + hi.shape))
        lo = np.stack([pg.CLOSURE_SHRINK * np.minimum(a.rho, b.rho) for a, b in self._segments])
        hi = np.stack([pg.CLOSURE_GROW * np.maximum(a.rho, b.rho) for a, b in self._segments])
        return lo[seg], hi[seg]

    def _codes_at(self, W, omega, seg, f):
        """Intrinsic variables (T, ...) at the times: per segment the two-key formulas for
        "linear", else the weighted keys."""
        T = W.shape[0]
        if self.timeline.interpolation == "linear":
            parts = [None] * 4
            for s in np.unique(seg):  # loop over segments
                sel = np.flatnonzero(seg == s)
                vals = pg.interpolate_codes(*self._pair(s), f[sel])
                for i, v in enumerate(vals):
                    if v is None:
                        continue
                    if parts[i] is None:
                        parts[i] = np.empty((T,) + v.shape[1:])
                    parts[i][sel] = v
            return tuple(parts)
        # the keys' codes weighted by einsum: W @ codes would wake BLAS threads
        rho = np.maximum(np.einsum("tk,kn->tn", W, self._rho), 0.0)
        # a twist belongs to a degenerate step of one key: the nearer key's of the segment
        near = np.where(f < 0.5, seg, (seg + 1) % self.count)
        if self._sides is not None:  # each segment its own codes of the keys
            sides = self._sides
            if "theta_at" in sides:  # per stencil position (a cycle of fewer than 4 keys)
                w = self.timeline.stencil_weights(seg, f)
                theta = np.einsum("tj,tjm->tm", w, sides["theta_at"][seg])
                phi = np.einsum("tj,tjm->tm", w, sides["phi_at"][seg])
                return rho, theta, phi, sides["twist"][seg, near]
            theta = (np.einsum("tk,tkm->tm", W, sides["theta"][seg])
                     + omega[:, None] * sides["period"][seg])
            phi = np.einsum("tk,tkm->tm", W, sides["phi"][seg])
            return rho, theta, phi, sides["twist"][seg, near]
        theta = np.einsum("tk,kn->tn", W, self._theta) + omega[:, None] * self._theta_period
        if self._phi is None:
            return rho, theta, None, None
        phi = np.einsum("tk,kn->tn", W, self._phi)
        twist = np.stack([self.codes[j].twist for j in near])
        return rho, theta, phi, twist

    def _anchor_targets(self, W, omega, seg, u, f):
        """Anchor point (T, d) and frame (T, d, d) for the non-fit modes."""
        T = W.shape[0]
        first, last = self.codes[0], self.codes[-1]
        if self.mode in ("source", "target") and self._segments is not None:
            return self._carried_anchor(0 if self.mode == "source" else self.count - 1,
                                        seg, f)
        if self.mode == "source":
            return (np.broadcast_to(first.anchor_point, (T,) + first.anchor_point.shape),
                    np.broadcast_to(first.anchor_frame, (T,) + first.anchor_frame.shape))
        if self.mode == "target":
            return (np.broadcast_to(last.anchor_point, (T,) + last.anchor_point.shape),
                    np.broadcast_to(last.anchor_frame, (T,) + last.anchor_frame.shape))
        if self.timeline.interpolation == "linear":
            point = np.empty((T, first.dim))
            frame = np.empty((T, first.dim, first.dim))
            for s in np.unique(seg):  # loop over segments
                sel = np.flatnonzero(seg == s)
                a, b = self._pair(s)
                point[sel], frame[sel] = anc.anchor_targets(
                    "interpolate", a.anchor_point, a.anchor_frame, b.anchor_point,
                    b.anchor_frame, f[sel])
            return point, frame
        point = W @ self._anchor_points
        if first.dim == 2:
            angles, period = self._anchor_angles
            return point, anc.rotation_2d(W @ angles + omega * period)
        quats = self._anchor_quats if self._sides is None else self._sides["quats"][seg]
        q = kf.blend_rotations(quats, W, seg, u, self.count, self.timeline.cyclic)
        return point, fr.matrix_from_quat(q)

    def _carried_anchor(self, r, seg, f):
        """Key r's anchor point and frame as "source" / "target" targets for "linear".

        A segment's two-key codes are the sequence's codes of its keys in another gauge
        (turned about X0), and the anchor frame an in-between is put on must be in the
        gauge of its code, or the placement turns about the anchor edge by the difference
        from one segment to the next (a jump at every interior key). So key r's frame is
        carried into the segment's gauge by each end key's change of gauge, D_k =
        A_k^T A'_k (sequence frame A_k, segment frame A'_k). Both keys of a segment change
        alike (one turn about X0) unless a straight key or a degenerate step's twist gauges
        one differently; then the carried frames of the two ends are slerped across the
        segment, which keeps the placement continuous at the keys. A segment holding key r
        uses its own frame of key r: the two-key rule."""
        T = len(seg)
        key = self.codes[r]
        point = np.broadcast_to(key.anchor_point, (T,) + key.anchor_point.shape)
        frame = np.empty((T, key.dim, key.dim))
        for s in np.unique(seg):  # loop over segments
            sel = np.flatnonzero(seg == s)
            ends = (s, (s + 1) % self.count)
            pair = self._pair(s)
            changes = [self.codes[j].anchor_frame.T @ c.anchor_frame
                       for j, c in zip(ends, pair)]
            carried = [c.anchor_frame if j == r else key.anchor_frame @ d
                       for j, c, d in zip(ends, pair, changes)]
            if np.abs(changes[0] - changes[1]).max() <= CARRY_SAME:
                frame[sel] = carried[1] if ends[1] == r else carried[0]
            else:
                frame[sel] = anc.interpolate_frames(carried[0], carried[1], f[sel])
        return point, frame

    def _frameless_key(self):
        """The ordered points of the "source" / "target" key when that key has no anchor
        frame (a 3-D key that is one line, or folds back on one: its frame's turn about
        the line is arbitrary, chosen by rounding that a rigid motion of the keys changes),
        else None."""
        if self.mode not in ("source", "target") or self.codes[0].dim != 3:
            return None
        r = 0 if self.mode == "source" else self.count - 1
        quality = 0.0 if self.codes[r].free else 1.0
        key = (None, None, self._ordered_keys[r])
        mode, key, _, _ = anc.frameless_fallback(self.mode, key, key, [quality])
        return key[2] if mode == "fit" else None

    def _frameless_place(self, chains, W, f):
        """Chains (T, n, d) placed by the rigid fit onto the mode's key, which has no anchor
        frame (``_frameless_key``), as ``mesh_keys`` places a frameless key; where that fit
        is free to turn about the key's line, the turn nearest the fit onto the keys'
        weighted blend at each time."""
        key = self._frameless_key()
        blend = np.einsum("tk,kni->tni", W, self._ordered_keys)
        return anc.fit_to_linear_blend(chains, key, key, f, (blend, blend))

    def at(self, t):
        """In-between(s) at time t (a number -> (n, d); a 1-D array -> (len(t), n, d))."""
        times, scalar = kf.as_times_array(t)
        out = self.at_weights(times, self.timeline.weights(times))
        return out[0] if scalar else out

    def at_weights(self, times, weights):
        """In-betweens (len(times), n, d) at the 1-D array ``times``, whose key weights
        ``weights`` = ``self.timeline.weights(times)`` the caller has at hand (an engine
        that combines more of its own key data with the same weights computes them once).
        """
        W, omega, seg, u, f = weights
        c0 = self.codes[0]
        if len(times) == 0:  # no times, no in-betweens (the codes' blend needs a time)
            none = np.zeros(0)
            self._latest = None
            self._report = {"segment": seg, "u": u, "f": f, "weights": W,
                            "edge_rms": none, "edge_max": none}
            return np.zeros((0,) + self.keys[0].shape)
        rho, theta, phi, twist = self._codes_at(W, omega, seg, f)
        chains, anchor_frame = plc.reconstruct_chain(rho, theta, phi, twist, self.frame,
                                                    frame_index=c0.anchor_frame_index)
        if self.closed and self.closure:
            chains = plz.close_chains(chains, self._size, times, c0.order,
                                      self._closure_bounds(seg))
        closed_chains = chains
        n = self.keys[0].shape[0]
        chains = chains[:, :n]
        canon_point = chains[:, c0.anchor_vertex]
        if self.mode == "fit":
            if self.timeline.interpolation == "linear":
                placed = np.empty_like(chains)
                for s in np.unique(seg):  # loop over segments
                    sel = np.flatnonzero(seg == s)
                    a, b = s, (s + 1) % self.count
                    placed[sel] = anc.fit_to_linear_blend(
                        chains[sel], self._ordered_keys[a], self._ordered_keys[b], f[sel])
            else:
                target = np.einsum("tk,kni->tni", W, self._ordered_keys)
                rot, shift = fr.rigid_fit(chains, target)
                placed = np.einsum("tij,tnj->tni", rot, chains) + shift[:, None, :]
        elif self._frameless_key() is not None:
            placed = self._frameless_place(chains, W, f)
        else:
            to_point, to_frame = self._anchor_targets(W, omega, seg, u, f)
            rot = to_frame @ np.swapaxes(anchor_frame, -1, -2)
            shift = to_point - np.einsum("tij,tj->ti", rot, canon_point)
            placed = fr.rotate_points(chains, rot) + shift[:, None, :]
        if self._unit != 1.0:
            placed = placed * self._unit
        self._report = None
        self._latest = (seg.copy(), u.copy(), f.copy(), W.copy(), rho, closed_chains)
        if self.closed:
            out = np.empty((len(times), n, c0.dim))
            out[:, self._order] = placed
            return out
        return placed


def blend_polyline_keys(keys: Sequence[Points], t: Times, *, times: Points | None = None,
                        interpolation: str = "smooth", closed: bool = False,
                        cyclic: bool = False, **options) -> Shapes:
    """Polylines through K >= 2 keys at time(s) t: ``PolylineKeysBlender(keys, ...).at(t)``.

    ``options``: ``closure``, ``blend``, ``anchor``, ``anchor_index``, ``frame`` (as in
    ``polygon.blend_polyline``). See :class:`PolylineKeysBlender`.
    """
    return PolylineKeysBlender(keys, times=times, interpolation=interpolation, closed=closed,
                               cyclic=cyclic, **options).at(t)
