"""Bezier spline blending with G1/G2 balancing (section 19.7).

Continuity is measured independently of the module: each segment is turned into its power
basis and differentiated at the joint, and the curvature vector (x' x x'') x x' / |x'|^4 is
compared on both sides.
"""

import numpy as np
import pytest

from addon.core import MorphError, bezier_continuity_report, blend_bezier_spline
from addon.core import bezier as bz
from tests.shapes import g2_bezier_spline

# Power basis of a cubic Bezier segment: x(tau) = [1 tau tau^2 tau^3] M [b0 b1 b2 b3].
POWER = np.array([[1, 0, 0, 0], [-3, 3, 0, 0], [3, -6, 3, 0], [-1, 3, -3, 1]], float)
TIMES = np.linspace(0.0, 1.0, 101)


def segments(s, cyclic):
    """Control points (m, 4, 3) of the segments of spline s (k, 3, 3)."""
    nxt = np.roll(s, -1, axis=0)
    seg = np.stack([s[:, 1], s[:, 2], nxt[:, 0], nxt[:, 1]], axis=1)
    return seg if cyclic else seg[:-1]


def derivs(seg, tau):
    coef = np.einsum("ij,mjk->mik", POWER, seg)  # (m, 4, 3) power coefficients
    d1 = np.array([0, 1, 2 * tau, 3 * tau**2]) @ coef
    d2 = np.array([0, 0, 2, 6 * tau]) @ coef
    return d1, d2


def kappa(d1, d2):
    return np.cross(np.cross(d1, d2), d1) / np.linalg.norm(d1, axis=-1, keepdims=True) ** 4


def continuity(s, cyclic):
    """(angle, curvature_rel) at every joint, independently of addon.core.bezier."""
    seg = segments(s, cyclic)
    left_d1, left_d2 = derivs(seg, 1.0)  # segment j ends at point j+1
    right_d1, right_d2 = derivs(seg, 0.0)  # segment j starts at point j
    if cyclic:
        right_d1, right_d2 = np.roll(right_d1, -1, 0), np.roll(right_d2, -1, 0)
    else:
        left_d1, left_d2, right_d1, right_d2 = left_d1[:-1], left_d2[:-1], right_d1[1:], right_d2[1:]
    cos = np.einsum("ij,ij->i", left_d1, right_d1)
    sin = np.linalg.norm(np.cross(left_d1, right_d1), axis=1)
    ku, kv = kappa(left_d1, left_d2), kappa(right_d1, right_d2)
    scale = np.maximum(np.linalg.norm(ku, axis=1), np.linalg.norm(kv, axis=1))
    return np.arctan2(sin, cos), np.linalg.norm(ku - kv, axis=1) / scale


def joint_ids(k, cyclic, ids):
    """Joint numbers (as returned by continuity) of spline points ids."""
    return (np.asarray(ids) - 1) % k  # joint j of continuity() is at point j + 1


def random_g2(rng, k, cyclic, round_shape=False):
    """A random G2 spline: a polygon T, inner handles at r < s on its edges, co by the rule.

    ``round_shape``: T is a noisy circle (a tame key pair) instead of random points.
    It is checked to be G2 by ``continuity`` (the independent measure) before use.
    """
    t = rng.normal(size=(k, 3)) * 2.0
    if round_shape:
        a = np.linspace(0, 2 * np.pi, k, endpoint=False)
        t = 3 * np.stack([np.cos(a), np.sin(a), 0 * a], 1) + 0.05 * t
    r, s = rng.uniform(0.15, 0.4, k), rng.uniform(0.6, 0.85, k)
    spl = g2_bezier_spline(t, r, s, cyclic)
    angle, curv = continuity(spl, cyclic)
    assert angle.max() < 1e-12 and curv.max() < 1e-10
    return spl


def slide_co(spl, ids, amount):
    """Break G2 but keep G1 at points ids: co slides along its handle line."""
    out = spl.copy()
    out[ids, 1] = out[ids, 1] + amount * (out[ids, 2] - out[ids, 0])
    return out


def kink(spl, ids, rng):
    """Break G1 at points ids: co leaves its handle line (neighbouring joints keep G2)."""
    out = spl.copy()
    out[ids, 1] += rng.normal(size=(len(ids), 3)) * 0.3
    return out


@pytest.fixture(params=[False, True], ids=["open", "cyclic"])
def cyclic(request):
    return request.param


def key_pair(seed, k, cyclic, round_shape=False):
    rng = np.random.default_rng(seed)
    return random_g2(rng, k, cyclic, round_shape), random_g2(rng, k, cyclic, round_shape)


