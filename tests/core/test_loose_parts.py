"""Meshes with more than one connected piece: loose vertices (in no face; the ends of a
faceless edge are such vertices in the core), several components and a lone face, with the
closure on and off. Keys come back, the output is finite, a rigid motion of both keys moves
the in-between along, and where the keys differ by one rigid motion the in-between is a
rigid motion of key 0, loose vertices included. (Fuzzed meshes with pieces:
``fuzz_cases.mesh_parts_case``, run by test_fuzz.py.)"""

import numpy as np
import pytest

from addon import core
from addon.core import frames, surfaces
from tests.core.fuzz_cases import random_rotation, size_of


def _pieces():
    """A cylinder (quads), a small sheet beside it, a lone triangle and three loose
    vertices: (vertices (n, 3), faces as (flat, sizes), index of the first loose vertex)."""
    cyl, cyl_faces = surfaces.grid_mesh(core.sample_surface("cylinder", 6, 4))
    cyl = np.asarray(cyl, dtype=np.float64)
    sheet = np.array([[3.0, 0, 0], [4, 0, 0], [4, 1, 0], [3, 1, 0.2], [5, 0, 0.3], [5, 1, 0]])
    tri = np.array([[0.0, 4, 0], [1, 4, 0.5], [0, 5, 0]])
    loose = np.array([[0.0, 0, 3], [1, 2, 3], [2, 2, -2]])
    offsets = np.cumsum([0, len(cyl), len(sheet), len(tri)])
    faces = [list(f) for f in np.asarray(cyl_faces)]
    faces += [[offsets[1] + k for k in (0, 1, 2, 3)], [offsets[1] + k for k in (1, 4, 5, 2)]]
    faces += [[offsets[2], offsets[2] + 1, offsets[2] + 2]]
    return np.concatenate([cyl, sheet, tri, loose]), faces, int(offsets[3])


def _bent(v, rng):
    """Key 1: every piece bent and moved its own way, the loose vertices moved too."""
    out = v.copy()
    z = v[:, 2] - v[:, 2].min()
    a = np.radians(120.0) * z / np.ptp(v[:, 2])
    out[:, 0] = np.cos(a) * v[:, 0] - np.sin(a) * v[:, 1]
    out[:, 1] = np.sin(a) * v[:, 0] + np.cos(a) * v[:, 1]
    return out @ random_rotation(rng).T + rng.normal(size=3) + 0.2 * rng.normal(size=v.shape)


@pytest.mark.parametrize("closure", [True, False])
@pytest.mark.parametrize("anchor", ["interpolate", "fit"])
def test_pieces_keys_finite_and_rigid(closure, anchor):
    rng = np.random.default_rng(11)
    v0, faces, _ = _pieces()
    v1 = _bent(v0, rng)
    size = size_of(v0, v1)
    times = np.array([0.0, 0.3, 0.7, 1.0])
    out = core.blend_mesh(v0, v1, faces, times, closure=closure, anchor=anchor)
    assert out.shape == (4,) + v0.shape and np.isfinite(out).all()
    assert np.abs(out[0] - v0).max() < 1e-9 * size
    assert np.abs(out[-1] - v1).max() < 1e-9 * size
    bar = 1e-4 if closure else 1e-9  # the closure's solves stop at a relative residual
    for _ in range(3):
        rot, shift = random_rotation(rng), rng.normal(size=3) * size
        moved = core.blend_mesh(v0 @ rot.T + shift, v1 @ rot.T + shift, faces, times[1:3],
                                closure=closure, anchor=anchor)
        assert np.abs(moved - (out[1:3] @ rot.T + shift)).max() < bar * size


@pytest.mark.parametrize("closure", [True, False])
@pytest.mark.parametrize("degrees", [90.0, 170.0])
def test_pieces_moved_rigidly_stay_one_rigid_body(closure, degrees):
    """Key 1 is key 0 turned and shifted as one body: every in-between is key 0 moved
    rigidly (the fit of all vertices, loose ones included, leaves no residual), and the
    anchor vertex follows its straight line."""
    v0, faces, first_loose = _pieces()
    a = np.radians(degrees)
    turn = np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    v1 = v0 @ turn.T + np.array([1.0, -2.0, 0.5])
    size = size_of(v0, v1)
    for f in (0.25, 0.5, 0.8):
        out = core.blend_mesh(v0, v1, faces, f, closure=closure)
        rot, shift = frames.rigid_fit(v0, out)
        assert np.abs(v0 @ rot.T + shift - out).max() < 1e-7 * size
        assert np.abs(out[0] - ((1 - f) * v0[0] + f * v1[0])).max() < 1e-9 * size
        # the turn is the key's turn scaled by f (the shorter way about the same axis)
        cos_angle = (np.trace(rot) - 1.0) / 2.0
        assert np.isclose(cos_angle, np.cos(f * a), atol=1e-7)
    assert first_loose < v0.shape[0]


@pytest.mark.parametrize("closure", [True, False])
def test_loose_copy_of_a_face_vertex_stays_on_it_when_welded(closure):
    v0, faces, first_loose = _pieces()
    v1 = _bent(v0, np.random.default_rng(3))
    twin = 7  # a cylinder vertex: the loose copy sits on it in both keys
    v0 = np.r_[v0, v0[twin:twin + 1]]
    v1 = np.r_[v1, v1[twin:twin + 1]]
    out = core.blend_mesh(v0, v1, faces, [0.3, 0.6], closure=closure, weld=True)
    np.testing.assert_array_equal(out[:, -1], out[:, twin])
    unwelded = core.blend_mesh(v0, v1, faces, 0.0, closure=closure, weld=False)
    assert np.abs(unwelded - v0).max() < 1e-9 * size_of(v0, v1)



@pytest.mark.parametrize("closure", [True, False])
@pytest.mark.parametrize("line_key", [0, 1])
def test_pieces_follow_rigid_motions_when_the_main_piece_is_one_line_in_a_key(closure,
                                                                               line_key):
    """The cylinder of ``_pieces`` squashed onto one line in a key (each ring to a point):
    the main piece's frame in that key is free to turn about the line, and the turn (world
    axes, rounding) placed the sheet, the lone triangle and the loose vertices, so a rigid
    motion of both keys moved the in-between by a quarter of its size. The keys still come
    back, and the in-betweens of the moved keys are the in-betweens moved."""
    rng = np.random.default_rng(5)
    v0, faces, _ = _pieces()
    v1 = _bent(v0, rng)
    n_cyl = core.sample_surface("cylinder", 6, 4).reshape(-1, 3).shape[0]  # they come first
    squashed = v0.copy()
    squashed[:n_cyl] = np.c_[np.zeros(n_cyl), np.zeros(n_cyl), v0[:n_cyl, 2]]
    keys = (squashed, v1) if line_key == 0 else (v1, squashed)
    size = size_of(*keys)
    times = np.array([0.0, 0.3, 0.7, 1.0])
    out = core.blend_mesh(*keys, faces, times, closure=closure)
    assert np.isfinite(out).all()
    assert np.abs(out[0] - keys[0]).max() < 1e-9 * size
    assert np.abs(out[-1] - keys[1]).max() < 1e-9 * size
    bar = 1e-4 if closure else 1e-9
    for _ in range(3):
        rot, shift = random_rotation(rng), rng.normal(size=3) * size
        moved = core.blend_mesh(*(k @ rot.T + shift for k in keys), faces, times[1:3],
                                closure=closure)
        assert np.abs(moved - (out[1:3] @ rot.T + shift)).max() < bar * size
