"""Quality report: against brute-force loops and shapes with known areas and volumes."""

import itertools

import numpy as np
import pytest

from addon.core.errors import MorphError
from addon.core.frames import matrix_from_quat
from addon.core.quality import QualityMeter, quality_report

CUBE = np.array(list(itertools.product([0.0, 1.0], repeat=3)))
CUBE_QUADS = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]


def grid(k=6):
    x, y = np.meshgrid(np.arange(k, dtype=float), np.arange(k, dtype=float), indexing="ij")
    pts = np.c_[x.ravel(), y.ravel(), np.zeros(k * k)]
    idx = np.arange(k * k).reshape(k, k)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    return pts, tris


def brute_edges(points, v0, v1, faces, f):
    edges = set()
    for face in faces:
        for i in range(len(face)):
            a, b = face[i], face[(i + 1) % len(face)]
            edges.add((min(a, b), max(a, b)))
    devs = []
    for a, b in sorted(edges):
        target = (1 - f) * np.linalg.norm(v0[a] - v0[b]) + f * np.linalg.norm(v1[a] - v1[b])
        devs.append(abs(np.linalg.norm(points[a] - points[b]) - target) / target)
    devs = np.array(devs)
    return np.sqrt(np.mean(devs ** 2)), devs.max(), len(edges)


def brute_folded(points, v0, v1, tris):
    """(T,) mask of the triangles folded against more than half of their edge neighbours in
    ``points`` while facing the same way as them in both keys, by a loop over triangles."""
    def normal(p, t):
        return np.cross(p[t[1]] - p[t[0]], p[t[2]] - p[t[0]])

    mask = np.zeros(len(tris), dtype=bool)
    for i, ti in enumerate(tris):
        nbrs = [j for j, tj in enumerate(tris) if j != i and len(set(ti) & set(tj)) == 2]
        folded = sum(1 for j in nbrs
                     if normal(points, ti) @ normal(points, tris[j]) < 0
                     and normal(v0, ti) @ normal(v0, tris[j]) > 0
                     and normal(v1, ti) @ normal(v1, tris[j]) > 0)
        mask[i] = 2 * folded > len(nbrs)
    return mask


def brute_flipped(points, v0, v1, tris):
    return int(brute_folded(points, v0, v1, tris).sum())


def test_edges_match_brute_force_on_mixed_faces():
    rng = np.random.default_rng(0)
    v0 = CUBE + 0.1 * rng.standard_normal(CUBE.shape)
    v1 = 2.0 * CUBE + 0.1 * rng.standard_normal(CUBE.shape)
    pts = 1.4 * CUBE + 0.1 * rng.standard_normal(CUBE.shape)
    q = quality_report(pts, v0, v1, CUBE_QUADS, 0.3)
    rms, mx, n_edges = brute_edges(pts, v0, v1, CUBE_QUADS, 0.3)
    assert q["n_edges"] == n_edges == 12  # quad edges only, not the fan diagonals
    assert q["edge_rms"] == pytest.approx(rms, rel=1e-12)
    assert q["edge_max"] == pytest.approx(mx, rel=1e-12)


def test_scaled_cube_area_and_volume():
    """Keys: unit cube and 2x cube. The 1.5x cube at f = 0.5 has exact edges, area 13.5
    against the blend 15 (-10%), volume 3.375 against 4.5 (-25%)."""
    q = quality_report(1.5 * CUBE, CUBE, 2.0 * CUBE, CUBE_QUADS, 0.5)
    assert q["closed"] and q["edge_rms"] == pytest.approx(0.0, abs=1e-15)
    assert q["area_change"] == pytest.approx(-0.1, rel=1e-12)
    assert q["volume_change"] == pytest.approx(-0.25, rel=1e-12)
    assert q["flipped"] == 0


