"""Free-form curves resampled to matching point counts (19.6)."""

import numpy as np
import pytest

from addon.core import MorphError, resample_polyline
from addon.core import resample as rs


def seg_lengths(p, cyclic):
    q = np.concatenate([p, p[:1]]) if cyclic else p
    return np.linalg.norm(np.diff(q, axis=0), axis=1)


def test_arc_length_on_a_square_hits_corners_and_midpoints():
    square = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], float)
    out = resample_polyline(square, 8, spacing="arc_length", cyclic=True)
    expect = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2], [0, 1]], float)
    np.testing.assert_allclose(out[:, :2], expect, atol=1e-12)


def test_arc_length_spacing_is_uniform_along_the_polyline():
    rng = np.random.default_rng(0)
    pts = np.cumsum(rng.normal(size=(9, 3)), axis=0)
    out = resample_polyline(pts, 200, spacing="arc_length")
    # Brute force: distance along the polyline of each sample by projecting on a fine copy.
    fine = resample_polyline(pts, 20001, spacing="parameter")
    along = np.concatenate([[0], np.cumsum(seg_lengths(fine, False))])
    nearest = np.argmin(np.linalg.norm(fine[None] - out[:, None], axis=2), axis=1)
    np.testing.assert_allclose(np.diff(along[nearest]), along[-1] / 199, rtol=0,
                               atol=3 * along[-1] / 20000)
    np.testing.assert_allclose(out[[0, -1]], pts[[0, -1]], atol=1e-12)


def test_parameter_spacing_steps_the_vertex_index():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(5, 3))
    out = resample_polyline(pts, 9, spacing="parameter")
    np.testing.assert_allclose(out[::2], pts, atol=1e-12)
    np.testing.assert_allclose(out[1::2], 0.5 * (pts[1:] + pts[:-1]), atol=1e-12)
    closed = resample_polyline(pts, 10, spacing="parameter", cyclic=True)
    np.testing.assert_allclose(closed[::2], pts, atol=1e-12)
    np.testing.assert_allclose(closed[-1], 0.5 * (pts[-1] + pts[0]), atol=1e-12)


@pytest.mark.parametrize("reverse", [False, True])
def test_align_cyclic_finds_the_brute_force_best_rotation(reverse):
    rng = np.random.default_rng(2)
    n = 40
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ref = np.stack([np.cos(angle) * (1 + 0.3 * np.cos(3 * angle)), np.sin(angle), 0 * angle], 1)
    other = np.roll(ref[::-1] if reverse else ref, 13, axis=0) * 1.2 + [5.0, -2.0, 1.0]
    other += rng.normal(size=other.shape) * 0.01
    aligned, shift, rev = rs.align_cyclic(ref, other)
    assert rev == reverse

    def cost(p):
        return np.sum(((ref - ref.mean(0)) - (p - p.mean(0))) ** 2)

    candidates = [np.roll(src, -s, axis=0) for src in (other, other[::-1]) for s in range(n)]
    best = min(candidates, key=cost)
    np.testing.assert_allclose(aligned, best, atol=1e-12)
    assert cost(aligned) < 0.1 * n


def test_align_without_reversal_keeps_the_direction():
    ref = np.random.default_rng(3).normal(size=(12, 3))
    _, _, rev = rs.align_cyclic(ref, ref[::-1].copy(), allow_reverse=False)
    assert rev is False


def test_sample_bezier_parameter_hits_points_and_arc_length_is_uniform():
    rng = np.random.default_rng(4)
    s = rng.normal(size=(4, 3, 3))
    by_param = rs.sample_bezier(s, 3 * 5 + 1, spacing="parameter")
    np.testing.assert_allclose(by_param[::5], s[:, 1], atol=1e-12)
    out = rs.sample_bezier(s, 50, spacing="arc_length")
    # Brute force: arc length of each sample from a very fine parameter sampling.
    fine = rs.sample_bezier(s, 30001, spacing="parameter")
    along = np.concatenate([[0], np.cumsum(seg_lengths(fine, False))])
    nearest = np.argmin(np.linalg.norm(fine[None] - out[:, None], axis=2), axis=1)
    step = seg_lengths(fine, False).max()  # resolution of the brute-force measure
    np.testing.assert_allclose(np.diff(along[nearest]), along[-1] / 49, rtol=0, atol=2 * step)


def test_nurbs_sampling_matches_bezier_and_polyline_cases():
    rng = np.random.default_rng(5)
    ctrl = rng.normal(size=(4, 3))
    # Order 4, 4 points, endpoint: one cubic Bezier segment with these control points.
    bez = np.array([[ctrl[0], ctrl[0], ctrl[1]], [ctrl[2], ctrl[3], ctrl[3]]])
    np.testing.assert_allclose(
        rs.sample_nurbs(ctrl, 33, order=4, endpoint=True, spacing="parameter"),
        rs.sample_bezier(bez, 33, spacing="parameter"), atol=1e-12)
    # Order 2: the control polygon itself.
    poly = rng.normal(size=(6, 3))
    np.testing.assert_allclose(
        rs.sample_nurbs(poly, 40, order=2, endpoint=True, spacing="arc_length"),
        resample_polyline(poly, 40, spacing="arc_length"), atol=1e-6)


def test_fit_bezier_passes_through_the_points_and_is_g1():
    from addon.core import bezier_continuity_report

    rng = np.random.default_rng(6)
    pts = rng.normal(size=(10, 3))
    for cyclic in (False, True):
        s = rs.fit_bezier(pts, cyclic=cyclic)
        np.testing.assert_allclose(s[:, 1], pts)
        report = bezier_continuity_report(s, cyclic=cyclic)
        assert report["none"] == 0 and report["max_angle"] < 1e-12


def test_errors():
    with pytest.raises(MorphError, match="count"):
        resample_polyline(np.zeros((3, 3)) + [[0, 0, 0], [1, 0, 0], [2, 0, 0]], 1)
    with pytest.raises(MorphError, match="spacing"):
        resample_polyline(np.eye(3), 5, spacing="chord")
    with pytest.raises(MorphError, match="zero length"):
        resample_polyline(np.zeros((4, 3)), 5)
    with pytest.raises(MorphError, match="shapes differ"):
        rs.align_cyclic(np.zeros((4, 3)), np.zeros((5, 3)))


@pytest.mark.parametrize("count", [float("inf"), None, "5", True, 2.5])
def test_bad_counts_are_named(count):
    """inf used to raise OverflowError and None a TypeError from int()."""
    from addon.core.errors import MorphError
    from addon.core.resample import resample_polyline

    with pytest.raises(MorphError, match="resample count must be an integer"):
        resample_polyline(np.random.default_rng(0).random((10, 3)), count)
