"""Whole curve objects: lists of splines blended in order (core.curves)."""

import numpy as np
import pytest

from addon.core import MorphError, Spline, blend_function, blend_splines
from addon.core.curves import Resample, check_compatible
from tests.shapes import g2_bezier_spline


def random_g2(rng, k, cyclic):
    """A random G2 Bezier spline (as in test_bezier: T polygon, ratios, G2 split)."""
    t = rng.normal(size=(k, 3)) * 2.0
    r, s = rng.uniform(0.15, 0.4, k), rng.uniform(0.6, 0.85, k)
    return g2_bezier_spline(t, r, s, cyclic)


def key_pair(seed, k, cyclic):
    rng = np.random.default_rng(seed)
    return random_g2(rng, k, cyclic), random_g2(rng, k, cyclic)


def circle(n, radius=1.0, start=0.0, reverse=False, center=(0, 0, 0)):
    a = start + np.linspace(0, 2 * np.pi, n, endpoint=False) * (-1 if reverse else 1)
    return np.stack([radius * np.cos(a), radius * np.sin(a), 0 * a], 1) + center


def test_poly_keys_reproduced_and_radius_tilt_follow_f():
    rng = np.random.default_rng(0)
    p0, p1 = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    a = Spline("POLY", p0, radius=np.full(7, 1.0), tilt=np.zeros(7))
    b = Spline("POLY", p1, radius=np.full(7, 3.0), tilt=np.full(7, 0.5))
    t = np.array([0.0, 0.3, 1.0])
    frames, report = blend_splines([a], [b], t, blend="smoothstep")
    f = blend_function("smoothstep")(t)
    np.testing.assert_allclose(frames[0][0].points, p0, atol=1e-9)
    np.testing.assert_allclose(frames[-1][0].points, p1, atol=1e-9)
    np.testing.assert_allclose([fr[0].radius[0] for fr in frames], 1 + 2 * f)
    np.testing.assert_allclose([fr[0].tilt[3] for fr in frames], 0.5 * f)
    assert report["splines"][0] == {"kind": "POLY", "resampled": False, "planar": False}


def test_coplanar_keys_use_the_planar_algorithm_in_their_plane():
    rng = np.random.default_rng(1)
    q0, q1 = rng.normal(size=(8, 2)), rng.normal(size=(8, 2))
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    origin = rng.normal(size=3)

    def lift(q):
        return origin + q @ rot[:, :2].T

    a, b = Spline("POLY", lift(q0), cyclic=True), Spline("POLY", lift(q1), cyclic=True)
    frames, report = blend_splines([a], [b], [0.4, 0.7])
    assert report["splines"][0]["planar"]
    from addon.core import blend_polyline

    # Independent: the 2-D algorithm on the test's own plane coordinates, lifted back.
    want = lift(blend_polyline(q0, q1, np.array([0.4, 0.7]), closed=True))
    for got, w in zip(frames, want):
        np.testing.assert_allclose(got[0].points, w, atol=1e-9)
        assert np.abs((got[0].points - origin) @ rot[:, 2]).max() < 1e-12


def test_nurbs_weights_blend_linearly_and_settings_must_match():
    rng = np.random.default_rng(2)
    kw = dict(order_u=3, resolution=8, flags={"use_endpoint_u": True, "use_bezier_u": False})
    a = Spline("NURBS", rng.normal(size=(6, 3)), weights=np.full(6, 1.0), **kw)
    b = Spline("NURBS", rng.normal(size=(6, 3)), weights=np.full(6, 2.0), **kw)
    frames, _ = blend_splines([a], [b], [0.25], method="linear")
    np.testing.assert_allclose(frames[0][0].weights, 1.25)
    assert frames[0][0].order_u == 3 and frames[0][0].flags == kw["flags"]
    bad = Spline("NURBS", b.points, order_u=4, resolution=8, flags=kw["flags"])
    with pytest.raises(MorphError, match="spline 0: NURBS order_u differs"):
        blend_splines([a], [bad], 0.5)
    bad = Spline("NURBS", b.points, order_u=3, resolution=8, flags={"use_endpoint_u": False,
                                                                   "use_bezier_u": False})
    with pytest.raises(MorphError, match="spline 0: NURBS flags differ .use_endpoint_u"):
        blend_splines([a], [bad], 0.5)


def test_bezier_splines_report_joint_counts():
    s0, s1 = key_pair(0, 6, True)
    o0, o1 = key_pair(1, 5, False)
    frames, report = blend_splines([Spline("BEZIER", s0, cyclic=True), Spline("BEZIER", o0)],
                                   [Spline("BEZIER", s1, cyclic=True), Spline("BEZIER", o1)],
                                   0.5, continuity="G2")
    assert (report["G2"], report["G1"], report["none"]) == (6 + 3, 0, 0)
    assert frames[0].points.shape == (6, 3, 3) and frames[1].points.shape == (5, 3, 3)


