"""Polylines through K keys: exact keys, C1 intrinsic variables, rigid invariance, a limb
curled through 360 degrees (against per-vertex Catmull-Rom), cyclic sequences, two keys."""

import numpy as np
import pytest

from addon.core import PolylineKeysBlender, blend_polyline, blend_polyline_keys
from addon.core import polygon as pg
from addon.core.errors import MorphError
from addon.core.frames import rigid_fit
from addon.core.keyframes import KeyTimeline
from tests.core.keys_checks import derivative_jumps, rigid
from tests.shapes import straight_steps_against_reversals

UNEVEN = [0.0, 0.2, 0.55, 0.7, 1.0]


def wiggly(a, b, c, n=30):
    """A generic space curve (no straight steps, torsion everywhere)."""
    s = np.linspace(0.0, 1.0, n)
    return np.c_[np.cos(a * s), np.sin(a * s) + 0.1 * np.sin(7 * s + c), b * s + 0.05 * s * s]


KEYS3 = [wiggly(2.0, 0.5, 0.0), wiggly(3.0, 0.2, 0.5), wiggly(1.5, 0.8, 1.0),
         wiggly(2.5, 0.4, 2.0), wiggly(3.5, 0.1, 0.3)]



def intrinsic(points):
    """Edge lengths, bend angles and torsion angles of polylines (..., n, 3), from the
    points (independent of the engine's code)."""
    e = np.diff(points, axis=-2)
    length = np.linalg.norm(e, axis=-1)
    d = e / length[..., None]
    bend = np.arctan2(np.linalg.norm(np.cross(d[..., :-1, :], d[..., 1:, :]), axis=-1),
                      np.sum(d[..., :-1, :] * d[..., 1:, :], axis=-1))
    b = np.cross(d[..., :-1, :], d[..., 1:, :])
    torsion = np.arctan2(np.sum(np.cross(b[..., :-1, :], b[..., 1:, :]) * d[..., 1:-1, :], -1),
                         np.sum(b[..., :-1, :] * b[..., 1:, :], axis=-1))
    return np.concatenate([length, bend, torsion], axis=-1)


def size_of(points):
    return float(np.linalg.norm(np.ptp(points, axis=0)))


def intrinsic_jumps(blender, tk, h=1e-4):
    """Per intrinsic variable, |left - right| of second-order one-sided derivatives at tk,
    and the scale of the derivative there."""
    return derivative_jumps(lambda t: intrinsic(blender.at(t)), tk, h)


# --- two keys ----------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("anchor", ["interpolate", "source", "target", "fit"])
def test_two_keys_linear_is_blend_polyline_exactly(dim, closed, anchor):
    rng = np.random.default_rng(dim * 10 + closed)
    p0 = rng.normal(size=(14, dim))
    p1 = p0 + 0.3 * rng.normal(size=(14, dim))
    t = np.linspace(0.0, 1.0, 9)
    want = blend_polyline(p0, p1, t, closed=closed, anchor=anchor, blend="smoothstep")
    got = blend_polyline_keys([p0, p1], t, interpolation="linear", closed=closed,
                              anchor=anchor, blend="smoothstep")
    assert np.array_equal(got, want)


def test_two_keys_with_a_reversal_and_a_straight_key_match_the_pair_rules():
    """Degenerate steps (a reversal in one key) and a straight key take the pair's twist and
    start normal: still exactly the two-key blend."""
    p0 = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0.0], [4, 0, 0]])
    p1 = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0, 0], [1, 1, 1.0], [2, 1, 0.5]])
    t = np.linspace(0.0, 1.0, 7)
    for a, b in ((p0, p1), (p1, p0)):
        assert np.array_equal(blend_polyline_keys([a, b], t, interpolation="linear"),
                              blend_polyline(a, b, t))


# --- exact keys, smoothness ----------------------------------------------------------------


@pytest.mark.parametrize("interpolation", ["linear", "smooth"])
@pytest.mark.parametrize("closed", [False, True])
def test_keys_are_exact_at_their_times(interpolation, closed):
    keys = [k[:-1] for k in KEYS3] if closed else KEYS3
    blender = PolylineKeysBlender(keys, times=UNEVEN, interpolation=interpolation,
                                  closed=closed)
    out = blender.at(np.array(UNEVEN))
    for k, key in enumerate(keys):
        assert np.abs(out[k] - key).max() < 1e-9 * size_of(key), k


