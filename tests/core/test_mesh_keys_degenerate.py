"""Meshes through K keys where a key has degenerate triangles (a key that is one straight
line, a sphere's collapsed poles): the in-between must still follow a rigid motion of the
keys, for every anchor mode and interpolation."""

import numpy as np
import pytest

from addon import core
from addon.core import surfaces
from addon.core.frames import matrix_from_quat, unit
from addon.core.keyframes import KeyTimeline
from addon.core.mesh_keys import dihedrals_where_defined
from addon.core.topology import triangle_adjacency
from tests.core.keys_checks import rigid

TIMES = np.array([0.1, 0.3, 0.45, 0.6, 0.85])


def strip_keys():
    """A wavy 10 x 1 strip, the strip bent through an arc, and the strip flattened onto one
    straight line (every triangle degenerate)."""
    u, v = np.meshgrid(np.linspace(0, 3, 11), np.linspace(0, 0.4, 2), indexing="ij")
    g = np.stack([u, v, 0.2 * np.sin(2 * u) * (1 + v)], axis=-1)
    strip, faces = surfaces.grid_mesh(g)
    strip = np.asarray(strip, dtype=np.float64)
    a = 0.5 * strip[:, 0]
    bent = np.c_[np.sin(a) / 0.5, strip[:, 1], (1 - np.cos(a)) / 0.5 + strip[:, 2]] + [0.1, 0.2, 0.3]
    line = np.c_[1.3 * strip[:, 0], np.zeros((len(strip), 2))] + [0.5, 0.0, 0.0]
    return strip, bent, line, np.asarray(faces)


def sphere_keys():
    """A sphere grid whose pole vertices coincide in key 0 only (its pole triangles are
    degenerate there), then two deformations of it that open the poles."""
    g = core.sample_surface("sphere", 5, 6)
    v0, faces = surfaces.grid_mesh(g)
    v0 = np.asarray(v0, dtype=np.float64)
    rng = np.random.default_rng(5)
    k1 = v0 * [1.3, 0.8, 1.0] + 0.05 * np.sin(3 * v0[:, [1, 2, 0]]) \
        + 0.03 * rng.normal(size=v0.shape)
    k2 = (k1 @ matrix_from_quat(unit(np.array([1.0, 0.3, 0.2, 0.1]))).T * [1.0, 1.0, 1.4]
          + 0.03 * rng.normal(size=v0.shape))
    return [v0, k1, k2], np.asarray(faces)


def rigid_error(keys, faces, **options):
    """Largest distance (over three rigid motions and TIMES), relative to the size, between
    the in-between of the moved keys and the in-between moved."""
    size = float(np.linalg.norm(np.ptp(np.concatenate(keys), axis=0)))
    out = core.blend_mesh_keys(keys, faces, TIMES, **options)
    worst = 0.0
    for seed in range(3):
        moved = core.blend_mesh_keys([rigid(k, seed) for k in keys], faces, TIMES, **options)
        expected = rigid(out.reshape(-1, 3), seed).reshape(out.shape)
        worst = max(worst, float(np.abs(moved - expected).max()) / size)
    return worst


@pytest.mark.parametrize("order", [(0, 1, 2), (2, 1, 0), (0, 2, 1)])
def test_smooth_turns_settle_the_fits_onto_a_line_key(order):
    """The whole-shape turn of "interpolate" (smooth) blends the shape's rigid fits onto the
    keys; a fit onto a line key is free to turn about the line and must be settled by the
    other keys' fits, not left to rounding (it moved the shape by up to a quarter of its
    size)."""
    strip, bent, line, faces = strip_keys()
    keys = [(strip, bent, line)[i] for i in order]
    assert rigid_error(keys, faces, interpolation="smooth", anchor="interpolate") < 1e-9