@pytest.mark.parametrize("method", ["linear", "msi"])
@pytest.mark.parametrize("seed", range(4))
def test_g2_balancing_holds_at_every_joint_for_dense_t(seed, cyclic, method):
    # Random 3-D polygons are wild; closed MSI of such pairs may fail to close (errata 6),
    # so closed MSI gets tame pairs (noisy circles).
    s0, s1 = key_pair(seed, 9, cyclic, round_shape=cyclic and method == "msi")
    out = blend_bezier_spline(s0, s1, TIMES, cyclic=cyclic, method=method, continuity="G2")
    for spl in out:
        angle, curv = continuity(spl, cyclic)
        assert angle.max() < 1e-9
        assert curv.max() < 1e-6


@pytest.mark.parametrize("seed", range(4))
def test_plain_blend_breaks_g1_and_g2(seed, cyclic):
    s0, s1 = key_pair(seed, 9, cyclic)
    out = blend_bezier_spline(s0, s1, 0.5, cyclic=cyclic, method="linear")
    angle, curv = continuity(out, cyclic)
    assert angle.max() > 1e-3  # the straight-line blend is not even G1
    assert curv.max() > 1e-2


@pytest.mark.parametrize("method", ["linear", "msi"])
def test_g1_balancing_holds_but_not_g2(cyclic, method):
    s0, s1 = key_pair(7, 9, cyclic)
    out = blend_bezier_spline(s0, s1, TIMES, cyclic=cyclic, method=method, continuity="G1")
    angles, curvs = zip(*(continuity(spl, cyclic) for spl in out[1:-1]))
    assert np.max(angles) < 1e-9
    assert np.max(curvs) > 1e-2  # G1 balancing moves co only: curvature still jumps


def test_keys_are_reproduced_even_when_nearly_continuous(cyclic):
    rng = np.random.default_rng(3)
    s0, s1 = key_pair(3, 8, cyclic)
    # Keys G2 only to ~1e-7 (as Blender's float32 data): still accepted as G2 ...
    s0 = s0 + rng.normal(size=s0.shape) * 1e-8
    report = bezier_continuity_report(s0, s1, cyclic=cyclic, continuity="G2")
    assert report["G2"] == report["joints"]
    size = np.ptp(np.concatenate([s0, s1]).reshape(-1, 3), axis=0).max()
    for method, rel in (("linear", 1e-15), ("msi", 1e-12)):
        out = blend_bezier_spline(s0, s1, np.array([0.0, 1.0]), cyclic=cyclic, method=method,
                                  continuity="G2")
        plain = blend_bezier_spline(s0, s1, np.array([0.0, 1.0]), cyclic=cyclic, method=method)
        # ... and balancing does not move the keys at all: the result is the plain blend.
        np.testing.assert_allclose(out, plain, rtol=0, atol=1e-12 * size)
        np.testing.assert_allclose(out[0], s0, rtol=0, atol=rel * size)
        np.testing.assert_allclose(out[1], s1, rtol=0, atol=rel * size)


def test_mixed_joints_fall_back_and_are_counted(cyclic):
    rng = np.random.default_rng(11)
    k = 12
    s0, s1 = key_pair(11, k, cyclic)
    s1 = slide_co(s1, [3, 7], 0.1)  # G1 only in key 1
    s0 = kink(s0, [5], rng)  # not even G1 in key 0
    report = bezier_continuity_report(s0, s1, cyclic=cyclic, continuity="G2")
    joints = k if cyclic else k - 2
    assert report["joints"] == joints
    assert (report["G2"], report["G1"], report["none"]) == (joints - 3, 2, 1)
    assert report["classes"][[3, 7]].tolist() == [bz.G1, bz.G1]
    assert report["classes"][5] == bz.FREE

    out = blend_bezier_spline(s0, s1, TIMES, cyclic=cyclic, method="linear", continuity="G2")
    plain = blend_bezier_spline(s0, s1, TIMES, cyclic=cyclic, method="linear")
    g2 = np.flatnonzero(report["classes"] == bz.G2)
    g1 = np.flatnonzero(report["classes"] == bz.G1)
    for spl in out:
        angle, curv = continuity(spl, cyclic)
        assert angle[joint_ids(k, cyclic, np.concatenate([g1, g2]))].max() < 1e-9
        assert curv[joint_ids(k, cyclic, g2)].max() < 1e-6
    # The corner is left alone: its point and handles are the plain blend's.
    np.testing.assert_allclose(out[:, 5], plain[:, 5], rtol=0, atol=1e-12)
    corner = joint_ids(k, cyclic, [5])[0]
    corner_angle = np.array([continuity(spl, cyclic)[0][corner] for spl in out[:-1]])
    assert corner_angle.min() > 1e-3  # a corner in key 0 (key 1 is smooth there)


