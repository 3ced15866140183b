"""Key time lines: weights of K keys at time t, angle unwrapping, the C1 rotation spline."""

import numpy as np
import pytest

from addon.core import blend_mesh_keys
from addon.core import frames as fr
from addon.core import keyframes as kf
from addon.core.errors import MorphError
from addon.core.keyframes import KeyTimeline, blend_rotations, quat_exp, quat_log, unwrap_sequence
from tests.core.keys_checks import one_sided

UNEVEN = [0.0, 0.1, 0.45, 0.6, 1.0]
VALUES = np.array([0.3, -1.0, 2.0, 0.5, 4.0])


def curve(timeline, t, values=VALUES):
    W, omega, _, _, _ = timeline.weights(np.atleast_1d(t))
    return W @ values


def one_sided_slopes(timeline, tk, h=1e-5, values=VALUES):
    return one_sided(curve(timeline, tk + h * np.arange(-2, 3), values), h)


@pytest.mark.parametrize("interpolation", ["linear", "smooth", "bspline"])
@pytest.mark.parametrize("cyclic", [False, True])
def test_weights_sum_to_one(interpolation, cyclic):
    tl = KeyTimeline(5, UNEVEN[:4] + [0.9] if cyclic else UNEVEN, interpolation, cyclic)
    W = tl.weights(np.linspace(-0.2, 1.2, 301))[0]
    assert np.abs(W.sum(axis=1) - 1.0).max() < 1e-12


@pytest.mark.parametrize("interpolation", ["linear", "smooth", "bspline"])
@pytest.mark.parametrize("blend", ["linear", "smoothstep", "ease_in", "ease_in_out",
                                   (0.1, 0.9, 0.7, 0.2)])
@pytest.mark.parametrize("cyclic", [False, True])
def test_weights_of_a_time_do_not_depend_on_the_other_times(interpolation, blend, cyclic):
    # an in-between at t must not change by rounding with the times asked for beside it
    # (the closure magnifies a difference in the weights)
    tl = KeyTimeline(5, UNEVEN[:4] + [0.9] if cyclic else UNEVEN, interpolation, cyclic,
                     blend)
    times = np.random.default_rng(3).random(60)
    batch = tl.weights(times)
    for i, t in enumerate(times):
        for together, alone in zip(batch, tl.weights(float(t))):
            assert np.array_equal(together[i], alone[0])


@pytest.mark.parametrize("interpolation", ["linear", "smooth"])
def test_interpolating_modes_meet_every_key_exactly(interpolation):
    tl = KeyTimeline(5, UNEVEN, interpolation)
    W = tl.weights(np.array(UNEVEN))[0]
    assert np.array_equal(W, np.eye(5))  # one weight, no rounding in the others


def test_smooth_is_c1_at_interior_keys_and_linear_is_not():
    smooth, linear = KeyTimeline(5, UNEVEN, "smooth"), KeyTimeline(5, UNEVEN, "linear")
    for tk in UNEVEN[1:-1]:
        left, right = one_sided_slopes(smooth, tk)
        assert abs(left - right) < 1e-4 * (1 + abs(left)), tk
        left, right = one_sided_slopes(linear, tk)
        assert abs(left - right) > 1.0, tk  # the control: a kink


def test_smooth_tangent_is_the_parabola_through_three_keys():
    """Quadratic data is reproduced at the keys' slopes: the tangent rule is exact there."""
    times = np.array(UNEVEN)
    quad = 3 * times ** 2 - times + 0.5
    tl = KeyTimeline(5, times, "smooth")
    for k in (1, 2, 3):
        left, right = one_sided_slopes(tl, times[k], values=quad)
        assert abs(left - (6 * times[k] - 1)) < 1e-5
        assert abs(right - (6 * times[k] - 1)) < 1e-5


def test_bspline_is_c2_and_ends_at_the_end_keys():
    tl = KeyTimeline(5, UNEVEN, "bspline")
    h = 1e-4
    for tk in UNEVEN[1:-1]:
        a = curve(tl, [tk - 2 * h, tk - h, tk, tk + h, tk + 2 * h])
        left = (a[2] - 2 * a[1] + a[0]) / h ** 2
        right = (a[4] - 2 * a[3] + a[2]) / h ** 2
        assert abs(left - right) < 1e-2 * (1 + abs(left)), (tk, left, right)
    ends = curve(tl, [0.0, 1.0])
    assert np.allclose(ends, VALUES[[0, -1]], atol=1e-12)
    assert abs(curve(tl, 0.45)[0] - VALUES[2]) > 1e-3  # approximating: not through key 2


