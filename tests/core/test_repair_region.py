"""The mesh closure's repair: its region growth and the straight line's code measured on the
region only are the plain computations' (``_dilate``, ``intrinsic_code``) bit for bit, and
the repaired region does not hang on where the frame solve stopped."""

import numpy as np
import pytest

from addon.core import mesh_closure as mc
from addon.core.mesh_closure import MeshClosure, _RegionCode
from tests.core.poses import load_pair


def grid_keys(n=9):
    """An n x n grid (triangulated) flat in key 0 and bent in key 1, a tiny separate
    triangle whose corners are on one line in both keys (degenerate, no host in its
    component), and one vertex of the grid moved onto its neighbour in key 0 (degenerate
    triangles with a host)."""
    u, v = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    flat = np.c_[u.ravel(), v.ravel(), np.zeros(n * n)]
    angle = 0.15 * flat[:, 0]
    bent = np.c_[np.sin(angle) / 0.15, flat[:, 1], (1 - np.cos(angle)) / 0.15]
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    line = np.array([[20.0, 0, 0], [21.0, 0, 0], [22.0, 0, 0]])
    v0 = np.r_[flat, line]
    v1 = np.r_[bent, line * 1.5]
    v0[idx[4, 4]] = v0[idx[4, 5]]
    tris = np.r_[tris, [[n * n, n * n + 1, n * n + 2]]]
    return v0, v1, tris


def _dilate(mask, tris, rings):
    """The plain dilation: a vertex joins when a triangle at it has a vertex in the mask."""
    for _ in range(rings):  # loop over rings
        mask = mask.copy()
        mask[tris[mask[tris].any(axis=1)].reshape(-1)] = True
    return mask


@pytest.mark.parametrize("rings", [1, 2, 5, 16])
def test_grown_region_is_the_dilation(rings):
    v0, v1, faces = load_pair("lion")
    closure = MeshClosure(v0, v1, faces, repair_passes=0)
    rng = np.random.default_rng(rings)
    for share in (0.0005, 0.01, 0.2):
        mask = rng.random(closure.n_vertices) < share
        np.testing.assert_array_equal(closure._grow_region(mask, rings),
                                      _dilate(mask, closure.tris, rings))


@pytest.mark.parametrize("with_orphan", [False, True])
def test_region_code_is_the_whole_code(with_orphan):
    v0, v1, tris = grid_keys()
    closure = MeshClosure(v0, v1, tris)
    assert closure._degenerate.size >= 2  # the collapsed vertex's triangles and the line
    f = 0.4
    line = closure.straight_line(f)
    local = closure.local_edges(f)
    whole_rel, whole_local = closure.intrinsic_code(line)
    code = _RegionCode(closure, line, local)
    n_grid = tris.shape[0] - 1
    rng = np.random.default_rng(3)
    mask = np.zeros(closure.n_triangles, dtype=bool)
    for step in range(3):  # a region that grows, as over the repair passes
        mask |= rng.random(closure.n_triangles) < 0.15
        mask[n_grid] = with_orphan and step == 2
        pulled = mask[closure.pairs[:, 0]] | mask[closure.pairs[:, 1]]
        sel = np.flatnonzero(pulled)
        rel, got_local = code.rows(sel, mask)
        np.testing.assert_array_equal(rel, whole_rel[sel])
        np.testing.assert_array_equal(got_local[mask], whole_local[mask])
        np.testing.assert_array_equal(got_local[~mask], local[~mask])
    assert (code.whole is not None) == with_orphan


@pytest.mark.parametrize("name", ["elephant", "lion"])
def test_repaired_region_does_not_hang_on_the_stopping_point(name, monkeypatch):
    """The default tolerance and a tighter one (the frame solve stopped later) repair the
    same triangles at t = 0.5, where both characters need a repair."""
    regions = []
    domain = MeshClosure._repair_domain

    def recorded(self, tri_pull):
        regions.append(np.flatnonzero(tri_pull > 0))
        return domain(self, tri_pull)

    monkeypatch.setattr(MeshClosure, "_repair_domain", recorded)
    v0, v1, faces = load_pair(name)
    found = []
    for tol in (mc.DEFAULT_TOL, 0.4 * mc.DEFAULT_TOL):
        regions.clear()
        MeshClosure(v0, v1, faces, tol=tol).solve(0.5)
        assert regions, (name, tol)
        found.append(regions[-1])
    np.testing.assert_array_equal(found[0], found[1])
