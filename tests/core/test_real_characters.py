"""The mesh engine on real characters (tests/data/poses: Sumner-Popovic horse, elephant, lion,
face), at default settings, against the straight line of the same keys.

The straight line is the independent baseline: its figures come from the keys alone.
"""

import numpy as np
import pytest

from addon.core.frames import rigid_fit
from addon.core.mesh import MeshBlender
from addon.core.quality import QualityMeter
from tests.core.poses import POSE_PAIRS, load_pair

TIMES = (0.25, 0.5, 0.75)
#: Edge RMS the default in-between must stay under (the straight line's: horse 0.065-0.088,
#: elephant 0.053-0.074, lion 0.12-0.17); the face's bound is the straight line's own.
RMS_BOUND = {"horse": 0.03, "elephant": 0.015, "lion": 0.086}


@pytest.fixture(scope="module", params=POSE_PAIRS)
def pair(request):
    v0, v1, faces = load_pair(request.param)
    return request.param, v0, v1, faces, MeshBlender(v0, v1, faces), QualityMeter(v0, v1, faces)


def test_default_in_betweens_beat_the_straight_line(pair):
    name, v0, v1, faces, blender, meter = pair
    shapes = blender.at(np.array(TIMES))
    for t, x in zip(TIMES, shapes):
        got = meter.report(x, t)
        line = meter.report((1 - t) * v0 + t * v1, t)
        assert got["edge_rms"] <= RMS_BOUND.get(name, line["edge_rms"]), (name, t, got)
        assert got["edge_rms"] < 0.5 * line["edge_rms"], (name, t)
        assert got["edge_max"] <= line["edge_max"], (name, t, got["edge_max"], line["edge_max"])
        assert got["flipped"] <= line["flipped"], (name, t, got["flipped"], line["flipped"])


def test_keys_are_exact(pair):
    name, v0, v1, faces, blender, _ = pair
    size = float(np.linalg.norm(np.ptp(v0, axis=0)))
    out = blender.at(np.array([0.0, 1.0]))
    assert np.abs(out[0] - v0).max() < 1e-9 * size, name
    assert np.abs(out[1] - v1).max() < 1e-9 * size, name


@pytest.mark.parametrize("name", ["horse", "lion"])
def test_a_bake_equals_one_off_calls(name):
    """Frames of a bake (one call with many times, in any order) equal one-off calls."""
    v0, v1, faces = load_pair(name)
    several = MeshBlender(v0, v1, faces).at(np.array([0.75, 0.25]))
    fresh = MeshBlender(v0, v1, faces).at(0.25)
    assert np.array_equal(several[1], fresh)


@pytest.mark.parametrize("name", ["horse", "lion", "face"])
def test_default_is_the_converged_in_between(name):
    v0, v1, faces = load_pair(name)
    meter = QualityMeter(v0, v1, faces)
    default = meter.report(MeshBlender(v0, v1, faces).at(0.5), 0.5)
    converged = meter.report(MeshBlender(v0, v1, faces, closure_tol=1e-9).at(0.5), 0.5)
    assert default["edge_rms"] <= 1.05 * converged["edge_rms"]
    assert default["edge_max"] <= 1.10 * converged["edge_max"]


def test_the_horse_stays_where_the_keys_put_it():
    """The in-between faces the way the straight line does (a rigid fit onto it turns by
    less than 2 degrees), its anchor vertex on its straight line, whichever vertex is the
    anchor: no local triangle decides the orientation."""
    v0, v1, faces = load_pair("horse")
    line = 0.5 * (v0 + v1)
    size = float(np.linalg.norm(np.ptp(v0, axis=0)))
    anchors = (0, 5000)
    placed = [MeshBlender(v0, v1, faces, anchor_index=a).at(0.5) for a in anchors]
    for a, x in zip(anchors, placed):
        rot, _ = rigid_fit(x, line)
        angle = np.degrees(np.arccos(np.clip((np.trace(rot) - 1) / 2, -1, 1)))
        assert angle < 2.0, angle
        assert np.linalg.norm(x[a] - line[a]) < 1e-9 * size
    # the two placements differ by a translation only
    offset = placed[1] - placed[0]
    assert np.abs(offset - offset.mean(0)).max() < 1e-9 * size


def test_rigid_motion_of_the_keys_moves_the_in_between_alike():
    """Exactly (to rounding) for a converged solve; at default settings to within the solver's
    own error (the default in-between differs from the converged one by about 3e-3 of the
    size here, invisible in the quality figures; rounding takes PCG along another path)."""
    v0, v1, faces = load_pair("lion")
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.linalg.det(q))
    shift = rng.standard_normal(3)
    size = float(np.linalg.norm(np.ptp(v0, axis=0)))
    for tol, bound in ((1e-10, 1e-7), (None, 5e-3)):
        a = MeshBlender(v0, v1, faces, closure_tol=tol).at(0.4)
        b = MeshBlender(v0 @ q.T + shift, v1 @ q.T + shift, faces, closure_tol=tol).at(0.4)
        assert np.abs(b - (a @ q.T + shift)).max() < bound * size, tol