@pytest.mark.parametrize("interpolation", ["linear", "smooth"])
@pytest.mark.parametrize("anchor, order", [("source", (2, 1, 0)), ("target", (0, 1, 2))])
def test_source_and_target_on_a_line_key_are_placed_by_the_fit(interpolation, anchor, order):
    """"source" / "target" on a key that is one line: the anchor triangle has no frame
    there, so the placement falls back to the rigid fit onto that key (settled about the
    line by the keys' weighted blend), as for two keys, not a frame of rounding noise."""
    strip, bent, line, faces = strip_keys()
    keys = [(strip, bent, line)[i] for i in order]
    assert rigid_error(keys, faces, interpolation=interpolation, anchor=anchor) < 1e-9
    # the fallback places the in-between where the fit onto the key puts it: its centroid
    # on the key's, at every time
    key = keys[0 if anchor == "source" else -1]
    out = core.blend_mesh_keys(keys, faces, TIMES, interpolation=interpolation, anchor=anchor)
    assert np.abs(out.mean(axis=1) - key.mean(axis=0)).max() < 1e-9 * np.ptp(key).max()


@pytest.mark.parametrize("anchor", ["interpolate", "fit", "source", "target"])
def test_smooth_code_ignores_the_angles_a_key_does_not_define(anchor):
    """A smooth code weights the keys beyond the segment's two: the dihedral angles of key
    0's collapsed poles (pairs with a degenerate triangle, rounding noise) entered the code
    of the segment from key 1 to key 2 and moved the in-between by 3e-3 of the size under a
    rigid motion."""
    keys, faces = sphere_keys()
    assert rigid_error(keys, faces, interpolation="smooth", anchor=anchor) < 1e-9


def test_undefined_angles_come_from_the_nearest_key_that_defines_them():
    """``dihedrals_where_defined`` on a strip: the line key (no angle defined) takes every
    angle from the nearest key in time, the earlier one at a tie; keys that define every
    angle are returned as they are."""
    strip, bent, line, faces = strip_keys()
    tris = np.r_[faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]]
    pairs = triangle_adjacency(tris).pairs
    angles = np.arange(3 * len(pairs), dtype=np.float64).reshape(3, -1)
    timeline = KeyTimeline(3, [0.0, 0.2, 1.0])
    filled = dihedrals_where_defined(angles, [strip, line, bent], tris, pairs, timeline)
    assert np.array_equal(filled[[0, 2]], angles[[0, 2]])
    assert np.array_equal(filled[1], angles[0])  # key 0 at 0.2 from it, key 2 at 0.8
    even = dihedrals_where_defined(angles, [strip, line, bent], tris, pairs, KeyTimeline(3))
    assert np.array_equal(even[1], angles[0])  # a tie: the earlier key
    unchanged = dihedrals_where_defined(angles, [strip, bent, strip], tris, pairs, timeline)
    assert unchanged is angles


@pytest.mark.parametrize("anchor", ["source", "target"])
def test_a_grid_through_keys_placed_on_a_line_key(anchor):
    """A grid through three keys whose "source" / "target" key is one line: placed by the
    fit onto that key at every time (it raised rigid_fit's shape error for more than one
    time), settled about the line, so rigid motions of the keys move it along."""
    strip, bent, line, _ = strip_keys()
    grids = [k.reshape(11, 2, 3) for k in (strip, bent, line)]
    keys = grids[::-1] if anchor == "source" else grids
    size = float(np.linalg.norm(np.ptp(np.concatenate(keys).reshape(-1, 3), axis=0)))
    for interpolation in ("linear", "smooth"):
        out = core.blend_grid_keys(keys, TIMES, interpolation=interpolation, anchor=anchor)
        assert out.shape == (TIMES.size, 11, 2, 3)
        key = keys[0 if anchor == "source" else -1].reshape(-1, 3)
        # the fit onto the key puts the centroid on the key's
        centroids = out.reshape(TIMES.size, -1, 3).mean(axis=1)
        assert np.abs(centroids - key.mean(axis=0)).max() < 1e-9 * size
        for seed in range(2):
            moved = core.blend_grid_keys([rigid(k.reshape(-1, 3), seed).reshape(k.shape)
                                          for k in keys], TIMES, interpolation=interpolation,
                                         anchor=anchor)
            expected = rigid(out.reshape(-1, 3), seed).reshape(out.shape)
            assert np.abs(moved - expected).max() < 1e-7 * size, (interpolation, seed)
