"""Mesh topology: faces to triangles, edges, triangle adjacency, connected components.

Topology only (but ``coincident_vertices``, which finds the vertices both keys put at one
point): nothing else here looks at vertex positions, so both keys of a morph (same
faces, different shapes) get the same triangles, edges and adjacency. Everything is
vectorized (sorting and grouping), with no Python loop over vertices or faces.

Faces come in three spellings, all accepted by :func:`as_faces`:

* a sequence of vertex-index sequences (triangles, quads and n-gons mixed);
* an ``(F, k)`` integer array (all faces of size ``k``);
* a ``(flat, sizes)`` tuple of two 1-D integer numpy arrays: the faces' vertex indices one
  after another and the size of each face, as Blender gives them
  (``mesh.loops.foreach_get("vertex_index")`` and ``mesh.polygons.foreach_get("loop_total")``).
"""

from dataclasses import dataclass

import numpy as np

from .errors import MorphError
from .graph import stable_order
from .tolerances import tol

__all__ = [
    "as_faces",
    "triangulate",
    "unique_edges",
    "face_edges",
    "TriangleAdjacency",
    "triangle_adjacency",
    "connected_components",
    "check_same_topology",
    "coincident_vertices",
]


def _two_index_arrays(faces):
    """True if ``faces`` is a tuple of two 1-D integer numpy arrays: the ``(flat, sizes)``
    spelling, or two faces."""
    if not (isinstance(faces, tuple) and len(faces) == 2):
        return False
    flat, sizes = faces
    if not (isinstance(flat, np.ndarray) and isinstance(sizes, np.ndarray)):
        return False
    if flat.ndim != 1 or sizes.ndim != 1:
        return False
    return flat.dtype.kind in "iu" and sizes.dtype.kind in "iu"


def _is_flat_sizes(faces):
    """True if ``faces`` is the ``(flat, sizes)`` spelling: two 1-D integer numpy arrays
    whose sizes add up to the length of the flat array."""
    if not _two_index_arrays(faces):
        return False
    flat, sizes = faces
    return int(sizes.sum()) == flat.shape[0] if sizes.size else flat.size == 0


def as_faces(faces, n_vertices=None):
    """Normalise faces to ``(flat, sizes)`` int64 arrays and validate them.

    Parameters
    ----------
    faces : sequence of sequences, (F, k) int array, or (flat, sizes) tuple of 1-D arrays
        See the module docstring.
    n_vertices : int, optional
        When given, every index must lie in ``0 .. n_vertices - 1``.

    Returns
    -------
    flat : (L,) int64
        Vertex indices of all faces, face after face.
    sizes : (F,) int64
        Number of vertices of each face (>= 3).

    Raises
    ------
    MorphError
        If a face has fewer than 3 vertices, repeats a vertex, or uses an index out of range
        (the message names the face and the vertex).
    """
    if _is_flat_sizes(faces):
        flat = np.asarray(faces[0], dtype=np.int64).copy()
        sizes = np.asarray(faces[1], dtype=np.int64).copy()
        try:
            _validate(flat, sizes, n_vertices)
        except MorphError as err:  # a tuple of two faces reads like (flat, sizes)
            raise MorphError(
                f"faces were read as (flat vertex indices, face sizes), Blender's loop "
                f"spelling: {err}. For a list of faces pass a list, not a tuple of two "
                f"arrays") from None
        return flat, sizes
    elif isinstance(faces, np.ndarray):
        if faces.ndim != 2:
            raise MorphError(f"faces array must have shape (F, k), got {faces.shape}")
        if faces.size and faces.dtype.kind not in "iu":
            if not np.all(np.equal(np.mod(faces, 1), 0)):
                raise MorphError("faces array must hold integer vertex indices")
        flat = faces.astype(np.int64).reshape(-1)
        sizes = np.full(faces.shape[0], faces.shape[1], dtype=np.int64)
    else:
        try:
            face_list = [np.asarray(f, dtype=np.int64).reshape(-1) for f in faces]
        except (TypeError, ValueError) as err:
            raise MorphError(f"faces must be sequences of integer vertex indices ({err})") from None
        sizes = np.array([f.size for f in face_list], dtype=np.int64)
        flat = np.concatenate(face_list) if face_list else np.zeros(0, dtype=np.int64)
        if _two_index_arrays(faces):  # (flat, sizes) whose sizes do not add up?
            try:
                _validate(flat, sizes, n_vertices)
            except MorphError as err:
                raise MorphError(
                    f"faces were read as a tuple of two faces: {err}. For Blender's loop "
                    f"spelling (flat vertex indices, face sizes) the sizes must add up to the "
                    f"flat length: they add up to {int(faces[1].sum())}, not the flat length "
                    f"{faces[0].size}") from None
            return flat, sizes
    _validate(flat, sizes, n_vertices)
    return flat, sizes


