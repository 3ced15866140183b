"""What the closure measures of a shape's triangles (``mesh_measures``): the edge vectors
rebuilt from the side lengths are the triangle's, and the measured ones in its own frame are
those rebuilt ones; pair rotations carry one triangle's frame onto its neighbour's."""

import numpy as np

from addon.core.marching import triangle_quality
from addon.core.mesh_measures import (
    in_frame_edges,
    local_edges_from_lengths,
    measure_key,
    pair_rotations,
    side_lengths,
    triangle_frames,
)


def test_local_edges_rebuild_the_triangle():
    rng = np.random.default_rng(0)
    p = rng.standard_normal((30, 3))
    tris = np.arange(30).reshape(10, 3)
    local = local_edges_from_lengths(side_lengths(p, tris))
    # same side lengths, and the rebuilt triangle is congruent (Gram matrices agree)
    e1, e2 = p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]]
    assert np.allclose(np.sum(local[:, 0] * local[:, 1], 1), np.sum(e1 * e2, 1))
    assert np.allclose(np.linalg.norm(local[:, 1], axis=1), np.linalg.norm(e2, axis=1))
    assert np.all(local[:, 1, 1] >= 0)


def test_edges_measured_in_the_own_frame_are_those_rebuilt_from_the_side_lengths():
    """In a triangle's frame (X along p1 - p0, Z its normal) its edges are (a, 0, 0) and
    (x, y, 0) with y >= 0: what the side lengths give. And F_l = F_k (F_k^T F_l) for any pair
    of triangles, the frames being rotations."""
    rng = np.random.default_rng(1)
    p = rng.standard_normal((60, 3))
    tris = np.arange(60).reshape(20, 3)
    frames = triangle_frames(p, tris)
    assert np.allclose(np.swapaxes(frames, 1, 2) @ frames, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(frames), 1.0)
    measured = in_frame_edges(p, tris, frames)
    assert np.allclose(measured, local_edges_from_lengths(side_lengths(p, tris)), atol=1e-12)
    pairs = rng.integers(0, 20, (15, 2))
    rel = pair_rotations(frames, pairs)
    assert np.allclose(frames[pairs[:, 0]] @ rel, frames[pairs[:, 1]], atol=1e-12)


def test_a_key_measured_at_once_is_each_measure_taken_alone():
    """measure_key gathers the corners once for all its measures: the side lengths, frames
    and qualities are those measured alone, to the bit; the in-frame edges are
    ``in_frame_edges``' to rounding, and the length fix brings the edges rebuilt from the
    side lengths back to them, to its float32 rounding (a sliver and a collapsed triangle
    among generic ones)."""
    rng = np.random.default_rng(2)
    p = rng.standard_normal((40, 3))
    tris = rng.permutation(40)[:39].reshape(13, 3)
    p[tris[3, 2]] = 0.5 * (p[tris[3, 0]] + p[tris[3, 1]]) + 1e-9  # a sliver
    p[tris[7, 1]] = p[tris[7, 0]]  # two corners coincide
    dihedrals = rng.standard_normal(5)
    m = measure_key(p, tris, dihedrals=dihedrals)
    frames, valid = triangle_frames(p, tris, return_valid=True)
    assert np.array_equal(m.lengths, side_lengths(p, tris))
    assert np.array_equal(m.frames, frames) and np.array_equal(m.valid, valid)
    assert np.array_equal(m.quality, triangle_quality(p, tris))
    assert not m.valid[7]
    np.testing.assert_allclose(m.local, in_frame_edges(p, tris, frames), rtol=0, atol=1e-14)
    assert m.length_fix.dtype == np.float32
    rebuilt = local_edges_from_lengths(m.lengths) + m.length_fix
    scale = np.abs(m.local - local_edges_from_lengths(m.lengths)).max()
    assert scale > 0  # the sliver's rebuilt edges do miss something
    np.testing.assert_allclose(rebuilt, m.local, rtol=0, atol=1e-6 * scale + 1e-15)
    assert m.dihedrals is dihedrals