def test_smooth_intrinsic_variables_are_c1_at_interior_keys():
    smooth = PolylineKeysBlender(KEYS3, times=UNEVEN, interpolation="smooth")
    linear = PolylineKeysBlender(KEYS3, times=UNEVEN, interpolation="linear")
    for tk in UNEVEN[1:-1]:
        jump, scale = intrinsic_jumps(smooth, tk)
        assert jump.max() < 1e-5 * scale, (tk, jump.max(), scale)
        kink, _ = intrinsic_jumps(linear, tk)
        assert kink.max() > 0.1 * scale, tk  # the control: linear has a corner there


def test_bspline_is_c1_and_starts_and_ends_at_the_end_keys():
    blender = PolylineKeysBlender(KEYS3, times=UNEVEN, interpolation="bspline")
    for tk in UNEVEN[1:-1]:
        jump, scale = intrinsic_jumps(blender, tk)
        assert jump.max() < 1e-5 * scale, tk
    ends = blender.at(np.array([0.0, 1.0]))
    assert np.abs(ends[0] - KEYS3[0]).max() < 1e-9 * size_of(KEYS3[0])
    assert np.abs(ends[1] - KEYS3[-1]).max() < 1e-9 * size_of(KEYS3[-1])


def test_rigid_motion_of_each_key_moves_nothing_but_the_placement():
    t = np.linspace(0.0, 1.0, 13)
    plain = PolylineKeysBlender(KEYS3, interpolation="smooth").at(t)
    moved_keys = [rigid(k, seed) for seed, k in enumerate(KEYS3)]
    moved = PolylineKeysBlender(moved_keys, interpolation="smooth").at(t)
    size = size_of(KEYS3[0])
    for a, b in zip(plain, moved):
        rot, shift = rigid_fit(a, b)
        assert np.abs(a @ rot.T + shift - b).max() < 1e-9 * size
    # the keys stay exact where they were moved to
    for k, tk in enumerate(np.linspace(0, 1, len(KEYS3))):
        assert np.abs(PolylineKeysBlender(moved_keys).at(tk) - moved_keys[k]).max() < 1e-9 * size


# --- a limb curled through a full turn -----------------------------------------------------


def curl(angle_deg, joints=24, length=1.0, plane_3d=True):
    """A limb of ``joints`` equal segments turning by angle / joints at every joint."""
    step = np.radians(angle_deg) / joints
    a = np.arange(joints) * step
    d = np.c_[np.cos(a), np.sin(a)] * (length / joints)
    pts = np.vstack([np.zeros(2), np.cumsum(d, axis=0)])
    return np.c_[pts, np.zeros(len(pts))] if plane_3d else pts


def per_vertex_catmull_rom(keys, t):
    tl = KeyTimeline(len(keys), None, "smooth")
    return np.einsum("tk,kni->tni", tl.weights(t)[0], np.stack(keys))


@pytest.mark.parametrize("plane_3d", [False, True])
def test_a_limb_curls_through_360_degrees_keeping_its_length(plane_3d):
    """0 -> 120 -> 240 -> 360 degrees through four keys: every in-between is the curl by
    360 t (equal turns at every joint, the same length); per-vertex Catmull-Rom of the same
    keys cuts across and shrinks the limb."""
    keys = [rigid(curl(a, plane_3d=plane_3d), i) if plane_3d else curl(a, plane_3d=False)
            for i, a in enumerate((0, 120, 240, 360))]
    t = np.linspace(0.0, 1.0, 61)
    ours = PolylineKeysBlender(keys, interpolation="smooth").at(t)
    pts = ours if plane_3d else np.pad(ours, ((0, 0), (0, 0), (0, 1)))
    code = intrinsic(pts)
    assert np.abs(code[:, :24] - 1.0 / 24).max() < 1e-12  # every segment keeps its length
    want = np.radians(360.0 * t / 24)
    assert np.abs(code[:, 24:47] - want[:, None]).max() < 1e-9  # equal turns, 360 t in all
    theirs = per_vertex_catmull_rom(keys, t)
    their_length = np.linalg.norm(np.diff(theirs, axis=1), axis=2).sum(axis=1)
    assert their_length.min() < 0.9  # shrinks by more than 10 % between the keys
    assert np.abs(their_length[[0, 20, 40, 60]] - 1.0).max() < 1e-12  # but not at the keys


def test_a_planar_curl_turns_past_180_degrees_per_joint_the_short_way():
    """Turning angles unwrapped along the sequence: a joint going 150 -> 170 -> -170 (190)
    degrees keeps turning the same way instead of swinging back through 0."""
    joints = 3
    keys = [curl(a * joints, joints=joints, plane_3d=False) for a in (150, 170, 190)]
    mid = PolylineKeysBlender(keys, interpolation="smooth").at(0.75)
    d = np.diff(mid, axis=0)
    turn = np.degrees(np.mod(np.diff(np.arctan2(d[:, 1], d[:, 0])), 2 * np.pi))
    assert np.all((turn > 170) & (turn < 190)), turn


