"""The mesh closure's repair (``mesh_repair``): the straight line's code measured on the region
only is the whole code (``intrinsic_code``) bit for bit, the repaired region does not hang on
where the frame solve stopped, a pass's local frame solve is the dense solve of its rows, and
the unfolding moves a fold back onto the straight line's shape."""

import numpy as np
import pytest

from addon.core import mesh_closure, mesh_repair
from addon.core.anchor import slerp_rotations
from addon.core.frames import matrix_from_quat, quat_from_matrix
from addon.core.mesh_closure import MeshClosure
from addon.core.rotations import rotations_from_two_rows
from tests.core.poses import load_pair
from tests.core.test_mesh_folds import folded, hinged_sheet
from tests.shapes import cylinder_grid, quads_to_triangles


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


@pytest.mark.parametrize("with_orphan", [False, True])
def test_region_code_is_the_whole_code(with_orphan):
    v0, v1, tris = grid_keys()
    closure = MeshClosure(v0, v1, tris)
    assert closure._degenerate.size >= 2  # the collapsed vertex's triangles and the line
    f = 0.4
    line = closure.straight_line(f)
    whole_rel, whole_local = closure.intrinsic_code(line)
    code = mesh_repair.RegionCode(closure, line)
    n_grid = tris.shape[0] - 1
    rng = np.random.default_rng(3)
    mask = np.zeros(closure.n_triangles, dtype=bool)
    for step in range(3):  # a region that grows, as over the repair passes
        mask |= rng.random(closure.n_triangles) < 0.15
        mask[n_grid] = with_orphan and step == 2
        pulled = mask[closure.pairs[:, 0]] | mask[closure.pairs[:, 1]]
        sel = np.flatnonzero(pulled)
        rel, got_local = code.rows(sel, np.flatnonzero(mask))
        np.testing.assert_array_equal(rel, whole_rel[sel])
        np.testing.assert_array_equal(got_local, whole_local[mask])
    assert (code.whole is not None) == with_orphan


#: How far an edge's relative deviation moves between the default tolerance and a tighter
#: one (the frame solve stopped later): the lion's worst at t = 0.5 moves 0.007.
STOPPING_POINT_SHIFT = 0.02


@pytest.mark.parametrize("name", ["elephant", "lion"])
def test_repaired_region_does_not_hang_on_the_stopping_point(name, monkeypatch):
    """The default tolerance and a tighter one (the frame solve stopped later) repair the
    same triangles at t = 0.5, where both characters need a repair, but for edges whose
    deviation sits at the repair's threshold (``REPAIR_EDGE``, or the straight line's own
    deviation where that is larger): an edge off by 0.4998 at one stopping point and 0.5068
    at the other (the lion's, under numpy 2's roundings) is in one region and not the other.
    So pass by pass, the edges that call for a repair are the same in both solves except
    such edges, and so are the folds."""
    passes = []
    weights = mesh_repair.repair_weights

    def recorded(closure, x, f, line):
        dev, ok = closure.meter.edge_deviation(x, f)
        bad = ok & (dev > mesh_repair.REPAIR_EDGE) & (dev > line.dev)
        folds = closure.meter.folded_triangles(x) & ~line.folded
        # the two thresholds an edge's deviation is held against
        passes[-1].append((bad, dev, np.maximum(line.dev, mesh_repair.REPAIR_EDGE), folds))
        return weights(closure, x, f, line)

    monkeypatch.setattr(mesh_repair, "repair_weights", recorded)
    v0, v1, faces = load_pair(name)
    for tol in (mesh_closure.DEFAULT_TOL, 0.4 * mesh_closure.DEFAULT_TOL):
        passes.append([])
        MeshClosure(v0, v1, faces, tol=tol).solve(0.5)
        assert passes[-1][0][0].any() or passes[-1][0][2].any(), (name, tol)
    assert len(passes[0]) == len(passes[1])
    for (bad0, dev0, bar, folds0), (bad1, dev1, _, folds1) in zip(*passes):
        differ = np.flatnonzero(bad0 != bad1)
        at_threshold = np.minimum(np.abs(dev0[differ] - bar[differ]),
                                  np.abs(dev1[differ] - bar[differ]))
        assert np.all(at_threshold < STOPPING_POINT_SHIFT), (name, differ, dev0[differ],
                                                             dev1[differ], bar[differ])
        np.testing.assert_array_equal(folds0, folds1)


