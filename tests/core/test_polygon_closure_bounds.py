"""The bounded closure of closed polygons: it never refuses a pair of valid keys, keeps
every edge within [0.5 min(l0, l1), 2 max(l0, l1)], closes, and equals the unbounded
least-squares closure where no bound is active."""

import numpy as np
import pytest

from addon import core
from addon.core import polygon as pg
from addon.core import polyline_closure as plz
from addon.core import polyline_code as plc
from tests.core.fuzz_cases import _deform, _loop


def random_pairs(count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        dim = int(rng.choice([2, 3]))
        n = int(rng.integers(3, 30))
        p0 = _loop(rng, n, dim)
        p1 = _loop(rng, n, dim) if rng.random() < 0.5 else _deform(rng, p0, rng.uniform(0, 1))
        yield p0, p1


def ring_lengths(p):
    return np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)


def test_random_closed_pairs_blend_within_the_bounds():
    """5 % of such pairs were refused (an edge would get a negative length) and 3 % had an
    edge below a third of both keys' lengths."""
    for p0, p1 in random_pairs(200, seed=5):
        l0, l1 = ring_lengths(p0), ring_lengths(p1)
        out = core.blend_polyline(p0, p1, np.array([0.25, 0.5, 0.75]), closed=True)
        for shape in out:
            length = ring_lengths(shape)  # includes the closing edge
            assert np.all(length >= 0.5 * np.minimum(l0, l1) * (1 - 1e-9))
            assert np.all(length <= 2.0 * np.maximum(l0, l1) * (1 + 1e-9))


def test_the_closed_chain_closes():
    p0, p1 = next(iter(random_pairs(1, seed=11)))
    c0, c1 = pg.encode_pair(p0, p1, True, 0, "transport")
    chains, _ = plc.reconstruct_chain(*pg.interpolate_codes(c0, c1, np.array([0.3, 0.6])))
    bounds = (0.5 * np.minimum(c0.rho, c1.rho), 2.0 * np.maximum(c0.rho, c1.rho))
    closed = plz.close_chains(chains, 1.0, np.array([0.3, 0.6]), c0.order, bounds)
    size = np.ptp(np.concatenate([p0, p1]), axis=0).max()
    assert np.abs(closed[:, -1] - closed[:, 0]).max() < 1e-9 * size
    assert np.abs(chains[:, -1] - chains[:, 0]).max() > 1e-3 * size  # there was a gap


def test_without_active_bounds_it_is_the_unbounded_closure():
    rng = np.random.default_rng(3)
    checked = 0
    for p0, _ in random_pairs(60, seed=7):
        p1 = _deform(rng, p0, 0.2)
        c0, c1 = pg.encode_pair(p0, p1, True, 0, "transport")
        chains, _ = plc.reconstruct_chain(*pg.interpolate_codes(c0, c1, np.array([0.5])))
        edges = np.diff(chains, axis=1)
        lengths = np.linalg.norm(edges, axis=-1)
        dirs = edges / lengths[..., None]
        s, _ = plz.closure_correction(lengths, dirs)
        lo, hi = 0.5 * np.minimum(c0.rho, c1.rho), 2.0 * np.maximum(c0.rho, c1.rho)
        if not np.all((lengths + s > lo) & (lengths + s < hi)):
            continue
        x, _ = plz.bounded_closure(lengths, dirs, lo, hi)
        assert np.abs(x - (lengths + s)).max() < 1e-12 * lengths.sum()
        checked += 1
    assert checked > 30