def test_report_is_zero_at_the_keys_and_placement_free():
    pts, tris = grid()
    rng = np.random.default_rng(1)
    v0 = pts + 0.05 * rng.standard_normal(pts.shape)
    v1 = pts * [1.0, 2.0, 1.0] + 0.05 * rng.standard_normal(pts.shape)
    q0 = quality_report(v0, v0, v1, tris, 0.0)
    assert q0["edge_max"] < 1e-12 and abs(q0["area_change"]) < 1e-12 and q0["flipped"] == 0
    assert q0["volume_change"] is None and not q0["closed"]
    mid = 0.5 * (v0 + v1) + 0.02 * rng.standard_normal(pts.shape)
    q = quality_report(mid, v0, v1, tris, 0.5)
    rot = matrix_from_quat(np.array([0.3, -0.5, 0.7, 0.2]))
    moved = quality_report(mid @ rot.T + [4.0, -2.0, 9.0], v0, v1, tris, 0.5)
    for key in ("edge_rms", "edge_max", "area_change", "flipped"):
        assert moved[key] == pytest.approx(q[key], rel=1e-9, abs=1e-15)


def test_flipped_triangles_match_brute_force():
    pts, tris = grid(5)
    folded = pts.copy()
    folded[12] = [3.6, 2.2, 0.0]  # interior vertex dragged across its neighbour: folds
    rigid = matrix_from_quat(np.array([0.1, 0.9, -0.3, 0.2]))
    q = quality_report(folded @ rigid.T, pts, pts, tris, 0.5)
    expected = brute_flipped(folded, pts, pts, tris)
    assert expected > 0
    assert q["flipped"] == expected
    # a mirror image of the whole mesh is not "flipped" against its neighbours
    assert quality_report(pts * [1.0, -1.0, 1.0], pts, pts, tris, 0.5)["flipped"] == 0


def test_bad_input_is_named():
    pts, tris = grid(3)
    with pytest.raises(MorphError, match="must all be"):
        quality_report(pts[:-1], pts, pts, tris, 0.5)
    bad = pts.copy()
    bad[4, 2] = np.inf
    with pytest.raises(MorphError, match="vertex 4"):
        quality_report(bad, pts, pts, tris, 0.5)


def test_against_line_names_what_is_worse_and_where():
    """The straight line against itself is never worse; a shape with one edge stretched is
    worse in its worst edge, and the report points at that edge's vertex."""
    from addon.core.quality import QualityMeter

    u, w = np.meshgrid(np.linspace(0, 1, 6), np.linspace(0, 1, 6), indexing="ij")
    v0 = np.c_[u.ravel(), w.ravel(), np.zeros(u.size)]
    v1 = v0 * [1.5, 1.0, 1.0]
    idx = np.arange(36).reshape(6, 6)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    meter = QualityMeter(v0, v1, tris)
    line = 0.5 * (v0 + v1)
    same = meter.against_line(line, 0.5)
    assert same["worse_than_line"] == [] and same["edge_max"] == same["line_edge_max"]
    bent = line.copy()
    bent[14, 2] += 0.3  # one vertex lifted: its edges stretch
    out = meter.against_line(bent, 0.5)
    rms, worst, _ = brute_edges(bent, v0, v1, tris, 0.5)
    line_rms, line_worst, _ = brute_edges(line, v0, v1, tris, 0.5)
    assert rms > line_rms and worst > line_worst  # the lifted vertex: both are worse
    assert out["worse_than_line"] == ["worst edge", "edge rms"]
    assert out["line_edge_rms"] == pytest.approx(line_rms, rel=1e-12)
    assert out["line_edge_max"] == pytest.approx(line_worst, rel=1e-12)
    worst = meter.edges[np.argmax(meter.edge_deviation(bent, 0.5)[0])]
    assert 14 in worst and out["worst_vertex"] == worst[0]


