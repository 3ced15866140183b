"""The block-wise passes of the Bezier balancing give what one pass over all points gives.

The key joints are measured in blocks of ``bezier.BLOCK`` points and the spline rows are
transposed block by block; a block length that does not divide the point count (and is
smaller than the neighbourhood of a joint) must not change the classes or the result.
"""

import numpy as np
import pytest

from addon.core import bezier as bz
from addon.core import blend_bezier_spline
from addon.core import frames as fr
from tests.core.test_bezier import kink, random_g2, slide_co

T = np.array([0.0, 0.3, 0.8, 1.0])


def mixed_pair(rng, k, cyclic):
    """G2 keys with some joints only G1 and one not even G1 (every class occurs)."""
    s0, s1 = random_g2(rng, k, cyclic), random_g2(rng, k, cyclic)
    return kink(s0, [5], rng), slide_co(s1, [3, 8], 0.1)


@pytest.mark.parametrize("cyclic", [False, True])
@pytest.mark.parametrize("method", ["msi", "linear"])
@pytest.mark.parametrize("continuity", ["G1", "G2"])
def test_small_blocks_change_nothing(monkeypatch, cyclic, method, continuity):
    rng = np.random.default_rng(7)
    s0, s1 = mixed_pair(rng, 23, cyclic)
    whole = blend_bezier_spline(s0, s1, T, cyclic=cyclic, method=method, continuity=continuity)
    report = bz.bezier_continuity_report(s0, s1, cyclic=cyclic, continuity=continuity)
    monkeypatch.setattr(bz, "BLOCK", 4)
    blocked = blend_bezier_spline(s0, s1, T, cyclic=cyclic, method=method,
                                  continuity=continuity)
    np.testing.assert_array_equal(
        bz.bezier_continuity_report(s0, s1, cyclic=cyclic, continuity=continuity)["classes"],
        report["classes"])
    assert report["G1"] > 0 and report["none"] > 0
    np.testing.assert_allclose(blocked, whole, rtol=0, atol=1e-13)


def test_rows_round_trip():
    s = np.random.default_rng(1).normal(size=(2, 37, 3, 3))
    rows = bz.to_rows(s)
    assert rows.shape == (2, 3, 3, 37) and rows.flags.c_contiguous
    np.testing.assert_array_equal(rows[1, 2, 0], s[1, :, 2, 0])
    np.testing.assert_array_equal(bz.from_rows(rows), s)


@pytest.mark.parametrize("planar", [False, True])
def test_plane_from_rows_is_the_plane_of_the_points(planar):
    rng = np.random.default_rng(3)
    s0, s1 = rng.normal(size=(2, 40, 3, 3)) + [5.0, -3.0, 2.0]
    if planar:  # both keys in one tilted plane
        normal = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
        s0 -= ((s0 - 1.0) @ normal)[..., None] * normal
        s1 -= ((s1 - 1.0) @ normal)[..., None] * normal
    p0, p1 = s0.reshape(-1, 3), s1.reshape(-1, 3)
    ref = fr.common_plane(p0, p1)
    got = fr.plane_of(*fr.scatter_rows([bz.to_rows(s0), bz.to_rows(s1)]),
                       lambda: np.concatenate([p0, p1]))
    assert (ref is None) == (got is None) == (not planar)
    if planar:
        np.testing.assert_allclose(got[0], np.concatenate([p0, p1]).mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(np.abs(got[1] @ normal), 0.0, atol=1e-12)
