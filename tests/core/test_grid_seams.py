"""blend_grid across closed directions: duplicated seams, cyclic storage, poles."""

import numpy as np
import pytest

from addon.core import blend_grid, sample_surface
from addon.core import surfaces as sf
from addon.core.errors import MorphError
from addon.core.grid import duplicated_seams, grid_quads
from addon.core.tolerances import tol

T = np.linspace(0.0, 1.0, 6)


def size(g):
    return float(np.linalg.norm(np.ptp(g.reshape(-1, 3), axis=0)))


def pairs():
    return {
        "cylinder to cone": (sample_surface("cylinder", 16, 8), sample_surface("cone", 16, 8)),
        "gourd to tyre": (
            sample_surface("revolution", 32, 24, profile=sf.gourd_profile(), pole_offset=0.01),
            sample_surface("revolution", 32, 24, profile=sf.tyre_profile(), closed=True,
                           pole_offset=0.01)),
        "gourd (exact poles) to tyre": (
            sample_surface("revolution", 32, 24, profile=sf.gourd_profile()),
            sample_surface("revolution", 32, 24, profile=sf.tyre_profile(), closed=True)),
    }


def seam_gap(out, axis):
    return max(float(np.abs(np.take(o, 0, axis=axis) - np.take(o, -1, axis=axis)).max())
               for o in out)


@pytest.mark.parametrize("name", sorted(pairs()))
@pytest.mark.parametrize("closure", [True, False])
def test_duplicated_seam_does_not_crack(name, closure):
    g0, g1 = pairs()[name]
    seams = duplicated_seams(g0, g1)
    assert seams == (True, False)  # u wraps (first and last rows coincide), v is open
    # "auto" welds with closure; without it the printed grid stays unless "weld" is asked
    out = blend_grid(g0, g1, T, closure=closure, seams="auto" if closure else "weld")
    assert np.all(np.isfinite(out))
    assert np.abs(out[0] - g0).max() < tol.key_exact * size(g0)
    assert np.abs(out[-1] - g1).max() < tol.key_exact * size(g1)
    assert seam_gap(out, 0) == 0.0  # bit-equal seams in the keys stay bit-equal
    # the chapter's grid as printed treats them as two boundaries: it cracks (the check
    # above could fail), but still reproduces the keys
    open_ = blend_grid(g0, g1, T, closure=closure, seams="open")
    assert seam_gap(open_, 0) > 1e-3 * size(g0)
    assert np.abs(open_[0] - g0).max() < tol.key_exact * size(g0)
    assert np.abs(open_[-1] - g1).max() < tol.key_exact * size(g1)


@pytest.mark.parametrize("closure", [True, False])
def test_cyclic_storage_equals_the_duplicated_seam(closure):
    """The same surfaces stored cyclically (m distinct rows, cyclic=(True, False)) and with
    the seam repeated blend to the same in-betweens (up to placement rounding)."""
    d0, d1 = sample_surface("cylinder", 16, 8), sample_surface("cone", 16, 8, radius=0.5)
    c0, c1 = d0[:-1], d1[:-1]  # 16 distinct rows around u
    dup = blend_grid(d0, d1, T, closure=closure, seams="weld")
    cyc = blend_grid(c0, c1, T, closure=closure, cyclic=(True, False))
    assert np.abs(cyc - dup[:, :-1]).max() < 1e-9 * size(d0)


def test_grid_quads_wrap():
    q = grid_quads(2, 1, cyclic=(True, False))
    assert q.shape == (3, 4)
    assert q[-1].tolist() == [4, 0, 1, 5]  # row 2 joined to row 0
    assert grid_quads(1, 1).tolist() == [[0, 2, 3, 1]]


def test_bad_seam_options():
    g = sample_surface("cylinder", 4, 4)
    with pytest.raises(MorphError, match="cyclic"):
        blend_grid(g, g, 0.5, cyclic=True)
    with pytest.raises(MorphError, match="seams"):
        blend_grid(g, g, 0.5, seams="closed")


def half_cone(m, n, sweep, height, radius):
    u = np.linspace(0, sweep, m + 1)
    v = np.linspace(0, 1, n + 1)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    rad = radius * (1 - vv)
    return np.stack([rad * np.cos(uu), rad * np.sin(uu), height * vv], -1)  # apex: column n


def test_apex_stays_a_point_with_closure():
    """An open grid whose last column is one point (a cone's apex) in both keys: with closure
    the apex nodes are blended as one; the lattice as printed spreads them apart."""
    from addon.core.grid import has_pole_line
    from addon.core.quality import quality_report

    g0 = half_cone(12, 6, np.pi, 2.0, 1.0)
    g1 = half_cone(12, 6, 1.5 * np.pi, 1.0, 1.5) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.]]).T
    assert has_pole_line(g0, g1) and duplicated_seams(g0, g1) == (False, False)
    out = blend_grid(g0, g1, T)
    assert np.abs(out[0] - g0).max() < tol.key_exact * size(g0)
    assert np.abs(out[-1] - g1).max() < tol.key_exact * size(g1)
    assert max(np.ptp(o[:, -1], axis=0).max() for o in out) < 1e-12 * size(g0)
    printed = blend_grid(g0, g1, T, seams="open")
    assert max(np.ptp(o[:, -1], axis=0).max() for o in printed) > 1e-3 * size(g0)
    faces = grid_quads(12, 6)
    report = quality_report(out[3].reshape(-1, 3), g0.reshape(-1, 3), g1.reshape(-1, 3), faces,
                            T[3])
    assert report["edge_rms"] < 0.05 and report["flipped"] == 0


def test_auto_without_closure_is_the_printed_grid():
    g0, g1 = pairs()["cylinder to cone"]
    auto = blend_grid(g0, g1, T, closure=False)
    assert np.array_equal(auto, blend_grid(g0, g1, T, closure=False, seams="open"))


@pytest.mark.parametrize("closure", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_printed_grid_with_collapsed_rows_reproduces_the_keys(closure, seed):
    """The 19.4 lattice on a grid whose key 1 collapses a row onto the next (exact zero-length
    frame edges), keys moved anywhere: the decoder's coincident nodes differ by ulps, and
    a frame built on that noise differed from the encoder's (key 1 came back 0.29 off)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:6, 0:7].astype(float)
    g0 = np.stack([xx, yy, 0.1 * np.sin(xx)], -1)
    g1 = g0 * [1.0, 1.3, 1.0]
    g1[2, :, 1] = g1[3, :, 1]  # row 2 onto row 3
    g1[0, 2] = g1[0, 1]
    q = rng.standard_normal((2, 4))
    from addon.core.frames import matrix_from_quat
    rot = matrix_from_quat(q / np.linalg.norm(q, axis=1, keepdims=True))
    g0 = g0 @ rot[0].T + rng.standard_normal(3) * 3
    g1 = g1 @ rot[1].T + rng.standard_normal(3) * 3
    out = blend_grid(g0, g1, T, closure=closure, seams="open")
    assert np.all(np.isfinite(out))
    assert np.abs(out[0] - g0).max() < tol.key_exact * size(g0)
    assert np.abs(out[-1] - g1).max() < tol.key_exact * size(g1)