def test_two_keys_smooth_is_the_straight_blend():
    """End keys take the chord's slope: two keys give the linear blend."""
    t = np.linspace(0, 1, 11)
    a = KeyTimeline(2, None, "smooth").weights(t)[0]
    assert np.allclose(a, np.c_[1 - t, t], atol=1e-14)


@pytest.mark.parametrize("interpolation", ["smooth", "bspline"])
def test_cyclic_is_periodic_and_smooth_across_the_seam(interpolation):
    tl = KeyTimeline(4, None, interpolation, cyclic=True)
    values = VALUES[:4]
    assert np.allclose(curve(tl, [0.1, 0.35], values), curve(tl, [1.1, 1.35], values),
                       atol=1e-12)
    left, right = one_sided_slopes(tl, 0.0, values=values)
    assert abs(left - right) < 1e-4 * (1 + abs(left))
    # the closing segment runs from the last key back to the first (not a jump)
    near_end = curve(tl, [1.0 - 1e-9], values)[0]
    assert abs(near_end - curve(tl, 0.0, values)[0]) < 1e-6


def test_times_outside_an_open_sequence_hold_the_end_keys():
    tl = KeyTimeline(3, [0.2, 0.5, 0.8], "smooth")
    W = tl.weights(np.array([0.0, 0.1, 0.9, 1.0]))[0]
    assert np.array_equal(W, np.array([[1, 0, 0], [1, 0, 0], [0, 0, 1], [0, 0, 1.0]]))


def test_unwrap_takes_the_shorter_arc_between_consecutive_keys():
    a = np.radians([170.0, -170.0, -10.0, 170.0])
    out, period = unwrap_sequence(a[:, None], cyclic=True)
    assert np.allclose(np.degrees(out[:, 0]), [170, 190, 350, 530])
    assert np.allclose(np.degrees(period), [360.0])  # 530 after the seam: 170 + 360
    assert np.allclose(np.mod(out - a[:, None], 2 * np.pi) % (2 * np.pi), 0, atol=1e-12)


def test_positive_lengths_bend_only_below_the_knee_and_stay_c1():
    """Above the knee a length is kept to the bit; below it (down to ten knees below zero)
    the bent length lies strictly between knee / 2 and the knee, grows with the length,
    and meets the straight line at the knee with its slope (second-order one-sided
    differences on both sides); a zero knee only clips at zero."""
    knee = 0.4
    above = np.array([knee, 0.41, 3.0])
    assert np.array_equal(kf.positive_lengths(above, knee), above)
    x = np.linspace(-4.0, knee, 2001)[:-1]
    bent = kf.positive_lengths(x, knee)
    assert np.all((bent > 0.5 * knee) & (bent < knee))
    assert np.all(np.diff(bent) > 0.0)
    h = 1e-6
    at = kf.positive_lengths(knee + h * np.arange(-2, 3), knee)
    left, right = one_sided(at, h)
    assert abs(left - 1.0) < 1e-6 and abs(right - 1.0) < 1e-6
    assert abs(at[2] - knee) == 0.0
    # per length knees, broadcast; zero knee: clipped
    out = kf.positive_lengths(np.array([[-1.0, 0.2], [-1.0, 0.2]]), np.array([0.0, 0.5]))
    assert out[0, 0] == 0.0 and 0.25 < out[0, 1] < 0.5


@pytest.mark.parametrize("bad, match", [
    (dict(count=1), "at least 2 keys"),
    (dict(count=3, times=[0.0, 0.5, 0.5]), "times must be increasing"),
    (dict(count=3, times=[0.0, 0.5]), "one time per key"),
    (dict(count=3, times=[0.0, 0.5, 1.5]), r"times must lie in \[0, 1\]"),
    (dict(count=3, times=[0.0, 0.5, 1.0], cyclic=True), "less than one period"),
    (dict(count=3, interpolation="cubic"), "interpolation: unknown value 'cubic'"),
    (dict(count=3, cyclic="yes"), "cyclic must be True or False"),
])
def test_bad_time_lines_name_the_argument(bad, match):
    with pytest.raises(MorphError, match=match):
        KeyTimeline(**bad)


