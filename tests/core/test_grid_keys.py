"""Quad grids and Bezier triangle nets through K keys (as their meshes with closure)."""

import numpy as np
import pytest

from addon.core import GridKeysBlender, blend_bezier_net, blend_bezier_net_keys, blend_grid, blend_grid_keys
from addon.core.errors import MorphError
from addon.core.frames import rigid_fit

UNEVEN = [0.0, 0.35, 0.6, 1.0]


def tube_grid(bend_deg, rows=9, around=12, seam=False):
    """A tube along z as a grid (rows, around [+ 1 with a duplicated seam], 3), bent."""
    cols = around + 1 if seam else around
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    z = i / (rows - 1) * 2.0
    a = 2 * np.pi * j / around
    x, y = 0.2 * np.cos(a), 0.2 * np.sin(a)
    th = np.radians(bend_deg) * z / 2
    return np.stack([x + 0.3 * np.sin(th) * z, y, z * np.cos(th) + 0.1 * x * np.sin(th)], -1)


def sheet(c, rows=7, cols=8):
    i, j = np.meshgrid(np.linspace(0, 1, rows), np.linspace(0, 1, cols), indexing="ij")
    return np.stack([i, j, c * np.sin(3 * i) * np.cos(2 * j)], -1)


TUBES = [tube_grid(b) for b in (0, 40, 90, 130)]
SHEETS = [sheet(c) for c in (0.0, 0.3, -0.2, 0.5)]


def congruent(a, b):
    """Largest distance of a (.., 3) from b after the best rigid motion."""
    a, b = a.reshape(-1, 3), b.reshape(-1, 3)
    rot, shift = rigid_fit(a, b)
    return float(np.abs(a @ rot.T + shift - b).max())


def test_two_keys_linear_closed_grid_is_blend_grid_exactly():
    t = np.linspace(0, 1, 5)
    want = blend_grid(TUBES[0], TUBES[2], t, cyclic=(False, True))
    got = blend_grid_keys([TUBES[0], TUBES[2]], t, interpolation="linear", closed=(False, True))
    assert np.array_equal(got, want)


def test_two_keys_linear_open_grid_has_blend_grids_shape():
    """The same triangles closed alike; only the placement rule differs (whole shape here,
    the anchor triangle there)."""
    t = np.array([0.25, 0.5, 0.75])
    want = blend_grid(SHEETS[0], SHEETS[3], t)
    got = blend_grid_keys([SHEETS[0], SHEETS[3]], t, interpolation="linear")
    assert got.shape == want.shape
    for a, b in zip(got, want):
        assert congruent(a, b) < 1e-9


@pytest.mark.parametrize("closed, keys", [((False, True), TUBES), ((False, False), SHEETS)])
def test_keys_are_exact_at_their_times(closed, keys):
    blender = GridKeysBlender(keys, times=UNEVEN, closed=closed)
    out = blender.at(np.array(UNEVEN))
    for k, key in enumerate(keys):
        assert np.abs(out[k] - key).max() < 1e-9 * np.linalg.norm(np.ptp(key.reshape(-1, 3), 0))


def test_a_duplicated_seam_stays_closed_through_four_keys():
    keys = [tube_grid(b, seam=True) for b in (0, 40, 90, 130)]
    out = blend_grid_keys(keys, np.linspace(0, 1, 7))
    gap = np.abs(out[:, :, 0] - out[:, :, -1]).max()
    assert gap < 1e-12
    opened = blend_grid_keys(keys, np.array([0.2]), seams="open")
    assert np.abs(opened[:, :, 0] - opened[:, :, -1]).max() > 1e-6  # the control


def net(seed, degree=3):
    rng = np.random.default_rng(seed)
    base = np.array([[i, j, 0.0] for i in range(degree + 1) for j in range(degree + 1 - i)])
    return base + 0.15 * rng.normal(size=base.shape)


def test_bezier_nets_through_four_keys_and_the_two_key_shape():
    keys = [net(s) for s in range(4)]
    out = blend_bezier_net_keys(keys, 3, np.array(UNEVEN), times=UNEVEN)
    for k, key in enumerate(keys):
        assert np.abs(out[k] - key).max() < 1e-9
    t = np.array([0.3, 0.7])
    two = blend_bezier_net_keys(keys[:2], 3, t, interpolation="linear")
    for a, b in zip(two, blend_bezier_net(keys[0], keys[1], 3, t)):
        assert congruent(a, b) < 1e-9


@pytest.mark.parametrize("call, match", [
    (lambda: blend_grid_keys([SHEETS[0], SHEETS[1][:-1]], 0.5), "key 1 has shape"),
    (lambda: blend_grid_keys([SHEETS[0].reshape(-1, 3)] * 2, 0.5), r"\(m \+ 1, n \+ 1, 3\)"),
    (lambda: blend_grid_keys(SHEETS[:2], 0.5, closed=True), "closed: cyclic must be two"),
    (lambda: blend_grid_keys(SHEETS[:2], 0.5, seams="glue"), "seams must be one of"),
    (lambda: blend_grid_keys(SHEETS[:1], 0.5), "at least 2 keys"),
    (lambda: blend_bezier_net_keys([net(0), net(1)[:-1]], 3, 0.5), "key 1 has shape"),
    (lambda: blend_bezier_net_keys([net(0), net(1)], 2, 0.5), "a net of degree 2"),
])
def test_bad_input_names_the_argument(call, match):
    with pytest.raises(MorphError, match=match):
        call()
