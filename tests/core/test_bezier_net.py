"""Bezier triangle nets (19.5.1): point order, the chapter's frames, exact keys, invariance."""

import numpy as np
import pytest

from addon.core import blend_bezier_net
from addon.core.errors import MorphError
from addon.core.frames import rigid_fit
from addon.core.grid import net_index, net_plan


def random_rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def net_points(degree, lift=0.0, seed=0):
    """Net of a triangular patch: P_ijk at barycentric (i, j, k) / n, lifted by a bump."""
    pts = []
    for i in range(degree + 1):
        for j in range(degree + 1 - i):
            u, w = i / degree, j / degree
            pts.append([u + 0.5 * w, w * np.sqrt(3) / 2, lift * np.sin(3 * u) * np.cos(2 * w)])
    pts = np.array(pts)
    return pts + np.random.default_rng(seed).normal(0, 0.01, pts.shape)


def shape_error(a, b):
    rot, shift = rigid_fit(a, b)
    return np.abs(a @ rot.T + shift - b).max()


def test_point_order_is_lexicographic_in_i_j():
    n = 4
    expected = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    for flat, (i, j) in enumerate(expected):
        assert net_index(n, i, j) == flat


def test_plan_follows_19_5_1_with_errata_4():
    n = 4
    plan = net_plan(n)
    ix = lambda i, j: int(net_index(n, i, j))  # noqa: E731
    assert plan.root.tolist() == [ix(0, 0), ix(0, 1), ix(1, 0)]
    parents = {int(v): tuple(p) for v, p in zip(plan.order, plan.parents.tolist())}
    assert len(parents) == (n + 1) * (n + 2) // 2 - 3
    for i in range(n + 1):
        for j in range(n + 1 - i):
            if (i, j) in ((0, 0), (0, 1), (1, 0)):
                continue
            if i >= 1 and j >= 1:  # <P_{i-1,j,k+1}, P_{i-1,j-1,k+2}, P_{i,j-1,k+1}>
                expect = (ix(i - 1, j), ix(i - 1, j - 1), ix(i, j - 1))
            elif j == 0:  # P_{-1,0,n+1} = P_{0,1,n-1}
                chain = [ix(0, 1)] + [ix(k, 0) for k in range(n + 1)]
                expect = tuple(chain[i - 2:i + 1])
            else:  # P_{0,-1,n+1} = P_{1,0,n-1}
                chain = [ix(1, 0)] + [ix(0, k) for k in range(n + 1)]
                expect = tuple(chain[j - 2:j + 1])
            assert parents[ix(i, j)] == expect, (i, j)
    assert plan.n_levels == n - 1  # levels i + j = 2 .. n


@pytest.mark.parametrize("degree", [1, 2, 3, 6])
def test_keys_exact(degree):
    p0 = net_points(degree)
    p1 = net_points(degree, lift=0.8, seed=1) @ random_rotation(2).T + 3.0
    out = blend_bezier_net(p0, p1, degree, [0.0, 1.0], closure=False)
    assert np.abs(out[0] - p0).max() < 1e-10
    assert np.abs(out[1] - p1).max() < 1e-10


def test_rigid_invariance_and_flip_keeps_shape():
    p0 = net_points(5)
    p1 = net_points(5, lift=0.6, seed=3)
    base = blend_bezier_net(p0, p1, 5, 0.5, closure=False)
    moved = blend_bezier_net(p0 @ random_rotation(4).T, p1 @ random_rotation(5).T - 2.0, 5, 0.5,
                             closure=False)
    assert shape_error(moved, base) < 1e-10
    flipped = p0 @ np.diag([1.0, -1.0, -1.0]).T
    mid = blend_bezier_net(p0, flipped, 5, 0.5, closure=False)
    assert shape_error(mid, p0) < 1e-10  # a rigid pair blends rigidly, no collapse


def test_errors():
    p = net_points(3)
    with pytest.raises(MorphError, match="a net of degree 4 has 15 points"):
        blend_bezier_net(p, p, 4, 0.5)
    with pytest.raises(MorphError, match="different shapes"):
        blend_bezier_net(p, p[:-1], 3, 0.5)
    with pytest.raises(MorphError, match="degree must be an integer"):
        blend_bezier_net(p, p, 3.0, 0.5)
