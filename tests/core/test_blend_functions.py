"""Blend functions f(t): end values, shapes, monotonicity, the CSS timing curve, errors."""

import numpy as np
import pytest

from addon.core.blend_functions import NAMES, blend_function, solve_bezier_x
from addon.core.errors import MorphError

SPECS = list(NAMES) + [(0.25, 0.1, 0.25, 1.0), (0.0, 0.0, 1.0, 1.0), (1.0, 0.0, 0.0, 1.0),
                       (0.3, -0.5, 0.7, 1.6)]


@pytest.mark.parametrize("spec", SPECS, ids=str)
def test_end_values_exact(spec):
    f = blend_function(spec)
    assert f(0.0) == 0.0
    assert abs(f(1.0) - 1.0) < 1e-12
    assert isinstance(f(0.5), float)


@pytest.mark.parametrize("spec", list(NAMES) + [(0.25, 0.1, 0.25, 1.0)], ids=str)
def test_monotone_and_shape(spec):
    f = blend_function(spec)
    t = np.linspace(0.0, 1.0, 1001)
    v = f(t)
    assert v.shape == t.shape
    assert np.all(np.diff(v) >= -1e-15)
    grid = np.linspace(0, 1, 12).reshape(3, 4)
    assert f(grid).shape == (3, 4)


def test_polynomials():
    t = np.linspace(0, 1, 9)
    assert np.allclose(blend_function("linear")(t), t, atol=0, rtol=0)
    assert np.allclose(blend_function("smoothstep")(t), 3 * t**2 - 2 * t**3, atol=1e-15)
    # smoothstep has zero slope at the ends and is symmetric
    f = blend_function("smoothstep")
    assert np.allclose(f(t) + f(1 - t), 1.0, atol=1e-15)


def brute_force_bezier(t, x1, y1, x2, y2, n=2_000_001):
    """Independent evaluation: dense sampling of the curve and interpolation of y(x)."""
    s = np.linspace(0, 1, n)
    bx = 3 * (1 - s) ** 2 * s * x1 + 3 * (1 - s) * s**2 * x2 + s**3
    by = 3 * (1 - s) ** 2 * s * y1 + 3 * (1 - s) * s**2 * y2 + s**3
    return np.interp(t, bx, by)


@pytest.mark.parametrize("spec", [(0.42, 0.0, 1.0, 1.0), (0.42, 0.0, 0.58, 1.0),
                                  (0.1, 0.9, 0.2, 0.05), (0.9, 0.1, 0.1, 0.9)])
def test_cubic_bezier_against_dense_sampling(spec):
    t = np.linspace(0, 1, 257)
    got = blend_function(spec)(t)
    ref = brute_force_bezier(t, *spec)
    assert np.max(np.abs(got - ref)) < 1e-6


def test_named_css_curves_equal_their_tuples():
    t = np.random.default_rng(1).random(100)
    assert np.array_equal(blend_function("ease_in_out")(t),
                          blend_function((0.42, 0.0, 0.58, 1.0))(t))
    assert np.array_equal(blend_function("ease-in")(t), blend_function("ease_in")(t))


def test_bezier_solver_accuracy_including_flat_slopes():
    # x1 = 1, x2 = 0 gives x'(1/2) = 0: Newton alone stalls there, bisection saves it
    x = np.linspace(0, 1, 10001)
    for x1, x2 in [(1.0, 0.0), (0.0, 1.0), (0.42, 0.58), (0.0, 0.0), (1.0, 1.0)]:
        s = solve_bezier_x(x, x1, x2)
        bx = 3 * (1 - s) ** 2 * s * x1 + 3 * (1 - s) * s**2 * x2 + s**3
        assert np.max(np.abs(bx - x)) < 1e-12
        assert np.all((s >= 0) & (s <= 1))


@pytest.mark.parametrize("bad", ["cubic", (1.2, 0, 0.5, 1), (0.5, 0, -0.1, 1), (0.1, 0.2, 0.3),
                                 (0.1, float("nan"), 0.3, 1), ("a", 0, 0, 1), 3.0])
def test_bad_specs_rejected(bad):
    with pytest.raises(MorphError):
        blend_function(bad)


def test_bad_times_rejected():
    f = blend_function("smoothstep")
    with pytest.raises(MorphError, match=r"\[0, 1\]"):
        f(1.5)
    with pytest.raises(MorphError, match="finite"):
        f(np.array([0.2, np.nan]))
    assert f(1.0 + 1e-12) == 1.0  # rounding slack is clipped


@pytest.mark.parametrize("name, css", [("ease_in", (0.42, 0.0, 1.0, 1.0)),
                                       ("ease_out", (0.0, 0.0, 0.58, 1.0)),
                                       ("ease_in_out", (0.42, 0.0, 0.58, 1.0))])
def test_named_curves_are_the_css_standard_ones(name, css):
    """Against the CSS Easing Functions' control points written out here (not the module's
    table), by dense sampling of the Bezier curve."""
    t = np.linspace(0, 1, 101)
    assert np.max(np.abs(blend_function(name)(t) - brute_force_bezier(t, *css))) < 1e-6


def test_rounding_slack_is_clipped_for_every_curve():
    """t a hair outside [0, 1] (frame / fps rounding) gives exactly f(0) or f(1); linear,
    unlike smoothstep, would show it unclipped."""
    for spec in ("linear", "smoothstep", "ease_in", (0.3, 0.1, 0.7, 0.9)):
        f = blend_function(spec)
        assert f(1.0 + 1e-12) == 1.0 and f(-1e-12) == 0.0, spec
        assert np.array_equal(f(np.array([-1e-12, 1.0 + 1e-12])), [0.0, 1.0])
