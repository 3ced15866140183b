"""Breadth-first search over sparse graphs, vectorized by levels.

The one home of the graph code the mesh engines share: the marching plan (levels and
centres of the vertex graph) and the mesh closure (centres of the vertex and dual graphs,
spanning trees, the nearest good triangle). A graph is held as CSR ``(indptr, indices)``:
row r's neighbours are ``indices[indptr[r]:indptr[r + 1]]``. Each breadth-first level is a
few whole-array steps (no Python loop over nodes); the rows of a frontier are read from a
padded neighbour table (one gather per level) where the graph's degrees allow it.
"""

from dataclasses import dataclass

import numpy as np

__all__ = [
    "NeighbourTable",
    "index_dtype",
    "bfs_distances",
    "bfs_tree",
    "csr_of_entries",
    "csr_of_sorted_edges",
    "gather",
    "graph_centres",
    "graph_distances",
    "neighbour_table",
    "stable_order",
]


def index_dtype(n):
    """The integer type of indices into n items that a closure keeps: int32 when they fit
    (half the memory of int64; numpy converts them where it indexes, a small cost against
    the gathers they serve), else int64."""
    return np.int32 if n < 2**31 - 1 else np.int64


def stable_order(key):
    """``np.argsort(key, kind="stable")`` of int64 keys (k,), and the sorted keys: where
    the keys are non-negative and leave room for the positions in their high bits, each key
    shifted up with its position below it is unique, so an unstable sort of those (numpy's
    vectorized one) gives the stable order itself, ties by position. Several times faster
    than the stable argsort's timsort on keys in no particular order (a transpose's, an
    aggregation's: 8 ms against 82 ms for 6e5 keys), as fast on keys in sorted runs.
    Returns (order (k,) int64, key[order])."""
    key = np.asarray(key, dtype=np.int64)
    shift = max(int(key.size - 1).bit_length(), 1)
    if key.size == 0 or key.min() < 0 or int(key.max()) >= 1 << (63 - shift):
        order = np.argsort(key, kind="stable")
        return order, key[order]
    packed = key << shift
    packed |= np.arange(key.size, dtype=np.int64)
    packed.sort()
    order = packed & ((1 << shift) - 1)
    packed >>= shift
    return order, packed


def csr_of_sorted_edges(lo, hi, n):
    """CSR (indptr, indices) of the undirected graph of the distinct edges ``(lo, hi)``,
    lo < hi, sorted by lo then hi: each row lists its neighbours ascending, the smaller ones
    (edges ending at the row) before the larger ones (edges starting there). Placed by
    counts rather than by sorting all 2E entries: only the edges are re-sorted by their
    larger end. ``indices`` are int32 when they fit (half the traffic of every pass)."""
    n_small = np.bincount(hi, minlength=n)
    n_large = np.bincount(lo, minlength=n)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(n_small + n_large, out=indptr[1:])
    indices = np.empty(2 * lo.size, dtype=index_dtype(n))
    run = np.arange(lo.size, dtype=np.int64)
    # edge j is the (j - start of lo's run)-th larger neighbour of lo
    larger_start = np.cumsum(n_large) - n_large
    pos = (indptr[:-1] + n_small - larger_start)[lo]
    pos += run
    indices[pos] = hi
    by_hi = stable_order(hi)[0]  # lo ascending within each hi
    smaller_start = np.cumsum(n_small) - n_small
    pos = (indptr[:-1] - smaller_start)[hi[by_hi]]
    pos += run
    indices[pos] = lo[by_hi]
    return indptr, indices


