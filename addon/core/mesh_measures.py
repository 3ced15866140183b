"""What the mesh closure measures of a shape's triangles, and the solves' weights made of it.

A triangle's frame (``triangle_frames``: X along p1 - p0, Z its normal), its side lengths and
its edge vectors in its own frame (measured, ``in_frame_edges``, or rebuilt from the side
lengths, ``local_edges_from_lengths``), and the relative rotations F_k^T F_l of adjacent
pairs (``pair_rotations``): the intrinsic code that ``mesh_closure`` blends and closes, and
that its repair (``mesh_repair``) measures on the straight line. The weights of the two
solves come from the keys' side lengths (the position solve's, ``edge_weights_of_lengths``)
and triangle qualities (the frame solve's, ``pair_weights_of_quality``). All a closure
measures on one key alone is one ``KeyMeasures`` (``measure_key``), so that the segments of a
K-key bake that meet at a key measure it once. Functions of the points and triangles alone: no
closure state.
"""

from typing import NamedTuple

import numpy as np

from . import frames as fr
from . import marching
from .tolerances import tol

#: Pair weight of the frame solve: the pair's worse triangle quality over the median,
#: clipped to [SLIVER_WEIGHT_MIN, 1].
SLIVER_WEIGHT_MIN = 0.05
#: Edge weights 1 / l^2 of the position solve, with l at least this fraction of the median
#: edge (zero-length edges of poles and seams would otherwise dominate the matrix).
EDGE_WEIGHT_FLOOR = 0.05


def triangle_frames(points, tris, return_valid=False):
    """Frames of triangles (T, 3, 3), columns X = unit(p1 - p0), Y = Z x X, Z = unit normal.

    Degenerate triangles get a finite rotation (X along p1 - p0 or the world x axis, Z an
    arbitrary perpendicular), so the solves stay defined; ``return_valid`` also returns the
    (T,) mask of non-degenerate triangles.
    """
    p = np.asarray(points, dtype=np.float64)[tris]
    # frame_from_points(a, b, c): X = unit(c - b), Z = unit((b - a) x (c - b))
    rot, valid = fr.frame_from_points(p[:, 2], p[:, 0], p[:, 1])
    return (rot, valid) if return_valid else rot


def side_lengths(points, tris):
    """Side lengths (T, 3) of triangles: |p1 - p0|, |p2 - p0|, |p2 - p1|."""
    p = np.asarray(points, dtype=np.float64)[tris]
    return np.stack([np.linalg.norm(p[:, 1] - p[:, 0], axis=1),
                     np.linalg.norm(p[:, 2] - p[:, 0], axis=1),
                     np.linalg.norm(p[:, 2] - p[:, 1], axis=1)], axis=1)


def local_edges_from_lengths(lengths):
    """In-frame edge vectors (T, 2, 3) of p1 - p0 and p2 - p0 from side lengths (T, 3).

    p1 - p0 = (a, 0, 0); p2 - p0 = (x, y, 0) with x = (a^2 + b^2 - c^2) / 2a, y >= 0.
    """
    a, b, c = lengths[:, 0], lengths[:, 1], lengths[:, 2]
    safe_a = np.where(a > 0, a, 1.0)
    x = np.where(a > 0, (a * a + b * b - c * c) / (2.0 * safe_a), 0.0)
    y = np.sqrt(np.maximum(b * b - x * x, 0.0))
    out = np.zeros((lengths.shape[0], 2, 3))
    out[:, 0, 0] = a
    out[:, 1, 0] = x
    out[:, 1, 1] = y
    return out


def in_frame_edges(points, tris, rot):
    """Edge vectors p1 - p0, p2 - p0 of triangles (T, 2, 3) in their frames rot (F^T e)."""
    p = points[tris]
    e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=1)
    return np.einsum("tji,tkj->tki", rot, e)


def pair_rotations(rot, pairs):
    """Relative rotations F_k^T F_l (P, 3, 3) of triangle pairs (k, l) with frames rot."""
    return np.matmul(np.swapaxes(rot[pairs[:, 0]], 1, 2), rot[pairs[:, 1]])