# --- cyclic ---------------------------------------------------------------------------------


def test_cyclic_sequence_returns_to_the_first_key_smoothly():
    keys = KEYS3[:4]
    blender = PolylineKeysBlender(keys, interpolation="smooth", cyclic=True)
    size = size_of(keys[0])
    for k, tk in enumerate([0.0, 0.25, 0.5, 0.75]):
        assert np.abs(blender.at(tk) - keys[k]).max() < 1e-9 * size
    assert np.abs(blender.at(1.0) - keys[0]).max() < 1e-9 * size
    # across the seam (t -> 1 and t -> 0); torsion changes fast there: a finer step
    jump, scale = intrinsic_jumps(blender, 0.0, h=1e-5)
    assert jump.max() < 1e-5 * scale
    # the closing segment is an in-between of the last key and the first, not a jump
    near = intrinsic(blender.at(np.array([0.99, 0.999999])))
    assert np.abs(near[1] - intrinsic(keys[0])).max() < 1e-3  # 1e-6 before the seam
    open_seq = PolylineKeysBlender(keys, interpolation="smooth")
    assert np.abs(open_seq.at(0.99) - keys[-1]).max() > 1e-3  # not the cyclic one's


@pytest.mark.parametrize("interpolation", ["linear", "smooth", "bspline"])
@pytest.mark.parametrize("closed", [False, True])
def test_a_cycle_moves_the_same_from_any_first_key_and_backwards(interpolation, closed):
    """A cycle has no first key: the closing pair is fitted into the gauge like every other
    pair (with one pair left out, the in-betweens of these walks moved by 30-40 % of their
    size when the cycle started at key 1 or ran backwards)."""
    from tests.core.fuzz_cases import _deform, _walk
    for seed in range(4):
        rng = np.random.default_rng(seed)
        base = _walk(rng, 12, 3, 0.6)
        keys = [_deform(rng, base, rng.uniform(0, 1)) for _ in range(4)]
        if seed % 2:  # a reversal in the last key: a step degenerate in it only
            keys[3][6] = keys[3][5] - 0.7 * (keys[3][5] - keys[3][4])
        opts = dict(interpolation=interpolation, closed=closed, cyclic=True, anchor="fit")
        blender = PolylineKeysBlender(keys, **opts)
        later = PolylineKeysBlender(keys[1:] + keys[:1], **opts)
        backwards = PolylineKeysBlender(keys[:1] + keys[:0:-1], **opts)
        t = np.array([0.1, 0.3, 0.6, 0.8, 0.9])
        size = max(size_of(k) for k in keys)
        out = blender.at(t)
        assert np.abs(out - later.at((t - 0.25) % 1.0)).max() < 1e-9 * size, seed
        assert np.abs(out - backwards.at((1.0 - t) % 1.0)).max() < 1e-9 * size, seed


def test_cyclic_closed_polygons_through_four_keys():
    rng = np.random.default_rng(11)
    ang = np.linspace(0, 2 * np.pi, 20, endpoint=False)
    keys = [np.c_[np.cos(ang) * (1 + 0.2 * np.sin(k * ang)), np.sin(ang),
                  0.1 * rng.normal(size=20)] for k in range(1, 5)]
    blender = PolylineKeysBlender(keys, interpolation="smooth", closed=True, cyclic=True,
                                  times=[0.0, 0.3, 0.5, 0.8])
    for k, tk in enumerate([0.0, 0.3, 0.5, 0.8]):
        assert np.abs(blender.at(tk) - keys[k]).max() < 1e-9
    out = blender.at(np.linspace(0, 1, 17))
    assert np.all(np.isfinite(out))


# --- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, match", [
    (dict(keys=[KEYS3[0]]), "at least 2 keys"),
    (dict(keys=[KEYS3[0], KEYS3[1][:-1]]), "key 1 has shape"),
    (dict(keys=KEYS3[:3], times=[0.0, 0.6, 0.4]), "times must be increasing"),
    (dict(keys=KEYS3[:3], interpolation="spline"), "interpolation: unknown value"),
    (dict(keys=[KEYS3[0], np.full_like(KEYS3[0], np.nan)]), "key 1"),
])
def test_bad_input_names_the_argument(kwargs, match):
    with pytest.raises(MorphError, match=match):
        blend_polyline_keys(t=0.5, **kwargs)


