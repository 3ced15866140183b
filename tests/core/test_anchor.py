"""anchor: frame interpolation, rigid placement, fit onto the straight-line blend."""

import numpy as np
import pytest

from addon.core import anchor as anc
from addon.core import frames as fr
from addon.core.errors import MorphError

RNG = np.random.default_rng(5)


def rot3():
    q = RNG.normal(size=4)
    return fr.matrix_from_quat(q / np.linalg.norm(q))


def angle_between(a, b):
    m = np.swapaxes(a, -1, -2) @ b
    return np.arccos(np.clip((np.trace(m, axis1=-2, axis2=-1) - 1) / 2, -1, 1))


def test_interpolate_frames_3d_ends_and_constant_speed():
    r0, r1 = rot3(), rot3()
    f = np.array([0.0, 0.25, 0.5, 1.0])
    r = anc.interpolate_frames(r0, r1, f)
    assert np.allclose(r[0], r0, atol=1e-14) and np.allclose(r[-1], r1, atol=1e-12)
    full = angle_between(r0, r1)
    assert np.allclose(angle_between(r0[None], r), f * full, atol=1e-7)


def test_interpolate_frames_2d_shorter_difference():
    r0 = anc.rotation_2d(np.radians(170))
    r1 = anc.rotation_2d(np.radians(-170))
    mid = anc.interpolate_frames(r0, r1, [0.5])[0]
    assert np.isclose(abs(np.arctan2(mid[1, 0], mid[0, 0])), np.pi)
    ends = anc.interpolate_frames(r0, r1, [0.0, 1.0])
    assert np.allclose(ends[0], r0, atol=1e-15) and np.allclose(ends[1], r1, atol=1e-15)


def test_wrap_angle_range():
    a = np.array([-np.pi, np.pi, 3 * np.pi, -3.5 * np.pi, 0.1])
    w = anc.wrap_angle(a)
    assert np.all((w > -np.pi) & (w <= np.pi))
    assert np.allclose(np.exp(1j * w), np.exp(1j * a))


@pytest.mark.parametrize("mode", ["interpolate", "source", "target"])
def test_place_puts_the_anchor_where_the_mode_says(mode):
    pts = RNG.normal(size=(3, 20, 3))
    cp, cf = pts[:, 4], np.stack([rot3() for _ in range(3)])
    k0 = (RNG.normal(size=3), rot3(), None)
    k1 = (RNG.normal(size=3), rot3(), None)
    f = np.array([0.0, 0.4, 1.0])
    out = anc.place(pts, mode, f, canon_point=cp, canon_frame=cf, key0=k0, key1=k1)
    expect_p, expect_r = anc.anchor_targets(mode, k0[0], k0[1], k1[0], k1[1], f)
    assert np.allclose(out[:, 4], expect_p)
    # rigid: pairwise distances kept
    d_in = np.linalg.norm(pts[:, :, None] - pts[:, None], axis=-1)
    d_out = np.linalg.norm(out[:, :, None] - out[:, None], axis=-1)
    assert np.allclose(d_in, d_out)
    # the frame rides along: a vector along the canonical frame's X ends along the target's
    x_out = out[:, 5] - out[:, 4]
    x_in = pts[:, 5] - pts[:, 4]
    local = np.einsum("tji,tj->ti", cf, x_in)
    assert np.allclose(x_out, np.einsum("tij,tj->ti", expect_r, local))


def test_fit_to_linear_blend_is_the_kabsch_fit():
    k0 = RNG.normal(size=(15, 3))
    k1 = k0 @ rot3().T + 2.0
    shape = k0 @ rot3().T - 7.0
    f = np.array([0.0, 1.0])
    out = anc.fit_to_linear_blend(np.stack([shape, shape]), k0, k1, f)
    assert np.allclose(out[0], k0, atol=1e-12) and np.allclose(out[1], k1, atol=1e-12)


def test_unknown_mode():
    with pytest.raises(MorphError, match="interpolate"):
        anc.check_anchor_mode("centroid")


@pytest.mark.parametrize("engine", ["mesh", "polyline", "grid"])
@pytest.mark.parametrize("mode", [np.array([1, 2]), np.array("fit"), None, 3, ["fit"]])
def test_anchor_that_is_not_a_name_is_named(engine, mode):
    from addon import core

    grid = core.sample_surface("sphere", 3, 3)
    pts = grid.reshape(-1, 3)[:6]
    calls = {
        "mesh": lambda: core.blend_mesh(pts[:4], pts[:4] * 1.1, [[0, 1, 2, 3]], 0.5, anchor=mode),
        "polyline": lambda: core.blend_polyline(pts, pts * 1.1, 0.5, anchor=mode),
        "grid": lambda: core.blend_grid(grid, grid * 1.1, 0.5, anchor=mode),
    }
    with pytest.raises(MorphError, match="anchor"):
        calls[engine]()