def test_mismatches_are_named():
    p = np.zeros((4, 3)) + np.arange(4)[:, None]
    poly, bez = Spline("POLY", p), Spline("BEZIER", np.stack([p, p, p], 1))
    with pytest.raises(MorphError, match="different numbers of splines"):
        blend_splines([poly], [poly, poly], 0.5)
    with pytest.raises(MorphError, match="spline 1: spline types differ"):
        blend_splines([poly, poly], [poly, bez], 0.5)
    with pytest.raises(MorphError, match="spline 0: point counts differ .4 vs 3 points"):
        blend_splines([poly], [Spline("POLY", p[:3])], 0.5)
    with pytest.raises(MorphError, match="spline 0: cyclic in one key only"):
        blend_splines([poly], [Spline("POLY", p, cyclic=True)], 0.5)
    with pytest.raises(MorphError, match="spline 0 of key 1: point 2 is not finite"):
        q = p.copy()
        q[2, 1] = np.inf
        blend_splines([poly], [Spline("POLY", q)], 0.5)
    with pytest.raises(MorphError, match="radius must have shape"):
        check_compatible([Spline("POLY", p, radius=np.ones(3))], [poly])


@pytest.mark.parametrize("method", ["linear", "msi"])
def test_resampling_aligns_cyclic_starts_and_directions(method):
    # Key 1: a bigger circle with another point count, another start and the other direction.
    a = Spline("POLY", circle(30), cyclic=True)
    b = Spline("POLY", circle(45, radius=2.0, start=2.0, reverse=True), cyclic=True)
    opts = Resample(count=90, spacing="arc_length")
    frames, report = blend_splines([a], [b], 0.5, method=method, resample=opts)
    rep = report["splines"][0]
    assert rep["resampled"] and rep["reversed"] == [False, True] and rep["count"] == 90
    radius = np.linalg.norm(frames[0].points[:, :2], axis=1)
    np.testing.assert_allclose(radius, 1.5, atol=0.02)  # a circle (of chords) in between
    # Without alignment the start points fight: the in-between is far from a circle.
    frames, _ = blend_splines([a], [b], 0.5, method="linear",
                              resample=Resample(count=90, align=False))
    assert np.ptp(np.linalg.norm(frames[0].points[:, :2], axis=1)) > 0.5


def test_resampled_bezier_output_and_mixed_kinds():
    s = random_g2(np.random.default_rng(3), 5, False)
    a = Spline("BEZIER", s, radius=np.linspace(1, 2, 5))
    b = Spline("POLY", np.linspace([0, 0, 0], [4, 0, 0], 11))
    with pytest.raises(MorphError, match="spline types differ"):
        blend_splines([a], [b], 0.5)
    frames, report = blend_splines([a], [b], [0.0, 1.0], method="linear",
                                   resample={"count": 25, "output": "BEZIER"})
    assert report["splines"][0]["count"] == 25
    start, end = frames[0][0], frames[1][0]
    assert start.kind == "BEZIER" and start.points.shape == (25, 3, 3)
    np.testing.assert_allclose(end.points[:, 1], np.linspace([0, 0, 0], [4, 0, 0], 25), atol=1e-9)
    np.testing.assert_allclose(start.points[[0, -1], 1], s[[0, -1], 1], atol=1e-12)
    np.testing.assert_allclose(start.radius[[0, -1]], [1, 2])


def test_surface_nets_blend_and_weights_are_linear():
    rng = np.random.default_rng(4)
    cu, cv = 4, 3
    kw = dict(grid=(cu, cv), order_u=3, order_v=3, flags={"use_endpoint_u": True})
    a = Spline("NURBS", rng.normal(size=(12, 3)), weights=np.ones(12), **kw)
    b = Spline("NURBS", rng.normal(size=(12, 3)), weights=np.full(12, 3.0), **kw)
    frames, _ = blend_splines([a], [b], [0.0, 0.5, 1.0], method="linear")
    np.testing.assert_allclose(frames[1][0].points, 0.5 * (a.points + b.points), atol=1e-12)
    np.testing.assert_allclose(frames[0][0].points, a.points, atol=1e-9)
    np.testing.assert_allclose(frames[2][0].points, b.points, atol=1e-9)
    np.testing.assert_allclose(frames[1][0].weights, 2.0)
    assert frames[1][0].grid == (cu, cv)
    with pytest.raises(MorphError, match=r"point counts differ \(grid"):
        blend_splines([a], [Spline("NURBS", b.points, grid=(cv, cu), order_u=3, order_v=3,
                                   flags=kw["flags"])], 0.5)