def test_report_says_where_each_time_falls_and_what_closure_changed():
    blender = PolylineKeysBlender(KEYS3, times=UNEVEN)
    out = blender.at(np.array([0.1, 0.6]))
    rep = blender.report
    assert list(rep["segment"]) == [0, 2]
    assert np.allclose(rep["u"], [0.5, 1 / 3])
    assert np.allclose(rep["weights"].sum(axis=1), 1.0)
    assert rep["edge_max"].max() < 1e-12  # open: the lengths are the combined code's
    lengths = intrinsic(out)[:, :len(KEYS3[0]) - 1]
    want = rep["weights"] @ np.stack([intrinsic(k)[:len(k) - 1] for k in KEYS3])
    assert np.abs(lengths - want).max() < 1e-12
    ring = [k[:-1] for k in KEYS3]
    closed = PolylineKeysBlender(ring, closed=True)
    out = closed.at(0.4)
    rep = closed.report

    def ring_lengths(points):
        return np.linalg.norm(np.roll(points, -1, axis=-2) - points, axis=-1)

    # edge_max as measured on the result against the weighted keys' lengths of each edge
    # (the combined code's lengths, whatever the chain start and gauge)
    combined = rep["weights"][0] @ np.stack([ring_lengths(k) for k in ring])
    got = ring_lengths(out)
    want = np.abs(got - combined).max() / combined.mean()
    # closure moved the edges (by 0.84 of the mean length here: this in-between's own gap,
    # see the next test)
    assert rep["edge_max"][0] > 0.1
    assert abs(rep["edge_max"][0] - want) < 1e-12
    lengths = np.stack([ring_lengths(k) for k in ring])
    assert np.all(got >= 0.5 * lengths.min(axis=0)) and np.all(got <= 2 * lengths.max(axis=0))


def test_closure_of_a_far_in_between_is_the_least_squares_one_within_the_bounds(monkeypatch):
    """Five arcs closed by chords of different lengths: 0.4 of the way their combined code
    leaves a wide gap, and the closure changes an edge by 0.84 of the mean length. That is
    the least-squares closure's own figure, not the bounds': with the bounds removed (the
    unbounded closure) the in-between is the same to the last bit."""
    ring = [k[:-1] for k in KEYS3]
    blender = PolylineKeysBlender(ring, closed=True)
    t = np.array([0.4])
    bounded = blender.at(t)
    edge_max = blender.report["edge_max"][0]
    monkeypatch.setattr(pg, "CLOSURE_SHRINK", 0.0)
    monkeypatch.setattr(pg, "CLOSURE_GROW", np.inf)
    assert np.array_equal(blender.at(t), bounded)
    assert blender.report["edge_max"][0] == edge_max > 0.5
    # and the bounds are what the closure keeps where they are active: tightened to the
    # keys' own range they bind, and every edge stays inside them
    monkeypatch.setattr(pg, "CLOSURE_SHRINK", 1.0)
    monkeypatch.setattr(pg, "CLOSURE_GROW", 1.0)
    tight = blender.at(t)[0]
    lengths = np.stack([np.linalg.norm(np.roll(k, -1, axis=0) - k, axis=1) for k in ring])
    got = np.linalg.norm(np.roll(tight, -1, axis=0) - tight, axis=1)
    assert np.abs(tight - bounded[0]).max() > 1e-3
    assert np.all(got >= lengths.min(axis=0) * (1 - 1e-9))
    assert np.all(got <= lengths.max(axis=0) * (1 + 1e-9))


@pytest.mark.parametrize("anchor", ["interpolate", "fit"])
def test_smooth_placement_is_c1_at_interior_keys(anchor):
    """Positions, not only the shape: the anchor's point and frame (a C1 rotation spline)
    or the fit onto the weighted keys carry no corner into the motion."""
    keys = [rigid(k, i) for i, k in enumerate(KEYS3)]
    h = 1e-4
    for interpolation, bound in (("smooth", 1e-5), ("linear", None)):
        blender = PolylineKeysBlender(keys, times=UNEVEN, anchor=anchor,
                                      interpolation=interpolation)
        for tk in UNEVEN[1:-1]:
            jumps, scale = derivative_jumps(blender.at, tk, h)
            jump = jumps.max()
            if bound is None:
                assert jump > 0.1 * scale  # the control
            else:
                assert jump < bound * scale, (anchor, tk, jump)


# --- linear segments -------------------------------------------------------------------------


