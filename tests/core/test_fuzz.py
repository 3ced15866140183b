"""Seeded fuzz of every engine: keys, shapes, finiteness, rigid motions, unchanged inputs,
named errors (the checks are in ``fuzz_cases``).

A fast subset runs with the core tier: ``FUZZ_CASES`` seeds per engine. A longer run:
``INTRINSIC_MORPH_FUZZ_CASES=2000 pytest tests/core/test_fuzz.py`` (and
``INTRINSIC_MORPH_FUZZ_SEED`` for another range), or ``scripts/fuzz_core.py``, which prints
a table of what failed per engine and seed.
"""

import os

import numpy as np
import pytest

from tests.core import fuzz_cases as fc

FUZZ_CASES = int(os.environ.get("INTRINSIC_MORPH_FUZZ_CASES", "25"))
FIRST_SEED = int(os.environ.get("INTRINSIC_MORPH_FUZZ_SEED", "0"))
SEEDS = range(FIRST_SEED, FIRST_SEED + FUZZ_CASES)


@pytest.mark.parametrize("engine", sorted(fc.GENERATORS))
@pytest.mark.parametrize("seed", SEEDS)
def test_valid_case(engine, seed):
    case = fc.GENERATORS[engine](seed)
    fails = fc.check_case(case)
    assert not fails, f"{engine} seed {seed} {case.info}: {fails}"


#: Seeds a longer fuzz run found off under rigid motion (the mesh closure's repair decision
#: flipped with rounding), kept in the fast subset.
RIGID_REGRESSIONS = (("mesh", 43),)


@pytest.mark.parametrize("engine,seed", RIGID_REGRESSIONS)
def test_rigid_regression_case(engine, seed):
    case = fc.GENERATORS[engine](seed)
    fails = fc.check_case(case)
    assert not fails, f"{engine} seed {seed} {case.info}: {fails}"


@pytest.mark.parametrize("engine", sorted(fc.GENERATORS))
def test_broken_inputs_are_named(engine):
    fails = []
    for seed in SEEDS:
        case = fc.GENERATORS[engine](seed)
        rng = np.random.default_rng(seed)
        for what in fc.broken_inputs(engine, case):
            fails += [f"seed {seed}: {f}" for f in fc.check_broken(case, what, rng)]
    assert not fails, fails[:10]


#: Seeds past the fast range where a long run found a failure, kept in the fast run.
FOUND = {"quality": (168, 185, 250), "polyline": (31, 72, 83, 166, 203, 224),
         "grid": (174, 190, 336, 795, 838, 2116, 4535,
                  # closure on, a flat 3-row torus key: half-turn ties in the mesh closure
                  40, 268, 1416, 1459, 1779, 2095, 3415, 3560, 3618, 3769, 4050,
                  # closure on, a torus key that is one line: no triangle has a frame there
                  562, 2381, 2407, 4416, 4574, 4635),
         "bezier_spline": (173, 250, 331),
         # without closure, a main part that is one line in a key (in both: 239) beside a
         # part turned half a turn: the main root frame's free turn placed the part
         "degenerate": (26, 53, 66, 99, 124, 132, 136, 169, 239),
         # a closed polygon folded onto its line as the middle key, anchored on the closing
         # edge (its frame runs back along the line): the turn taken from the neighbour key
         # had the wrong sign and kept the arbitrary start frame's turn
         "polyline_keys": (7133,),
         # closure on, a repaired region: the default solves of two placements stop 2.6e-4
         # and 6.8e-5 of the size from the one converged shape (the tolerance, not a choice)
         "mesh": (31071,),
         # smooth, a sphere key with pole triangles, uneven times: the weights drove a side
         # below zero, clipped to zero it had no direction, and the turn about it came from
         # rounding (1.5e-3 of the size between placements, converged too)
         "mesh_keys": (204061,),
         # a closed Bezier spline (in a curve object) through a key that is one line and
         # folds back where the others go straight on: half a turn either way, by rounding
         "spline_keys": (82,),
         # closure on, smooth or B-spline, a key folded flat (a 3-row torus, ellipsoid or
         # sphere: hinges at +-180 degrees, the sign by rounding): the code's unwrap along
         # the keys started a whole turn apart in two placements
         "grid_keys": (200197, 200415, 200918, 201186, 201273, 201416, 201817,
                       # closure on, a key whose rows collapse each to a point beside a
                       # flat-folded or poled key: the cross-covariance of the segment's two
                       # keys has rank one, and rounding chose the free turn of key 1 onto
                       # key 0 (linear: 200594)
                       200486, 200594, 201137, 201606,
                       # smooth, key times 0.33 and 0.36 (weights -2.1 and 3.0): a side
                       # driven below zero, its turn from rounding, as mesh_keys 204061
                       206197)}


@pytest.mark.parametrize("engine, seed", [(e, s) for e, seeds in FOUND.items()
                                          for s in seeds if e != "quality"])
def test_valid_case_found_by_a_long_run(engine, seed):
    case = fc.GENERATORS[engine](seed)
    fails = fc.check_case(case)
    assert not fails, f"{engine} seed {seed} {case.info}: {fails}"


@pytest.mark.parametrize("seed", list(SEEDS) + list(FOUND["quality"]))
def test_quality_report(seed):
    fails = fc.check_quality(seed)
    assert not fails, fails


def test_the_checks_catch_a_broken_engine():
    """The harness itself: an engine that returns the straight line turned by a fixed world
    rotation (not rigid-equivariant), drops key 1 at t = 1, and modifies its input must fail
    all three checks."""
    case = fc.GENERATORS["mesh"](3)
    turn = fc.random_rotation(np.random.default_rng(0))

    def bad(keys, t):
        t = np.asarray(t, dtype=float)
        w = np.minimum(t, 0.9)[..., None, None]
        keys[0][0, 0] += 0.0  # touch, no change
        out = ((1 - w) * keys[0] + w * keys[1]) @ turn.T
        keys[1][0] *= 1.0 + 1e-3  # changes the caller's array
        return out

    case.run = bad
    case.key_check = True
    fails = " ".join(fc.check_case(case))
    assert "key 0 at t=0 " in fails and "key 1 at t=1 " in fails
    assert "modified" in fails
    assert "rigid" in fails


def test_a_closure_case_beyond_its_bar_is_judged_by_its_converged_solves():
    """The harness: where a closure case's placements disagree by more than its bar, the
    check passes only if the converged solves of both placements agree to RIGID_REL. With
    the bar at zero the converged runs decide: the engine's own pass, a converged run that
    depends on the placement (a fixed world turn) fails."""
    case = fc.GENERATORS["mesh"](31071)
    assert case.converged is not None
    case.rigid_rel = 0.0
    assert not fc.check_case(case)
    turn = fc.random_rotation(np.random.default_rng(1))
    good = case.converged
    case.converged = lambda keys, t: good(keys, t) @ turn.T
    fails = " ".join(fc.check_case(case))
    assert "not rigid-equivariant" in fails and "converged" in fails
