"""Multigrids lent between the closures of one set of triangles: the segments of a K-key mesh.

A closure's preparation is mostly its two multigrids (the frame solve's, of the dual graph, and
the position solve's). The closures of one triangulation between other keys can take another's
instead (``MeshClosure(preconditioners=)``): ``SharedPreconditioners`` holds them with the
weights they were built from, a closure's own (``MeshClosure.shared_preconditioners()``) or
new ones of weights that favour no pair of keys (``preconditioners_of_keys``, what
``mesh_keys`` lends every segment). A preconditioner changes only the rounding of a
converged solve; a closure whose weights stray too far from the lent ones
(``weights_stray``) builds one of its own matrix on their aggregates (``stray_multigrid``).
"""

from typing import NamedTuple

import numpy as np

from . import sparse
from .errors import MorphError
from .mesh_measures import edge_weights_of_lengths, key_pair_weights, side_lengths


class SharedPreconditioners(NamedTuple):
    """Multigrids lent to the closures of one set of triangles: the frame solve's (dual
    graph, ``anchor_tris`` fixed) and the position solve's, with the weights they were built
    from (pair weights (P,) and edge weights (3T,)): a closure whose own weights stray from
    those by more than ``OWN_MULTIGRID_SPREAD`` builds one of its own matrix instead
    (``stray_multigrid``)."""
    n_vertices: int
    anchor_tris: np.ndarray
    frame: object
    position: object
    frame_weight: np.ndarray = None
    position_weight: np.ndarray = None


#: A closure lent a multigrid (``preconditioners=``) builds its own (``stray_multigrid``)
#: instead when the ratio of its weights to the multigrid's spreads by more than this factor
#: (largest over smallest): PCG's iterations grow about as the square root of that spread
#: (on a tube bent through 270 degrees in ten keys, position iterations 7 at a spread of 8,
#: 22 at 45, 92 at 1000, against 8 to 11 with a multigrid of its own, which costs as much as
#: about 16 of them built from scratch, half that on the lent one's aggregates).
OWN_MULTIGRID_SPREAD = 10.0


def weights_stray(weight, reference):
    """Whether ``weight`` / ``reference`` (positive arrays of one shape) spread by more than
    ``OWN_MULTIGRID_SPREAD``."""
    if reference is None:
        return False
    if weight.shape != reference.shape:
        return True
    if weight.size == 0:
        return False
    ratio = weight / reference
    return bool(ratio.max() > OWN_MULTIGRID_SPREAD * ratio.min())


def stray_multigrid(lent, matrix):
    """The multigrid of a closure whose weights stray from the lent multigrid's: ``matrix``'s
    own Galerkin operators on the lent one's aggregates (``AggregationAMG.with_matrix``),
    nearly as good a preconditioner as a multigrid built for ``matrix`` at about half its
    cost (a tube bent through 270 degrees in ten keys, 2.4e4 vertices, PCG to 1e-6 from
    random right-hand sides: the last two segments' position solves 16 and 24 iterations
    against 14 and 16 with multigrids of their own and 48 and 95 with the lent one; the last
    segment's frame multigrid 19 against 20 and 28). It depends on the lent multigrid and
    ``matrix`` alone: a segment's preconditioner does not depend on the segments solved
    before it."""
    return lent.with_matrix(matrix)


def multigrid_weights(multigrid, own_weight, lenders):
    """The weights ``multigrid`` was built from: a lender's (pairs (multigrid, weights)) when
    it is that lender's, else ``own_weight``."""
    for lent, weight in lenders:
        if multigrid is lent:
            return weight
    return own_weight


def preconditioners_of_keys(closure, keys):
    """``SharedPreconditioners`` for the closures of ``closure``'s triangles whose weights
    favour no pair of ``keys`` (``MeshClosure.shared_preconditioners(keys)``): the position
    solve's edge weights of the keys' mean side lengths, the frame solve's pair weights the
    geometric mean of each key's (``closure``'s anchor triangles fixed). Raises MorphError for
    keys of another shape."""
    keys = [np.asarray(k, dtype=np.float64) for k in keys]
    if not keys or any(k.shape != closure.v0.shape for k in keys):
        raise MorphError(f"shared_preconditioners: keys must be shapes {closure.v0.shape}")
    n, n_tri, pairs = closure.n_vertices, closure.n_triangles, closure.pairs
    lengths = np.mean([side_lengths(k, closure.tris) for k in keys], axis=0)
    edge_weight = edge_weights_of_lengths(lengths)
    a, b = closure._edge_a, closure._edge_b
    laplacian = sparse.CSRMatrix.from_coo(np.r_[a, b, a, b], np.r_[b, a, a, b],
                                          np.r_[-edge_weight, -edge_weight, edge_weight,
                                                edge_weight], (n, n))
    position = sparse.AggregationAMG(laplacian.with_fixed(closure.fixed_vertices))
    pair_weight = np.exp(np.mean([np.log(key_pair_weights(k, closure.tris, pairs))
                                  for k in keys], axis=0)) if pairs.size else closure.pair_weight
    frame = None
    if n_tri:
        rows, cols = np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]]
        weights = np.r_[pair_weight, pair_weight]
        dual = sparse.CSRMatrix.from_coo(np.r_[rows, rows], np.r_[cols, rows],
                                         np.r_[-weights, weights], (n_tri, n_tri))
        frame = sparse.AggregationAMG(dual.with_fixed(closure.anchor_tris), dtype=np.float32)
    return SharedPreconditioners(n, closure.anchor_tris, frame, position, pair_weight,
                                 edge_weight)