def csr_of_entries(rows, cols, n):
    """CSR (indptr, indices) of the directed entries rows[e] -> cols[e], each distinct entry
    once (repeats change no distance), neighbours ascending: one plain sort of the entries'
    int64 keys."""
    key = np.unique(np.asarray(rows, dtype=np.int64) * n + np.asarray(cols, dtype=np.int64))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(key // n, minlength=n), out=indptr[1:])
    return indptr, (key % n).astype(index_dtype(n))


def gather(indptr, indices, nodes, skip=0):
    """(source, neighbour) pairs of the CSR rows of ``nodes``, concatenated; ``skip``: leave
    out the first entries of each row (those in the neighbour table)."""
    starts = indptr[nodes] + skip
    counts = indptr[nodes + 1] - starts
    total = int(counts.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    offsets = np.repeat(starts - np.cumsum(counts) + counts, counts)
    return np.repeat(nodes, counts), indices[offsets + np.arange(total, dtype=np.int64)]


#: Width of the neighbour table of the BFS: rows of higher degree (hubs) keep the rest of
#: their neighbours in the CSR (gathered for the few such nodes of a frontier), so one hub
#: does not pad every row.
TABLE_MAX_DEGREE = 12

#: Without a table when more than this fraction of the nodes has a higher degree.
TABLE_MAX_WIDE_SHARE = 1.0 / 16.0


@dataclass(frozen=True)
class NeighbourTable:
    """The graph's first ``width`` neighbours per row, padded with the sentinel n (row n:
    all sentinel); ``wide`` flags rows with more (None: there are none)."""

    rows: np.ndarray  # (n + 1, width) int32
    wide: object  # (n + 1,) bool or None

    @property
    def width(self):
        return self.rows.shape[1]


def neighbour_table(indptr, indices, n):
    """``NeighbourTable`` of the CSR graph, or None (too many wide rows, or too many
    nodes for int32): one gather per BFS level instead of the CSR expansion's half
    dozen calls."""
    counts = np.diff(indptr)
    width = max(1, min(int(counts.max(initial=0)), TABLE_MAX_DEGREE))
    wide = counts > width
    n_wide = int(np.count_nonzero(wide))
    if n >= 2**31 - 1 or n_wide > TABLE_MAX_WIDE_SHARE * n:
        return None
    table = np.full((n + 1, width), n, dtype=np.int32)
    # flat slot of CSR entry j of row r: r * width + (j - indptr[r]); a wide row's entries
    # from the width-th on stay in the CSR
    kind = np.int32 if (n + 1) * width < 2**31 and indices.size < 2**31 else np.int64
    row_start = np.arange(n, dtype=kind) * kind(width)
    slot = np.repeat(row_start - indptr[:-1].astype(kind), counts)
    slot += np.arange(indices.size, dtype=kind)
    if n_wide:
        keep = slot < np.repeat(row_start + kind(width), counts)
        table.reshape(-1)[slot[keep]] = indices[keep]
    else:
        table.reshape(-1)[slot] = indices
    return NeighbourTable(table, np.append(wide, False) if n_wide else None)


def bfs_distances(indptr, indices, sources, n, table=None):
    """Hop distances (n,) int64 from the nearest source (-1 where unreachable); loop over
    levels. ``table``: ``neighbour_table`` of the same graph, if at hand."""
    dist = np.full(n + 1, -1, dtype=np.int32)  # int32: half the cache lines per lookup
    dist[n] = 0  # the table's sentinel counts as visited
    stamp = np.empty(n + 1, dtype=np.int32)  # dedupe without sorting: keep one copy of each
    # One slot per gathered neighbour (with repeats: a node reached from several frontier
    # nodes), grown when a level needs more.
    slots_all = np.arange(1 << 16, dtype=np.int32)
    frontier = np.unique(np.asarray(sources, dtype=np.int64))
    dist[frontier] = 0
    d = 0
    while frontier.size:
        # Rows of the table by take() (3-4x faster than fancy indexing), then the 1-D lookups
        # by fancy indexing with intp indices: numpy's fastest gather in 1.26 and in 2.x
        # (int32 indices are converted on every call; 1-D take() is slow in numpy 2).
        if table is not None:
            nbr = table.rows.take(frontier, axis=0).ravel()
            if table.wide is not None:  # the rest of the wide rows, from the CSR
                wide = frontier[table.wide[frontier]]
                if wide.size:
                    nbr = np.concatenate([nbr, gather(indptr, indices, wide, table.width)[1]])
        else:
            nbr = gather(indptr, indices, frontier)[1]
        nbr = nbr.astype(np.intp)
        nbr = nbr[dist[nbr] < 0]
        if nbr.size > slots_all.size:
            slots_all = np.arange(2 * nbr.size, dtype=np.int32)
        slots = slots_all[:nbr.size]
        stamp[nbr] = slots
        nbr = nbr[stamp[nbr] == slots]
        d += 1
        dist[nbr] = d
        frontier = nbr
    return dist[:n].astype(np.int64)


def graph_distances(rows, cols, n, sources):
    """Hop distances (n,) from the nearest source (-1 where unreachable) over the directed
    entries rows[e] -> cols[e] (repeats allowed)."""
    indptr, indices = csr_of_entries(rows, cols, n)
    return bfs_distances(indptr, indices, sources, n, neighbour_table(indptr, indices, n))


def _farthest(dist, labels, n_comp):
    """Per component, the node of largest distance (lowest index on ties)."""
    order = np.lexsort((np.arange(dist.size), -dist, labels))
    first = np.r_[True, labels[order][1:] != labels[order][:-1]]
    out = np.zeros(n_comp, dtype=np.int64)
    out[labels[order][first]] = order[first]
    return out


def graph_centres(rows, cols, n, labels, n_comp):
    """An approximate centre of each connected component of a graph (one node each), over
    the directed entries rows[e] -> cols[e]; ``labels`` (n,) the component of each node.

    Two sweeps (lowest node -> farthest u -> farthest v), then the node minimizing
    max(d(u, .), d(v, .)): about the middle of a longest path, so breadth-first trees from it
    are about half as deep as from an end (less error accumulates along them).
    Topology only; vectorized over components.
    """
    first = np.full(n_comp, n, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(n))
    indptr, indices = csr_of_entries(rows, cols, n)
    table = neighbour_table(indptr, indices, n)  # the three sweeps share it
    u = _farthest(bfs_distances(indptr, indices, first, n, table), labels, n_comp)
    dist_u = bfs_distances(indptr, indices, u, n, table)
    v = _farthest(dist_u, labels, n_comp)
    dist_v = bfs_distances(indptr, indices, v, n, table)
    return _farthest(-np.maximum(dist_u, dist_v), labels, n_comp)


def bfs_tree(rows, cols, n, sources, all_parents=False):
    """Breadth-first spanning tree of the graph of directed entries rows[e] -> cols[e].

    Returns a list, one item per level, of (child, parent, entry) arrays: each child is first
    reached at that level from parent through entry e. With ``all_parents`` every entry from
    the previous level into a new child is listed (children repeat). Loops over levels only.
    """
    # CSR whose "neighbours" are the entries themselves, each row's in input order
    order = stable_order(rows)[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    visited = np.zeros(n, dtype=bool)
    frontier = np.unique(sources)
    visited[frontier] = True
    levels = []
    while frontier.size:  # loop over BFS levels
        e = gather(indptr, order, frontier)[1]
        e = e[~visited[cols[e]]]
        if e.size == 0:
            break
        child, first = np.unique(cols[e], return_index=True)
        if not all_parents:
            e = e[first]
        visited[child] = True
        levels.append((cols[e], rows[e], e))
        frontier = child
    return levels
