"""The breadth-first graph code the mesh engines share (addon/core/graph.py), against a
textbook queue BFS and graphs whose answers are known by hand."""

import numpy as np
import pytest

from addon.core import graph, marching
from addon.core.topology import triangulate
from tests.core.graph_checks import queue_bfs_distances
from tests.shapes import cylinder_grid, quads_to_triangles


def _grid_with_fans(fan_degree, n_fans=3, seed=0):
    """A 30 x 30 quad grid's triangles plus ``n_fans`` new vertices, each joined to
    ``fan_degree + 1`` grid vertices by a fan of triangles, and two lone vertices."""
    rng = np.random.default_rng(seed)
    k = 30
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    a = (i[:-1, :-1] * (k + 1) + j[:-1, :-1]).ravel()
    tris, _ = triangulate(np.stack([a, a + 1, a + k + 2, a + k + 1], axis=1))
    n_grid = (k + 1) ** 2
    hubs = np.arange(n_grid, n_grid + n_fans)
    ring = [rng.choice(n_grid, fan_degree + 1, replace=False) for _ in hubs]
    fans = np.concatenate([np.c_[r[:-1], r[1:], np.full(fan_degree, h)] for h, r in zip(hubs, ring)])
    return np.concatenate([tris, fans]), n_grid + n_fans + 2, n_grid


@pytest.mark.parametrize("fan_degree", [5, 13, 40])
def test_bfs_with_wide_rows_equals_a_queue_bfs(fan_degree):
    """The neighbour table holds TABLE_MAX_DEGREE neighbours per row; wider rows (hubs)
    fetch the rest from the CSR. Distances must equal a plain BFS with and without it."""
    tris, n, n_grid = _grid_with_fans(fan_degree)
    lo, hi = marching._tri_edges(tris, n)
    indptr, indices = graph.csr_of_sorted_edges(lo, hi, n)
    table = graph.neighbour_table(indptr, indices, n)
    wide = np.diff(indptr) > graph.TABLE_MAX_DEGREE
    assert table is not None and (table.wide is not None) == wide.any() == (fan_degree > 12)
    for sources in ([0], [n_grid + 1], [3, 40, n_grid]):
        expected = queue_bfs_distances(np.r_[lo, hi], np.r_[hi, lo], n, sources)
        np.testing.assert_array_equal(graph.bfs_distances(indptr, indices, sources, n, table),
                                      expected)
        np.testing.assert_array_equal(graph.bfs_distances(indptr, indices, sources, n), expected)


def test_csr_of_sorted_edges_lists_each_rows_neighbours_ascending():
    tris, n, _ = _grid_with_fans(13)
    lo, hi = marching._tri_edges(tris, n)
    indptr, indices = graph.csr_of_sorted_edges(lo, hi, n)
    for row in range(n):  # a plain per-row scan of the edge list
        nbrs = np.sort(np.r_[hi[lo == row], lo[hi == row]])
        np.testing.assert_array_equal(indices[indptr[row]:indptr[row + 1]], nbrs)


def test_without_a_table_when_many_rows_are_wide():
    """A graph where most nodes exceed TABLE_MAX_DEGREE (a complete graph) gets no table;
    its distances still match the queue BFS."""
    n = 20
    rows, cols = np.nonzero(~np.eye(n, dtype=bool))
    indptr, indices = graph.csr_of_entries(rows, cols, n)
    assert graph.neighbour_table(indptr, indices, n) is None
    np.testing.assert_array_equal(graph.graph_distances(rows, cols, n, [4]),
                                  queue_bfs_distances(rows, cols, n, [4]))


