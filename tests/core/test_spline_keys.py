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
from addon.core.grid import LatticeBlender, grid_plan, grid_triangles
from addon.core.polygon import PolylineBlender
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


def _side_curvatures(s):
    """Unit tangents and curvature vectors on both sides of every point of Bezier splines
    (T, k, 3, 3), from the cubic's derivatives at its ends (B'(0) = 3 (P1 - P0),
    B''(0) = 6 (P2 - 2 P1 + P0); B'(1) = 3 (P3 - P2), B''(1) = 6 (P3 - 2 P2 + P1)); the
    interior points of an open spline only."""
    hl, co, hr = s[..., 0, :], s[..., 1, :], s[..., 2, :]
    # left side: the segment ending at point i (P0..P3 = co[i-1], hr[i-1], hl[i], co[i])
    d_left = 3 * (co[:, 1:-1] - hl[:, 1:-1])
    dd_left = 6 * (co[:, 1:-1] - 2 * hl[:, 1:-1] + hr[:, :-2])
    # right side: the segment starting at point i (co[i], hr[i], hl[i+1], co[i+1])
    d_right = 3 * (hr[:, 1:-1] - co[:, 1:-1])
    dd_right = 6 * (hl[:, 2:] - 2 * hr[:, 1:-1] + co[:, 1:-1])

    def tangent_and_curvature(d, dd):
        speed2 = np.sum(d * d, axis=-1, keepdims=True)
        tangent = d / np.sqrt(speed2)
        normal = dd - np.sum(dd * tangent, axis=-1, keepdims=True) * tangent
        return tangent, normal / speed2

    return tangent_and_curvature(d_left, dd_left), tangent_and_curvature(d_right, dd_right)


def test_two_keys_linear_curve_objects_blend_each_spline_by_its_own_rules():
    """Each spline of a curve object by the rules of its kind, derived here: a poly curve's
    edges are the straight blend of the keys' edge lengths (MSI on an open chain) and its
    first point moves on the straight line; a NURBS ring closes and its weights, like
    every radius and tilt, are (1 - f) a + f b; the Bezier spline is G2 at every interior
    joint (tangents and curvature vectors from the cubics' derivatives) and the keys come
    back at t = 0, 1; the surface net is the lattice algorithm on its grid."""
    t = np.linspace(0, 1, 5)
    k0, k1 = CURVES[0], CURVES[1]
    got = blend_spline_keys(CURVES[:2], t, interpolation="linear", continuity="G2")
    poly0, poly1 = (np.asarray(k.points) for k in (k0[0], k1[0]))
    edges0, edges1 = (np.linalg.norm(np.diff(p, axis=0), axis=1) for p in (poly0, poly1))
    bezier = np.stack([np.asarray(frame[2].points) for frame in got])
    for f, frame in zip(t, got):
        assert [x.kind for x in frame] == [a.kind for a in k0]
        poly = np.asarray(frame[0].points)
        edges = np.linalg.norm(np.diff(poly, axis=0), axis=1)
        assert np.abs(edges - ((1 - f) * edges0 + f * edges1)).max() < 1e-12
        assert np.abs(poly[0] - ((1 - f) * poly0[0] + f * poly1[0])).max() < 1e-12
        ring = np.asarray(frame[1].points)
        assert frame[1].cyclic and np.isfinite(ring).all()
        for x, a, b in zip(frame, k0, k1):
            for attr in ("radius_or_default", "tilt_or_default", "weights_or_default"):
                want = (1 - f) * getattr(a, attr)() + f * getattr(b, attr)()
                assert np.abs(getattr(x, attr)() - want).max() < 1e-14, (x.kind, attr)
    for key, i in ((k0, 0), (k1, -1)):
        assert np.abs(bezier[i] - np.asarray(key[2].points)).max() < 1e-12
    (tan_l, curv_l), (tan_r, curv_r) = _side_curvatures(bezier)
    assert np.abs(tan_l - tan_r).max() < 1e-9
    scale = np.maximum(np.linalg.norm(curv_l, axis=-1), np.linalg.norm(curv_r, axis=-1))
    assert (np.linalg.norm(curv_l - curv_r, axis=-1) / scale).max() < 1e-9
    cu, cv = k0[3].grid
    m, n = cv - 1, cu - 1
    lattice = LatticeBlender(np.asarray(k0[3].points, float), np.asarray(k1[3].points, float),
                             grid_plan(m, n), grid_triangles(m, n))
    surface = np.stack([np.asarray(frame[3].points) for frame in got])
    assert np.abs(surface - lattice.at_f(t)).max() < 1e-12


def test_the_ring_of_a_curve_object_is_the_closed_polygon_blend():
    """The cyclic NURBS ring by the two-key polygon engine (``polygon.PolylineBlender``,
    not the K-key engine the curve object uses)."""
    t = np.linspace(0, 1, 5)
    got = blend_spline_keys(CURVES[:2], t, interpolation="linear")
    want = PolylineBlender(np.asarray(CURVES[0][1].points), np.asarray(CURVES[1][1].points),
                           closed=True).at(t)
    ring = np.stack([np.asarray(frame[1].points) for frame in got])
    assert np.abs(ring - want).max() < 1e-12


