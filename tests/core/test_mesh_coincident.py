"""Meshes with coincident vertices: poles (a grid row that is one point), duplicated seams
(two boundary chains on top of each other), zero-area faces and zero-length edges.

Blender meshes have them all (a UV sphere's poles before merging, an unwelded seam, a
collapsed quad). Keys must come back exactly (1e-9 relative) with and without closure, and
no in-between may hold a NaN. The closure used to rebuild every triangle from its side
lengths in its own frame; for a triangle with a 1e-17 side that frame is rounding noise and
x = (a^2 + b^2 - c^2) / 2a is garbage, so the keys came back 0.44 off.
"""

import numpy as np
import pytest

from addon.core import MeshBlender, blend_mesh, sample_surface
from addon.core.frames import matrix_from_quat
from addon.core.mesh_closure import MeshClosure
from addon.core.tolerances import tol
from addon.core.topology import coincident_vertices


def grid_quads(rows, cols):
    """Quad faces (F, 4) of a (rows, cols) vertex grid, row-major."""
    idx = np.arange(rows * cols).reshape(rows, cols)
    return np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)


def ellipsoid_pair():
    """sample_surface ellipsoids: exact poles (a grid line of coincident vertices) and a
    duplicated seam; the second key stretched."""
    g0 = sample_surface("ellipsoid", 8, 12, a=1, b=1, c=1)
    g1 = sample_surface("ellipsoid", 8, 12, a=1, b=2, c=0.5)
    return g0.reshape(-1, 3), g1.reshape(-1, 3), grid_quads(*g0.shape[:2])


def cylinder_grid(nu=12, nv=6, bend=0.0, apex=False):
    """A tube (or a cone with an apex of nu + 1 coincident vertices) whose seam column is an
    exact copy of the first: two coincident boundary chains. ``bend`` curls it about x."""
    ang = np.linspace(0.0, 2 * np.pi, nu + 1)
    ang[-1] = 0.0  # the seam repeats the first column bit for bit
    z = np.linspace(0.0, 2.0, nv + 1)
    radius = (1.0 - z / 2.0) if apex else np.ones_like(z)
    pts = np.stack([radius[:, None] * np.cos(ang), radius[:, None] * np.sin(ang),
                    np.broadcast_to(z[:, None], (nv + 1, nu + 1))], -1).reshape(-1, 3)
    if bend:
        c, s = np.cos(bend * pts[:, 2] / 2), np.sin(bend * pts[:, 2] / 2)
        y, zz = pts[:, 1], pts[:, 2]
        pts = np.c_[pts[:, 0], c * y - s * zz * 0.3, s * y + c * zz]
    return pts, grid_quads(nv + 1, nu + 1)


def collapsed_pair():
    """A flat grid whose key 1 collapses one quad row onto the next (zero-area quads, exact
    zero-length edges) and one vertex onto its neighbour; triangles mixed in with quads."""
    rows, cols = 6, 7
    yy, xx = np.mgrid[0:rows, 0:cols].astype(float)
    v0 = np.c_[xx.ravel(), yy.ravel(), 0.1 * np.sin(xx.ravel())]
    v1 = v0 * [1.0, 1.3, 1.0] + [0.0, 0.0, 0.5]
    v1[cols * 2:cols * 3, 1] = v1[cols * 3:cols * 4, 1]  # row 2 onto row 3
    v1[2] = v1[1]  # a zero-length boundary edge
    quads = grid_quads(rows, cols)
    faces = [list(q) for q in quads[:-3]] + [[q[0], q[1], q[2]] for q in quads[-3:]] \
        + [[q[0], q[2], q[3]] for q in quads[-3:]]
    return v0, v1, faces


def rigid(points, seed):
    rng = np.random.default_rng(seed)
    q = rng.standard_normal(4)
    return points @ matrix_from_quat(q / np.linalg.norm(q)).T + rng.standard_normal(3) * 3


CASES = {
    "ellipsoid poles + duplicated seam": ellipsoid_pair,
    "tube with bit-equal seam": lambda: (*cylinder_grid()[:1], cylinder_grid(bend=1.5)[0],
                                         cylinder_grid()[1]),
    "cone apex + seam": lambda: (*cylinder_grid(apex=True)[:1],
                                 cylinder_grid(bend=2.5, apex=True)[0],
                                 cylinder_grid(apex=True)[1]),
    "collapsed quads and edge": collapsed_pair,
}