@pytest.mark.parametrize("lie_step", [False, True])
def test_a_repair_pass_solves_the_frames_of_its_domain_against_the_rest_held(lie_step,
                                                                             monkeypatch):
    """The repair's local frame solve (the region plus halo free, every other frame held)
    against a direct dense solve of the same rows of the connection Laplacian, assembled
    here from the pairs: A_kk += w I, A_ll += w I, A_kl = -w R_kl, A_lk = -w R_kl^T. A
    halo of 2 rings, so that the small mesh keeps held triangles. From the held frames or
    from their Lie step (which starts nearer: a lower initial residual)."""
    monkeypatch.setattr(mesh_repair, "REPAIR_HALO", 2)
    monkeypatch.setattr(mesh_repair, "LIE_STEP_MIN_TRIANGLES", 0 if lie_step else 10 ** 9)
    v0, quads = cylinder_grid(12, 10, 0.3, 2.0)
    tris = quads_to_triangles(quads)
    th = np.radians(120.0) * np.clip(v0[:, 2] / 2.0, 0.0, 1.0) ** 2
    v1 = np.c_[v0[:, 0], np.cos(th) * v0[:, 1] - np.sin(th) * v0[:, 2],
               np.sin(th) * v0[:, 1] + np.cos(th) * v0[:, 2]]
    mc = MeshClosure(v0, v1, tris, tol=1e-13, frame_maxiter=2000)
    f = 0.5
    rel = mc.relative_rotations(f)
    frames = mc.solve_frames(f, rel)
    # a changed code in a patch of triangles (its hinges turned by 0.4 rad), other weights
    rng = np.random.default_rng(3)
    pull = np.zeros(mc.n_triangles)
    pull[rng.choice(mc.n_triangles, 3, replace=False)] = 1.0
    changed = np.flatnonzero(pull[mc.pairs[:, 0]] + pull[mc.pairs[:, 1]] > 0)
    turn = matrix_from_quat(np.array([[np.cos(0.2), np.sin(0.2), 0.0, 0.0]]))[0]
    rel_r = rel.copy()
    rel_r[changed] = rel[changed] @ turn
    weight = mc.pair_weight * rng.uniform(0.5, 1.5, mc.pair_weight.size)
    free = mesh_repair.repair_domain(mc, pull)
    assert 0 < free.size < mc.n_triangles - 20  # a real subsystem, with held triangles
    code = lambda index: (rel_r[index], weight[index])  # noqa: E731
    mc.last_report = {}
    out = mesh_repair.solve_frames_local(mc, code, frames, free)
    held = np.setdiff1d(np.arange(mc.n_triangles), free)
    assert np.array_equal(out[held], frames[held])
    into = frames.copy()  # in place: the same frames, in the array handed in
    assert mesh_repair.solve_frames_local(mc, code, into, free, in_place=True) is into
    np.testing.assert_array_equal(into, out)
    if lie_step:  # the same solve from the held frames starts farther
        start = mc.last_report["frames"]["initial_residual"]
        monkeypatch.setattr(mesh_repair, "LIE_STEP_MIN_TRIANGLES", 10 ** 9)
        mc.last_report = {}
        mesh_repair.solve_frames_local(mc, code, frames, free)
        assert start < 0.9 * mc.last_report["frames"]["initial_residual"]
    # dense reference in the anchors' gauge (G = F^T A_anchor, first two columns)
    n_tri = mc.n_triangles
    dense = np.zeros((3 * n_tri, 3 * n_tri))
    for (k, l), w, r in zip(mc.pairs, weight, rel_r):
        dense[3 * k:3 * k + 3, 3 * k:3 * k + 3] += w * np.eye(3)
        dense[3 * l:3 * l + 3, 3 * l:3 * l + 3] += w * np.eye(3)
        dense[3 * k:3 * k + 3, 3 * l:3 * l + 3] -= w * r
        dense[3 * l:3 * l + 3, 3 * k:3 * k + 3] -= w * r.T
    anchor = frames[mc.anchor_tris][mc.tri_comp]
    g = (np.swapaxes(frames, 1, 2) @ anchor)[..., :2].reshape(3 * n_tri, 2)
    rows_f = (3 * free[:, None] + np.arange(3)).reshape(-1)
    rows_h = (3 * held[:, None] + np.arange(3)).reshape(-1)
    g_free = np.linalg.solve(dense[np.ix_(rows_f, rows_f)],
                             -dense[np.ix_(rows_f, rows_h)] @ g[rows_h])
    want = anchor[free] @ rotations_from_two_rows(
        np.swapaxes(g_free.reshape(free.size, 3, 2), 1, 2))
    assert np.abs(out[free] - want).max() < 1e-9
    assert np.abs(out[free] - frames[free]).max() > 1e-3  # the changed code moved them