def test_quaternion_log_and_exp_are_inverse():
    rng = np.random.default_rng(3)
    q = fr.unit(rng.normal(size=(50, 4)))
    back = quat_exp(quat_log(q))
    assert np.allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    assert np.allclose(quat_exp(np.zeros((1, 3))), [[1, 0, 0, 0]])


def _rotation_track(interpolation, t, cyclic=False):
    rng = np.random.default_rng(5)
    keys = fr.unit(rng.normal(size=(5, 4)))
    tl = KeyTimeline(5, None if cyclic else UNEVEN, interpolation, cyclic)
    W, _, seg, u, _ = tl.weights(np.asarray(t, dtype=float))
    return keys, fr.matrix_from_quat(blend_rotations(keys, W, seg, u, 5, cyclic))


def test_rotation_spline_meets_the_keys_and_linear_is_the_slerp():
    keys, rots = _rotation_track("smooth", UNEVEN)
    assert np.abs(rots - fr.matrix_from_quat(keys)).max() < 1e-12
    t = np.linspace(0.1, 0.45, 9)
    _, lin = _rotation_track("linear", t)
    f = (t - 0.1) / 0.35
    slerp = fr.matrix_from_quat(fr.quat_slerp(keys[1], keys[2], f))
    assert np.abs(lin - slerp).max() < 1e-12


@pytest.mark.parametrize("cyclic", [False, True])
def test_rotation_spline_is_c1_at_interior_keys(cyclic):
    h = 1e-5
    knots = (0.2, 0.4, 0.6, 0.8, 0.0) if cyclic else UNEVEN[1:-1]
    for tk in knots:
        _, r = _rotation_track("smooth", tk + h * np.arange(-2, 3), cyclic)
        left, right = one_sided(r, h)
        _, rl = _rotation_track("linear", tk + h * np.arange(-2, 3), cyclic)
        kink = np.abs(np.subtract(*one_sided(rl, h))).max()
        assert np.abs(left - right).max() < 1e-4 * max(1.0, np.abs(left).max()), tk
        assert kink > 0.1  # the control: the slerp has a corner at the key


@pytest.mark.parametrize("t", ["abc", 0.5 + 1j, None, [0.2, "x"]])
def test_a_time_that_is_not_a_real_number_is_named(t):
    """Every K-key engine reads t through ``as_times_array``: a string, complex number or
    None is a MorphError naming t (it was numpy's ValueError or TypeError), as for two keys."""
    with pytest.raises(MorphError, match="time t"):
        kf.as_times_array(t)
    square = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    with pytest.raises(MorphError, match="time t"):
        blend_mesh_keys([square, square * 2.0, square * 3.0], [[0, 1, 2, 3]], t)


@pytest.mark.parametrize("cyclic", [False, True])
def test_keys_half_a_turn_apart_blend_alike_in_any_placement(cyclic):
    """Key rotations 0 and 2 exactly half a turn apart (about y), key 1 off that axis:
    turning every key by one rotation turns the blend by it (the way round a half turn is
    the keys' own, not the rounding of a quaternion component that should be zero)."""
    half = np.array([0.0, 0.0, 1.0, 0.0])
    mid = fr.unit(np.array([0.99, -0.011, 0.02, 0.14]))
    keys = np.stack([[1.0, 0.0, 0.0, 0.0], mid, half])
    timeline = KeyTimeline(3, interpolation="smooth", cyclic=cyclic)
    t = np.linspace(0.0, 1.0, 23)
    W, _, seg, u, _ = timeline.weights(t)
    base = fr.matrix_from_quat(blend_rotations(keys, W, seg, u, 3, cyclic))
    rng = np.random.default_rng(11)
    for _ in range(8):  # loop over rigid turns of the keys
        turn = fr.unit(rng.standard_normal(4))
        moved = fr.matrix_from_quat(blend_rotations(fr.quat_mul(turn[None], keys), W, seg, u,
                                                    3, cyclic))
        assert np.abs(moved - fr.matrix_from_quat(turn) @ base).max() < 1e-9