def _face_ids(sizes):
    """Face index of every corner of the flat array."""
    return np.repeat(np.arange(sizes.size, dtype=np.int64), sizes)


def _validate(flat, sizes, n_vertices):
    small = np.flatnonzero(sizes < 3)
    if small.size:
        f = int(small[0])
        raise MorphError(f"face {f} has {int(sizes[f])} vertices; a face needs at least 3")
    if flat.size == 0:
        return
    def face_of_corner(c):
        return int(np.searchsorted(np.cumsum(sizes), c, side="right"))

    if flat.min() < 0:
        c = int(np.flatnonzero(flat < 0)[0])
        raise MorphError(f"face {face_of_corner(c)} uses negative vertex index {int(flat[c])}")
    if n_vertices is not None and flat.max() >= n_vertices:
        c = int(np.flatnonzero(flat >= n_vertices)[0])
        raise MorphError(
            f"face {face_of_corner(c)} uses vertex {int(flat[c])}, but the mesh has only "
            f"{n_vertices} vertices"
        )
    # A vertex repeated inside one face: sort each face's corners, look at neighbours (one
    # row sort when all faces have the same size, the common case; else one global sort).
    if np.all(sizes == sizes[0]):
        k = int(sizes[0])
        rows = flat.reshape(-1, k)
        if k <= 4:  # triangles, quads: compare the corner pairs (cheaper than a row sort)
            dup = np.zeros(rows.shape[0], dtype=bool)
            for i in range(k):
                for j in range(i + 1, k):
                    dup |= rows[:, i] == rows[:, j]
            dup = np.flatnonzero(dup)
        else:
            dup = np.flatnonzero(np.any(np.diff(np.sort(rows, axis=1), axis=1) == 0, axis=1))
        if dup.size:
            f = int(dup[0])
            corners, counts = np.unique(rows[f], return_counts=True)
            raise MorphError(f"face {f} uses vertex {int(corners[counts > 1][0])} more than once")
        return
    span = int(flat.max()) + 1
    key = np.sort(_face_ids(sizes) * span + flat)
    same = np.flatnonzero(key[1:] == key[:-1])
    if same.size:
        k = int(key[same[0]])
        raise MorphError(f"face {k // span} uses vertex {k % span} more than once")


def triangulate(faces, n_vertices=None):
    """Fan-triangulate faces: ``(v0, v1, ..., vk-1)`` gives ``(v0, vi, vi+1)``, i = 1..k-2.

    The fan depends on topology only, so two keys with the same faces triangulate the same.

    Returns
    -------
    tris : (T, 3) int64
        Triangles, face after face.
    tri_face : (T,) int64
        The original face of each triangle.
    """
    return _fan(*as_faces(faces, n_vertices))


def _fan(flat, sizes):
    """``triangulate`` of validated ``(flat, sizes)`` faces."""
    if sizes.size == 0:
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    k = int(sizes[0])
    if np.all(sizes == k):  # one face size (all triangles, all quads): columns of the rows
        rows = flat.reshape(-1, k)
        corners = np.array([[0, i, i + 1] for i in range(1, k - 1)]).reshape(-1)
        tris = rows.take(corners, axis=1).reshape(-1, 3)  # C order (fancy indexing is not)
        return tris, np.repeat(np.arange(rows.shape[0], dtype=np.int64), k - 2)
    n_tri = sizes - 2
    tri_face = np.repeat(np.arange(sizes.size, dtype=np.int64), n_tri)
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.int64)
    # Position of each triangle inside its face's fan: 1 .. k-2.
    first_tri = np.concatenate(([0], np.cumsum(n_tri)[:-1])).astype(np.int64)
    fan = np.arange(tri_face.size, dtype=np.int64) - np.repeat(first_tri, n_tri) + 1
    base = starts[tri_face]
    tris = np.stack([flat[base], flat[base + fan], flat[base + fan + 1]], axis=1)
    return tris, tri_face


