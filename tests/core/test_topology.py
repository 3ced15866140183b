"""Topology helpers: checked against brute-force Python computations on small meshes."""

import itertools

import numpy as np
import pytest

from addon.core import MeshKeysBlender, blend_mesh
from addon.core.errors import MorphError
from addon.core.straight_line import LinearBlender
from addon.core.topology import (
    as_faces,
    chain_order,
    check_same_topology,
    connected_components,
    face_centres,
    triangle_adjacency,
    triangulate,
    triangulate_with_centres,
    unique_edges,
)

MIXED = [[0, 1, 2], [1, 3, 4, 2], [3, 5, 6, 7, 4]]  # a triangle, a quad, a pentagon


def test_three_spellings_agree():
    flat = np.array([0, 1, 2, 1, 3, 4, 2, 3, 5, 6, 7, 4])
    sizes = np.array([3, 4, 5])
    for spelling in (MIXED, (flat, sizes), [tuple(f) for f in MIXED]):
        f, s = as_faces(spelling)
        assert f.tolist() == flat.tolist() and s.tolist() == sizes.tolist()
    f, s = as_faces(np.array([[0, 1, 2, 3], [3, 2, 4, 5]]))
    assert f.tolist() == [0, 1, 2, 3, 3, 2, 4, 5] and s.tolist() == [4, 4]


def test_flat_sizes_tuple_not_confused_with_two_faces():
    # Two triangles given as a tuple of two arrays: sizes would not add up, so a face list.
    f, s = as_faces((np.array([0, 1, 2]), np.array([2, 3, 0])))
    assert s.tolist() == [3, 3]


def test_fan_triangulation_brute_force():
    tris, tri_face = triangulate(MIXED)
    expected, owner = [], []
    for fi, face in enumerate(MIXED):
        for k in range(1, len(face) - 1):
            expected.append([face[0], face[k], face[k + 1]])
            owner.append(fi)
    assert tris.tolist() == expected
    assert tri_face.tolist() == owner


def test_triangulation_is_topology_only():
    # Same call, nothing about positions: a permutation of input order permutes output.
    t1, _ = triangulate(MIXED)
    t2, _ = triangulate(MIXED[::-1])
    assert sorted(map(tuple, t1)) == sorted(map(tuple, t2))


def test_unique_edges_brute_force():
    edges, inverse = unique_edges(MIXED, return_inverse=True)
    brute = set()
    corners = []
    for face in MIXED:
        for a, b in zip(face, face[1:] + face[:1]):
            brute.add((min(a, b), max(a, b)))
            corners.append((min(a, b), max(a, b)))
    assert [tuple(e) for e in edges] == sorted(brute)
    assert [tuple(edges[i]) for i in inverse] == corners


def test_triangle_adjacency_brute_force_with_nonmanifold_edge():
    # A fan of three triangles on edge (0, 1) (non-manifold) plus a normal neighbour.
    tris = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [2, 1, 5]])
    adj = triangle_adjacency(tris)
    brute_pairs = []
    for s, t in itertools.combinations(range(len(tris)), 2):
        shared = set(tris[s]) & set(tris[t])
        if len(shared) == 2:
            apex_s = (set(tris[s]) - shared).pop()
            apex_t = (set(tris[t]) - shared).pop()
            brute_pairs.append((s, t, tuple(sorted(shared)), apex_s, apex_t))
    got = [
        (int(p[0]), int(p[1]), tuple(adj.edges[e]), int(ap[0]), int(ap[1]))
        for p, e, ap in zip(adj.pairs, adj.pair_edge, adj.pair_apex)
    ]
    assert got == brute_pairs
    nm = [tuple(adj.edges[e]) for e in adj.nonmanifold_edges]
    assert nm == [(0, 1)]
    assert adj.edge_triangle_count[adj.nonmanifold_edges].tolist() == [3]
    boundary = {tuple(adj.edges[e]) for e in adj.boundary_edges}
    assert (1, 5) in boundary and (0, 1) not in boundary


def test_connected_components_against_bfs():
    rng = np.random.default_rng(3)
    n = 300
    # Random sparse triangles: many components, some isolated vertices.
    tris = rng.integers(0, n, size=(120, 3))
    tris = tris[(tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])]
    k, labels = connected_components(n, tris)
    # Brute force: BFS over an adjacency dict.
    nbrs = {v: set() for v in range(n)}
    for a, b, c in tris:
        for u, v in ((a, b), (b, c), (a, c)):
            nbrs[u].add(v)
            nbrs[v].add(u)
    seen, comps = set(), []
    for v in range(n):
        if v in seen:
            continue
        stack, comp = [v], set()
        while stack:
            x = stack.pop()
            if x in comp:
                continue
            comp.add(x)
            stack.extend(nbrs[x] - comp)
        seen |= comp
        comps.append(comp)
    assert k == len(comps)
    for ci, comp in enumerate(comps):  # comps are found in order of lowest vertex
        assert set(np.flatnonzero(labels == ci).tolist()) == comp


