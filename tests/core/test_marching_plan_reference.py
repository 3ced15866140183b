"""The vectorized marching plan (all levels at once) against the plain level-by-level march.

The reference below is the march written the direct way: a frontier loop that, level by
level, ranks the known triangles around each frontier vertex for each new neighbour (wings
first, then shape quality, ties to the lowest C and incidence). ``plan_mesh`` must give the
same order, parents and levels on grids, shuffled vertex ids, several components with loose
vertices, and hubs (vertices with many neighbours one level down).
"""

import numpy as np
import pytest

from addon.core import graph
from addon.core import marching as mc
from addon.core.topology import triangulate, unique_edges


def csr(rows, cols, n):
    """CSR (indptr, indices) of the relation rows -> cols (by a stable sort of the rows)."""
    order = np.argsort(rows, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return indptr, cols[order]


def reference_march(n, tris, quality, roots):
    """(order, parents, level_starts, loose) by an explicit loop over levels."""
    edges = unique_edges(tris, n)  # topology's own edge list, not the plan's fast path
    v_ptr, v_idx = csr(np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]], n)
    t_ptr, t_inc = csr(tris.reshape(-1), np.arange(tris.size), n)
    known = np.zeros(n, dtype=bool)
    known[roots.reshape(-1)] = True
    frontier = np.unique(roots)
    order, parents, sizes = [], [], []
    edge_set = set(map(tuple, edges.tolist()))
    while frontier.size:
        src, dst = graph.gather(v_ptr, v_idx, frontier)
        keep = ~known[dst]
        src, dst = src[keep], dst[keep]
        if not dst.size:
            break
        tri_known = known[tris].all(axis=1)
        best = {}
        # candidates in the rule's tie order: C ascending, then C's incidences ascending
        for c, d in sorted(zip(src.tolist(), dst.tolist())):
            for inc in t_inc[t_ptr[c]:t_ptr[c + 1]].tolist():
                t, k = divmod(inc, 3)
                if not tri_known[t]:
                    continue
                nxt, prv = tris[t, (k + 1) % 3], tris[t, (k + 2) % 3]
                wing_n = (min(nxt, d), max(nxt, d)) in edge_set
                wing_p = (min(prv, d), max(prv, d)) in edge_set
                score = ((wing_n or wing_p) and quality[t] > mc.WING_MIN) * 2.0 + quality[t]
                if d not in best or score > best[d][0]:
                    best[d] = (score, t, k, wing_p and not wing_n)
        level = sorted(best)
        for d in level:
            _, t, k, flip = best[d]
            a = tris[t, (k + 1) % 3] if flip else tris[t, (k + 2) % 3]
            b = tris[t, (k + 2) % 3] if flip else tris[t, (k + 1) % 3]
            order.append(d)
            parents.append((a, b, tris[t, k]))
        known[level] = True
        sizes.append(len(level))
        frontier = np.array(level, dtype=np.int64)
    return (np.array(order, dtype=np.int64), np.array(parents, dtype=np.int64).reshape(-1, 3),
            np.r_[0, np.cumsum(sizes)].astype(np.int64), np.flatnonzero(~known))


def grid(side, rng):
    i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    v0 = np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], 1).astype(float)
    a = (i[:-1, :-1] * side + j[:-1, :-1]).ravel()
    tris, _ = triangulate(np.stack([a, a + 1, a + side + 1, a + side], 1), side * side)
    v1 = v0 + rng.normal(0.0, 0.2, v0.shape)
    return v0, v1, tris


def tube_with_caps(rings=9, around=24):
    """A tube closed by two fans: each cap's hub has ``around`` neighbours one level down."""
    i, j = np.meshgrid(np.arange(rings), np.arange(around), indexing="ij")
    pts = np.c_[np.cos(2 * np.pi * j.ravel() / around), np.sin(2 * np.pi * j.ravel() / around),
                0.3 * i.ravel()]
    a = (i[:-1] * around + j[:-1]).ravel()
    b = (i[:-1] * around + (j[:-1] + 1) % around).ravel()
    ring = np.arange(around)
    hub0, hub1 = rings * around, rings * around + 1
    tris = np.concatenate([
        np.c_[a, b, b + around], np.c_[a, b + around, a + around],
        np.c_[(ring + 1) % around, ring, np.full(around, hub0)],
        np.c_[(rings - 1) * around + ring, (rings - 1) * around + (ring + 1) % around,
              np.full(around, hub1)],
    ])
    pts = np.concatenate([pts, [[0, 0, -0.2], [0, 0, 0.3 * rings]]])
    bent = pts.copy()
    bent[:, 0] *= 1.0 + pts[:, 2]
    return pts, bent, tris


def cases():
    rng = np.random.default_rng(4)
    v0, v1, tris = grid(12, rng)
    yield "grid", v0, v1, tris, 0
    perm = rng.permutation(len(v0))
    inv = np.argsort(perm)
    yield "shuffled", v0[perm], v1[perm], inv[tris], 7
    m = len(v0)
    two = np.concatenate([tris, tris[: len(tris) // 2] + m])
    k0 = np.concatenate([v0, v0 + 30.0, np.zeros((2, 3))])
    k1 = np.concatenate([v1, v1 - 9.0, np.ones((2, 3))])
    yield "components", k0, k1, two, m + 3
    flat = np.c_[v0[:, :2], np.zeros(m)]
    yield "equal quality ties", flat, flat * 2.0, tris, 0
    p0, p1, tt = tube_with_caps()
    yield "hubs", p0, p1, tt, 0
    yield "hubs, anchor at a hub", p0, p1, tt, len(p0) - 1


@pytest.mark.parametrize("case", list(cases()), ids=lambda c: c[0])
def test_plan_equals_the_level_by_level_march(case):
    _, v0, v1, tris, anchor = case
    n = len(v0)
    plan = mc.plan_mesh(n, tris, keys=(v0, v1), anchor_vertex=anchor)
    quality = np.minimum(mc.triangle_quality(v0, tris), mc.triangle_quality(v1, tris))
    # the rule compares qualities on a grid of QUALITY_STEP (ties by topology, not noise)
    quality = np.round(quality / mc.QUALITY_STEP) * mc.QUALITY_STEP
    order, parents, starts, loose = reference_march(n, tris, quality, plan.roots)
    assert plan.n_levels > 2
    np.testing.assert_array_equal(plan.order, order)
    np.testing.assert_array_equal(plan.parents, parents)
    np.testing.assert_array_equal(plan.level_starts, starts)
    np.testing.assert_array_equal(plan.loose, loose)
