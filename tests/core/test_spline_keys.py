"""Bezier splines (with G1/G2 balancing) and curve objects through K keys."""

import numpy as np
import pytest

from addon.core import (
    BezierKeysBlender,
    Spline,
    SplineKeysBlender,
    blend_bezier_keys,
    blend_bezier_spline,
    blend_spline_keys,
    blend_splines,
)
from addon.core.bezier import joint_continuity
from addon.core.errors import MorphError
from addon.core.frames import rigid_fit
from tests.shapes import g2_bezier_spline

UNEVEN = [0.0, 0.3, 0.65, 1.0]


def g2_key(seed, cyclic=False, k=7):
    rng = np.random.default_rng(seed)
    a = np.linspace(0, 5, k) + 0.1 * rng.normal(size=k)
    poly = np.c_[np.cos(a), np.sin(a), 0.3 * rng.normal(size=k)] * (1 + 0.2 * rng.random())
    return g2_bezier_spline(poly, 0.2 + 0.1 * rng.random(k), 0.7 + 0.1 * rng.random(k), cyclic)


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("continuity", [None, "G1", "G2"])
@pytest.mark.parametrize("method", ["msi", "linear"])
def test_two_keys_linear_is_blend_bezier_spline(closed, continuity, method):
    s0, s1 = g2_key(1, closed), g2_key(2, closed)
    t = np.linspace(0, 1, 7)
    want = blend_bezier_spline(s0, s1, t, cyclic=closed, continuity=continuity, method=method)
    got = blend_bezier_keys([s0, s1], t, interpolation="linear", closed=closed,
                            continuity=continuity, method=method)
    assert np.abs(got - want).max() < 1e-12


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("interpolation", ["smooth", "bspline"])
def test_g2_keys_give_exactly_g2_in_betweens(closed, interpolation):
    keys = [g2_key(s, closed) for s in range(4)]
    blender = BezierKeysBlender(keys, times=UNEVEN, interpolation=interpolation,
                                closed=closed, continuity="G2")
    out = blender.at(np.linspace(0, 1, 17))
    angle, curv = joint_continuity(out, closed)
    joints = ~np.isnan(angle[0])
    assert np.nanmax(angle[:, joints]) < 1e-9
    assert np.nanmax(curv[:, joints]) < 1e-9
    assert blender.report["G2"] == int(joints.sum())
    assert blender.report["max_curvature_rel"] < 1e-9
    plain = BezierKeysBlender(keys, times=UNEVEN, interpolation=interpolation, closed=closed)
    _, plain_curv = joint_continuity(plain.at(np.linspace(0, 1, 17)), closed)
    assert np.nanmax(plain_curv[:, joints]) > 1e-3  # the control: unbalanced it is not G2


def test_bezier_keys_are_exact_at_their_times():
    keys = [g2_key(s) for s in range(4)]
    out = BezierKeysBlender(keys, times=UNEVEN, continuity="G2").at(np.array(UNEVEN))
    for k, key in enumerate(keys):
        assert np.abs(out[k] - key).max() < 1e-9


def curve_key(seed):
    rng = np.random.default_rng(seed)
    poly = Spline("POLY", np.c_[np.linspace(0, 1, 9), 0.2 * rng.normal(size=9),
                                0.1 * rng.normal(size=9)], radius=1 + 0.1 * rng.random(9),
                  tilt=0.2 * rng.normal(size=9))
    ring = Spline("NURBS", np.c_[np.cos(np.arange(8)), np.sin(np.arange(8)),
                                 0.1 * rng.normal(size=8)], weights=1 + 0.2 * rng.random(8),
                  cyclic=True)
    bez = Spline("BEZIER", g2_key(seed + 10))
    u, v = np.meshgrid(np.linspace(0, 1, 4), np.linspace(0, 1, 5))
    surface = Spline("NURBS", np.c_[u.ravel(), v.ravel(), 0.2 * rng.normal(size=20)],
                     grid=(4, 5))
    return [poly, ring, bez, surface]


CURVES = [curve_key(s) for s in range(4)]


def test_two_keys_linear_curve_objects_match_blend_splines():
    t = np.linspace(0, 1, 5)
    want, _ = blend_splines(CURVES[0], CURVES[1], t, continuity="G2")
    got = blend_spline_keys(CURVES[:2], t, interpolation="linear", continuity="G2")
    for a, b in zip(got, want):
        for i, (x, y) in enumerate(zip(a, b)):
            assert x.kind == y.kind
            p, q = np.asarray(x.points), np.asarray(y.points)
            if i == 3:  # the open surface net: the lattice's shape, placed by the whole shape
                rot, shift = rigid_fit(p, q)
                assert np.abs(p @ rot.T + shift - q).max() < 1e-9
            else:
                assert np.abs(p - q).max() < 1e-12, i
            assert np.allclose(x.radius_or_default(), y.radius_or_default(), atol=1e-14)
            assert np.allclose(x.tilt_or_default(), y.tilt_or_default(), atol=1e-14)
            assert np.allclose(x.weights_or_default(), y.weights_or_default(), atol=1e-14)


def test_curve_objects_through_four_keys_are_exact_at_the_keys():
    blender = SplineKeysBlender(CURVES, times=UNEVEN, continuity="G2")
    for k, tk in enumerate(UNEVEN):
        out = blender.at(tk)
        for x, key in zip(out, CURVES[k]):
            assert np.abs(np.asarray(x.points) - np.asarray(key.points)).max() < 1e-9
            assert np.allclose(x.radius_or_default(), key.radius_or_default(), atol=1e-12)
            assert np.allclose(x.weights_or_default(), key.weights_or_default(), atol=1e-12)
    assert blender.report["G2"] == 5


@pytest.mark.parametrize("mutate, match", [
    (lambda k: k[:3], "key 1 has 3 splines"),
    (lambda k: [Spline("POLY", k[0].points[:-1])] + k[1:], "spline 0 of key 1: 8 points"),
    (lambda k: [Spline("NURBS", k[0].points)] + k[1:], "spline 0 of key 1: kind NURBS"),
    (lambda k: k[:1] + [Spline("NURBS", k[1].points, cyclic=False)] + k[2:],
     "spline 1 of key 1: cyclic differs"),
])
def test_mismatched_curve_keys_name_the_spline(mutate, match):
    with pytest.raises(MorphError, match=match):
        SplineKeysBlender([CURVES[0], mutate(list(CURVES[1]))])


def test_bad_bezier_keys_name_the_argument():
    with pytest.raises(MorphError, match="key 1 has shape"):
        blend_bezier_keys([g2_key(0), g2_key(1, k=6)], 0.5)
    with pytest.raises(MorphError, match="continuity must be"):
        blend_bezier_keys([g2_key(0), g2_key(1)], 0.5, continuity="C2")
