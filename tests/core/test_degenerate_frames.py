"""Where a degenerate triangle gets its frame (``degenerate_frames``): the host is the nearest
good triangle across the dual graph, a set's frame is ``anchor.frame_from_nodes`` of the set
at its first point, and a component's frame turns with a rigid motion of its points."""

import numpy as np

from addon.core.anchor import frame_from_nodes
from addon.core.degenerate_frames import (
    component_frames,
    frames_without_host,
    host_triangles,
    labelled_frames,
)
from addon.core.frames import matrix_from_quat
from addon.core.tolerances import tol
from addon.core.topology import triangle_adjacency
from tests.core.graph_checks import queue_bfs_distances


def grid_triangles(n, offset=0):
    """Triangles (2 (n-1)^2, 3) of an n x n vertex grid, vertex indices from ``offset``."""
    idx = np.arange(n * n).reshape(n, n) + offset
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    return np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]


def grid_points(n, rng):
    u, v = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    return np.c_[u.ravel(), v.ravel(), 0.3 * rng.standard_normal(n * n)]


def test_a_bad_triangle_is_hosted_by_a_nearest_good_one_of_its_component():
    """Two grids: one with a few good triangles, one all bad (its triangles host
    themselves). Each host is good and no good triangle is nearer (a textbook queue BFS
    from each triangle)."""
    tris = np.r_[grid_triangles(7), grid_triangles(4, offset=49)]
    pairs = triangle_adjacency(tris).pairs
    n_tri = tris.shape[0]
    first = 2 * 6 * 6
    bad = np.ones(n_tri, dtype=bool)
    bad[[3, 40, 61]] = False
    host = host_triangles(bad, pairs)
    rows, cols = np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]]
    for k in range(n_tri):
        dist = queue_bfs_distances(rows, cols, n_tri, [k])
        if k >= first:  # the all-bad grid
            assert host[k] == k
            continue
        assert not bad[host[k]], k
        assert dist[host[k]] == dist[~bad].min(), k
    assert np.array_equal(host[~bad], np.flatnonzero(~bad))


def test_labelled_frames_are_frame_from_nodes_of_each_set_at_its_first_point():
    """All sets at once give each set's own frame: a generic set, one on a line, one whose
    first points coincide (to rounding), one at a single point (the world axes)."""
    rng = np.random.default_rng(4)
    generic = rng.standard_normal((5, 3))
    direction = np.array([0.3, -0.8, 0.5])
    on_line = np.array([1.0, 2.0, 3.0]) + np.outer([0.0, 1.0, -2.0, 0.5], direction)
    # its first points coincide but for rounding-sized noise (within tol.coincident)
    repeated = np.r_[[[0.5, 0.5, 0.5], [0.5, 0.5, 0.5 + 1e-15]], rng.standard_normal((3, 3))]
    one_point = np.tile([[2.0, -1.0, 0.0]], (3, 1))
    sets = [generic, on_line, repeated, one_point]
    points = np.concatenate(sets)
    label = np.repeat(np.arange(len(sets)), [len(s) for s in sets])
    # the sets interleaved, each in its own order (the coincident pair first in its set)
    key = rng.random(label.size)
    for j in range(len(sets)):
        key[label == j] = np.sort(key[label == j])
    mixed = np.argsort(key)
    mixed_points, mixed_label = points[mixed], label[mixed]
    frames = labelled_frames(mixed_points, mixed_label, len(sets))
    for j, own in enumerate(sets):
        assert np.array_equal(mixed_points[mixed_label == j], own)
        reach = np.linalg.norm(own - own[0], axis=1).max()
        expected, _ = frame_from_nodes(own[0], own, tol.coincident * reach)
        np.testing.assert_allclose(frames[j], expected, atol=1e-12)
    assert np.array_equal(frames[3], np.eye(3))


def test_a_component_without_a_good_triangle_takes_one_frame_that_turns_with_it():
    """frames_without_host: an orphan reached by a triangle good in this key takes that
    triangle's frame; a component with none shares one frame of its corners
    (``component_frames``), which turns with a rigid motion of the key."""
    rng = np.random.default_rng(5)
    points = np.r_[grid_points(4, rng), grid_points(3, rng)]
    tris = np.r_[grid_triangles(4), grid_triangles(3, offset=16)]
    pairs = triangle_adjacency(tris).pairs
    n_tri, first = tris.shape[0], 2 * 3 * 3
    # stand-ins, one of its own per triangle: not rotations, easy to spot
    own = np.eye(3) * np.arange(1.0, n_tri + 1)[:, None, None]
    orphan = np.ones(n_tri, dtype=bool)
    good = np.zeros(n_tri, dtype=bool)
    good[4] = True  # the first grid has one triangle good in this key
    out = frames_without_host(points, tris, pairs, orphan, good, own)
    assert np.array_equal(out[:first], np.broadcast_to(own[4], (first, 3, 3)))
    second = np.arange(first, n_tri)
    np.testing.assert_array_equal(out[second], component_frames(points, tris, pairs, second))
    assert np.all(out[second] == out[first])  # one frame for the whole component
    np.testing.assert_allclose(np.swapaxes(out[first], 0, 1) @ out[first], np.eye(3),
                               atol=1e-12)
    q = rng.standard_normal(4)
    turn = matrix_from_quat(q / np.linalg.norm(q))
    moved = frames_without_host(points @ turn.T + [3.0, -1.0, 2.0], tris, pairs, orphan,
                                good, own)
    np.testing.assert_allclose(moved[second], turn @ out[second], atol=1e-12)