def edge_weights_of_lengths(mean_lengths):
    """Position-solve edge weights (3T,) of side lengths (T, 3): 1 / l^2 relative to the
    median, each l at least ``EDGE_WEIGHT_FLOOR`` of the median (``MeshClosure``'s rule)."""
    mean_len = np.asarray(mean_lengths, dtype=np.float64).reshape(-1)
    ref = float(np.median(mean_len)) if mean_len.size else 1.0
    ref = ref if ref > 0 else 1.0
    return (ref / np.maximum(mean_len, EDGE_WEIGHT_FLOOR * ref)) ** 2


def pair_weights_of_quality(quality, good, pairs):
    """Frame-solve pair weights (P,): the worse triangle quality (T,) of each pair over the
    median quality of the ``good`` triangles, clipped to [SLIVER_WEIGHT_MIN, 1]. A sliver's
    in-plane angles swing with tiny changes of its sides, so its relative rotations are the
    least reliable data of the solve."""
    good_q = quality[good]
    median_q = float(np.median(good_q)) if good_q.size else 1.0
    pq = np.minimum(quality[pairs[:, 0]], quality[pairs[:, 1]]) if pairs.size else quality[:0]
    return np.clip(pq / max(median_q, 1e-300), SLIVER_WEIGHT_MIN, 1.0)


def key_pair_weights(points, tris, pairs):
    """Frame-solve pair weights (P,) of one shape (``pair_weights_of_quality`` of its own
    triangle qualities; ``MeshClosure`` takes each triangle's worse quality of its two keys)."""
    quality = marching.triangle_quality(points, tris)
    return pair_weights_of_quality(quality, quality >= tol.degenerate_quality, pairs)


class KeyMeasures(NamedTuple):
    """What a closure measures on each of its keys alone (``measure_key``): side lengths
    (T, 3), triangle frames (T, 3, 3) and whether each is valid (T,), triangle qualities
    (T,), the in-frame edges p1 - p0, p2 - p0 (T, 2, 3) in those frames and what the
    side-length formula misses of them (float32, ``local_edges_from_lengths``), and
    optionally the signed dihedral angles (P,) of the closure's adjacent pairs in those
    frames (``MeshClosure.dihedrals``). A K-key bake measures a key once for the segments it
    ends and starts; a closure recomputes only the rows of its degenerate triangles, whose
    frames are their hosts' (which depend on both keys)."""
    lengths: np.ndarray
    frames: np.ndarray
    valid: np.ndarray
    quality: np.ndarray
    local: np.ndarray = None
    length_fix: np.ndarray = None
    dihedrals: np.ndarray = None


def measure_key(points, tris, dihedrals=None):
    """``KeyMeasures`` of one key (n, 3) of the triangles (T, 3); ``dihedrals``: the key's
    signed dihedral angles (P,) when measured already (kept as they are)."""
    points = np.asarray(points, dtype=np.float64)
    # the corners gathered once (np.take: three times faster than fancy indexing here) for
    # what triangle_frames, side_lengths and in_frame_edges would each gather again
    p = np.take(points, tris, axis=0)
    frames, valid = fr.frame_from_points(p[:, 2], p[:, 0], p[:, 1])  # triangle_frames'
    edges = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=1)
    third = p[:, 2] - p[:, 1]
    # side_lengths' values to the bit (np.linalg.norm's own sum of squares)
    lengths = np.stack([np.sqrt(np.add.reduce(e * e, axis=1))
                        for e in (edges[:, 0], edges[:, 1], third)], axis=1)
    # F^T e per triangle as e^T F: one batched matmul, several times faster than einsum
    local = np.matmul(edges, frames)
    return KeyMeasures(lengths, frames, valid, marching.triangle_quality(points, tris), local,
                       length_formula_fix(local, lengths), dihedrals)


def length_formula_fix(exact, lengths):
    """What the side-length formula misses of the in-frame edges ``exact`` (T, 2, 3) (the
    rounding of slivers: the sqrt of a difference of squares), blended in so that both keys
    come back exactly. Stored in float32: the correction is tiny, so its own rounding (1e-7
    of it) lies far below the keys' float64 rounding, at half the memory."""
    return (exact - local_edges_from_lengths(lengths)).astype(np.float32)