def test_against_line_says_edge_rms_when_only_the_average_is_worse():
    """The straight line stretched by 0.9 of its worst deviation: no edge is off by more than
    the straight line's worst (only its diagonals were off), but on average they are off by
    more (the others now are)."""
    pts, tris = grid(6)
    v0, v1 = pts, pts * [1.5, 1.0, 1.0]  # the straight line's diagonals come out short
    line = 0.5 * (v0 + v1)
    line_rms, line_worst, _ = brute_edges(line, v0, v1, tris, 0.5)
    stretched = line * (1.0 + 0.9 * line_worst)
    rms, worst, _ = brute_edges(stretched, v0, v1, tris, 0.5)
    assert rms > line_rms and worst <= line_worst  # the case this test is about
    out = QualityMeter(v0, v1, tris).against_line(stretched, 0.5)
    assert out["worse_than_line"] == ["edge rms"]
    assert out["edge_rms"] == pytest.approx(rms, rel=1e-12)
    assert out["line_edge_rms"] == pytest.approx(line_rms, rel=1e-12)


def test_against_line_says_folds_where_the_straight_line_does_not_fold():
    """A noisy sheet bent by 170 degrees: the straight line folds a few triangles at the bend.
    An in-between folding fewer triangles, but elsewhere (the flat key with one vertex pushed
    across its neighbours), is worse: the folds are new, whatever their count."""
    pts, tris = grid(8)
    rng = np.random.default_rng(0)
    x = pts[:, 0] - 3.5
    angle = np.radians(170)
    bent = pts.copy()
    bent[:, 0] = np.where(x > 0, 3.5 + x * np.cos(angle), pts[:, 0])
    bent[:, 2] = np.where(x > 0, x * np.sin(angle), 0.0)
    v0 = pts + 0.1 * rng.standard_normal(pts.shape)
    v1 = bent + 0.1 * rng.standard_normal(pts.shape)
    line = 0.5 * (v0 + v1)
    pushed = v0.copy()
    pushed[8 * 2 + 2, 1] += 1.5  # a vertex of the flat half, across its ring
    line_folds = brute_folded(line, v0, v1, tris)
    folds = brute_folded(pushed, v0, v1, tris)
    new = folds & ~line_folds
    assert 0 < folds.sum() <= line_folds.sum() and new.any()  # the case this test is about
    out = QualityMeter(v0, v1, tris).against_line(pushed, 0.5)
    assert "folds" in out["worse_than_line"]
    assert out["flipped"] == folds.sum() and out["line_flipped"] == line_folds.sum()
    assert out["new_folds"] == new.sum()
    assert out["flipped_vertex"] in tris[new]
    # and the straight line against itself has no new folds, however many it has
    same = QualityMeter(v0, v1, tris).against_line(line, 0.5)
    assert same["worse_than_line"] == [] and same["new_folds"] == 0


def test_against_line_measures_the_straight_line_as_a_full_report_does():
    """The straight line's figures beside the in-between's are those of its own report."""
    pts, tris = grid(6)
    rng = np.random.default_rng(3)
    v0 = pts + 0.1 * rng.standard_normal(pts.shape)
    v1 = pts * [1.0, 1.7, 1.0] + 0.1 * rng.standard_normal(pts.shape)
    meter = QualityMeter(v0, v1, tris)
    for f in (0.2, 0.5, 0.9):
        points = (1 - f) * v0 + f * v1 + 0.05 * rng.standard_normal(pts.shape)
        out = meter.against_line(points, f)
        line = quality_report((1 - f) * v0 + f * v1, v0, v1, tris, f)
        assert out["line_edge_rms"] == line["edge_rms"]
        assert out["line_edge_max"] == line["edge_max"]
        assert out["line_flipped"] == line["flipped"]
        assert {k: out[k] for k in line} == quality_report(points, v0, v1, tris, f) | {
            "flipped_vertex": out["flipped_vertex"]}


def test_nan_keys_or_f_are_refused_by_name():
    """NaN edges used to fall into the zero-length bucket and read as a perfect in-between."""
    import pytest

    from addon.core.errors import MorphError
    from addon.core.quality import quality_report

    v0 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    tris = np.array([[0, 1, 2]])
    bad = v0.copy()
    bad[2, 1] = np.nan
    with pytest.raises(MorphError, match="vertex 2 of the key v1"):
        quality_report(v0, v0, bad, tris, 0.5)
    with pytest.raises(MorphError, match="f must be finite"):
        quality_report(v0, v0, v0 * 2, tris, float("nan"))
    with pytest.raises(MorphError, match="f must be a number"):
        quality_report(v0, v0, v0 * 2, tris, "half")