def test_linear_segments_are_the_two_key_blends_of_their_keys():
    """Every "linear" segment is blend_polyline of its two keys (the pair's gauge, twists
    and closure bounds), whatever the other keys are. Sharply turning random walks: with
    one gauge for the whole sequence these segments moved with the other keys, by up to
    0.85 of a key's size (smooth curves barely: 4e-5 for the wiggly ones)."""
    from tests.core.fuzz_cases import _deform, _walk
    rng = np.random.default_rng(7)
    sets = [[rigid(k, i) for i, k in enumerate(KEYS3)]]
    for _ in range(6):
        base = _walk(rng, int(rng.integers(5, 20)), 3, rng.uniform(0.05, 1.0))
        sets.append([_deform(rng, base, rng.uniform(0, 1)) for _ in range(5)])
    t = np.linspace(0.0, 1.0, 23)[1:-1]
    for keys in sets:
        blender = PolylineKeysBlender(keys, times=UNEVEN, interpolation="linear")
        out = blender.at(t)
        seg, f = blender.report["segment"], blender.report["f"]
        for s in np.unique(seg):
            sel = seg == s
            want = blend_polyline(keys[s], keys[s + 1], f[sel])
            assert np.abs(out[sel] - want).max() < 1e-12 * size_of(keys[s]), s


@pytest.mark.parametrize("anchor", ["source", "target"])
def test_linear_source_and_target_placements_are_continuous_at_the_keys(anchor):
    """Each segment's codes have their own gauge; the anchor key's frame is carried into
    it, so nothing turns about the anchor edge at an interior key (0.35 of the size if it
    were put on the sequence's frame), also next to a straight key, which the pair and the
    sequence gauge differently."""
    straight = np.c_[np.linspace(0.0, 2.0, 30), np.zeros(30), np.zeros(30)]
    keys = [rigid(k, i) for i, k in enumerate(KEYS3[:2] + [straight] + KEYS3[3:])]
    blender = PolylineKeysBlender(keys, times=UNEVEN, interpolation="linear", anchor=anchor)
    size = size_of(keys[0])
    for tk in UNEVEN[1:-1]:
        before, after = blender.at(np.array([tk - 1e-12, tk + 1e-12]))
        assert np.abs(before - after).max() < 1e-9 * size, tk
        moved = blender.at(tk + 1e-3) - after
        assert np.abs(moved).max() > 1e-5 * size  # the control: it does move there
    r = 0 if anchor == "source" else -1
    out = blender.at(np.linspace(0.0, 1.0, 11))
    assert np.abs(out[:, 0] - keys[r][0]).max() < 1e-12 * size  # the anchor point stays


# --- reversed sequences ---------------------------------------------------------------------


@pytest.mark.parametrize("interpolation", ["linear", "smooth", "bspline"])
@pytest.mark.parametrize("closed", [False, True])
def test_reversed_sequence_gives_the_same_in_betweens(interpolation, closed):
    """Keys in reverse order at times 1 - t_k, asked at 1 - t: the same in-between (the
    K-key form of the two-key engine's swap symmetry). The gauge depends on fitted angle
    differences only, centred on all keys; the weights and the chain start do not depend
    on the direction of the sequence (steps degenerate in one key only: the tests below).
    Random walks turn sharply, where the gauge matters most (with every key fitted onto
    key 0's gauge these cases moved by 0.36 to 0.67 of the size)."""
    from tests.core.fuzz_cases import _deform, _loop, _walk
    rng = np.random.default_rng(23)
    t = np.array([0.1, 0.3, 0.5, 0.62, 0.9])
    worst = 0.0
    for trial in range(5 if closed else 8):  # closed: each blender tries chain starts
        if trial == 0:
            keys = [rigid(k[:-1] if closed else k, i) for i, k in enumerate(KEYS3)]
        else:
            n = int(rng.integers(5, 20))
            base = _loop(rng, n, 3) if closed else _walk(rng, n, 3, rng.uniform(0.05, 1.0))
            keys = [_deform(rng, base, rng.uniform(0, 1)) for _ in range(rng.integers(3, 6))]
        times = np.sort(np.r_[0.0, rng.uniform(0.05, 0.95, len(keys) - 2), 1.0])
        for anchor in ("interpolate", "fit"):
            opts = dict(interpolation=interpolation, closed=closed, anchor=anchor)
            a = PolylineKeysBlender(keys, times=times, **opts).at(t)
            b = PolylineKeysBlender(keys[::-1], times=1.0 - times[::-1], **opts).at(1.0 - t)
            scale = max(size_of(k) for k in keys)
            worst = max(worst, np.abs(a - b).max() / scale)
    assert worst < 1e-9


