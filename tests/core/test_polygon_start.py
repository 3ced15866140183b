"""Closed polygons: the chain start is chosen from the keys, the anchor only places the result.

QA found that a 40-point circle blended into a saddle ellipse closed or failed ("edge k would
get the negative length") depending on anchor_index, because the chain started at the anchor
and the open in-between's gap (what closure must remove) depends on the start.
"""


import numpy as np
import pytest

from addon.core import blend_polyline
from addon.core import frames as fr
from addon.core import polygon as pg
from addon.core import polyline_closure as plz
from addon.core import polyline_code as plc
from addon.core.errors import MorphError

TIMES = np.array([0.0, 0.25, 0.5, 0.75, 1.0])


def circle_to_saddle(n=40):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring0 = np.column_stack([np.cos(a), np.sin(a), 0 * a])
    ring1 = np.column_stack([np.cos(a), 0.4 * np.sin(a), 0.3 * np.sin(2 * a)])
    return ring0, ring1


def open_gap(p0, p1, start, f=0.5, frame="transport"):
    """|P_m - P_0| of the unclosed in-between whose chain starts at ``start``."""
    c0, c1 = pg.encode_pair(p0, p1, True, 0, frame, start=start)
    chain, _ = plc.reconstruct_chain(*pg.interpolate_codes(c0, c1, np.array([f])), frame)
    return np.linalg.norm(chain[0, -1] - chain[0, 0])


def kabsch_residual(a, b):
    r, t = fr.rigid_fit(a, b)
    return np.max(np.linalg.norm(a @ r.T + t - b, axis=1))


def closing_gap(ring):
    return np.linalg.norm(np.diff(np.vstack([ring, ring[:1]]), axis=0).sum(0))


def test_the_open_gap_depends_on_the_start_and_a_bad_start_still_closes():
    # why the start matters: the gap of the open in-between doubles between starts, and
    # with the chain started at vertex 10 the unbounded least-squares closure makes an edge
    # negative; the bounded one keeps every edge within [0.5 min, 2 max] of the keys' and
    # closes
    p0, p1 = circle_to_saddle()
    gaps = np.array([open_gap(p0, p1, s) for s in range(40)])
    assert gaps.max() > 2 * gaps.min()
    c0, c1 = pg.encode_pair(p0, p1, True, 0, "transport", start=10)
    chains, _ = plc.reconstruct_chain(*pg.interpolate_codes(c0, c1, np.array([0.25])))
    edges = np.diff(chains, axis=1)
    lengths = np.linalg.norm(edges, axis=-1)
    s, _ = plz.closure_correction(lengths, edges / lengths[..., None])
    assert np.any(lengths + s < 0)
    lo, hi = 0.5 * np.minimum(c0.rho, c1.rho), 2.0 * np.maximum(c0.rho, c1.rho)
    closed = plz.close_chains(chains, 2.0, np.array([0.25]), c0.order, (lo, hi))[0]
    assert np.linalg.norm(closed[-1] - closed[0]) < 1e-12
    new = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    assert np.all(new >= lo * (1 - 1e-9)) and np.all(new <= hi * (1 + 1e-9))
    # the chosen start is (within the tie margin) the best of its candidates, and far from
    # the worst start
    start = pg.closed_chain_start(p0, p1)
    cands = np.unique(np.arange(pg.START_CANDIDATES) * 40 // pg.START_CANDIDATES)
    best = min(open_gap(p0, p1, int(s)) for s in cands)
    assert open_gap(p0, p1, start) <= (1 + pg.START_GAP_TIE) * best
    assert open_gap(p0, p1, start) < 0.6 * gaps.max()


@pytest.mark.parametrize("direction", [1, -1])
def test_every_anchor_of_the_qa_repro_closes(direction):
    p0, p1 = circle_to_saddle()
    idx = np.arange(40)[::direction]
    p0, p1 = p0[idx], p1[idx]
    for anchor_index in (0, 1, 3, 10, 20, 39):
        out = blend_polyline(p0, p1, TIMES, closed=True, anchor_index=anchor_index)
        assert np.max(np.abs(out[0] - p0)) < 1e-9 and np.max(np.abs(out[-1] - p1)) < 1e-9
        for ring in out:
            assert closing_gap(ring) < 1e-9 * 2.0


@pytest.mark.parametrize("dim,frame", [(2, "transport"), (3, "transport"), (3, "osculating")])
def test_closed_shape_depends_on_anchor_index_only_through_placement(dim, frame):
    p0, p1 = circle_to_saddle()
    p0, p1 = p0[:, :dim], p1[:, :dim] + (0.0 if dim == 3 else 0.2 * p1[:, :dim] ** 3)
    t = TIMES[1:-1]
    fit = [blend_polyline(p0, p1, t, closed=True, anchor="fit", anchor_index=a, frame=frame)
           for a in (0, 10, 27)]
    for other in fit[1:]:
        assert np.max(np.abs(other - fit[0])) < 1e-10
    for a in (0, 10, 27):
        placed = blend_polyline(p0, p1, t, closed=True, anchor_index=a, frame=frame)
        for k in range(len(t)):
            assert kabsch_residual(placed[k], fit[0][k]) < 1e-10
        # "interpolate" still moves the anchor vertex on the straight line
        f = t[:, None]
        assert np.allclose(placed[:, a], (1 - f) * p0[a] + f * p1[a], atol=1e-12)


def test_start_choice_is_rigid_invariant_and_ignores_the_anchor():
    p0, p1 = circle_to_saddle()
    rng = np.random.default_rng(7)
    q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    q *= np.sign(np.linalg.det(q))
    start = pg.closed_chain_start(p0, p1)
    assert pg.closed_chain_start(p0 @ q.T + 1.0, p1 @ q.T - 2.0) == start
    for a in (0, 10, 33):
        assert pg.PolylineBlender(p0, p1, closed=True, anchor_index=a).start == start
        code = pg.PolylineBlender(p0, p1, closed=True, anchor_index=a).codes[0]
        assert code.order[0] == start and code.order[code.anchor_vertex] == a


def test_encode_start_round_trip_and_anchor_frame_leaves_the_anchor():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(25, 3))
    for start, a in ((0, 0), (7, 0), (7, 12), (24, 3)):
        code = plc.encode_polyline(p, closed=True, anchor_index=a, start=start)
        assert np.max(np.abs(plc.decode_polyline(code) - p)) < 1e-12
        assert np.array_equal(code.anchor_point, p[a])
        edge = p[(a + 1) % 25] - p[a]
        assert np.allclose(code.anchor_frame[:, 0], edge / np.linalg.norm(edge), atol=1e-12)
    with pytest.raises(MorphError, match="start"):
        plc.encode_polyline(p, closed=True, start=25)