@pytest.mark.parametrize("seed", range(6))
def test_active_bounds_satisfy_the_optimality_conditions(seed):
    """An independent certificate: the bounded minimiser of sum (x - l)^2 / l^2 with
    sum x_i d_i = 0 has multipliers lam with x_i = l_i - l_i^2 lam . d_i on the free edges,
    that value at most the lower bound on edges held there and at least the upper one on
    edges held there (KKT)."""
    rng = np.random.default_rng(seed)
    m = 7
    ang = np.sort(rng.uniform(0, 2 * np.pi, m))
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    # lengths x* that close these directions (a feasible point), then the blended lengths
    # off them and bounds just wide enough to hold both: some bounds are active
    x_star = np.zeros(m)
    while not np.all(x_star > 0.2):
        x_star = rng.uniform(0.5, 2.0, m)
        x_star -= np.linalg.lstsq(dirs.T, dirs.T @ x_star, rcond=None)[0]
    lengths = x_star * rng.uniform(0.6, 1.4, m)
    lo, hi = 0.95 * np.minimum(lengths, x_star), 1.05 * np.maximum(lengths, x_star)
    x, rem = plz.bounded_closure(lengths[None], dirs[None], lo, hi)
    x = x[0]
    assert np.linalg.norm(rem) < 1e-12 * lengths.sum() and np.linalg.norm(dirs.T @ x) < 1e-12
    at_lo, at_hi = np.isclose(x, lo, atol=1e-12), np.isclose(x, hi, atol=1e-12)
    free = ~(at_lo | at_hi)
    assert np.all((x >= lo - 1e-12) & (x <= hi + 1e-12))
    # lam from the free edges (least squares), then the conditions on all edges
    a = lengths[free, None] ** 2 * dirs[free]
    lam = np.linalg.lstsq(a, lengths[free] - x[free], rcond=None)[0]
    raw = lengths - lengths ** 2 * (dirs @ lam)
    assert np.allclose(raw[free], x[free], atol=1e-9)
    assert np.all(raw[at_lo] <= lo[at_lo] + 1e-9) and np.all(raw[at_hi] >= hi[at_hi] - 1e-9)
    if seed == 0:
        assert (at_lo | at_hi).any()  # the case is one with active bounds


def test_a_pair_the_closure_refused_blends_as_a_cyclic_spline():
    # closed triangles the unbounded closure refused ("edge would get the negative length")
    p0 = np.array([[1.0, 0.0, 0.0], [-0.5, 0.9, 0.1], [-0.4, -0.8, -0.2]])
    p1 = np.array([[0.2, 0.1, 0.0], [1.3, 0.2, 0.4], [1.0, -0.3, 0.0]])
    c0, c1 = pg.encode_pair(p0, p1, True, 0, "transport", start=pg.closed_chain_start(p0, p1))
    chains, _ = plc.reconstruct_chain(*pg.interpolate_codes(c0, c1, np.array([0.5])))
    edges = np.diff(chains, axis=1)
    lengths = np.linalg.norm(edges, axis=-1)
    s, _ = plz.closure_correction(lengths, edges / lengths[..., None])
    refused_before = bool(np.any(lengths + s < 0))
    frames, _ = core.blend_splines([core.Spline("POLY", p0, cyclic=True)],
                                   [core.Spline("POLY", p1, cyclic=True)], 0.5)
    out = frames[0].points
    assert np.all(np.isfinite(out))
    length = ring_lengths(out)
    assert np.all(length >= 0.5 * np.minimum(ring_lengths(p0), ring_lengths(p1)) * (1 - 1e-9))
    assert refused_before or np.all(length > 0)


def test_in_betweens_move_continuously_also_where_lengths_cannot_close():
    """Where no lengths within the bounds close the chain the penalised form decides the
    lengths, so a small step in t is a small step of the shape (the dual iteration's
    stopping point jumped by 0.13 of the size between t = 0.5 - 1e-9 and 0.5)."""
    worst = 0.0
    rng = np.random.default_rng(17)  # the pairs of test_polygon_swap: one jumped there
    for _ in range(20):
        n = int(rng.integers(3, 25))
        p0 = _loop(rng, n, 3)
        p1 = _deform(rng, p0, rng.uniform(0, 1)) if rng.random() < 0.6 else _loop(rng, n, 3)
        size = np.ptp(np.concatenate([p0, p1]), axis=0).max()
        for frame in ("transport", "osculating"):
            for t in (0.25, 0.5, 0.75):
                a, b = core.blend_polyline(p0, p1, np.array([t - 1e-9, t]), closed=True,
                                           frame=frame)
                worst = max(worst, np.abs(a - b).max() / size)
    assert worst < 1e-6