def test_volume_and_zero_edges_at_an_asymmetric_f_against_brute_force():
    """A closed tetrahedron and a copy twice as large: at f = 0.3 the target volume is
    0.7 V0 + 0.3 V1 (f and 1 - f swapped would give 0.3 V0 + 0.7 V1); a duplicated vertex
    (a zero-length edge in both keys) opened to length L in the in-between reads L over the
    mean blended edge length."""
    from addon.core.quality import quality_report

    tet = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    v0, v1 = tet, 2.0 * tet
    vol = lambda p: abs(np.linalg.det(p[1:] - p[0])) / 6  # noqa: E731
    f = 0.3
    points = 1.1 * tet
    rep = quality_report(points, v0, v1, faces, f)
    target = 0.7 * vol(v0) + 0.3 * vol(v1)
    assert rep["volume_change"] == pytest.approx(vol(points) / target - 1, rel=1e-12)
    # a fifth vertex on vertex 3 in both keys, joined by a thin face, opened in the in-between
    v0z, v1z = np.r_[v0, v0[3:4]], np.r_[v1, v1[3:4]]
    faces_z = faces + [[1, 3, 4]]
    opened = np.r_[points, points[3:4] + [0.05, 0, 0]]
    rep = quality_report(opened, v0z, v1z, faces_z, f)
    edges = {tuple(sorted((a, b))) for fc in faces_z for a, b in zip(fc, fc[1:] + fc[:1])}
    blended = [np.linalg.norm((1 - f) * (v0z[a] - v0z[b]) + f * (v1z[a] - v1z[b]))
               for a, b in edges]
    assert rep["zero_edges"] == 1
    assert rep["zero_edge_max"] == pytest.approx(0.05 / np.mean(blended), rel=1e-12)


def test_edges_without_faces_are_measured_as_a_polygon():
    """A ring of edges (a faceless mesh, morphed as a polygon): the meter measures the ring's
    edges against their blended lengths, with no area, volume or folds to report."""
    n = 24
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring0 = np.c_[np.cos(u), np.sin(u), 0 * u]
    ring1 = np.c_[2 * np.cos(u), 0.5 * np.sin(u), 0.3 * np.sin(2 * u)]
    edges = np.c_[np.arange(n), (np.arange(n) + 1) % n][::-1]  # any order and direction
    f = 0.3
    points = (1 - f) * ring0 + f * ring1
    points[5] += [0.2, 0.0, 0.0]  # one vertex off: its two edges deviate
    meter = QualityMeter(ring0, ring1, [], edges=edges)
    report = meter.report(points, f)
    # the same figures computed directly from the ring
    e = np.c_[np.arange(n), (np.arange(n) + 1) % n]
    length = lambda p: np.linalg.norm(p[e[:, 1]] - p[e[:, 0]], axis=1)  # noqa: E731
    target = (1 - f) * length(ring0) + f * length(ring1)
    rel = np.abs(length(points) - target) / target
    assert report["n_edges"] == n and report["n_triangles"] == 0
    assert np.isclose(report["edge_rms"], np.sqrt(np.mean(rel ** 2)))
    assert np.isclose(report["edge_max"], rel.max())
    assert report["worst_vertex"] in (4, 5, 6)
    assert report["area_change"] is None and report["volume_change"] is None
    assert report["flipped"] == 0
    line = meter.against_line(points, f)
    straight = np.abs(length((1 - f) * ring0 + f * ring1) - target) / target
    assert np.isclose(line["line_edge_max"], straight.max())
    assert np.isclose(line["line_edge_rms"], np.sqrt(np.mean(straight ** 2)))
    assert line["worse_than_line"] == (
        (["worst edge"] if rel.max() > straight.max() else [])
        + (["edge rms"] if np.mean(rel ** 2) > np.mean(straight ** 2) else []))
    with pytest.raises(MorphError, match="edges must index"):
        QualityMeter(ring0, ring1, [], edges=[[0, n]])