def _keys_with_a_reversal(seed):
    """Four sharply turning keys; key 1 steps back along its previous edge at one vertex
    (a step degenerate in that key only: its twist there is a choice of the encoding)."""
    from tests.core.fuzz_cases import _deform, _walk
    rng = np.random.default_rng(seed)
    base = _walk(rng, 12, 3, 0.6)
    keys = [_deform(rng, base, rng.uniform(0, 1)) for _ in range(4)]
    keys[1][6] = keys[1][5] - 0.7 * (keys[1][5] - keys[1][4])
    assert PolylineKeysBlender(keys).codes[1].degenerate.any()
    return keys


def test_linear_through_a_key_with_a_reversal_is_continuous_and_reversible():
    """Each segment takes its pair's twists, so nothing jumps next to the key with the
    reversal, and the reversed sequence gives the same in-betweens."""
    for seed in range(4):
        keys = _keys_with_a_reversal(seed)
        blender = PolylineKeysBlender(keys, interpolation="linear", anchor="fit")
        size = max(size_of(k) for k in keys)
        x = blender.at(np.array([1 / 3 - 1e-9, 1 / 3, 1 / 3 + 1e-9]))
        assert np.abs(x[1] - keys[1]).max() < 1e-9 * size
        assert np.abs(x[[0, 2]] - x[1]).max() < 1e-6 * size
        t = np.array([0.2, 0.3, 0.4, 0.5])
        back = PolylineKeysBlender(keys[::-1], interpolation="linear", anchor="fit")
        assert np.abs(blender.at(t) - back.at(1.0 - t)).max() < 1e-12 * size


@pytest.mark.parametrize("interpolation", ["smooth", "bspline"])
def test_smooth_through_a_key_with_a_reversal_is_continuous_and_reversible(interpolation):
    """A smooth in-between approaches the key along the curve's tangent, from both sides;
    the reversal's twist that continues it is the tangent's (one half turn serves both
    sides), not either neighbour pair's: with the next pair's twist the chain's tail after
    the reversal turned just before and after the key (by 6 % and 5 % of the size on two
    of these walks), and the reversed sequence differed near it."""
    for seed in range(4):
        keys = _keys_with_a_reversal(seed)
        blender = PolylineKeysBlender(keys, interpolation=interpolation, anchor="fit")
        size = max(size_of(k) for k in keys)
        if interpolation == "smooth":
            x = blender.at(np.array([1 / 3 - 1e-9, 1 / 3, 1 / 3 + 1e-9]))
            assert np.abs(x[1] - keys[1]).max() < 1e-9 * size
            assert np.abs(x[[0, 2]] - x[1]).max() < 1e-6 * size, seed
        t = np.array([0.2, 0.3, 0.4, 0.5])
        back = PolylineKeysBlender(keys[::-1], interpolation=interpolation, anchor="fit")
        assert np.abs(blender.at(t) - back.at(1.0 - t)).max() < 1e-12 * size, seed


def _keys_with_a_straight_run():
    """Four wiggly keys; in key 1 three points in a row are collinear (a step degenerate in
    that key only: its osculating frame is undefined there)."""
    keys = [wiggly(2.0, 0.5, 0.0), wiggly(3.0, 0.2, 0.5), wiggly(1.5, 0.8, 1.0),
            wiggly(2.5, 0.4, 2.0)]
    keys[1][13] = 2 * keys[1][12] - keys[1][11]
    return keys


@pytest.mark.parametrize("cyclic", [False, True])
@pytest.mark.parametrize("anchor", ["interpolate", "fit"])
def test_smooth_osculating_frames_are_continuous_through_a_straight_run(cyclic, anchor):
    """The osculating frame of an in-between step near the key's straight step tends to
    R_x(b) before the key and R_x(b + pi) after it (the curve of codes passes the key along
    its tangent), so the key's code takes a twist per side: with one twist (towards the
    next key) the chain after the run jumped by 0.26 and 0.68 of the size just before and
    after the key. The sequence backwards gives the same in-betweens."""
    keys = _keys_with_a_straight_run()
    opts = dict(interpolation="smooth", frame="osculating", anchor=anchor, cyclic=cyclic)
    blender = PolylineKeysBlender(keys, **opts)
    assert blender.codes[1].degenerate.any()
    size = max(size_of(k) for k in keys)
    tk = blender.timeline.times[1]
    # 1e-6 from the key (nearer, the in-between's step is itself degenerate): the shape
    # moves at most ~5 sizes per unit of t here
    x = blender.at(np.array([tk - 1e-6, tk, tk + 1e-6]))
    assert np.abs(x[1] - keys[1]).max() < 1e-9 * size
    assert np.abs(x[[0, 2]] - x[1]).max() < 1e-5 * size
    times = blender.timeline.times
    if cyclic:  # the same cycle backwards from key 0
        back_keys, back_times = [keys[0]] + keys[:0:-1], np.r_[0.0, 1.0 - times[:0:-1]]
    else:
        back_keys, back_times = keys[::-1], 1.0 - times[::-1]
    back = PolylineKeysBlender(back_keys, times=back_times, **opts)
    t = np.array([0.1, tk - 0.05, tk + 0.05, 0.6])
    assert np.abs(blender.at(t) - back.at((1.0 - t) % 1.0)).max() < 1e-9 * size


