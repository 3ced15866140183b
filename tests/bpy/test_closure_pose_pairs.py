"""Closure correction on pose pairs Blender makes itself (armatures deforming meshes).

Ground truth of the in-between at t = 0.5: the same rig posed at half the angle. With closure
the in-between must be closer (after the best rigid alignment) to it than the straight-line
blend and than plain marching (closure=False), with RMS edge-length deviation below 5% and
no edge off by more than 50% (``quality_report``).
"""

import numpy as np
import posepairs
import pytest

from addon.core.frames import rigid_fit
from addon.core.mesh import MeshBlender
from addon.core.quality import quality_report


def aligned_rms(points, truth):
    """RMS distance to ``truth`` after the best rigid motion of ``points`` (Kabsch)."""
    rot, shift = rigid_fit(points, truth)
    return float(np.sqrt(np.mean(np.sum((points @ rot.T + shift - truth) ** 2, axis=1))))


@pytest.mark.parametrize("builder, angle", posepairs.POSE_PAIRS,
                         ids=[f"{b.__name__}-{a:g}" for b, a in posepairs.POSE_PAIRS])
def test_closure_beats_linear_and_marching(empty_scene, builder, angle):
    pair = builder(angle)
    assert pair.v0.shape == pair.v1.shape == pair.half.shape
    assert np.abs(pair.v1 - pair.v0).max() > 0.5  # the rig really moved the mesh
    closed = MeshBlender(pair.v0, pair.v1, pair.faces, closure=True).at(0.5)
    marched = MeshBlender(pair.v0, pair.v1, pair.faces, closure=False).at(0.5)
    linear = 0.5 * (pair.v0 + pair.v1)

    err = aligned_rms(closed, pair.half)
    err_marched = aligned_rms(marched, pair.half)
    err_linear = aligned_rms(linear, pair.half)
    assert err < err_linear, (pair.name, err, err_linear)
    assert err < err_marched, (pair.name, err, err_marched)

    report = quality_report(closed, pair.v0, pair.v1, pair.faces, 0.5)
    assert report["edge_rms"] < 0.05, (pair.name, report)
    assert report["edge_max"] < 0.5, (pair.name, report)
    assert report["flipped"] == 0, (pair.name, report)


def test_keys_of_a_rig_are_reproduced(empty_scene):
    pair = posepairs.elbow(270.0)
    blender = MeshBlender(pair.v0, pair.v1, pair.faces, closure=True, anchor="fit")
    ends = blender.at(np.array([0.0, 1.0]))
    size = np.abs(pair.v0).max()
    assert aligned_rms(ends[0], pair.v0) < 1e-9 * size
    assert aligned_rms(ends[1], pair.v1) < 1e-9 * size