def size(v):
    return float(np.linalg.norm(np.ptp(v, axis=0)))


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("closure", [True, False])
@pytest.mark.parametrize("moved", [False, True])
@pytest.mark.parametrize("weld", [True, False])
def test_keys_exact_and_in_betweens_finite(case, closure, moved, weld):
    """weld=False keeps every zero-area triangle and zero-length edge in the solve (the
    degenerate-frame rules); weld=True merges what coincides in both keys first."""
    v0, v1, faces = CASES[case]()
    if moved:  # the keys anywhere: nothing may depend on the placement
        v0, v1 = rigid(v0, 1), rigid(v1, 2)
    t = np.linspace(0.0, 1.0, 9)
    out = blend_mesh(v0, v1, faces, t, closure=closure, weld=weld)
    assert np.all(np.isfinite(out))
    assert np.abs(out[0] - v0).max() < tol.key_exact * size(v0)
    assert np.abs(out[-1] - v1).max() < tol.key_exact * size(v1)
    # in-betweens stay between the keys' sizes (no blow-up from a noise frame)
    for shape in out[1:-1]:
        assert size(shape) < 1.5 * max(size(v0), size(v1))


@pytest.mark.parametrize("case", sorted(CASES))
def test_closure_keys_from_any_warm_start(case):
    """The closure alone reproduces the keys whatever the (finite) warm start: the fix is
    in the equations (frames of degenerate triangles, side-length rebuild), not in the guess."""
    v0, v1, faces = CASES[case]()
    from addon.core.topology import triangulate
    tris, _ = triangulate(faces, len(v0))
    mc = MeshClosure(v0, v1, tris, tol=1e-12)
    for f, key in ((0.0, v0), (1.0, v1)):
        x = mc.solve(f, initial=key)
        assert np.abs(x - key).max() < tol.key_exact * size(key)
        x = mc.solve(f)  # no guess: the trees alone
        err = np.abs(x - x.mean(0) - (key - key.mean(0)))
        assert np.all(np.isfinite(x))
        # placement is arbitrary without a guess: compare edge lengths
        e = tris[:, [0, 1]]
        assert np.allclose(np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1),
                           np.linalg.norm(key[e[:, 0]] - key[e[:, 1]], axis=1),
                           atol=1e-7 * size(key)), err.max()


@pytest.mark.parametrize("closure", [True, False])
def test_poles_and_seams_stay_together_in_between(closure):
    """Vertices at one point in both keys are blended as one: the poles stay points and the
    duplicated seam does not crack. Without welding the marching tore the seam open by a
    third of the size and spread the poles into stars (and the closure by 3 percent)."""
    v0, v1, faces = ellipsoid_pair()
    g_shape = sample_surface("ellipsoid", 8, 12).shape
    g0 = v0.reshape(g_shape)
    # which grid lines are poles (one point) and which two lines are the seam: from key 0
    pole_cols = [j for j in (0, -1) if np.ptp(g0[:, j], axis=0).max() < 1e-12]
    pole_rows = [i for i in (0, -1) if np.ptp(g0[i], axis=0).max() < 1e-12]
    assert len(pole_cols) + len(pole_rows) == 2
    out = blend_mesh(v0, v1, faces, np.linspace(0, 1, 5), closure=closure, weld=True)
    for shape in out.reshape((5,) + g_shape):
        for j in pole_cols:
            assert np.ptp(shape[:, j], axis=0).max() < 1e-12 * size(v0)
        for i in pole_rows:
            assert np.ptp(shape[i], axis=0).max() < 1e-12 * size(v0)
        seam = (shape[0], shape[-1]) if pole_cols else (shape[:, 0], shape[:, -1])
        assert np.abs(seam[0] - seam[1]).max() < 1e-12 * size(v0)


def test_welding_keeps_float32_noise_offsets_exact():
    """A seam whose copy differs by float32 rounding (1e-7 of the size) is welded, and each
    copy still returns to its own key position."""
    v0, v1, faces = CASES["tube with bit-equal seam"]()
    rng = np.random.default_rng(3)
    seam = np.arange(len(v0)).reshape(7, 13)[:, -1]
    v0 = v0.copy()
    v0[seam] += rng.uniform(-1, 1, (seam.size, 3)) * 1e-7 * size(v0)
    mb = MeshBlender(v0, v1, faces)
    assert mb.welded
    out = mb.at(np.array([0.0, 0.5, 1.0]))
    assert np.abs(out[0] - v0).max() < tol.key_exact * size(v0)
    assert np.abs(out[2] - v1).max() < tol.key_exact * size(v1)
    gap = np.abs(out[1][seam] - out[1][seam - 12]).max()
    assert gap < 1e-6 * size(v0)  # only the blended offset remains