def test_g1_balancing_is_the_identity_when_theorem_19_7_1_holds():
    # Handles of both keys parallel at every joint (nabla P^1 = lambda nabla P^0): the
    # straight-line blend is already G1, and (19.7.9)-(19.7.11) must not move anything.
    rng = np.random.default_rng(5)
    k = 6
    co0, co1 = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
    tangent = rng.normal(size=(k, 3))
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)

    def spline(co):
        a, c = rng.uniform(0.2, 1.0, (2, k, 1))
        return np.stack([co - a * tangent, co, co + c * tangent], axis=1)

    s0, s1 = spline(co0), spline(co1)
    out = blend_bezier_spline(s0, s1, TIMES, method="linear", continuity="G1")
    plain = blend_bezier_spline(s0, s1, TIMES, method="linear")
    np.testing.assert_allclose(out, plain, rtol=0, atol=1e-12)


def test_g1_moves_only_co_by_19_7_11():
    s0, s1 = key_pair(2, 7, False)
    s1 = slide_co(s1, [1, 2, 3, 4, 5], 0.05)  # G1-only keys
    w = 0.3
    out = blend_bezier_spline(s0, s1, w, method="linear", continuity="G2")
    plain = (1 - w) * s0 + w * s1
    np.testing.assert_allclose(out[:, [0, 2]], plain[:, [0, 2]], rtol=0, atol=1e-12)
    a = [np.linalg.norm(s[:, 1] - s[:, 0], axis=1) for s in (s0, s1)]
    c = [np.linalg.norm(s[:, 2] - s[:, 1], axis=1) for s in (s0, s1)]
    lam = a[1] / a[0]  # (19.7.12)
    beta0, beta1 = c[0] / a[0], c[1] / a[1]
    beta = ((1 - w) * beta0 + lam * w * beta1) / ((1 - w) + lam * w)  # (19.7.9)
    expect = (beta[:, None] * plain[:, 0] + plain[:, 2]) / (1 + beta[:, None])  # (19.7.11)
    np.testing.assert_allclose(out[1:-1, 1], expect[1:-1], rtol=0, atol=1e-12)


def test_rigid_motion_of_both_keys_moves_the_msi_result_rigidly():
    s0, s1 = key_pair(4, 8, True)
    rng = np.random.default_rng(4)
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot *= np.sign(np.linalg.det(rot))
    shift = rng.normal(size=3)
    moved = [s @ rot.T + shift for s in (s0, s1)]
    out = blend_bezier_spline(s0, s1, 0.4, cyclic=True, continuity="G2")
    out_moved = blend_bezier_spline(*moved, 0.4, cyclic=True, continuity="G2")
    np.testing.assert_allclose(out_moved, out @ rot.T + shift, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [1, 2])
def test_cyclic_msi_closes_and_stays_g2_across_the_seam(seed):
    # Tame pairs: very different 3-D keys can make the closure of 19.3.2 fail (errata 6).
    s0, s1 = key_pair(seed, 10, True, round_shape=True)
    out = blend_bezier_spline(s0, s1, TIMES, cyclic=True, method="msi", continuity="G2")
    # Joint 0 is the seam (point 0 follows point k-1): continuous like the others.
    for spl in out:
        angle, curv = continuity(spl, True)
        assert angle[-1] < 1e-9 and curv[-1] < 1e-6
    # The closing edge of the control polygon has an in-between length, not a gap or a spike.
    gap = [np.linalg.norm(s[0, 0] - s[-1, 2]) for s in (s0, s1)]
    blended = np.linalg.norm(out[:, 0, 0] - out[:, -1, 2], axis=1)
    assert blended.min() > 0.5 * min(gap) and blended.max() < 2.0 * max(gap)


def test_report_on_one_spline_measures_it():
    s0, _ = key_pair(1, 6, False)
    report = bezier_continuity_report(s0)
    assert (report["joints"], report["G2"]) == (4, 4)
    assert report["max_angle"] < 1e-12
    broken = kink(s0, [2], np.random.default_rng(0))
    report = bezier_continuity_report(broken)
    assert (report["G2"], report["G1"], report["none"]) == (3, 0, 1)
    assert report["max_angle"] > 1e-3


