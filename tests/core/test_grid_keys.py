"""Quad grids and Bezier triangle nets through K keys (as their meshes with closure)."""

import numpy as np
import pytest

from addon.core import (
    GridKeysBlender,
    blend_bezier_net_keys,
    blend_grid,
    blend_grid_keys,
    mesh_closure,
    sample_surface,
)
from addon.core.errors import MorphError
from addon.core.grid import (
    LatticeBlender,
    grid_plan,
    grid_quads,
    grid_triangles,
    net_plan,
    net_triangles,
)
from addon.core.mesh import MeshBlender
from tests.core.keys_checks import rigid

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


def test_two_keys_linear_closed_grid_is_the_welded_quad_mesh():
    """A grid closed along j is its welded quad mesh blended by the mesh algorithm."""
    t = np.linspace(0, 1, 5)
    a, b = TUBES[0], TUBES[2]
    m, n = a.shape[0] - 1, a.shape[1] - 1
    want = MeshBlender(a.reshape(-1, 3), b.reshape(-1, 3), grid_quads(m, n, (False, True)),
                       weld=True).at(t)
    got = blend_grid_keys([a, b], t, interpolation="linear", closed=(False, True))
    assert np.abs(got.reshape(want.shape) - want).max() < 1e-12


def test_two_keys_linear_open_grid_is_the_lattice_algorithm():
    t = np.array([0.25, 0.5, 0.75])
    a, b = SHEETS[0], SHEETS[3]
    m, n = a.shape[0] - 1, a.shape[1] - 1
    lattice = LatticeBlender(a.reshape(-1, 3), b.reshape(-1, 3), grid_plan(m, n),
                             grid_triangles(m, n))
    got = blend_grid_keys([a, b], t, interpolation="linear")
    assert np.abs(got.reshape(len(t), -1, 3) - lattice.at_f(t)).max() < 1e-12