def test_curve_objects_through_four_keys_are_exact_at_the_keys():
    blender = SplineKeysBlender(CURVES, times=UNEVEN, continuity="G2")
    for k, tk in enumerate(UNEVEN):
        out = blender.at(tk)
        for x, key in zip(out, CURVES[k]):
            assert np.abs(np.asarray(x.points) - np.asarray(key.points)).max() < 1e-9
            assert np.allclose(x.radius_or_default(), key.radius_or_default(), atol=1e-12)
            assert np.allclose(x.weights_or_default(), key.weights_or_default(), atol=1e-12)
    assert blender.report["G2"] == 5


def _ring(count, phase=0.0, squash=1.0, lift=0.0):
    """A closed poly ring of ``count`` points (start turned by ``phase``)."""
    a = phase + np.linspace(0, 2 * np.pi, count, endpoint=False)
    return Spline("POLY", np.c_[2 * np.cos(a), 2 * squash * np.sin(a), lift * np.sin(2 * a)],
                  cyclic=True, radius=np.linspace(1.0, 2.0, count))


def _distance_to_polygon(points, polygon):
    """Distance of each point to the closed polygon (its nearest edge)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    d = b - a
    u = np.clip(np.einsum("pke,ke->pk", points[:, None] - a, d) / np.sum(d * d, axis=1), 0, 1)
    near = a + u[..., None] * d
    return np.linalg.norm(points[:, None] - near, axis=2).min(axis=1)


def test_two_keys_of_different_point_counts_resample_as_blend_splines_does():
    """blend_splines is the engine's two-key front door; both are checked against the
    resampling built from its parts: each key sampled to the count, key 1's start aligned
    to key 0's, the polygons blended, a Bezier spline fitted for BEZIER output."""
    from addon import core
    from addon.core import resample as rs
    from addon.core.curves import sample_key

    keys = [[_ring(12)], [_ring(19, phase=0.7, squash=0.5, lift=0.4)]]
    t = np.linspace(0, 1, 5)
    p0, p1 = (sample_key(k[0], 30, "arc_length") for k in keys)
    p1, shift, reverse = rs.align_cyclic(p0, p1)
    polygons = core.blend_polyline(p0, p1, t, closed=True)
    for output in ("POLY", "BEZIER"):
        resample = {"count": 30, "output": output}
        via_front_door, front_report = blend_splines(keys[0], keys[1], t, resample=resample)
        blender = SplineKeysBlender(keys, interpolation="linear", resample=resample)
        got = blender.at(t)
        for a, b, polygon in zip(got, via_front_door, polygons):
            want = rs.fit_bezier(polygon, cyclic=True) if output == "BEZIER" else polygon
            assert a[0].kind == b[0].kind == output
            assert np.abs(np.asarray(a[0].points) - want).max() < 1e-9
            assert np.abs(np.asarray(b[0].points) - want).max() < 1e-9
            assert np.allclose(a[0].radius_or_default(), b[0].radius_or_default(), atol=1e-12)
        for report in (blender.report["splines"][0], front_report["splines"][0]):
            assert report["resampled"] and report["count"] == 30
            assert report["shifts"] == [0, shift] and report["reversed"] == [False, reverse]


def test_keys_of_different_point_counts_through_a_cycle_stay_on_their_keys():
    """Three rings of 12, 19 and 27 points (starts turned): resampled to one count, each
    key's start aligned to the previous key's; at its time an in-between lies on its key's
    polygon, and the cycle comes back to the first."""
    rings = [_ring(12), _ring(19, phase=2.0, squash=0.6, lift=0.3), _ring(27, phase=4.0)]
    blender = SplineKeysBlender([[r] for r in rings], cyclic=True, resample={"count": 24})
    for k, tk in enumerate([0.0, 1 / 3, 2 / 3, 1.0]):
        points = np.asarray(blender.at(tk)[0].points)
        assert points.shape == (24, 3)
        assert _distance_to_polygon(points, rings[k % 3].points).max() < 1e-9, k
    shifts = blender.report["splines"][0]["shifts"]
    assert len(shifts) == 3 and shifts[0] == 0
    with pytest.raises(MorphError, match="turn resampling on"):
        SplineKeysBlender([[r] for r in rings])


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


@pytest.mark.parametrize("continuity", [None, "G1", "G2"])
def test_no_times_give_no_in_betweens(continuity):
    """An empty array of times gives an empty stack (as meshes and grids do), not a numpy
    error from blending codes at no time: K-key polylines, Bezier splines (two keys and K
    keys) and curve objects, whose splines are polylines underneath."""
    from addon import core

    rng = np.random.default_rng(0)
    chain = rng.normal(size=(6, 3))
    spline = rng.normal(size=(4, 3, 3))
    none = np.array([])
    assert core.blend_polyline_keys([chain, chain + 0.3, 1.1 * chain], none).shape == (0, 6, 3)
    assert core.blend_bezier_spline(spline, spline + 0.1, none,
                                    continuity=continuity).shape == (0, 4, 3, 3)
    assert core.blend_bezier_keys([spline, spline + 0.1, 1.2 * spline], none,
                                  continuity=continuity).shape == (0, 4, 3, 3)
    frames, _ = core.blend_splines([core.Spline("POLY", chain)],
                                   [core.Spline("POLY", chain + 0.5)], none)
    assert frames == []
    assert core.blend_spline_keys([[core.Spline("POLY", chain)], [core.Spline("POLY", chain + 0.5)],
                                   [core.Spline("POLY", 1.1 * chain)]], none) == []