def test_errors_name_the_problem():
    s0, s1 = key_pair(0, 6, False)
    with pytest.raises(MorphError, match="point count"):
        blend_bezier_spline(s0, s1[:-1], 0.5)
    with pytest.raises(MorphError, match=r"shape \(k, 3, 3\)"):
        blend_bezier_spline(s0[:, :2], s1, 0.5)
    with pytest.raises(MorphError, match="continuity"):
        blend_bezier_spline(s0, s1, 0.5, continuity="G3")
    with pytest.raises(MorphError, match="method"):
        blend_bezier_spline(s0, s1, 0.5, method="cubic")
    bad = s1.copy()
    bad[3, 1, 0] = np.nan
    with pytest.raises(MorphError, match="point 3"):
        blend_bezier_spline(s0, bad, 0.5)


def circle_spline(k, rx, ry, tilt):
    """A Bezier ellipse (the usual 4/3 tan(pi / 2k) handles), tilted about x by ``tilt``."""
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    co = np.stack([rx * np.cos(a), ry * np.sin(a), 0 * a], 1)
    tan = np.stack([-rx * np.sin(a), ry * np.cos(a), 0 * a], 1) * (4 / 3 * np.tan(np.pi / (2 * k)))
    c, s = np.cos(tilt), np.sin(tilt)
    return np.stack([co - tan, co, co + tan], 1) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T


def test_msi_of_float32_keys_is_stable():
    # Blender stores float32: handles are collinear with co only to ~1e-7, and MSI frames
    # built on such noise are arbitrary. The keys are snapped to exact collinearity first.
    tilt = 0.3
    a = circle_spline(12, 1, 1, 0.0).astype(np.float32).astype(float)
    b = circle_spline(12, 2, 1, tilt).astype(np.float32).astype(float)
    normal = np.array([0, -np.sin(tilt / 2), np.cos(tilt / 2)])  # the plane half-way
    out = blend_bezier_spline(a, b, TIMES, cyclic=True, continuity="G1")
    assert np.abs(out[50].reshape(-1, 3) @ normal).max() < 1e-6
    # G1 as good as the float32 keys themselves (their own defect is faded in, ~3e-7 rad).
    key_defect = max(continuity(s, True)[0].max() for s in (a, b))
    for spl in out:
        assert continuity(spl, True)[0].max() <= key_defect + 1e-12


def test_planar_keys_stay_in_their_plane_and_g2_with_an_easing_blend():
    s0, s1 = key_pair(6, 8, True, round_shape=True)
    rng = np.random.default_rng(6)
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    flat = [(s * [1, 1, 0]) @ rot.T for s in (s0, s1)]  # both keys in one tilted plane
    out = blend_bezier_spline(*flat, TIMES, cyclic=True, continuity="G2", blend="ease_in_out")
    assert np.abs(out.reshape(-1, 3) @ rot[:, 2]).max() < 1e-12
    for spl in out:
        angle, curv = continuity(spl, True)
        assert angle.max() < 1e-9 and curv.max() < 1e-6


def test_plain_msi_keeps_g1_but_not_g2():
    # MSI interpolates the turning angle at co, which is 0 in both keys at a G1 joint, so
    # the plain MSI blend stays G1; the curvature still jumps without G2 balancing.
    s0, s1 = key_pair(5, 9, False)
    out = blend_bezier_spline(s0, s1, TIMES[1:-1], method="msi")
    angles, curvs = zip(*(continuity(spl, False) for spl in out))
    assert np.max(angles) < 1e-9
    assert np.max(curvs) > 1e-2


def uniform_bspline(control):
    """Bezier form of the closed uniform cubic B-spline with de Boor points ``control``."""
    nxt = np.roll(control, -1, axis=0)
    hr = (2 * control + nxt) / 3
    hl = np.roll((control + 2 * nxt) / 3, 1, axis=0)
    return np.stack([hl, 0.5 * (hl + hr), hr], axis=1)


def test_g2_balancing_leaves_a_blend_of_b_splines_alone():
    # Keys from another construction: uniform cubic B-splines (C2, hence G2). Their straight
    # blend is the B-spline of the blended de Boor points, already G2, and the balancing
    # (T = the de Boor points, ratios 1/3 and 2/3 in both keys) must give it back unchanged.
    rng = np.random.default_rng(9)
    d0, d1 = rng.normal(size=(2, 11, 3))
    s0, s1 = uniform_bspline(d0), uniform_bspline(d1)
    out = blend_bezier_spline(s0, s1, TIMES, cyclic=True, method="linear", continuity="G2")
    assert bezier_continuity_report(s0, s1, cyclic=True)["G2"] == 11
    np.testing.assert_allclose(out, [uniform_bspline((1 - w) * d0 + w * d1) for w in TIMES],
                               rtol=0, atol=1e-12)
