"""Hinges folded to nearly 180 degrees: the fold case of real characters (eyelids, lips),
small and procedural, with the isometric fold as the ground truth."""

import numpy as np

from addon.core.frames import rigid_fit
from addon.core.mesh import blend_mesh
from addon.core.quality import quality_report


def hinged_sheet(n=9):
    """A square sheet x in [-1, 1], y in [0, 1] (triangulated grid), hinged along x = 0."""
    u = np.linspace(-1.0, 1.0, 2 * n + 1)
    w = np.linspace(0.0, 1.0, n + 1)
    uu, ww = np.meshgrid(u, w, indexing="ij")
    pts = np.c_[uu.ravel(), ww.ravel(), np.zeros(uu.size)]
    idx = np.arange(uu.size).reshape(uu.shape)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    return pts, tris


def folded(pts, angle):
    """The flap x > 0 turned about the hinge (the y axis) by ``angle`` radians: isometric."""
    x = np.maximum(pts[:, 0], 0.0)
    out = pts.copy()
    out[:, 0] = np.where(pts[:, 0] > 0, x * np.cos(angle), pts[:, 0])
    out[:, 2] = np.where(pts[:, 0] > 0, x * np.sin(angle), 0.0)
    return out


def shape_error(x, ref):
    rot, shift = rigid_fit(x, ref)
    return float(np.abs(x @ rot.T + shift - ref).max())


def test_hinge_folded_to_178_degrees_in_one_key():
    pts, tris = hinged_sheet()
    v0, v1 = pts, folded(pts, np.radians(178))
    for f in (0.25, 0.5, 0.75):
        x = blend_mesh(v0, v1, tris, f)
        truth = folded(pts, np.radians(178) * f)
        assert shape_error(x, truth) < 1e-6, f
        line = (1 - f) * v0 + f * v1
        assert shape_error(line, truth) > 0.05  # the straight line shrinks the flap
        q = quality_report(x, v0, v1, tris, f)
        assert q["edge_max"] < 1e-6 and q["flipped"] == 0


def test_fold_passing_through_180_degrees_takes_the_short_way():
    """+170 -> -170 degrees: the flap passes through the fully folded state (20 degrees of
    motion), as the straight line does, not the long way round through the flat sheet (340
    degrees), which a blend of the raw angles would take."""
    pts, tris = hinged_sheet()
    v0, v1 = folded(pts, np.radians(170)), folded(pts, np.radians(190))
    for f in (0.25, 0.5, 0.75):
        x = blend_mesh(v0, v1, tris, f)
        truth = folded(pts, np.radians(170 + 20 * f))
        assert shape_error(x, truth) < 1e-6, f
        flat = folded(pts, np.radians(170 * (1 - f) - 170 * f))
        assert shape_error(x, flat) > 0.1


def test_repair_pulls_a_crumpled_sheet_toward_the_straight_line():
    """A noisy sheet creased by 100 degrees (small triangles turned far between the keys):
    the plain least squares folds more triangles than the straight line; with the repair
    (the default) it folds no more, and the solve reports what it repaired."""
    from addon.core.mesh_closure import MeshClosure

    pts, tris = hinged_sheet(12)
    rng = np.random.default_rng(0)
    v0 = pts + 0.025 * rng.standard_normal(pts.shape)
    v1 = folded(pts, np.radians(100)) + 0.05 * rng.standard_normal(pts.shape)
    line = quality_report(0.5 * (v0 + v1), v0, v1, tris, 0.5)
    # the premise on the least-squares solution itself: at the default tolerance the plain
    # solve of this small sheet stops where the rounding of its preconditioner puts it
    plain = MeshClosure(v0, v1, tris, repair_passes=0, tol=1e-9).solve(0.5)
    assert quality_report(plain, v0, v1, tris, 0.5)["flipped"] > line["flipped"]
    mc = MeshClosure(v0, v1, tris)
    q = quality_report(mc.solve(0.5), v0, v1, tris, 0.5)
    assert q["flipped"] <= line["flipped"]
    assert q["edge_max"] <= line["edge_max"]
    assert mc.last_report["repaired_triangles"] > 0


def test_against_line_names_folds_the_straight_line_does_not_have():
    """The plain least squares (no repair) of the crumpled sheet folds more than the straight
    line: ``against_line`` says so and points at a triangle folded there but not in the
    straight line (measured here from the normals directly)."""
    from addon.core.mesh_closure import MeshClosure
    from addon.core.quality import QualityMeter

    pts, tris = hinged_sheet(12)
    rng = np.random.default_rng(0)
    v0 = pts + 0.025 * rng.standard_normal(pts.shape)
    v1 = folded(pts, np.radians(100)) + 0.05 * rng.standard_normal(pts.shape)
    plain = MeshClosure(v0, v1, tris, repair_passes=0).solve(0.5)
    out = QualityMeter(v0, v1, tris).against_line(plain, 0.5)
    assert "folds" in out["worse_than_line"] and out["new_folds"] > 0

    def folded_by_normals(x):
        n = np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]])
        n0 = np.cross(v0[tris[:, 1]] - v0[tris[:, 0]], v0[tris[:, 2]] - v0[tris[:, 0]])
        n1 = np.cross(v1[tris[:, 1]] - v1[tris[:, 0]], v1[tris[:, 2]] - v1[tris[:, 0]])
        bad = np.zeros(len(tris), int)
        deg = np.zeros(len(tris), int)
        edge_tris = {}
        for t, tri in enumerate(tris):  # a small sheet: a loop is fine in a test
            for i in range(3):
                edge_tris.setdefault(tuple(sorted((tri[i], tri[(i + 1) % 3]))), []).append(t)
        for k, l in (e for e in edge_tris.values() if len(e) == 2):
            deg[[k, l]] += 1
            if n0[k] @ n0[l] > 0 and n1[k] @ n1[l] > 0 and n[k] @ n[l] < 0:
                bad[[k, l]] += 1
        return 2 * bad > deg

    new = folded_by_normals(plain) & ~folded_by_normals(0.5 * (v0 + v1))
    assert out["new_folds"] == int(new.sum())
    assert out["flipped_vertex"] in tris[new]