#: Faces with more corners than this get a centre vertex for the intrinsic set (see
#: ``triangulate_with_centres``). Quads split into two triangles are fine.
CENTRE_MIN_CORNERS = 5


def triangulate_with_centres(faces, n_vertices, min_corners=CENTRE_MIN_CORNERS):
    """Triangulate for the intrinsic set: small faces by fan, n-gons around a centre vertex.

    A fan from one corner of an n-gon is a spray of slivers (a 12-gon's first triangle has a
    15-degree corner); when the key deforms the n-gon, a sliver's frame turns erratically and
    the intrinsic blend explodes (a 12-sided cylinder bent by 120 degrees: edges 20x their
    length). A centre vertex per n-gon (the mean of its corners in each key, as Blender's
    "Triangle Fan" caps have) gives well-shaped triangles. The centres are extra vertices
    ``n_vertices, n_vertices + 1, ...``, one per face with at least ``min_corners`` corners;
    the caller places them with ``face_centres`` and drops them from the result.

    Returns
    -------
    tris : (T, 3) int64
        Fan triangles of the small faces, then the centre fans, face after face.
    centre_faces : (C,) int64
        The faces that got a centre vertex; centre ``n_vertices + j`` belongs to face
        ``centre_faces[j]``.
    """
    flat, sizes = as_faces(faces, n_vertices)
    big = sizes >= min_corners
    if not big.any():
        return _fan(flat, sizes)[0], np.zeros(0, dtype=np.int64)
    face_of = _face_ids(sizes)
    small_corner = ~big[face_of]
    small_tris = _fan(flat[small_corner], sizes[~big])[0]
    centre_faces = np.flatnonzero(big)
    # Corner c of a big face and the next corner around it, with the face's centre.
    corner_edges, edge_face = face_edges((flat, sizes), n_vertices)
    keep = big[edge_face]
    centre_of_face = np.full(sizes.size, -1, dtype=np.int64)
    centre_of_face[centre_faces] = n_vertices + np.arange(centre_faces.size)
    ring = corner_edges[keep]
    centre_tris = np.column_stack([ring, centre_of_face[edge_face[keep]]])
    return np.concatenate([small_tris, centre_tris]), centre_faces


def face_centres(points, faces, centre_faces):
    """Mean of the corners of each face in ``centre_faces``: (C, 3) (see
    ``triangulate_with_centres``)."""
    flat, sizes = as_faces(faces, points.shape[0])
    face_of = _face_ids(sizes)
    picked = np.isin(face_of, centre_faces)
    index = np.searchsorted(centre_faces, face_of[picked])
    sums = np.zeros((centre_faces.size, points.shape[1]))
    np.add.at(sums, index, points[flat[picked]])
    return sums / sizes[centre_faces][:, None]


def face_edges(faces, n_vertices=None):
    """Every edge of every face, in face order: ``(L, 2)`` int64 (one row per corner: the
    edge from that corner to the next one around its face)."""
    flat, sizes = as_faces(faces, n_vertices)
    if sizes.size == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64)
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.int64)
    face_of = _face_ids(sizes)
    corner = np.arange(flat.size, dtype=np.int64)
    nxt = corner + 1
    last = starts + sizes - 1
    nxt[last] = starts  # close each face's cycle
    return np.stack([flat[corner], flat[nxt]], axis=1), face_of


