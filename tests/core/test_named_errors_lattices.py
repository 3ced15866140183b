"""Grids, Bezier nets, Bezier splines and curve splines: bad options are named (MorphError),
never a raw numpy or Python error, and keys of extreme size blend like unit ones."""

import warnings

import numpy as np
import pytest

from addon import core
from tests.core import fuzz_cases as fc


def _bezier_pair():
    s = fc._bezier(np.random.default_rng(0), 5, False)
    return s, s * 1.1 + 0.2


@pytest.mark.parametrize("kwargs, words", [
    (dict(method="x", continuity="G2"), "method"),
    (dict(method="x", continuity="G1"), "method"),
    (dict(cyclic="yes"), "cyclic"),
    (dict(closure="no", continuity="G2"), "closure"),
])
def test_bezier_spline_options_are_named(kwargs, words):
    s0, s1 = _bezier_pair()
    with pytest.raises(core.MorphError, match=words):
        core.blend_bezier_spline(s0, s1, 0.5, **kwargs)


def test_lattice_closure_flag_is_named():
    g0, g1 = fc.grid_case(1).keys
    with pytest.raises(core.MorphError, match="closure"):
        core.blend_grid(g0, g1, 0.5, closure="no")
    case = fc.bezier_net_case(2)
    with pytest.raises(core.MorphError, match="closure"):
        core.blend_bezier_net(*case.keys, case.info["degree"], 0.5, closure="no")


@pytest.mark.parametrize("name", ["order_u", "order_v", "resolution", "resolution_v"])
def test_spline_settings_must_be_positive_integers(name):
    pts = np.random.default_rng(1).normal(size=(5, 3))
    bad = core.Spline("NURBS", pts, **{name: "x"})
    with pytest.raises(core.MorphError, match=name):
        core.blend_splines([bad], [bad], 0.5)


def test_the_order_of_a_bezier_or_poly_spline_is_not_checked():
    """Blender keeps order_u = 0 on some Bezier splines; the order means something for NURBS
    only, so such splines blend and a NURBS spline of order 0 is refused."""
    rng = np.random.default_rng(2)
    bez = rng.normal(size=(4, 3, 3))
    s0 = core.Spline("BEZIER", bez, order_u=0, order_v=0)
    s1 = core.Spline("BEZIER", bez + 0.1 * rng.normal(size=bez.shape), order_u=0, order_v=0)
    frames, _ = core.blend_splines([s0], [s1], [0.0, 1.0])
    np.testing.assert_allclose(frames[0][0].points, bez, atol=1e-9)
    nurbs = core.Spline("NURBS", rng.normal(size=(5, 3)), order_u=0)
    with pytest.raises(core.MorphError, match="order_u"):
        core.blend_splines([nurbs], [nurbs], 0.5)


@pytest.mark.parametrize("scale", [1e150, 1e-200])
@pytest.mark.parametrize("engine", ["grid", "bezier_net"])
def test_lattices_of_extreme_size_blend_like_unit_ones(engine, scale):
    case = fc.GENERATORS[engine](4)
    opts = {k: v for k, v in case.info.items() if k not in ("kinds", "degree")}
    opts["closure"] = False
    k0, k1 = case.keys

    def run(a, b):
        if engine == "grid":
            return core.blend_grid(a, b, 0.4, **opts)
        return core.blend_bezier_net(a, b, case.info["degree"], 0.4, **opts)

    ref = run(k0, k1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow or underflow on the way
        out = run(k0 * scale, k1 * scale)
    np.testing.assert_allclose(out / scale, ref, atol=1e-12 * fc.size_of(k0, k1))


def _front_doors():
    g0, g1 = fc.grid_case(1).keys
    net = fc.bezier_net_case(2)
    s0, s1 = _bezier_pair()
    poly = [core.Spline("POLY", np.random.default_rng(3).normal(size=(6, 3)))]
    return [
        ("blend_grid", lambda t: core.blend_grid(g0, g1, t)),
        ("blend_bezier_net", lambda t: core.blend_bezier_net(*net.keys, net.info["degree"], t)),
        ("blend_bezier_spline", lambda t: core.blend_bezier_spline(s0, s1, t)),
        ("blend_splines", lambda t: core.blend_splines(poly, poly, t)),
    ]


@pytest.mark.parametrize("name", ["blend_grid", "blend_bezier_net", "blend_bezier_spline",
                                  "blend_splines"])
@pytest.mark.parametrize("t", [1.5, -0.2, [0.5, 2.0], np.nan])
def test_front_doors_refuse_times_the_engines_would_clip(name, t):
    """The K-key engines' timeline clips a time outside the keys' range; the two-key front
    doors refused such times before they were front doors, and still do, naming t."""
    call = dict(_front_doors())[name]
    with pytest.raises(core.MorphError, match="time t must"):
        call(t)