@pytest.mark.parametrize("count, times", [(2, [0.0, 0.35]), (3, None), (3, [0.0, 0.3, 0.55])])
@pytest.mark.parametrize("anchor", ["interpolate", "fit"])
def test_short_cycles_are_continuous_through_a_straight_run(count, times, anchor):
    """A cycle of two or three keys has a key at two positions of a segment's stencil,
    behind the segment and ahead of it, so its two codes (one per side of its time) enter
    per position: with one code per key (the twist towards the next key), the chain after
    the run jumped by 0.13 to 0.79 of the size just before or after the keys. Continuous at
    every key (key 2's run as well), and the cycle backwards gives the same in-betweens."""
    keys = _keys_with_a_straight_run()[:count]
    if count == 3:
        keys[2][5] = 2 * keys[2][4] - keys[2][3]
    opts = dict(interpolation="smooth", frame="osculating", anchor=anchor, cyclic=True)
    blender = PolylineKeysBlender(keys, times=times, **opts)
    assert blender.codes[1].degenerate.any()
    size = max(size_of(k) for k in keys)
    key_times = blender.timeline.times
    for k, tk in enumerate(key_times):
        x = blender.at(np.array([(tk - 1e-6) % 1.0, tk, tk + 1e-6]))
        assert np.abs(x[1] - keys[k]).max() < 1e-9 * size
        assert np.abs(x[[0, 2]] - x[1]).max() < 1e-5 * size, k
    back_keys, back_times = [keys[0]] + keys[:0:-1], np.r_[0.0, 1.0 - key_times[:0:-1]]
    back = PolylineKeysBlender(back_keys, times=back_times, **opts)
    t = np.array([0.1, key_times[1] - 0.05, key_times[1] + 0.05, 0.6, 0.93])
    assert np.abs(blender.at(t) - back.at((1.0 - t) % 1.0)).max() < 1e-9 * size


# --- keys that are one line under a rigid motion --------------------------------------------


def _triangle(a, b, c):
    return np.array([a, b, c], dtype=np.float64)


# A closed triangle folded onto one line has no anchor frame (its turn about the line is
# arbitrary), nor has a 2-point chain: the placement must still follow the keys' motion.
FOLDED = np.array([0.0, 0.38, 1.0])[:, None] * (np.array([-0.88, 0.11, -0.44])
                                                / np.linalg.norm([-0.88, 0.11, -0.44]))
TRIANGLES = [_triangle([-0.913, -0.243, -0.164], [-0.256, 0.048, -1.317], [-0.385, -0.92, -1.029]),
             _triangle([1.984, 0.359, 0.127], [2.031, 0.488, 1.497], [2.706, 0.964, 0.933]),
             _triangle([-0.716, -0.601, -1.24], [-1.833, 0.98, -0.862], [-2.474, -0.301, -1.289])]
STRAIGHT_CASES = {
    "source key folded": ([FOLDED] + TRIANGLES, dict(
        interpolation="linear", cyclic=True, closed=True, closure=False, anchor="source",
        anchor_index=-1)),
    "target key folded": (TRIANGLES[:2] + [FOLDED], dict(
        interpolation="linear", closed=True, blend="ease_in_out", anchor="target",
        anchor_index=-1)),
    "every key one edge": ([np.array([[0.0, 0.0, 0.0], [0.369, 0.187, -0.069]]),
                            np.array([[-0.747, -1.109, -0.7], [-0.095, -0.852, -0.597]]),
                            np.array([[0.0, 0.0, 0.0], [0.489, -0.343, -0.246]])], dict(
        interpolation="bspline", cyclic=True, anchor="interpolate", anchor_index=1)),
}


