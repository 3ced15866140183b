"""Multigrids lent between the closures of one mesh (``shared_multigrids``): those of all
keys favour no segment, and a segment whose weights stray from them builds its own."""

import numpy as np
import pytest

from addon.core import MeshKeysBlender
from addon.core.errors import MorphError
from addon.core.mesh_closure import MeshClosure
from addon.core.mesh_measures import EDGE_WEIGHT_FLOOR
from addon.core.shared_multigrids import OWN_MULTIGRID_SPREAD
from tests.core.test_mesh_keys import BENT, BENT_TRIS, size_of


def test_multigrids_of_all_keys_favour_no_segment():
    """``shared_preconditioners(keys)``: the position weights are 1 / l^2 of the keys' mean
    side lengths (relative to the median, floored), the pair weights the geometric mean of
    each key's own (a closure from the key to itself measures them); whichever segment's
    closure builds them, in either key order."""
    sides = np.stack([np.linalg.norm(k[BENT_TRIS[:, [1, 2, 2]]] - k[BENT_TRIS[:, [0, 0, 1]]],
                                     axis=-1) for k in BENT]).mean(axis=0).reshape(-1)
    median = np.median(sides)
    want_edges = (median / np.maximum(sides, EDGE_WEIGHT_FLOOR * median)) ** 2
    own = np.stack([MeshClosure(k, k, BENT_TRIS).pair_weight for k in BENT])
    want_pairs = np.exp(np.log(own).mean(axis=0))
    first = MeshClosure(BENT[0], BENT[1], BENT_TRIS).shared_preconditioners(BENT)
    last = MeshClosure(BENT[2], BENT[3], BENT_TRIS).shared_preconditioners(BENT[::-1])
    for shared in (first, last):
        assert np.allclose(shared.position_weight, want_edges, rtol=1e-12, atol=0)
        assert np.allclose(shared.frame_weight, want_pairs, rtol=1e-12, atol=0)
    # the straight key's weights are not the reference: no segment's are
    assert not np.allclose(first.position_weight,
                           MeshClosure(BENT[0], BENT[1], BENT_TRIS).shared_preconditioners()
                           .position_weight, rtol=0.1)
    with pytest.raises(MorphError, match="keys"):
        MeshClosure(BENT[0], BENT[1], BENT_TRIS).shared_preconditioners([BENT[0][:-1]])


def test_a_segment_whose_weights_stray_builds_its_own_multigrid():
    """A segment whose edge weights stray from the lent multigrid's gets a multigrid of its
    own matrix (its finest level and Galerkin operators) on the lent one's prolongators, and
    solves to the tolerance of a fresh closure."""
    blender = MeshKeysBlender(BENT, BENT_TRIS, interpolation="linear")
    shared = blender.closure_for(0).shared_preconditioners()
    size = size_of(BENT[0])
    owns = []
    for seg in (2, 0, 1):
        closure = blender.closure_for(seg)
        ratio = closure.shared_preconditioners().position_weight / shared.position_weight
        strays = ratio.max() > OWN_MULTIGRID_SPREAD * ratio.min()
        own = closure.shared_preconditioners().position is not shared.position
        assert own == strays, seg
        if own:
            amg = closure.shared_preconditioners().position
            assert amg.levels[0][3] is shared.position.levels[0][3]
            assert np.array_equal(amg.levels[0][0].data,
                                  closure.laplacian_fixed.data.astype(amg.dtype))
        owns.append(own)
        fresh = MeshClosure(closure.v0, closure.v1, closure.tris)
        exact = MeshClosure(closure.v0, closure.v1, closure.tris, tol=1e-12)
        for f in (0.3, 0.7):
            reference = exact.solve(f)
            fresh_error = np.abs(fresh.solve(f) - reference).max()
            error = np.abs(closure.solve(f) - reference).max()
            assert error <= 5.0 * max(fresh_error, fresh.tol * size), (seg, f)
    assert owns == [True, False, False]  # the control: the strongest bend strays, the rest not