def test_coincident_vertices_against_brute_force():
    rng = np.random.default_rng(0)
    base = rng.random((60, 3))
    v0 = base[rng.integers(0, 60, 300)]  # many exact copies
    v1 = v0 * 2.0
    v1[::7] += 0.3  # some copies separate in key 1: not coincident
    v0[::5] += 1e-9  # within tolerance
    rep = coincident_vertices([v0, v1])
    s0, s1 = np.linalg.norm(np.ptp(v0, 0)), np.linalg.norm(np.ptp(v1, 0))
    d0 = np.abs(v0[:, None] - v0[None]).max(-1) <= tol.weld * s0
    d1 = np.abs(v1[:, None] - v1[None]).max(-1) <= tol.weld * s1
    # the groups are the components of the pair graph d0 & d1 (brute force, transitive)
    reach = d0 & d1
    for _ in range(6):
        reach = (reach.astype(int) @ reach.astype(int)) > 0
    expect = np.argmax(reach, axis=1)  # lowest index reachable
    assert np.array_equal(rep, expect)
    assert coincident_vertices([v0, v1], 0.0)[0] == np.flatnonzero(
        (v0 == v0[0]).all(1) & (v1 == v1[0]).all(1))[0]


def test_closure_tol_reaches_the_solver():
    from addon.core.errors import MorphError

    v0, v1, faces = collapsed_pair()
    loose = MeshBlender(v0, v1, faces, closure_tol=1e-1)
    tight = MeshBlender(v0, v1, faces, closure_tol=1e-10)
    assert loose._closure.tol == 1e-1 and tight._closure.tol == 1e-10
    tight.at(0.5)
    assert tight._closure.last_report["positions"]["residual"] <= 1e-10
    with pytest.raises(MorphError, match="closure_tol"):
        MeshBlender(v0, v1, faces, closure_tol=-1.0)


def test_quality_report_leaves_zero_length_edges_out_of_the_relative_measure():
    """The pole's zero-length edges have no relative deviation (it used to read 3e14): they
    are counted apart, and measured against the mean edge length."""
    from addon.core.quality import quality_report

    v0, v1, faces = ellipsoid_pair()
    for weld in (True, False):
        out = blend_mesh(v0, v1, faces, 0.5, weld=weld)
        rep = quality_report(out, v0, v1, faces, 0.5)
        assert rep["zero_edges"] == 16  # 8 per pole line
        assert rep["edge_max"] < 1.0 and rep["edge_rms"] < 0.1
        if weld:
            assert rep["zero_edge_max"] < 1e-12
        else:  # the unwelded pole spreads into a star, a few percent of an edge
            assert 1e-6 < rep["zero_edge_max"] < 0.2


@pytest.mark.parametrize("case", sorted(CASES))
def test_in_between_does_not_depend_on_key_placement(case):
    """Welding and the degenerate-frame rules look at intrinsic data only: moving either key
    rigidly moves nothing in the in-between's shape."""
    from addon.core.frames import rigid_fit

    v0, v1, faces = CASES[case]()
    # converged: at the default tolerance rounding takes PCG along another path (1e-6 here)
    base = blend_mesh(v0, v1, faces, 0.4, closure_tol=1e-11)
    moved = blend_mesh(rigid(v0, 5), rigid(v1, 6), faces, 0.4, closure_tol=1e-11)
    rot, shift = rigid_fit(moved, base)
    assert np.abs(moved @ rot.T + shift - base).max() < 1e-8 * size(v0)


def test_coincident_vertices_edge_cases():
    rng = np.random.default_rng(0)
    base = rng.random((50, 3))
    v0 = base[rng.integers(0, 50, 200)]
    v1 = v0 * 3.0 + 1e-3  # the same groups
    assert np.array_equal(coincident_vertices([v0, v1], 0.0), coincident_vertices([v0, v1]))
    line = np.arange(15.0).reshape(5, 3)
    point = np.zeros((5, 3))
    assert coincident_vertices([point, line]).tolist() == [0, 1, 2, 3, 4]  # key 1 decides
    assert coincident_vertices([point, point]).tolist() == [0, 0, 0, 0, 0]
    # a mesh whose keys are both one point: nothing to weld onto, blended as it is
    faces = [[0, 1, 2], [0, 2, 3], [1, 2, 4]]
    out = blend_mesh(point, point + 1.0, faces, np.array([0.0, 1.0]))
    assert np.allclose(out[0], point) and np.allclose(out[1], point + 1.0)
