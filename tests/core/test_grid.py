"""Quad grids (19.4): the chapter's frames, exact keys, rigid invariance, a bend."""

import numpy as np
import pytest

from addon.core import blend_grid
from addon.core.errors import MorphError
from addon.core.frames import rigid_fit
from addon.core.grid import grid_plan


def random_rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def flat_grid(m, n, length=4.0, width=1.0):
    i, j = np.meshgrid(np.arange(m + 1), np.arange(n + 1), indexing="ij")
    return np.stack([i * width / m, j * length / n, np.zeros(i.shape)], axis=-1).astype(float)


def bent(g, angle, length):
    if angle == 0:
        return g.copy()
    radius = length / angle
    th = g[..., 1] / radius
    out = g.copy()
    out[..., 1] = radius * np.sin(th)
    out[..., 2] = radius * (1.0 - np.cos(th))
    return out


def shape_error(a, b):
    a, b = a.reshape(-1, 3), b.reshape(-1, 3)
    rot, shift = rigid_fit(a, b)
    return np.abs(a @ rot.T + shift - b).max()


def test_plan_follows_definition_19_4_1_with_errata():
    m, n = 3, 4
    plan = grid_plan(m, n)
    idx = lambda i, j: i * (n + 1) + j  # noqa: E731
    assert plan.root.tolist() == [idx(0, 0), idx(0, 1), idx(1, 0)]
    parents = {int(v): tuple(p) for v, p in zip(plan.order, plan.parents.tolist())}
    for i in range(m + 1):
        for j in range(n + 1):
            if (i, j) in ((0, 0), (0, 1), (1, 0)):
                continue
            if i >= 1 and j >= 1:  # errata 3
                expect = (idx(i - 1, j), idx(i - 1, j - 1), idx(i, j - 1))
            elif j == 0:  # column chain with P_{-1,0} = P_{0,1}
                col = [idx(0, 1)] + [idx(k, 0) for k in range(m + 1)]
                expect = tuple(col[i - 2:i + 1])
            else:  # row chain with P_{0,-1} = P_{1,0}
                row = [idx(1, 0)] + [idx(0, k) for k in range(n + 1)]
                expect = tuple(row[j - 2:j + 1])
            assert parents[idx(i, j)] == expect, (i, j)
    # anti-diagonals: every parent lies on an earlier one
    diag = {int(v): sum(divmod(int(v), n + 1)) for v in range((m + 1) * (n + 1))}
    for v, p in parents.items():
        assert all(diag[q] < diag[v] for q in p)
    assert plan.n_levels == m + n - 1


@pytest.fixture
def keys():
    g0 = flat_grid(5, 7) + np.random.default_rng(0).normal(0, 0.02, (6, 8, 3))
    g1 = bent(g0, 2.5, 4.0) @ random_rotation(3).T + 1.0
    return g0, g1


@pytest.mark.parametrize("anchor", ["interpolate", "source", "target", "fit"])
def test_keys_exact(keys, anchor):
    g0, g1 = keys
    out = blend_grid(g0, g1, [0.0, 1.0], closure=False, anchor=anchor)
    assert out.shape == (2,) + g0.shape
    assert shape_error(out[0], g0) < 1e-10 and shape_error(out[1], g1) < 1e-10
    if anchor in ("interpolate", "fit"):
        assert np.abs(out[0] - g0).max() < 1e-10 and np.abs(out[1] - g1).max() < 1e-10


def test_flat_straight_rows_are_exact_too():
    # exactly collinear boundary chains: the degenerate-frame rule, no NaN
    g0 = flat_grid(3, 6)
    g1 = bent(g0, 1.0, 4.0)
    out = blend_grid(g0, g1, [0.0, 0.5, 1.0], closure=False)
    assert np.all(np.isfinite(out))
    assert np.abs(out[0] - g0).max() < 1e-12 and np.abs(out[2] - g1).max() < 1e-12


def test_rigid_invariance(keys):
    g0, g1 = keys
    base = blend_grid(g0, g1, 0.3, closure=False)
    moved = blend_grid(g0 @ random_rotation(5).T, g1 @ random_rotation(6).T + 4.0, 0.3,
                       closure=False)
    assert shape_error(moved, base) < 1e-10


@pytest.mark.parametrize("degrees", [90, 180, 360])
def test_bend_in_between_matches_half_bend(degrees):
    g0 = flat_grid(10, 40)
    angle = np.radians(degrees)
    g1, half = bent(g0, angle, 4.0), bent(g0, angle / 2, 4.0)
    msi = shape_error(blend_grid(g0, g1, 0.5, closure=False), half) / 4.0
    lin = shape_error(blend_grid(g0, g1, 0.5, method="linear"), half) / 4.0
    assert msi < 1e-3 and msi < 0.01 * lin