@pytest.mark.parametrize("hub", [False, True])
def test_graph_distances_match_a_queue_bfs(hub):
    """On a mesh's vertex graph with repeated entries, an unreachable part and (``hub``) one
    node joined to every other, whose row is far wider than the table."""
    pts, quads = cylinder_grid(10, 12, 0.3, 3.0)
    tris = quads_to_triangles(quads)
    n = pts.shape[0] + 3  # three lone nodes, never reached
    a, b = tris[:, [0, 0, 1]].reshape(-1), tris[:, [1, 2, 2]].reshape(-1)
    rows, cols = np.r_[a, b], np.r_[b, a]
    if hub:
        others = np.arange(1, pts.shape[0])
        rows, cols = np.r_[rows, np.zeros_like(others), others], np.r_[cols, others,
                                                                       np.zeros_like(others)]
    indptr, indices = graph.csr_of_entries(rows, cols, n)
    table = graph.neighbour_table(indptr, indices, n)
    assert table is not None and (table.wide is not None) == hub
    for sources in ([0], [7, 7, 50], [pts.shape[0] - 1]):
        expected = queue_bfs_distances(rows, cols, n, sources)
        assert np.array_equal(graph.graph_distances(rows, cols, n, sources), expected)


def test_graph_centres_halve_the_depth_of_a_path():
    n = 11
    rows = np.r_[np.arange(n - 1), np.arange(1, n)]
    cols = np.r_[np.arange(1, n), np.arange(n - 1)]
    # two components: a path of 11 nodes and one of 5 nodes (15 .. 19), 11 .. 14 alone
    rows2, cols2 = rows[rows < 4] + 15, cols[rows < 4] + 15
    rows2 = np.r_[rows2, np.arange(16, 20)]
    cols2 = np.r_[cols2, np.arange(15, 19)]
    labels = np.r_[np.zeros(n, int), 1, 2, 3, 4, np.full(5, 5)]
    centres = graph.graph_centres(np.r_[rows, rows2], np.r_[cols, cols2], 20, labels, 6)
    assert centres.tolist() == [5, 11, 12, 13, 14, 17]


@pytest.mark.parametrize("all_parents", [False, True])
def test_bfs_tree_levels_are_the_queue_bfs_distances(all_parents):
    """Each level's children are the nodes at that hop distance, each parent one level up
    and joined to its child by the listed entry; with ``all_parents`` every such entry."""
    tris, n, n_grid = _grid_with_fans(13)
    lo, hi = marching._tri_edges(tris, n)
    rows, cols = np.r_[lo, hi], np.r_[hi, lo]
    sources = [5, n_grid]
    dist = queue_bfs_distances(rows, cols, n, sources)
    levels = graph.bfs_tree(rows, cols, n, sources, all_parents=all_parents)
    reached = set(sources)
    for depth, (child, parent, entry) in enumerate(levels, start=1):
        assert (dist[child] == depth).all() and (dist[parent] == depth - 1).all()
        assert (rows[entry] == parent).all() and (cols[entry] == child).all()
        expected = np.flatnonzero(dist == depth)
        if all_parents:  # every entry from the level above into the level
            into = (dist[cols] == depth) & (dist[rows] == depth - 1)
            assert sorted(entry.tolist()) == np.flatnonzero(into).tolist()
        else:
            assert sorted(child.tolist()) == expected.tolist()
        reached.update(child.tolist())
    assert reached == set(np.flatnonzero(dist >= 0).tolist())


def test_stable_order_is_the_stable_argsort():
    """``stable_order``: numpy's stable argsort and the sorted keys, ties in input order,
    on keys with many ties, keys in sorted runs, keys too large to pack (the fallback) and
    no keys."""
    rng = np.random.default_rng(5)
    cases = [rng.integers(0, 40, 5000),  # ties everywhere: an unstable sort would reorder
             np.sort(rng.integers(0, 10 ** 9, 3000)).reshape(3, -1)[:, ::-1].ravel(),
             rng.integers(0, 2 ** 62, 2000),  # no room for the positions: argsort itself
             np.zeros(0, dtype=np.int64), np.array([7])]
    for key in cases:
        order, sorted_key = graph.stable_order(key)
        expected = np.argsort(key, kind="stable")
        assert np.array_equal(order, expected)
        assert np.array_equal(sorted_key, key[expected])