def test_connected_components_long_chain_is_one():
    n = 5000
    perm = np.random.default_rng(0).permutation(n)
    edges = np.stack([perm[:-1], perm[1:]], axis=1)  # one long path in scrambled order
    k, labels = connected_components(n, edges)
    assert k == 1 and np.all(labels == 0)


@pytest.mark.parametrize(
    "faces, n, message",
    [
        ([[0, 1]], 3, "face 0 has 2 vertices"),
        ([[0, 1, 2], [2, 1, 2]], 3, "face 1 uses vertex 2 more than once"),
        ([[0, 1, 2, 3], [4, 5, 6, 4]], 7, "face 1 uses vertex 4 more than once"),
        ([[0, 1, 2, 3, 4], [5, 6, 7, 6, 8]], 9, "face 1 uses vertex 6 more than once"),
        ([[0, 1, 2, 3, 4, 5], [6, 7, 8, 6]], 9, "face 1 uses vertex 6 more than once"),
        ([[0, 1, 2], [2, 3, 9]], 4, "face 1 uses vertex 9, but the mesh has only 4 vertices"),
        ([[0, -1, 2]], 4, "face 0 uses negative vertex index -1"),
        (np.array([0, 1, 2]), 4, "shape (F, k)"),
    ],
)
def test_validation_messages_name_the_culprit(faces, n, message):
    with pytest.raises(MorphError, match=message.replace("(", r"\(").replace(")", r"\)")):
        triangulate(faces, n)


def test_check_same_topology():
    check_same_topology(MIXED, [list(f) for f in MIXED])
    with pytest.raises(MorphError, match="numbers of faces"):
        check_same_topology(MIXED, MIXED[:2])
    with pytest.raises(MorphError, match="face 1 has 4 vertices in the first key and 3"):
        check_same_topology(MIXED, [[0, 1, 2], [1, 3, 4], [3, 5, 6, 7, 4]])
    with pytest.raises(MorphError, match="face 2 uses different vertices"):
        check_same_topology(MIXED, [[0, 1, 2], [1, 3, 4, 2], [3, 5, 6, 4, 7]])


def test_no_faces_at_all():
    tris, tri_face = triangulate([])
    assert tris.shape == (0, 3) and tri_face.shape == (0,)
    assert unique_edges([]).shape == (0, 2)
    assert triangle_adjacency(tris).pairs.shape == (0, 2)
    k, labels = connected_components(3, tris)
    assert k == 3 and labels.tolist() == [0, 1, 2]


def test_blender_int32_loop_arrays():
    # mesh.loops.foreach_get("vertex_index") / polygons "loop_total" into int32 buffers
    flat = np.array([0, 1, 2, 1, 3, 4, 2], dtype=np.int32)
    sizes = np.array([3, 4], dtype=np.int32)
    tris, tri_face = triangulate((flat, sizes), 5)
    assert tris.tolist() == [[0, 1, 2], [1, 3, 4], [1, 4, 2]] and tri_face.tolist() == [0, 1, 1]


def test_centre_triangulation_brute_force():
    # a triangle, a quad, a pentagon and a hexagon, with Blender's flat loop spelling
    faces = [[0, 1, 2], [2, 1, 3, 4], [4, 3, 5, 6, 7], [7, 6, 8, 9, 10, 11]]
    tris, centre_faces = triangulate_with_centres(faces, 12)
    assert centre_faces.tolist() == [2, 3]
    expected = {(0, 1, 2), (2, 1, 3), (2, 3, 4)}  # small faces: the fan
    for j, face in enumerate(faces[2:]):  # big faces: every edge with the face's centre
        k = len(face)
        expected |= {(face[i], face[(i + 1) % k], 12 + j) for i in range(k)}
    assert {tuple(t) for t in tris.tolist()} == expected
    assert len(tris) == len(expected)


def test_face_centres_are_corner_means():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(12, 3))
    faces = [[0, 1, 2], [4, 3, 5, 6, 7], [7, 6, 8, 9, 10, 11]]
    centres = face_centres(points, faces, np.array([1, 2]))
    np.testing.assert_allclose(centres[0], points[[4, 3, 5, 6, 7]].mean(0), atol=1e-15)
    np.testing.assert_allclose(centres[1], points[[7, 6, 8, 9, 10, 11]].mean(0), atol=1e-15)