def test_folds_left_after_the_repair_are_unfolded_toward_the_straight_line():
    """A fold on the positions alone (one vertex pushed through its neighbourhood of an
    otherwise exact in-between, as slivers of eyelids flip): the unfolding moves the patch
    back onto the straight line's shape (exact in the limit of its rotation fits, which start
    from the rigid fit of the pushed patch: 1e-6 of the size after its ten), and says how
    many vertices it moved."""
    pts, tris = hinged_sheet()
    v0, v1 = pts, folded(pts, np.radians(60))
    mc = MeshClosure(v0, v1, tris)
    f = 0.5
    line = mc.straight_line(f)
    pushed = line.copy()
    vertex = 2 * 10 + 4  # an interior vertex of the flat half, not a fixed one
    assert vertex not in mc.fixed_vertices
    pushed[vertex, 1] += 0.3  # across its neighbours: their normals turn over
    line_folded = mc.meter.folded_triangles(line)
    assert not line_folded.any()
    assert mc.meter.folded_triangles(pushed).any()
    mc.last_report = {}
    line_worst = float(mc.meter.edge_deviation(line, f)[0].max())
    out = mesh_repair.unfold(mc, pushed, f, line, line_folded, line_worst)
    assert not mc.meter.folded_triangles(out).any()
    assert np.abs(out - line).max() < 1e-5
    assert np.abs(pushed - line).max() > 0.29  # the fold was far from it
    assert mc.last_report["unfolded_vertices"] > 0


def whole_mesh_repair(closure, f, line, local, rel, frames, x, initial):
    """The repair's passes computed on whole-mesh arrays, as they were before the repair
    kept its code and its frame system region-sized: the straight line's whole code
    (``intrinsic_code``), full copies of the relative rotations, in-frame edges and pair
    weights with the region's rows moved, and a fresh frames array per pass."""
    line_rel, line_local = closure.intrinsic_code(line)
    measures = mesh_repair.LineMeasures(closure.meter, line, f)
    tri_pull = np.zeros(closure.n_triangles)
    x_folded = None
    for step in range(closure.repair_passes):
        more, x_folded = mesh_repair.repair_weights(closure, x, f, measures)
        if more is None:
            break
        more = np.maximum(tri_pull, more)
        if step > 0 and np.array_equal(more, tri_pull):
            break
        tri_pull, x_folded = more, None
        pull = np.maximum(tri_pull[closure.pairs[:, 0]], tri_pull[closure.pairs[:, 1]])
        sel = np.flatnonzero(pull > 0)
        rel_r = rel.copy()
        rel_r[sel] = matrix_from_quat(slerp_rotations(
            quat_from_matrix(rel[sel]), quat_from_matrix(line_rel[sel]), pull[sel]))
        pulled = tri_pull > 0
        local_r = local + tri_pull[:, None, None] * (
            np.where(pulled[:, None, None], line_local, local) - local)
        weight_r = np.maximum(closure.pair_weight, pull)
        frames = mesh_repair.solve_frames_local(
            closure, lambda index: (rel_r[index], weight_r[index]), frames,
            mesh_repair.repair_domain(closure, tri_pull))
        x = closure.solve_positions(f, frames, local_r, initial, previous=x)
    if x_folded is None:
        x_folded = closure.meter.folded_triangles(x)
    if x_folded.any():
        x = mesh_repair.unfold(closure, x, f, line, measures.folded, measures.worst, x_folded)
    return x


@pytest.mark.parametrize("seed, f", [(0, 0.4), (1, 0.3), (2, 0.6)])
def test_the_region_sized_repair_is_the_whole_mesh_computation(seed, f, monkeypatch):
    """The repair (region-sized code, the pairs touching its domain only, frames updated in
    place) gives bit for bit what its passes give computed on whole-mesh arrays, on a
    crumpled sheet that the repair pulls toward the straight line over two passes. A halo
    of 2 rings, so that each pass holds triangles."""
    monkeypatch.setattr(mesh_repair, "REPAIR_HALO", 2)
    pts, tris = hinged_sheet(12)
    rng = np.random.default_rng(seed)
    v0 = pts + 0.025 * rng.standard_normal(pts.shape)
    v1 = folded(pts, np.radians(100)) + 0.05 * rng.standard_normal(pts.shape)
    domains = []
    domain = mesh_repair.repair_domain

    def recorded(closure, tri_pull):
        out = domain(closure, tri_pull)
        domains.append((np.count_nonzero(tri_pull), out.size))
        return out

    monkeypatch.setattr(mesh_repair, "repair_domain", recorded)
    got = MeshClosure(v0, v1, tris).solve(f)
    assert len(domains) == 2 and 0 < domains[0][0] < domains[1][0]  # two passes, grown
    assert all(size < tris.shape[0] - 50 for _, size in domains)  # with held triangles
    monkeypatch.setattr(mesh_closure, "repair", whole_mesh_repair)
    want = MeshClosure(v0, v1, tris).solve(f)
    np.testing.assert_array_equal(got, want)