def rotation(axis, angle):
    """Rodrigues' rotation matrix about ``axis`` by ``angle``."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


@pytest.mark.parametrize("closure, interpolation",
                         [(True, "linear"), (False, "linear"), (True, "smooth")])
def test_a_rigidly_moved_grid_turns_about_its_anchor_frame(closure, interpolation):
    """Key 1 is key 0 turned by 100 degrees and moved: every in-between is key 0 itself,
    its node P_00 on the straight line and its anchor frame (P_00, P_01, P_10) turned by
    f times the turn about the same axis (derived here by Rodrigues' formula, not by the
    engine's slerp)."""
    g0 = SHEETS[1]
    axis, angle, shift = np.array([0.3, -0.5, 0.8]), np.radians(100.0), np.array([1.0, 2.0, -0.5])
    turn = rotation(axis, angle)
    g1 = g0 @ turn.T + shift
    t = np.array([0.2, 0.5, 0.9])
    got = blend_grid_keys([g0, g1], t, interpolation=interpolation, closure=closure)
    a0, a1 = g0[0, 0], g1[0, 0]
    for f, out in zip(t, got):
        want = (g0 - a0) @ rotation(axis, f * angle).T + (1 - f) * a0 + f * a1
        assert np.abs(out - want).max() < 1e-9


@pytest.mark.parametrize("anchor", ["interpolate", "source", "target", "fit"])
def test_open_lattices_are_placed_alike_by_linear_and_smooth(anchor):
    """Two keys: "smooth" has the linear weights, so switching the interpolation must not
    move the shape (the lattice's segments place by the anchor triangle, the mesh through
    all keys placed by the whole shape's turn before: 1.9e-2 of the size on the grid, 5.6e-2
    on the net at t = 0.5)."""
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    grids = SHEETS[0], SHEETS[3]
    size = np.linalg.norm(np.ptp(grids[0].reshape(-1, 3), axis=0))
    linear = blend_grid_keys(grids, t, interpolation="linear", anchor=anchor)
    smooth = blend_grid_keys(grids, t, interpolation="smooth", anchor=anchor)
    assert np.abs(linear - smooth).max() < 1e-9 * size
    nets = net(0), net(3)
    linear = blend_bezier_net_keys(nets, 3, t, interpolation="linear", anchor=anchor)
    smooth = blend_bezier_net_keys(nets, 3, t, interpolation="smooth", anchor=anchor)
    assert np.abs(linear - smooth).max() < 1e-9


def test_smooth_lattices_follow_the_anchor_triangle_through_four_keys():
    """Through four keys the smooth in-between's anchor node is the weighted combination
    of the keys' anchor nodes (the key weights at t), as the linear segments' is."""
    blender = GridKeysBlender(SHEETS, times=UNEVEN, interpolation="smooth", anchor_index=9)
    t = np.array([0.1, 0.47, 0.8])
    out = blender.at(t).reshape(len(t), -1, 3)
    weights = blender.timeline.weights(t)[0]
    nodes = np.stack([g.reshape(-1, 3)[9] for g in SHEETS])
    assert np.abs(out[:, 9] - weights @ nodes).max() < 1e-12


@pytest.mark.parametrize("interpolation", ["smooth", "bspline"])
@pytest.mark.parametrize("anchor", ["fit", "source", "target", "interpolate"])
def test_a_key_folded_flat_starts_a_cyclic_sequence_alike_in_any_placement(interpolation,
                                                                          anchor):
    """A 3-row ellipsoid grid is folded flat (its hinges at +-180 degrees, the sign by
    rounding): as the first key of a cyclic smooth sequence its angles started the unwrap
    a whole turn apart in two placements while the next key's did not, so the code (and the
    in-between) differed by up to a third of the size under a rigid motion of the keys.
    Its anchor frame is also exactly half a turn from the torus key's: "interpolate" blended
    the keys' frames along a way chosen by rounding (0.6 of the size)."""
    folded, torus = sample_surface("ellipsoid", 2, 3), sample_surface("torus", 2, 3)
    middle = 0.5 * (folded + torus) + 0.05 * np.random.default_rng(3).normal(size=folded.shape)
    keys = [folded, middle, torus]
    times = np.array([0.15, 0.3, 0.5, 0.8])
    options = dict(interpolation=interpolation, cyclic=True, anchor=anchor)
    out = blend_grid_keys(keys, times, **options)
    size = float(np.linalg.norm(np.ptp(np.concatenate([k.reshape(-1, 3) for k in keys]), 0)))
    for seed in range(5):  # loop over rigid motions
        moved = blend_grid_keys([rigid(k.reshape(-1, 3), seed).reshape(k.shape) for k in keys],
                                times, **options)
        expected = rigid(out.reshape(-1, 3), seed).reshape(out.shape)
        assert np.abs(moved - expected).max() < 1e-9 * size


@pytest.mark.parametrize("collapsed_first", [False, True])
def test_a_key_of_points_is_turned_onto_the_other_alike_in_any_placement(collapsed_first):
    """A folded 3-row torus grid and a key whose rows collapse each to a point (no triangle
    has a frame): their cross-covariance has rank one, so the closure's least-squares turn
    of key 1 onto key 0 is free about one axis and rounding chose it, which moved the
    in-between by a third of the size under a rigid motion of the keys."""
    torus = sample_surface("torus", 2, 6)
    rows = np.array([[0.6, -0.2, 0.4], [0.4, -1.2, 0.6], [0.6, -0.25, 0.7]])
    collapsed = np.broadcast_to(rows[:, None, :], torus.shape).copy()
    pair = (collapsed, torus) if collapsed_first else (torus, collapsed)
    f = np.array([0.2, 0.5, 0.8])
    out = blend_grid(*pair, f, closure=True)
    size = float(np.linalg.norm(np.ptp(np.concatenate([torus.reshape(-1, 3), rows]), 0)))
    for seed in range(5):  # loop over rigid motions
        moved = blend_grid(*[rigid(k.reshape(-1, 3), seed).reshape(k.shape) for k in pair], f,
                           closure=True)
        expected = rigid(out.reshape(-1, 3), seed).reshape(out.shape)
        # the default solves stop within their tolerance of one shape, wherever placed
        assert np.abs(moved - expected).max() < 20.0 * mesh_closure.DEFAULT_TOL * size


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


def test_bezier_nets_through_four_keys_and_two_keys_by_the_lattice():
    keys = [net(s) for s in range(4)]
    out = blend_bezier_net_keys(keys, 3, np.array(UNEVEN), times=UNEVEN)
    for k, key in enumerate(keys):
        assert np.abs(out[k] - key).max() < 1e-9
    t = np.array([0.3, 0.7])
    two = blend_bezier_net_keys(keys[:2], 3, t, interpolation="linear")
    lattice = LatticeBlender(keys[0], keys[1], net_plan(3), net_triangles(3))
    assert np.abs(two - lattice.at_f(t)).max() < 1e-12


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