def test_a_tuple_of_two_faces_read_as_flat_and_sizes_says_so():
    """(array([0, 1, 2]), array([2, 1, 0])) is two triangles to a reader, but its sizes add
    up to the flat length, so it reads as (flat, sizes): the error names that spelling."""
    from addon.core.topology import as_faces

    two = (np.array([0, 1, 2]), np.array([2, 1, 0]))
    with pytest.raises(MorphError, match=r"read as \(flat vertex indices, face sizes\)"):
        as_faces(two, 3)
    flat, sizes = as_faces([two[0], np.array([0, 2, 3])], 4)  # a list means faces
    assert sizes.tolist() == [3, 3]


def test_flat_and_sizes_that_do_not_add_up_are_named_as_that_spelling():
    """(flat, sizes) whose sizes do not add up to the flat length reads as a tuple of two
    faces; where that fails (here: a "face" [3, 3]), the error says how it was read and
    what the (flat, sizes) spelling needs, not only that face 1 has 2 vertices."""
    from addon.core.topology import as_faces

    said = r"read as a tuple of two faces: face 1 has 2 vertices.*add up to 6, not the flat length 4"
    with pytest.raises(MorphError, match=said):
        as_faces((np.array([0, 1, 2, 3]), np.array([3, 3])), 4)


@pytest.mark.parametrize("closed", [True, False])
def test_chain_order_walks_a_shuffled_ring_or_chain(closed):
    """A ring or chain of edges numbered at random and listed in random directions: the order
    walks along the edges (consecutive vertices share an edge) through every vertex once."""
    rng = np.random.default_rng(7)
    n = 40
    for _ in range(5):
        perm = rng.permutation(n)
        path = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])[: n if closed else n - 1]
        edges = perm[path][rng.permutation(len(path))]
        edges = np.where(rng.random((len(edges), 1)) < 0.5, edges, edges[:, ::-1])
        order, is_closed = chain_order(n, edges, "shuffled")
        assert is_closed == closed and sorted(order.tolist()) == list(range(n))
        walked = {frozenset(e) for e in zip(order[:-1].tolist(), order[1:].tolist())}
        if closed:
            walked.add(frozenset((int(order[-1]), int(order[0]))))
        assert walked == {frozenset(e) for e in edges.tolist()}
        if not closed:  # a chain starts at one of its two ends
            assert np.sum(edges == order[0]) == 1


def test_chain_order_refuses_what_is_not_one_chain_and_names_the_object():
    two_rings = np.array([[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3]])
    with pytest.raises(MorphError, match="'two'.*more than one ring"):
        chain_order(6, two_rings[[0, 3, 1, 4, 2, 5]][:, ::-1], "two")
    branch = np.array([[0, 1], [1, 2], [1, 3]])
    with pytest.raises(MorphError, match="'star'.*branch: vertex 1 joins 3 edges"):
        chain_order(4, branch, "star")
    # several chains, a loose vertex, no edges at all: each named, with what is supported
    for edges, n, what in (([[0, 1], [1, 2], [3, 4], [4, 5]], 6, "2 separate pieces"),
                           ([[0, 1], [1, 2], [2, 3]], 5, "one of them a loose vertex"),
                           (np.zeros((0, 2), int), 3, "no edges either")):
        with pytest.raises(MorphError, match=f"'wires' has no faces, and .*{what}.*one chain "
                                             "or one ring through every vertex"):
            chain_order(n, edges, "wires")
    # one edge is a chain (two vertices), numbered either way
    assert chain_order(2, [[1, 0]], "edge")[1] is False


def test_linear_blender_is_the_straight_line_with_the_timing():
    v0, v1 = np.zeros((3, 3)), np.arange(9.0).reshape(3, 3)
    blender = LinearBlender(v0, v1, lambda t: t * t)
    np.testing.assert_allclose(blender.at(0.5), 0.25 * v1)
    np.testing.assert_array_equal(blender.at(0.0), v0)
    np.testing.assert_array_equal(blender.at(1.0), v1)


@pytest.mark.parametrize("faces", [[], np.zeros((0, 3), int)])
def test_a_mesh_without_faces_is_refused_naming_faces_and_what_is_supported(faces):
    """Through K keys and as a pair (it used to blame the anchor vertex for being in no
    face); the straight line needs no faces."""
    rng = np.random.default_rng(3)
    keys = [rng.normal(size=(6, 3)) for _ in range(3)]
    match = "faces: the mesh has no faces; .*one chain or one ring"
    with pytest.raises(MorphError, match=match):
        MeshKeysBlender(keys, faces)
    with pytest.raises(MorphError, match=match):
        blend_mesh(keys[0], keys[1], faces, 0.5)
    line = blend_mesh(keys[0], keys[1], faces, 0.25, method="linear")
    assert np.abs(line - (0.75 * keys[0] + 0.25 * keys[1])).max() < 1e-15