def torus_net(cu, cv, major, minor):
    """Control net of a torus, u around the axis, v around the tube, stored u-fastest."""
    u = np.linspace(0, 2 * np.pi, cu, endpoint=False)
    v = np.linspace(0, 2 * np.pi, cv, endpoint=False)
    uu, vv = np.meshgrid(u, v)  # (cv, cu)
    ring = major + minor * np.cos(vv)
    return np.stack([ring * np.cos(uu), ring * np.sin(uu), minor * np.sin(vv)], -1).reshape(-1, 3)


def test_open_surface_net_is_the_grid_blend_of_its_rows():
    from addon.core import blend_grid

    rng = np.random.default_rng(5)
    cu, cv = 5, 4
    kw = dict(grid=(cu, cv), order_u=3, order_v=3)
    plane = np.stack([*np.meshgrid(np.arange(cu), np.arange(cv)), np.zeros((cv, cu))], -1)
    p0 = plane + rng.normal(size=(cv, cu, 3)) * 0.2
    p1 = p0 @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]).T + rng.normal(size=(cv, cu, 3)) * 0.1
    # Row v of the net holds points v * cu .. v * cu + cu - 1 (Blender's u-fastest order).
    flat = [np.array([p[j, i] for j in range(cv) for i in range(cu)]) for p in (p0, p1)]
    frames, _ = blend_splines([Spline("NURBS", flat[0], **kw)], [Spline("NURBS", flat[1], **kw)],
                              [0.0, 0.4, 1.0])
    want = blend_grid(p0, p1, np.array([0.0, 0.4, 1.0]))
    for got, w in zip(frames, want):
        np.testing.assert_allclose(got[0].points, np.array([w[j, i] for j in range(cv) for i in range(cu)]),
                                   atol=1e-12)
    np.testing.assert_allclose(frames[0][0].points, flat[0], atol=1e-9)


def test_cyclic_surface_net_closes_across_its_seams():
    from addon.core.curves import surface_faces

    cu, cv = 8, 6
    kw = dict(grid=(cu, cv), cyclic=True, cyclic_v=True, order_u=3, order_v=3)
    p0 = torus_net(cu, cv, 3.0, 1.0)
    c, s = np.cos, np.sin
    rot = np.array([[1, 0, 0], [0, c(1.0), -s(1.0)], [0, s(1.0), c(1.0)]]) @ \
        np.array([[c(1.9), -s(1.9), 0], [s(1.9), c(1.9), 0], [0, 0, 1]])
    p1 = p0 @ rot.T + [1.0, 2.0, 3.0]  # the same torus turned: every edge keeps its length
    quads = surface_faces(cu, cv, True, True)
    assert len(quads) == cu * cv  # the wrapping quads are there
    edges = np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]]])

    def lengths(p):
        return np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1)

    t = np.array([0.0, 0.5, 1.0])
    frames, _ = blend_splines([Spline("NURBS", p0, **kw)], [Spline("NURBS", p1, **kw)], t)
    np.testing.assert_allclose(frames[0][0].points, p0, atol=1e-9)
    np.testing.assert_allclose(frames[2][0].points, p1, atol=1e-9)
    # MSI with closure keeps every edge, the seam-crossing ones included; the line shrinks.
    np.testing.assert_allclose(lengths(frames[1][0].points), lengths(p0), rtol=1e-9)
    straight, _ = blend_splines([Spline("NURBS", p0, **kw)], [Spline("NURBS", p1, **kw)], 0.5,
                                method="linear")
    assert np.abs(lengths(straight[0].points) / lengths(p0) - 1).max() > 0.2


def test_keys_that_are_not_lists_of_splines_are_named():
    from addon.core.errors import MorphError
    from addon.core.spline_keys import blend_splines

    with pytest.raises(MorphError, match="splines0 must be a list of Spline"):
        blend_splines(None, None, 0.5)


@pytest.mark.parametrize("name, value, message", [
    ("radius", np.nan, "radius of point 1 is not finite"),
    ("tilt", np.inf, "tilt of point 1 is not finite"),
    ("weights", np.nan, "weights of point 1 is not finite"),
    ("weights", -1.0, "weight of point 1 must be positive"),
])
def test_non_finite_radius_tilt_or_weights_are_named(name, value, message):
    """They used to be accepted and blended into NaN radii and tilts."""
    pts = np.random.default_rng(0).random((4, 3))
    values = np.ones(4)
    values[1] = value
    bad = Spline(kind="NURBS", points=pts, **{name: values})
    good = Spline(kind="NURBS", points=pts)
    with pytest.raises(MorphError, match=message):
        blend_splines([bad], [good], 0.5)
