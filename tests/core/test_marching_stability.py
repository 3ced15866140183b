"""Plain marching (closure off) reproduces its keys to rounding however deep the march:
decoding composes relative rigid transforms, so rounding adds up along a chain instead of
being multiplied at every level. The cases are those that came back off by up to the
shape's size when frames were rebuilt from decoded positions."""

import numpy as np
import pytest

from addon import core
from addon.core import surfaces
from tests.shapes import cylinder_grid, icosphere

KEY_REL = 1e-9


def twist_about_z(v, degrees):
    """v turned about the z axis by an angle growing linearly from 0 to ``degrees`` along z."""
    z = v[:, 2]
    a = np.radians(degrees) * (z - z.min()) / np.ptp(z)
    c, s = np.cos(a), np.sin(a)
    return np.c_[c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], z]


def flat_grid_random_diagonals(k, seed=0):
    u, v = np.meshgrid(np.arange(k, dtype=float), np.arange(k, dtype=float), indexing="ij")
    verts = np.stack([u, v, 0 * u], axis=-1).reshape(-1, 3)
    quads = surfaces.grid_faces(k, k)
    diag = np.random.default_rng(seed).random(len(quads)) < 0.5
    tris = np.r_[np.where(diag[:, None], quads[:, [0, 1, 2]], quads[:, [0, 1, 3]]),
                 np.where(diag[:, None], quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])]
    return verts, tris


def size_of(*keys):
    p = np.concatenate(keys)
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def cases():
    for k in (200, 316):
        v, tris = flat_grid_random_diagonals(k)
        yield f"flat {k} x {k}, random diagonals, with itself", v, v, tris
    v, quads = cylinder_grid(32, 200, 1.0, 10.0)
    yield "tube 32 x 200 twisted 720 degrees", v, twist_about_z(v, 720.0), quads
    v, tris = icosphere(4)
    v = v * [1.0, 0.7, 1.6]
    yield "icosphere(4) ellipsoid twisted 360 degrees", v, twist_about_z(v, 360.0), tris


@pytest.mark.parametrize("case", list(cases()), ids=lambda c: c[0])
def test_keys_come_back_however_deep_the_march(case):
    _, v0, v1, faces = case
    blender = core.MeshBlender(v0, v1, faces, closure=False)
    assert blender.plan.n_levels >= 30  # deep enough for rounding to have compounded
    out = blender.at(np.array([0.0, 1.0, 0.999]))
    size = size_of(v0, v1)
    assert np.abs(out[0] - v0).max() < KEY_REL * size
    assert np.abs(out[1] - v1).max() < KEY_REL * size
    # and continuously so: next to a key, next to the key (no special case of t = 1)
    assert np.abs(out[2] - v1).max() < 0.01 * size


def test_a_million_vertex_grid_comes_back():
    k = 1000
    u, v = np.meshgrid(np.arange(k, dtype=float), np.arange(k, dtype=float), indexing="ij")
    v0 = np.stack([u, v, 30.0 * np.sin(u / 30.0) * np.cos(v / 40.0)], axis=-1).reshape(-1, 3)
    v1 = twist_about_z(v0[:, [0, 2, 1]], 90.0)[:, [0, 2, 1]]  # twisted about the v axis
    blender = core.MeshBlender(v0, v1, surfaces.grid_faces(k, k), closure=False)
    assert blender.plan.n_levels > 500
    size = size_of(v0, v1)
    for t, key in ((0.0, v0), (1.0, v1)):
        assert np.abs(blender.at(t) - key).max() < KEY_REL * size


@pytest.mark.parametrize("degrees", [90.0, 180.0, 360.0])
def test_in_between_of_a_twist_is_near_the_half_twist(degrees):
    """The in-between itself against an independent truth: a tube twisted by ``degrees``
    should be at t = 0.5 near the tube twisted by half (a twist shears the quads, so MSI
    is not exact). Frames rebuilt from decoded positions were worse than the straight line
    here (0.36 of the size at 180 degrees against its 0.20); composed turns are 0.07."""
    v0, quads = cylinder_grid(24, 40, 1.0, 4.0)
    v1 = twist_about_z(v0, degrees)
    truth = twist_about_z(v0, degrees / 2.0)

    def error(x):
        rot, shift = core.frames.rigid_fit(x, truth)
        return np.abs(x @ rot.T + shift - truth).max() / size_of(v0)

    mid = core.blend_mesh(v0, v1, quads, 0.5, closure=False)
    assert error(mid) < 0.45 * error(0.5 * (v0 + v1))
