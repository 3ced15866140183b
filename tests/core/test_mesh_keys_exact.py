"""At a key the in-between is the key itself, without a solve: the same as the full solve.

``MeshBlender`` at f = 0 and 1 and ``MeshKeysBlender`` at its keys' times return the key
(its code is the key's own) instead of solving. Here the full solve is run instead (the
shortcut switched off) and both are compared, placed by every anchor mode, on meshes with
what could make a solve at a key differ from the key: welded seams, several components, a
degenerate triangle, an n-gon's centre vertex, a real character.
"""

import numpy as np
import pytest

from addon.core import mesh
from addon.core.mesh import MeshBlender
from addon.core.mesh_keys import MeshKeysBlender
from tests.core.poses import load_pair
from tests.shapes import cylinder_grid

ANCHORS = ("interpolate", "source", "target", "fit")


def bent(v, angle_deg, height):
    """The tube's upper half bent about the x axis by up to ``angle_deg`` (smooth weights)."""
    w = 1.0 / (1.0 + np.exp(-(v[:, 2] - height / 2) / (height / 12)))
    th = np.radians(angle_deg) * w
    y, zc = v[:, 1], v[:, 2] - height / 2
    return np.c_[v[:, 0], np.cos(th) * y - np.sin(th) * zc,
                 np.sin(th) * y + np.cos(th) * zc + height / 2]


def awkward_keys(angles):
    """Keys of a mesh with two components (a bent tube and a small box-like tube beside it),
    a seam of duplicated vertices (welded), a triangle collapsed in every other key, and
    pentagons at the small tube's ends (centre vertices); faces as a list."""
    height = 2.0
    tube, quads = cylinder_grid(12, 10, 0.3, height)
    # a seam: the first column duplicated, the last quads using the copies
    n_tube = tube.shape[0]
    copies = np.arange(0, n_tube, 12)
    tube = np.r_[tube, tube[copies]]
    quads = quads.copy()
    last = quads[:, 1] % 12 == 0
    remap = dict(zip(copies.tolist(), range(n_tube, n_tube + copies.size)))
    quads[last, 1] = [remap[i] for i in quads[last, 1]]
    quads[last, 2] = [remap[i] for i in quads[last, 2]]
    small, small_quads = cylinder_grid(5, 3, 0.1, 0.4)
    offset = tube.shape[0]
    small = small + [1.0, 0.0, 0.0]
    faces = [list(q) for q in quads] + [list(q + offset) for q in small_quads]
    faces += [list(range(offset, offset + 5))[::-1], list(range(offset + 10, offset + 15))]
    keys = []
    for j, angle in enumerate(angles):
        key = np.r_[bent(tube, angle, height), small @ _turn_z(angle / 3).T]
        if j % 2:  # a degenerate triangle: one corner on its opposite edge
            a, b, c = quads[40, 0], quads[40, 1], quads[40, 2]
            key[b] = 0.5 * (key[a] + key[c])
        keys.append(key)
    return keys, faces


def _turn_z(angle_deg):
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def size(keys):
    return max(float(np.linalg.norm(np.ptp(k, axis=0))) for k in keys)


@pytest.fixture
def full_solves(monkeypatch):
    """Switch the shortcut off: every time solves."""
    def switch_off():
        monkeypatch.setattr(mesh, "key_of_blend", lambda f: None)
        monkeypatch.setattr(MeshKeysBlender, "_key_of_weights", staticmethod(lambda w: None))
    return switch_off


@pytest.mark.parametrize("anchor", ANCHORS)
def test_two_keys_at_the_keys_are_the_full_solve(anchor, full_solves):
    keys, faces = awkward_keys([0.0, 150.0])
    quick = MeshBlender(keys[0], keys[1], faces, anchor=anchor).at(np.array([0.0, 1.0]))
    full_solves()
    solver = MeshBlender(keys[0], keys[1], faces, anchor=anchor)
    full = solver.at(np.array([0.0, 1.0]))
    assert solver.welded  # the seam is in play
    tolerance = 1e-9 * size(keys)
    assert np.abs(quick - full).max() <= tolerance
    # and both are the keys where the anchor mode keeps a key in place
    if anchor in ("interpolate", "fit"):
        assert np.abs(quick[0] - keys[0]).max() <= tolerance
        assert np.abs(quick[1] - keys[1]).max() <= tolerance


def test_the_horse_at_its_keys_is_the_full_solve(full_solves):
    v0, v1, faces = load_pair("horse")
    quick_blender = MeshBlender(v0, v1, faces)
    quick = quick_blender.at(np.array([0.0, 1.0]))
    assert quick_blender.last_report["key"] == 1
    full_solves()
    solver = MeshBlender(v0, v1, faces)
    full = solver.at(np.array([0.0, 1.0]))
    assert "key" not in solver.last_report  # solved
    assert np.abs(quick - full).max() <= 1e-9 * size([v0, v1])


@pytest.mark.parametrize("interpolation, cyclic, anchor", [
    ("smooth", False, "interpolate"), ("linear", False, "interpolate"),
    ("bspline", False, "interpolate"), ("smooth", True, "interpolate"),
    ("smooth", False, "fit"), ("smooth", False, "source"), ("linear", True, "target")])
def test_k_keys_at_their_times_are_the_full_solve(interpolation, cyclic, anchor, full_solves):
    keys, faces = awkward_keys([0.0, 60.0, 130.0, 200.0])
    times = np.array([0.0, 0.2, 0.7, 1.0]) if not cyclic else np.array([0.0, 0.2, 0.7, 0.9])
    at = np.r_[times, 1.0] if cyclic else times
    options = dict(times=times, interpolation=interpolation, cyclic=cyclic, anchor=anchor)
    quick_blender = MeshKeysBlender(keys, faces, **options)
    quick = quick_blender.at(at)
    keyed = [entry.get("key") for entry in quick_blender.report["times"]]
    full_solves()
    full = MeshKeysBlender(keys, faces, **options).at(at)
    tolerance = 1e-9 * size(keys)
    assert np.abs(quick - full).max() <= tolerance
    if interpolation != "bspline":  # an approximating spline does not pass through its keys
        assert all(k is not None for k in keyed)
        if anchor in ("interpolate", "fit"):
            expected = [keys[k % len(keys)] for k in range(at.size)]
            assert np.abs(quick - np.stack(expected)).max() <= tolerance