@pytest.mark.parametrize("case", sorted(STRAIGHT_CASES))
def test_keys_that_are_one_line_follow_a_rigid_motion_of_the_keys(case):
    keys, options = STRAIGHT_CASES[case]
    t = np.array([0.0, 0.15, 0.3, 0.5, 0.8, 1.0])
    plain = blend_polyline_keys(keys, t, **options)
    size = max(size_of(k) for k in keys)
    for seed in range(4):
        moved = blend_polyline_keys([rigid(k, seed) for k in keys], t, **options)
        # the same motion applied to the in-betweens (rigid() is one motion per seed)
        assert np.abs(moved - rigid(plain.reshape(-1, 3), seed).reshape(plain.shape)).max() \
            < 1e-9 * size
    if options["anchor"] != "interpolate":
        # the anchored key is still met at its own time
        k = 0 if options["anchor"] == "source" else -1
        assert np.abs(plain[k] - keys[k]).max() < 1e-9 * size


# A closed polygon folded onto its line, anchored at its last vertex: the anchor frame's X
# is the closing edge, which runs back along the line against the chain's X0.
FOLD_COUNT = 10
FOLD_LOOP = np.c_[np.cos(np.arange(FOLD_COUNT) * 2 * np.pi / FOLD_COUNT),
                  np.sin(np.arange(FOLD_COUNT) * 2 * np.pi / FOLD_COUNT),
                  0.3 * np.sin(2 * np.arange(FOLD_COUNT) * 2 * np.pi / FOLD_COUNT + 1.0)]
FOLD_LINE = (np.cumsum(np.r_[0.0, np.linspace(0.3, 1.0, FOLD_COUNT - 1)])[:, None]
             * np.array([0.5, 0.8, 0.25]) / np.linalg.norm([0.5, 0.8, 0.25]))


@pytest.mark.parametrize("frame", ["osculating", "transport"])
@pytest.mark.parametrize("interpolation", ["smooth", "linear"])
def test_a_folded_key_anchored_on_its_closing_edge_follows_a_rigid_motion(frame, interpolation):
    """The folded key's turn about its line comes from its neighbour: its anchor frame's Z
    is the neighbour's anchor Z made perpendicular to the line (a direct projection), and a
    rigid motion of the keys moves the in-betweens by that motion."""
    keys = [FOLD_LOOP, FOLD_LINE, 1.2 * FOLD_LOOP[:, [1, 2, 0]]]
    options = dict(closed=True, closure=False, frame=frame, anchor_index=-1,
                   interpolation=interpolation)
    blender = PolylineKeysBlender(keys, **options)
    if interpolation == "smooth":
        folded, near = blender.codes[1], blender.codes[2]  # the later key on a tie
        line = folded.anchor_frame[:, 0]
        expected = near.anchor_frame[:, 2] - np.dot(near.anchor_frame[:, 2], line) * line
        expected /= np.linalg.norm(expected)
        assert np.abs(folded.anchor_frame[:, 2] - expected).max() < 1e-12
    t = np.array([0.15, 0.3, 0.5, 0.8])
    plain = blender.at(t)
    size = max(size_of(k) for k in keys)
    for seed in range(3):
        moved = blend_polyline_keys([rigid(k, seed) for k in keys], t, **options)
        assert np.abs(moved - rigid(plain.reshape(-1, 3), seed).reshape(plain.shape)).max() \
            < 1e-9 * size


@pytest.mark.parametrize("frame", ["osculating", "transport"])
@pytest.mark.parametrize("interpolation", ["smooth", "bspline", "linear"])
def test_a_step_half_a_turn_apart_between_keys_follows_a_rigid_motion(frame, interpolation):
    """A step straight in one key and folded back in the next (``straight_steps_against_
    reversals``): the keys' theta there are unwrapped along the sequence by the two-key
    engines' tie rule, not by the rounding of +-pi, so a rigid motion of the keys moves the
    in-betweens by that motion."""
    loop, folded = straight_steps_against_reversals()
    keys = [loop, folded, 1.2 * loop]
    options = dict(closed=True, frame=frame, interpolation=interpolation)
    t = np.array([0.15, 0.3, 0.5, 0.8])
    plain = blend_polyline_keys(keys, t, **options)
    size = max(size_of(k) for k in keys)
    for seed in range(8):
        moved = blend_polyline_keys([rigid(k, seed) for k in keys], t, **options)
        assert np.abs(moved - rigid(plain.reshape(-1, 3), seed).reshape(plain.shape)).max() \
            < 1e-9 * size, seed