def unique_edges(faces, n_vertices=None, return_inverse=False):
    """The distinct undirected edges of a set of faces (or triangles).

    Returns
    -------
    edges : (E, 2) int64
        Sorted pairs ``(lo, hi)``, sorted lexicographically.
    inverse : (L,) int64, only with ``return_inverse``
        For every face corner (see :func:`face_edges`), the index of its edge in ``edges``.
    """
    directed, _ = face_edges(faces, n_vertices)
    pairs = np.sort(directed, axis=1)
    if pairs.size == 0:
        edges = np.zeros((0, 2), dtype=np.int64)
        inverse = np.zeros(0, dtype=np.int64)
    else:
        # one int64 key per edge: much faster than np.unique(axis=0)
        span = int(pairs.max()) + 1
        keys, inverse = np.unique(pairs[:, 0] * span + pairs[:, 1], return_inverse=True)
        edges = np.stack([keys // span, keys % span], axis=1)
        inverse = inverse.reshape(-1)
    return (edges, inverse) if return_inverse else edges


@dataclass(frozen=True)
class TriangleAdjacency:
    """Triangles that share an edge.

    Attributes
    ----------
    edges : (E, 2) int64
        The distinct edges of the triangles, sorted pairs.
    edge_triangle_count : (E,) int64
        How many triangles use each edge: 1 on a boundary, 2 inside a manifold surface,
        more at a non-manifold edge.
    pairs : (P, 2) int64
        Pairs of triangles ``(s, t)``, ``s < t``, sharing an edge (every pair at a
        non-manifold edge is listed).
    pair_edge : (P,) int64
        Index into ``edges`` of the edge each pair shares.
    pair_apex : (P, 2) int64
        The vertex of ``s`` and of ``t`` that is not on the shared edge.
    """

    edges: np.ndarray
    edge_triangle_count: np.ndarray
    pairs: np.ndarray
    pair_edge: np.ndarray
    pair_apex: np.ndarray

    @property
    def boundary_edges(self):
        """Indices into ``edges`` of edges used by one triangle only."""
        return np.flatnonzero(self.edge_triangle_count == 1)

    @property
    def nonmanifold_edges(self):
        """Indices into ``edges`` of edges used by more than two triangles."""
        return np.flatnonzero(self.edge_triangle_count > 2)


def triangle_adjacency(tris):
    """Adjacency of triangles across shared edges.

    Parameters
    ----------
    tris : (T, 3) int array
        Triangles (for example from :func:`triangulate`).

    Returns
    -------
    TriangleAdjacency
    """
    tris = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    n_tri = tris.shape[0]
    # Half-edges: triangle t, corner c; the edge opposite corner c and its apex tris[t, c].
    tri_of = np.repeat(np.arange(n_tri, dtype=np.int64), 3)
    apex = tris.reshape(-1)
    a = tris[:, [1, 2, 0]].reshape(-1)
    b = tris[:, [2, 0, 1]].reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    if n_tri == 0:
        empty = np.zeros((0, 2), dtype=np.int64)
        return TriangleAdjacency(empty, np.zeros(0, np.int64), empty, np.zeros(0, np.int64), empty)
    # one int64 key per half-edge, sorted stably: the order of lexsort((tri_of, hi, lo)),
    # as the half-edges come in triangle order, at a fraction of its cost
    span = int(hi.max()) + 1
    order = stable_order(lo * span + hi)[0]
    lo_s, hi_s, tri_s, apex_s = lo[order], hi[order], tri_of[order], apex[order]
    new_group = np.ones(order.size, dtype=bool)
    new_group[1:] = (lo_s[1:] != lo_s[:-1]) | (hi_s[1:] != hi_s[:-1])
    group_start = np.flatnonzero(new_group)
    counts = np.diff(np.append(group_start, order.size))
    edges = np.stack([lo_s[group_start], hi_s[group_start]], axis=1)

    # All pairs inside each group. Groups of size 2 dominate; larger groups (non-manifold
    # edges) are handled per distinct group size, a handful of sizes at most.
    pair_list, edge_list = [], []
    for m in np.unique(counts[counts >= 2]):
        groups = np.flatnonzero(counts == m)
        iu, ju = np.triu_indices(int(m), k=1)
        first = group_start[groups][:, None]
        pair_list.append(np.stack([(first + iu).reshape(-1), (first + ju).reshape(-1)], axis=1))
        edge_list.append(np.repeat(groups, iu.size))
    if pair_list:
        idx = np.concatenate(pair_list)
        pair_edge = np.concatenate(edge_list)
        pairs = np.stack([tri_s[idx[:, 0]], tri_s[idx[:, 1]]], axis=1)
        pair_apex = np.stack([apex_s[idx[:, 0]], apex_s[idx[:, 1]]], axis=1)
        # Half-edges were sorted by triangle inside each group, so s < t already.
        order_p = np.argsort(pairs[:, 0] * n_tri + pairs[:, 1], kind="stable")
        pairs, pair_edge, pair_apex = pairs[order_p], pair_edge[order_p], pair_apex[order_p]
    else:
        pairs = np.zeros((0, 2), dtype=np.int64)
        pair_edge = np.zeros(0, dtype=np.int64)
        pair_apex = np.zeros((0, 2), dtype=np.int64)
    return TriangleAdjacency(edges, counts.astype(np.int64), pairs, pair_edge, pair_apex)


def connected_components(n_vertices, tris):
    """Connected components of the vertices, linked through the edges of the triangles
    (or of any faces given as an (F, k) array, including (E, 2) edges).

    Union-find done the vectorized way: hook every root onto the smallest root it touches,
    then compress paths by pointer jumping, until no edge joins two roots (O(log n) rounds
    in practice).

    Parameters
    ----------
    n_vertices : int
    tris : (T, k) int array, k >= 2
        Vertices in one row are connected to each other. Vertices in no row are components
        of their own.

    Returns
    -------
    n_components : int
    labels : (n_vertices,) int64
        Component of each vertex, numbered 0, 1, ... in order of each component's
        lowest vertex index.
    """
    tris = np.asarray(tris, dtype=np.int64)
    if tris.ndim != 2:
        raise MorphError(f"connected_components needs a (T, k) array, got shape {tris.shape}")
    parent = np.arange(n_vertices, dtype=np.int64)
    if tris.size and tris.shape[1] >= 2:
        if tris.min() < 0 or tris.max() >= n_vertices:
            bad = int(tris[(tris < 0) | (tris >= n_vertices)][0])
            raise MorphError(f"vertex index {bad} out of range 0..{n_vertices - 1}")
        a = tris[:, :-1].reshape(-1)
        b = tris[:, 1:].reshape(-1)
        while True:
            ra, rb = parent[a], parent[b]
            join = ra != rb
            if not join.any():
                break
            a, b = a[join], b[join]  # edges inside one component stay joined for good
            lo, hi = np.minimum(ra[join], rb[join]), np.maximum(ra[join], rb[join])
            # Hook roots onto a smaller root (parent[x] <= x always, so no cycles form).
            parent[hi] = np.minimum(parent[hi], lo)
            while True:
                jumped = parent[parent]
                if np.array_equal(jumped, parent):
                    break
                parent = jumped
    roots, labels = np.unique(parent, return_inverse=True)
    return int(roots.size), labels.reshape(-1).astype(np.int64)


def check_same_topology(faces0, faces1):
    """Raise a MorphError naming the first difference if two face sets differ.

    Faces must match in number, size and vertex indices, corner by corner (Blender keeps
    corner order stable between shape keys, so a rotated face is a different face here).
    """
    flat0, sizes0 = as_faces(faces0)
    flat1, sizes1 = as_faces(faces1)
    if sizes0.size != sizes1.size:
        raise MorphError(f"the keys have different numbers of faces: {sizes0.size} and {sizes1.size}")
    bad = np.flatnonzero(sizes0 != sizes1)
    if bad.size:
        f = int(bad[0])
        raise MorphError(
            f"face {f} has {int(sizes0[f])} vertices in the first key and {int(sizes1[f])} in the second"
        )
    diff = np.flatnonzero(flat0 != flat1)
    if diff.size:
        f = int(_face_ids(sizes0)[diff[0]])
        raise MorphError(f"face {f} uses different vertices in the two keys")



def coincident_vertices(keys, tol_rel=tol.weld):
    """Groups of vertices that coincide in every key: poles stored as a row of vertices,
    duplicated (unwelded) seams.

    Two vertices coincide when in each key their distance (max-abs per coordinate) is at most
    ``tol_rel`` times that key's size (bounding-box diagonal); groups are the transitive
    closure. Candidates come from one sort along a fixed generic direction and a scan over
    sorted neighbours (a loop over the largest group's size, not over vertices).

    Parameters
    ----------
    keys : sequence of (n, 3) arrays
    tol_rel : float >= 0 (0: only bit-equal positions)

    Returns
    -------
    rep : (n,) int64, the lowest index of each vertex's group (rep[i] == i for lone vertices).
    """
    keys = [np.asarray(k, dtype=np.float64) for k in keys]
    n = keys[0].shape[0]
    if n < 2:
        return np.arange(n, dtype=np.int64)
    if not tol_rel > 0:  # bit-equal positions only: group equal rows of all keys
        _, first, inverse = np.unique(np.concatenate(keys, axis=1), axis=0, return_index=True,
                                      return_inverse=True)
        return first[inverse.reshape(-1)].astype(np.int64)
    tols = [tol_rel * float(np.linalg.norm(k.max(axis=0) - k.min(axis=0))) for k in keys]
    if min(tols) <= 0.0:  # a key collapsed to one point: coincidence is decided by the others
        live = [i for i, t in enumerate(tols) if t > 0.0]
        if not live:
            return np.zeros(n, dtype=np.int64)
        keys, tols = [keys[i] for i in live], [tols[i] for i in live]
    # two generic fixed projections of all keys, each key in units of its tolerance: for a
    # coincident pair each differs by at most its direction's 1-norm (times the key count)
    dirs = np.array([[0.5773, 0.6151, 0.5369], [0.3813, -0.7012, 0.6024],
                     [-0.6658, 0.2461, 0.7044], [0.7236, 0.5522, -0.4140]])
    # (einsum, not k @ dir: a matrix-vector product would wake BLAS threads)
    proj = [sum(np.einsum("nj,j->n", k, dirs[(2 * p + i) % 4]) / t
                for i, (k, t) in enumerate(zip(keys, tols)))
            for p in (0, 1)]
    window = [sum(float(np.abs(dirs[(2 * p + i) % 4]).sum()) for i in range(len(keys)))
              * (1.0 + 1e-9) + 1e-12 * float(np.abs(proj[p]).max()) for p in (0, 1)]
    order = np.argsort(proj[0], kind="stable")
    ps, qs = proj[0][order], proj[1][order]
    pairs = []
    for k in range(1, n):  # loop over the offset in the sorted order (groups are small)
        near = ps[k:] - ps[:-k] <= window[0]
        if not near.any():
            break
        cand = np.flatnonzero(near & (np.abs(qs[k:] - qs[:-k]) <= window[1]))
        i, j = order[cand], order[cand + k]
        close = np.ones(cand.size, dtype=bool)
        for key, key_tol in zip(keys, tols):
            close &= np.max(np.abs(key[i] - key[j]), axis=1) <= key_tol
        if close.any():
            pairs.append(np.c_[i[close], j[close]])
    rep = np.arange(n, dtype=np.int64)
    if not pairs:
        return rep
    pairs = np.concatenate(pairs)
    _, labels = connected_components(n, pairs)
    low = np.full(labels.max() + 1, n, dtype=np.int64)
    np.minimum.at(low, labels, rep)
    return low[labels]


#: What a mesh without faces may be, for the messages that refuse one.
FACELESS_RULE = ("a mesh without faces is morphed as one polyline along its edges, so its "
                 "edges must make one chain or one ring through every vertex; join the pieces "
                 "into one, give the mesh faces, or morph each piece as an object of its own")


def _not_one_chain(n_vertices, edges, degree):
    """What keeps the edges from being one chain or ring (for the message)."""
    if len(edges) == 0:
        return f"it has no edges either ({n_vertices} loose vertices)"
    branch = np.flatnonzero(degree > 2)
    if branch.size:
        return (f"its edges branch: vertex {int(branch[0])} joins {int(degree[branch[0]])} "
                "edges")
    count, _ = connected_components(n_vertices, edges)
    loose = np.flatnonzero(degree == 0)
    if count > 1:
        extra = (f", {loose.size} of them loose vertices" if loose.size > 1 else
                 ", one of them a loose vertex" if loose.size else "")
        return f"its edges and vertices make {count} separate pieces{extra}"
    return f"its edges are not one chain or ring through all {n_vertices} vertices"


def check_has_faces(tris, what="faces"):
    """MorphError when a mesh has no triangles (a mesh of edges only, or none at all)."""
    if len(tris) == 0:
        raise MorphError(f"{what}: the mesh has no faces; {FACELESS_RULE} "
                         "(polyline_keys.PolylineKeysBlender, polygon.blend_polyline)")


def chain_order(n_vertices, edges, name):
    """Vertex order of a single chain or ring of edges: (order (n,), closed).

    ``name`` names the object in the error (a faceless mesh is morphed as a polygon).

    Raises MorphError when the edges do not form one simple chain or ring through every
    vertex (branches, several pieces, loose vertices).
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    degree = np.bincount(edges.ravel(), minlength=n_vertices)
    closed = len(edges) == n_vertices
    ends = np.flatnonzero(degree == 1)
    simple = (np.all(degree == 2) if closed else
              len(edges) == n_vertices - 1 and len(ends) == 2 and np.all(degree[degree != 1] == 2))
    if n_vertices < 2 or (closed and n_vertices < 3) or not simple:  # one edge is a chain
        raise MorphError(f"'{name}' has no faces, and {_not_one_chain(n_vertices, edges, degree)}"
                         f": {FACELESS_RULE}")
    consecutive = np.sort(edges, axis=1)
    ring = np.column_stack([np.arange(n_vertices), (np.arange(n_vertices) + 1) % n_vertices])
    ring = np.sort(ring if closed else ring[:-1], axis=1)
    if np.array_equal(np.unique(consecutive, axis=0), np.unique(ring, axis=0)):
        return np.arange(n_vertices), closed  # vertices already numbered along the chain
    order = walk_order(n_vertices, edges, degree, 0 if closed else int(ends[0]))
    if order is None:
        raise MorphError(f"'{name}' has no faces, and its edges form more than one ring: "
                         f"{FACELESS_RULE}")
    return order, closed


def walk_order(n_vertices, edges, degree, start_vertex):
    """Vertex order of a walk along a simple chain or ring from ``start_vertex``, or None
    when the walk does not reach every vertex (several rings).

    Vectorized list ranking: each directed edge u->v points to its successor v->w (w the
    other neighbour of v); pointer jumping (log2 n rounds) gives every edge its distance
    from the start edge, i.e. its place along the walk.
    """
    src = np.concatenate([edges[:, 0], edges[:, 1]])
    dst = np.concatenate([edges[:, 1], edges[:, 0]])
    key = src * n_vertices + dst
    sort = np.argsort(key, kind="stable")
    # the (up to two) neighbours of every vertex, from the directed edges grouped by source
    first = np.searchsorted(key[sort], np.arange(n_vertices) * n_vertices)
    nb0 = dst[sort][np.minimum(first, len(src) - 1)]
    nb1 = dst[sort][np.minimum(first + 1, len(src) - 1)]
    nb1 = np.where(degree == 2, nb1, nb0)
    after = np.where(nb0[dst] == src, nb1[dst], nb0[dst])  # w: the next vertex after u->v
    successor = sort[np.searchsorted(key[sort], dst * n_vertices + after)]
    start = sort[np.searchsorted(key[sort], start_vertex * n_vertices + nb0[start_vertex])]
    # stop the walk: at an end of a chain, or on the edge that closes the ring
    stop = (degree[dst] == 1) | (dst == start_vertex)
    successor = np.where(stop, np.arange(len(src)), successor)
    remaining = (~stop).astype(np.int64)  # edges left to walk after this one
    for _ in range(int(np.ceil(np.log2(max(n_vertices, 2)))) + 1):  # loop over levels
        remaining = remaining + remaining[successor]
        successor = successor[successor]
    same_walk = successor == successor[start]
    place = remaining[start] - remaining[same_walk] + 1  # index in the order of dst
    order = np.full(n_vertices, -1, dtype=np.int64)
    order[0] = start_vertex
    keep = place < n_vertices
    order[place[keep]] = dst[same_walk][keep]
    if np.any(order < 0) or len(np.unique(order)) != n_vertices:
        return None
    return order


def weld_groups(keys, tris, anchor_index, weld):
    """The mesh a solve runs on when vertices coinciding in every key are blended as one.

    ``weld``: True (within ``tol.weld`` of each key's size), False, or a tolerance >= 0.
    Returns (uniq (m,), inv (n,), tris): the kept vertex of each group, every vertex's
    group and the triangles on the groups with collapsed ones dropped. Without anything to
    weld, or when welding would leave no triangle at the anchor, the mesh as it is
    (``uniq = inv = arange(n)``).
    """
    n = keys[0].shape[0]
    if weld is False:
        rep = None
    else:
        weld_tol = tol.weld if weld is True else float(weld)
        if weld_tol < 0 or not np.isfinite(weld_tol):
            raise MorphError(f"weld must be True, False or a tolerance >= 0, got {weld!r}")
        rep = coincident_vertices(keys, weld_tol)
        if np.array_equal(rep, np.arange(n)):
            rep = None
    if rep is None:
        return np.arange(n), np.arange(n), tris
    uniq, inv = np.unique(rep, return_inverse=True)
    welded = inv[tris]
    welded = welded[(welded[:, 0] != welded[:, 1]) & (welded[:, 1] != welded[:, 2])
                    & (welded[:, 0] != welded[:, 2])]
    if welded.shape[0] == 0 or not np.any(welded == inv[anchor_index]):
        return np.arange(n), np.arange(n), tris  # nothing left to weld onto
    return uniq, inv, welded