def test_errors():
    g = flat_grid(2, 2)
    with pytest.raises(MorphError, match="different shapes"):
        blend_grid(g, flat_grid(2, 3), 0.5)
    with pytest.raises(MorphError, match="at least 2 x 2"):
        blend_grid(g[:1], g[:1], 0.5)
    with pytest.raises(MorphError, match=r"\(m \+ 1, n \+ 1, 3\)"):
        blend_grid(g[..., :2], g[..., :2], 0.5)


def test_flat_key_comes_back_with_closure():
    """A 2 x 2 sample of an ellipsoid is flat (every node in one plane, the poles doubled):
    blended from a torus with closure, key 1 used to come back turned (off by its size),
    as the whole-shape placement fitted key 0 onto a flat shape."""
    from addon.core.surfaces import sample_surface

    g0, g1 = sample_surface("torus", 2, 2), sample_surface("ellipsoid", 2, 2)
    out = blend_grid(g0, g1, [0.0, 0.5, 1.0])
    assert np.abs(out[0] - g0).max() < 1e-9 * np.ptp(g0.reshape(-1, 3), 0).max()
    assert np.abs(out[2] - g1).max() < 1e-9 * np.ptp(g1.reshape(-1, 3), 0).max()
    assert np.isfinite(out).all()


@pytest.mark.parametrize("other", ["sphere", "cone"])
@pytest.mark.parametrize("seams", ["auto", "open"])
@pytest.mark.parametrize("anchor", ["interpolate", "fit", "source", "target"])
def test_a_key_that_is_one_line_follows_rigid_motions_with_closure(other, seams, anchor):
    """A 2 x 2 sample of a torus is four points on one line: with closure no triangle of the
    grid has a frame in that key, and their rounding-noise frames, which a rigid motion of
    both keys changes, moved the in-between by up to a third of the size (the fuzz's grid
    seeds 562, 4635). The in-betweens of the moved keys are the in-betweens moved."""
    from addon.core.surfaces import sample_surface

    g0 = sample_surface("torus", 2, 2)
    g1 = sample_surface(other, 2, 2) @ random_rotation(3).T
    size = np.linalg.norm(np.ptp(np.r_[g0.reshape(-1, 3), g1.reshape(-1, 3)], 0))
    t = [0.0, 0.3, 0.5, 1.0]
    out = blend_grid(g0, g1, t, seams=seams, anchor=anchor)
    assert np.isfinite(out).all()
    if anchor in ("interpolate", "fit"):
        assert np.abs(out[0] - g0).max() < 1e-9 * size
        assert np.abs(out[3] - g1).max() < 1e-9 * size
    for seed in range(4):
        rot, shift = random_rotation(10 + seed), np.random.default_rng(seed).normal(size=3)
        moved = blend_grid(g0 @ rot.T + shift, g1 @ rot.T + shift, t, seams=seams,
                           anchor=anchor)
        assert np.abs(moved - (out @ rot.T + shift)).max() < 1e-7 * size, seed


def test_two_keys_that_are_lines_turn_the_shortest_way_for_every_placement():
    """Both keys 2 x 2 torus samples (four points on one line), the second turned, stretched
    and moved: with closure the in-between is a line again, and turning it ("interpolate",
    the whole-shape fits slerped) is free about each key's line. Settled each towards the
    other's unsettled fit, the turns were rounding (the in-between moved by its size under a
    rigid motion); the in-between's line must take the shortest way between the keys'
    lines: its direction at f is the great-circle slerp of theirs (derived here), for every
    placement of the keys."""
    from addon.core.surfaces import sample_surface

    g0 = sample_surface("torus", 2, 2)
    g1 = 1.3 * g0 @ random_rotation(0).T + 0.2
    size = np.linalg.norm(np.ptp(np.r_[g0.reshape(-1, 3), g1.reshape(-1, 3)], 0))
    t = np.array([0.3, 0.5, 0.8])
    out = blend_grid(g0, g1, t)

    def direction(g):  # node (0, 0) to node (1, 0): the line's orientation in point order
        d = g[1, 0] - g[0, 0]
        return d / np.linalg.norm(d)

    d0, d1 = direction(g0), direction(g1)
    angle = np.arccos(np.clip(d0 @ d1, -1.0, 1.0))
    for f, shape in zip(t, out):
        expected = (np.sin((1 - f) * angle) * d0 + np.sin(f * angle) * d1) / np.sin(angle)
        assert np.abs(direction(shape) - expected).max() < 1e-9
        off_line = np.cross(shape.reshape(-1, 3) - shape[0, 0], expected)
        assert np.abs(off_line).max() < 1e-9 * size
    for seed in range(4):
        rot, shift = random_rotation(20 + seed), np.random.default_rng(seed).normal(size=3)
        moved = blend_grid(g0 @ rot.T + shift, g1 @ rot.T + shift, t)
        assert np.abs(moved - (out @ rot.T + shift)).max() < 1e-7 * size, seed
