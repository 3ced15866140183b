"""Knot vectors and B-spline bases in Blender's NURBS conventions (core.nurbs)."""

import numpy as np

from addon.core.nurbs import nurbs_basis, nurbs_knots


def test_nurbs_knots_follow_blender_rules():
    assert nurbs_knots(4, 4).tolist() == list(range(8))  # uniform
    assert nurbs_knots(4, 4, endpoint=True).tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    assert nurbs_knots(5, 3, endpoint=True, bezier=True).tolist() == [0, 0, 0, 1, 1, 2, 2, 2]
    cyc = nurbs_knots(6, 3, cyclic=True)
    assert len(cyc) == 6 + 2 * 3 - 1 and np.all(np.diff(cyc) == 1)
    # a tail longer than the head: later tail knots copy earlier tail knots
    assert nurbs_knots(4, 4, cyclic=True).tolist() == list(range(11))


def test_nurbs_basis_is_a_partition_of_unity():
    knots = nurbs_knots(7, 4, endpoint=True)
    t = np.linspace(knots[3], knots[7], 50)
    basis = nurbs_basis(knots, 4, t)
    assert basis.shape == (50, 7) and np.all(basis >= -1e-15)
    assert np.allclose(basis.sum(1), 1.0)
    assert np.allclose(basis[0], np.eye(7)[0]) and np.allclose(basis[-1], np.eye(7)[-1])
