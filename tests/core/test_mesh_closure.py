"""Mesh closure: exact keys, invariance, shapes whose in-between is known in closed form."""

import numpy as np
import pytest

from addon.core import marching, mesh_closure
from addon.core.errors import MorphError
from addon.core.frames import matrix_from_quat, rigid_fit
from addon.core.mesh import MeshBlender
from addon.core.mesh_closure import MeshClosure
from addon.core.mesh_measures import local_edges_from_lengths, side_lengths
from addon.core.quality import QualityMeter, quality_report
from addon.core.sparse import CSRMatrix
from tests.core.poses import load_pair
from tests.shapes import cylinder_grid, quads_to_triangles


def strip(n_len=40, n_wid=5, length=2 * np.pi, width=0.6):
    """Flat strip in the xy plane: (n_len * n_wid, 3) points, triangles, grid parameters."""
    u = np.linspace(0.0, length, n_len)
    w = np.linspace(0.0, width, n_wid)
    uu, ww = np.meshgrid(u, w, indexing="ij")
    pts = np.c_[uu.ravel(), ww.ravel(), np.zeros(uu.size)]
    idx = np.arange(n_len * n_wid).reshape(n_len, n_wid)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    return pts, tris, uu.ravel(), ww.ravel()


def rolled(u, w, angle, length=2 * np.pi):
    """The strip bent isometrically into an arc of ``angle`` radians (a full circle at 2 pi)."""
    if abs(angle) < 1e-12:
        return np.c_[u, w, np.zeros_like(u)]
    r = length / angle
    th = u / r
    return np.c_[r * np.sin(th), w, r * (1.0 - np.cos(th))]


def cylinder(nu=16, nv=24, r=0.3, h=3.0):
    verts, quads = cylinder_grid(nu, nv, r, h)
    return verts, quads_to_triangles(quads)


def skin_bend(pts, angle, h=3.0, width=1.5):
    """Two-bone skinning-like bend about the x axis at z = h / 2 (smooth weights)."""
    w = 1.0 / (1.0 + np.exp(-(pts[:, 2] - h / 2) / (width / 6)))
    c, s = np.cos(angle * w), np.sin(angle * w)
    y, z = pts[:, 1], pts[:, 2] - h / 2
    return np.c_[pts[:, 0], c * y - s * z, s * y + c * z + h / 2]


def random_rigid(rng):
    q = rng.standard_normal(4)
    return matrix_from_quat(q / np.linalg.norm(q)), rng.standard_normal(3) * 5


def shape_error(x, ref):
    """RMS distance after the best rigid alignment, relative to the size of ref."""
    rot, shift = rigid_fit(x, ref)
    size = np.sqrt(np.mean(np.sum((ref - ref.mean(0)) ** 2, axis=1)))
    return np.sqrt(np.mean(np.sum((x @ rot.T + shift - ref) ** 2, axis=1))) / size


def march(v0, v1, tris, f):
    plan = marching.plan_mesh(len(v0), tris, keys=(v0, v1))
    i0, i1 = marching.encode(plan, v0), marching.encode(plan, v1)
    return marching.decode(plan, marching.interpolate(i0, i1, f))


def test_the_closures_quality_meter_measures_as_a_fresh_one():
    """A closure's meter takes the triangles' adjacency from the closure, a re-keyed one
    its topology from the first's meter: their reports equal a fresh meter's, folds too."""
    v0, tris = cylinder(12, 10)
    v1 = skin_bend(v0, 2.0)
    v2 = skin_bend(v0, -1.2)
    base = MeshClosure(v0, v1, tris)
    again = base.rekeyed(v1, v2)
    rng = np.random.default_rng(4)
    for closure, k0, k1 in ((base, v0, v1), (again, v1, v2)):
        fresh = QualityMeter(k0, k1, tris)
        x = closure.solve(0.4)
        folded = x.copy()
        folded[tris[5]] = folded[tris[5, [1, 0, 2]]]  # two corners swapped: a fold
        for points in (x, folded, x + 0.01 * rng.standard_normal(x.shape)):
            assert closure.meter.report(points, 0.4) == fresh.report(points, 0.4)
        assert closure.meter.report(folded, 0.4)["flipped"] > 0
    with pytest.raises(MorphError, match="like="):
        QualityMeter(v0[:-1], v1[:-1], tris[:3], like=base.meter)


def test_the_closures_matrices_are_kept_once_and_are_those_of_its_weights():
    """After a solve, the anchored position Laplacian and dual Laplacian hold their entries
    in their products' layout alone (a hub vertex's long row in the overflow), and what
    they give back is, to the bit, the matrices built afresh from the closure's weights;
    the kept index arrays are int32 and int8 and index what the int64 ones did."""
    n_ring = 48  # a double cone: each apex has 48 neighbours, more than the padded slots,
    # and at most one of them is the fixed vertex (whose row the anchoring makes the identity)
    angle = np.linspace(0.0, 2.0 * np.pi, n_ring, endpoint=False)
    v0 = np.r_[[[0.0, 0.0, 1.0]], np.c_[np.cos(angle), np.sin(angle), np.zeros(n_ring)],
               [[0.0, 0.0, -1.0]]]
    ring, step = 1 + np.arange(n_ring), 1 + (np.arange(n_ring) + 1) % n_ring
    tris = np.r_[np.c_[np.zeros(n_ring, int), ring, step],
                 np.c_[np.full(n_ring, n_ring + 1), step, ring]]
    v1 = v0 * np.r_[1.0, 1.0, 0.5] + 0.1 * np.sin(3.0 * v0[:, :1])
    closure = MeshClosure(v0, v1, tris)
    closure.solve(0.5)
    lap, dual = closure.laplacian_fixed, closure._dual_fixed
    assert lap._indices is None and dual._indices is None
    assert lap._ell()[2] is not None  # the apex's row overflows the slots
    fresh = closure.laplacian.with_fixed(closure.fixed_vertices)
    for got, want in zip(lap.to_coo(), fresh.to_coo()):
        assert np.array_equal(got, want)
    pairs, w = closure.pairs, closure.pair_weight
    rows, cols = np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]]
    fresh_dual = CSRMatrix.from_coo(np.r_[rows, rows], np.r_[cols, rows], np.r_[-w, -w, w, w],
                                    dual.shape).with_fixed(closure.anchor_tris)
    for got, want in zip(dual.to_coo(), fresh_dual.to_coo()):
        assert np.array_equal(got, want)
    assert closure._edge_a.dtype == closure._row.dtype == np.int32
    assert np.array_equal(closure._edge_a, tris[:, [0, 0, 1]].reshape(-1))
    assert np.array_equal(closure._row, rows)
    assert closure._slot.dtype == closure._hinge_corners[0][0].dtype == np.int8
    for side, (lo, hi) in enumerate(closure._hinge_corners):
        corner = tris[pairs[:, side]]
        assert np.array_equal(corner[np.arange(pairs.shape[0]), lo], closure._hinge[:, 0])
        assert np.array_equal(corner[np.arange(pairs.shape[0]), hi], closure._hinge[:, 1])


@pytest.mark.parametrize("f", [0.0, 1.0])
def test_keys_are_exact_when_warm_started_from_the_marching_result(f):
    pts, tris = cylinder()
    v0, v1 = pts, skin_bend(pts, np.radians(150))
    guess = march(v0, v1, tris, f)
    mc = MeshClosure(v0, v1, tris)
    x = mc.solve(f, initial=guess)
    key = v0 if f == 0.0 else v1
    assert shape_error(x, key) < 1e-9
    assert np.abs(x - guess).max() < 1e-9 * np.abs(key).max()
    assert mc.last_report["frames"]["iterations"] == 0
    assert mc.last_report["positions"]["iterations"] == 0


def test_keys_without_initial_up_to_solver_tolerance():
    pts, tris = cylinder()
    v0, v1 = pts, skin_bend(pts, np.radians(90))
    mc = MeshClosure(v0, v1, tris, tol=1e-12)
    assert shape_error(mc.solve(0.0), v0) < 1e-8
    assert shape_error(mc.solve(1.0), v1) < 1e-8


def test_rigid_motion_and_scaling_between_keys_are_followed_exactly():
    """Key 1 = s R key 0 + t: every in-between is key 0 scaled by (1 - f) + f s, no bending."""
    rng = np.random.default_rng(2)
    pts, tris = cylinder()
    rot, shift = random_rigid(rng)
    for scale in (1.0, 2.0):
        v1 = scale * pts @ rot.T + shift
        mc = MeshClosure(pts, v1, tris, tol=1e-12)
        for f in (0.3, 0.5, 0.8):
            expected = ((1 - f) + f * scale) * pts
            assert shape_error(mc.solve(f), expected) < 1e-8


def test_result_does_not_depend_on_key_placement():
    rng = np.random.default_rng(3)
    pts, tris = cylinder()
    v0, v1 = pts, skin_bend(pts, np.radians(120))
    a = MeshClosure(v0, v1, tris, tol=1e-11).solve(0.4)
    r0, t0 = random_rigid(rng)
    r1, t1 = random_rigid(rng)
    b = MeshClosure(v0 @ r0.T + t0, v1 @ r1.T + t1, tris, tol=1e-11).solve(0.4)
    assert shape_error(b, a) < 1e-7


def test_strip_rolled_into_a_full_circle_unrolls_halfway():
    """A 360 degree roll: at f = 0.5 the strip is an arc of 180 degrees (isometric bending).

    Global rotations along the strip reach 360 degrees, relative ones stay small.
    The ground truth is the arc itself; chords make it inexact at the 1e-3 level only.
    """
    pts, tris, u, w = strip()
    v0, v1 = rolled(u, w, 0.0), rolled(u, w, 2 * np.pi)
    mc = MeshClosure(v0, v1, tris, tol=1e-10)
    for f in (0.25, 0.5, 0.75):
        truth = rolled(u, w, 2 * np.pi * f)
        x = mc.solve(f)
        err = shape_error(x, truth)
        assert err < 5e-3, (f, err)
        assert shape_error((1 - f) * v0 + f * v1, truth) > 20 * err
        q = quality_report(x, v0, v1, tris, f)
        assert q["edge_rms"] < 1e-2 and q["flipped"] == 0


def test_closure_beats_marching_and_linear_on_a_bent_cylinder():
    """A long elbow (bend radius >= 2 tube radii), so that the keys are close to isometric."""
    pts, tris = cylinder(24, 64, h=6.0)
    for degrees in (90, 150, 270):
        angle = np.radians(degrees)
        v0, v1 = pts, skin_bend(pts, angle, h=6.0, width=3.0)
        truth = skin_bend(pts, angle / 2, h=6.0, width=3.0)
        guess = march(v0, v1, tris, 0.5)
        x = MeshClosure(v0, v1, tris).solve(0.5, initial=guess)
        linear = 0.5 * (v0 + v1)
        err = shape_error(x, truth)
        # plain marching (a chain of relative rigid transforms) comes close in shape (at
        # 150 degrees 0.0239 against the closure's 0.0243) but not in edge lengths (RMS
        # 0.042 against 0.0026, asserted below)
        assert err < 1.05 * shape_error(guess, truth), degrees
        assert err < shape_error(linear, truth), degrees
        q = quality_report(x, v0, v1, tris, 0.5)
        assert q["edge_rms"] < 0.05 and q["edge_max"] < 0.5, (degrees, q)
        assert q["edge_rms"] < quality_report(guess, v0, v1, tris, 0.5)["edge_rms"]


@pytest.mark.parametrize("rings", [3, 4])
def test_a_coarse_cylinder_bent_far_keeps_every_edge_within_the_polygon_bounds(rings):
    """A 14 x 3 cylinder bent 342 degrees (rings of 14 edges of 0.134): a ring edge had
    shrunk to 0.036. Every edge of every in-between stays within the bounds the polygon
    closure keeps, [0.5 min(l0, l1), 2 max(l0, l1)] of the keys' lengths."""
    pts, tris = cylinder(14, rings)
    bent = skin_bend(pts, np.radians(342.0))
    a, b = tris[:, [0, 0, 1]].reshape(-1), tris[:, [1, 2, 2]].reshape(-1)
    l0 = np.linalg.norm(pts[a] - pts[b], axis=1)
    l1 = np.linalg.norm(bent[a] - bent[b], axis=1)
    blender = MeshBlender(pts, bent, tris)
    for x in blender.at(np.linspace(0.05, 0.95, 19)):
        length = np.linalg.norm(x[a] - x[b], axis=1)
        assert np.all(length >= 0.5 * np.minimum(l0, l1))
        assert np.all(length <= 2.0 * np.maximum(l0, l1))


def test_a_solve_does_not_depend_on_the_solves_before_it():
    """A bake solves its frames in order; each must equal a one-off solve at the same f
    (no warm start carried from frame to frame), bit for bit."""
    pts, tris = cylinder(24, 48)
    v0, v1 = pts, skin_bend(pts, np.radians(150))
    mc = MeshClosure(v0, v1, tris)
    for f in (0.9, 0.1, 0.5):
        mc.solve(f)
    x = mc.solve(0.52)
    cold = MeshClosure(v0, v1, tris).solve(0.52)
    assert np.array_equal(x, cold)


def test_several_components_each_solved():
    pts, tris = cylinder()
    n = len(pts)
    rng = np.random.default_rng(4)
    rot, shift = random_rigid(rng)
    v0 = np.r_[pts, pts + [3.0, 0, 0]]
    v1 = np.r_[skin_bend(pts, np.radians(100)), 2.0 * pts @ rot.T + shift]
    both = np.r_[tris, tris + n]
    guess = march(v0, v1, both, 0.5)
    x = MeshClosure(v0, v1, both).solve(0.5, initial=guess)
    # the scaled, rotated copy is exact; the bent one is closed (good edges)
    assert shape_error(x[n:], 1.5 * pts) < 1e-6
    assert quality_report(x[:n], v0[:n], v1[:n], tris, 0.5)["edge_rms"] < 0.02


def test_components_keep_their_relative_placement():
    """Two cylinders side by side. Moved rigidly together, every in-between is key 0 up to a
    rigid motion; with the second one turned by 90 degrees about its own axis in key 1, at
    f = 0.5 it is turned by 45 degrees relative to the first (the rotation slerped)."""
    pts, tris = cylinder()
    n = len(pts)
    both = np.r_[tris, tris + n]
    # equal sizes: the first component leads (stable order)
    v0 = np.r_[pts, pts + [2.0, 0.0, 0.0]]
    rot, shift = random_rigid(np.random.default_rng(5))
    mc = MeshClosure(v0, v0 @ rot.T + shift, both, tol=1e-10)
    for f in (0.3, 0.7):
        assert shape_error(mc.solve(f), v0) < 1e-8
    turn = matrix_from_quat(np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]))
    v1 = np.r_[pts, pts @ turn.T + [2.0, 0.0, 0.0]]
    x = MeshClosure(v0, v1, both, tol=1e-10).solve(0.5)
    main_rot, main_shift = rigid_fit(x[:n], pts)  # back into key 0's frame of the first
    second = x[n:] @ main_rot.T + main_shift
    rel, _ = rigid_fit(pts + [2.0, 0.0, 0.0], second)
    angle = np.degrees(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)))
    assert angle == pytest.approx(45.0, abs=1e-6)
    assert np.allclose(second.mean(0), [2.0, 0.0, 1.5], atol=1e-8)


def test_loose_vertices_and_bad_input():
    pts, tris = cylinder(8, 6)
    v0 = np.r_[pts, [[5.0, 5.0, 5.0]]]
    v1 = np.r_[skin_bend(pts, 1.0), [[6.0, 5.0, 5.0]]]
    mc = MeshClosure(v0, v1, tris)
    f = 0.3
    x = mc.solve(f)
    # the loose vertex hangs on the mesh as each key holds it (the key's mesh fitted onto the
    # in-between's), the two placements blended at f: wherever the solve put the mesh
    n = len(pts)
    hung = []
    for key in (v0, v1):
        rot, shift = rigid_fit(key[:n], x[:n])
        hung.append(key[-1] @ rot.T + shift)
    assert np.allclose(x[-1], (1 - f) * hung[0] + f * hung[1], atol=1e-12)
    assert np.allclose(mc.solve(0.0)[-1], v0[-1], atol=1e-9)
    with pytest.raises(MorphError, match="keys must both be"):
        MeshClosure(v0, v1[:-1], tris)
    bad = v1.copy()
    bad[3, 1] = np.nan
    with pytest.raises(MorphError, match="vertex 3"):
        MeshClosure(v0, bad, tris)
    with pytest.raises(MorphError, match="triangle 2"):
        MeshClosure(v0, v1, np.r_[tris[:2], [[0, 1, 999]]])
    with pytest.raises(MorphError, match="initial"):
        MeshClosure(v0, v1, tris).solve(0.5, initial=v0[:3])


def test_degenerate_triangles_stay_finite_and_keys_exact():
    """A key with a collapsed triangle (two vertices merged) and a sliver: no NaN anywhere,
    the keys still come back exactly from an exact warm start, the input is not modified."""
    pts, tris, u, w = strip(12, 4)
    v0 = rolled(u, w, 0.0)
    v1 = rolled(u, w, np.pi)
    v1[tris[5, 1]] = v1[tris[5, 0]]  # triangle 5 has zero area in key 1
    v0[tris[9, 2]] = 0.5 * (v0[tris[9, 0]] + v0[tris[9, 1]])  # triangle 9 is a sliver in key 0
    keep = v1.copy()
    mc = MeshClosure(v0, v1, tris)
    for f in (0.0, 0.5, 1.0):
        guess = march(v0, v1, tris, f) if f in (0.0, 1.0) else None
        x = mc.solve(f, initial=guess)
        assert np.all(np.isfinite(x))
        if guess is not None:
            assert np.abs(x - guess).max() < 1e-9
    assert np.array_equal(v1, keep)


def _collapsed_keys(kind):
    """A rolled strip and a key of the same strip in which no triangle has a frame: its
    rows collapsed onto one curve ("curve": every triangle has two coincident corners) or
    its columns each collapsed to a point of one line ("line")."""
    pts, tris, u, w = strip(5, 3)
    v0 = rolled(u, w, 2.0)
    zero = np.zeros_like(u)
    v1 = np.c_[u, np.sin(u), zero] if kind == "curve" else np.c_[zero, w, zero]
    return v0, v1, tris


@pytest.mark.parametrize("kind", ["curve", "line"])
@pytest.mark.parametrize("swap", [False, True])
def test_a_key_without_a_single_good_triangle_follows_rigid_motions(kind, swap):
    """Every triangle degenerate in one key: no triangle can lend its frame to the others,
    and the triangles' own frames there are rounding noise (Z of collinear corners), which
    a rigid motion of the keys changed: the in-between's shape moved by a quarter of its
    size. Frames from the key's geometry follow the motion, so the shape of a solve of the
    moved keys is the shape of the solve, at the keys exactly."""
    v0, v1, tris = _collapsed_keys(kind)
    keys = (v1, v0) if swap else (v0, v1)
    mc = MeshClosure(*keys, tris)
    assert mc._degenerate.size == len(tris)
    assert shape_error(mc.solve(0.0), keys[0]) < 1e-9
    assert shape_error(mc.solve(1.0), keys[1]) < 1e-9
    shapes = {f: mc.solve(f) for f in (0.3, 0.5)}
    assert all(np.isfinite(x).all() for x in shapes.values())
    rng = np.random.default_rng(1)
    for _ in range(5):
        rot, shift = random_rigid(rng)
        moved = MeshClosure(*(k @ rot.T + shift for k in keys), tris)
        for f, x in shapes.items():
            assert shape_error(moved.solve(f), x) < 1e-7, f


@pytest.mark.parametrize("kind", ["curve", "line"])
def test_the_code_of_a_shape_without_a_good_triangle_is_the_keys_code(kind):
    """``intrinsic_code`` (the repair's straight-line code) measured on a key in which no
    triangle is good is the code the closure holds for that key (its frames from the
    key's geometry), not the triangles' own frames there (rounding noise: the relative
    rotations changed under a rigid motion of the shape); so it is the same for every
    placement of the shape."""
    good, collapsed, tris = _collapsed_keys(kind)
    mc = MeshClosure(collapsed, good, tris)
    rel, local = mc.intrinsic_code(collapsed)
    held = np.swapaxes(mc.frames0[mc.pairs[:, 0]], 1, 2) @ mc.frames0[mc.pairs[:, 1]]
    edges = collapsed[tris[:, 1:]] - collapsed[tris[:, :1]]  # p1 - p0, p2 - p0
    assert np.abs(rel - held).max() < 1e-12
    assert np.abs(local - np.einsum("tji,tkj->tki", mc.frames0, edges)).max() < 1e-12
    rng = np.random.default_rng(2)
    for _ in range(5):
        rot, shift = random_rigid(rng)
        moved_rel, moved_local = mc.intrinsic_code(collapsed @ rot.T + shift)
        assert np.abs(moved_rel - rel).max() < 1e-9
        assert np.abs(moved_local - local).max() < 1e-9


def test_thousands_of_loose_parts():
    """1500 tetrahedra, each turned rigidly between the keys: every in-between part is its
    key shape (intrinsic data unchanged). The multigrid stalls at one aggregate per part and
    must not fall back to a dense solve of that level (it would take minutes)."""
    rng = np.random.default_rng(6)
    count = 1500
    tet = 0.1 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    v0 = (tet[None] + 10 * rng.random((count, 1, 3))).reshape(-1, 3)
    q = rng.standard_normal((count, 4))
    rot = matrix_from_quat(q / np.linalg.norm(q, axis=1, keepdims=True))
    v1 = np.einsum("cij,cnj->cni", rot, v0.reshape(count, 4, 3)).reshape(-1, 3)
    tris = (faces[None] + 4 * np.arange(count)[:, None, None]).reshape(-1, 3)
    mc = MeshClosure(v0, v1, tris)
    assert mc.position_precond.coarse_inverse is None  # the Jacobi coarse solve
    x = mc.solve(0.5).reshape(count, 4, 3)
    sides = lambda p: np.linalg.norm(p[:, :, None] - p[:, None, :], axis=-1)  # noqa: E731
    assert np.allclose(sides(x), sides(v0.reshape(count, 4, 3)), atol=1e-9)


def test_components_moving_apart_follow_f_not_one_minus_f():
    """The second cylinder turns by 90 degrees about its own axis and moves by (0, 1, 0)
    relative to the first between the keys: at f = 0.3 it is turned by 27 degrees and moved by
    0.3 of the way (a swap of f and 1 - f in either blend gives 63 degrees or 0.7), and the keys
    come back whole at f = 0 and 1."""
    pts, tris = cylinder()
    n = len(pts)
    both = np.r_[tris, tris + n]
    v0 = np.r_[pts, pts + [2.0, 0.0, 0.0]]
    turn = matrix_from_quat(np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]))
    v1 = np.r_[pts, (pts - pts.mean(0)) @ turn.T + pts.mean(0) + [2.0, 1.0, 0.0]]
    mc = MeshClosure(v0, v1, both, tol=1e-10)
    for f, key in ((0.0, v0), (1.0, v1)):
        assert shape_error(mc.solve(f), key) < 1e-8, f
    f = 0.3
    x = mc.solve(f)
    main_rot, main_shift = rigid_fit(x[:n], pts)  # back into key 0's frame of the first
    second = x[n:] @ main_rot.T + main_shift
    rel, _ = rigid_fit(pts + [2.0, 0.0, 0.0], second)
    angle = np.degrees(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)))
    assert angle == pytest.approx(90.0 * f, abs=1e-6)
    assert np.allclose(second.mean(0), pts.mean(0) + [2.0, f, 0.0], atol=1e-8)


def _sheet_part(offset):
    """A small bent quad of two triangles (no symmetry), moved by ``offset``."""
    quad = 0.5 * np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.6, 0.0], [1.2, 0.7, 0.3]])
    return quad + offset, np.array([[0, 1, 2], [1, 3, 2]])


def _follows_rigid_motions(v0, v1, tris, fs=(0.3, 0.5), motions=6):
    """The largest shape difference (``shape_error``) between the solve of rigidly moved keys
    and the solve, over a few seeded motions."""
    mc = MeshClosure(v0, v1, tris)
    shapes = {f: mc.solve(f) for f in fs}
    worst = 0.0
    for seed in range(motions):
        rot, shift = random_rigid(np.random.default_rng(seed))
        moved = MeshClosure(v0 @ rot.T + shift, v1 @ rot.T + shift, tris)
        worst = max(worst, max(shape_error(moved.solve(f), x) for f, x in shapes.items()))
    return worst


def test_a_part_turned_half_a_turn_turns_a_quarter_at_half_the_same_way_for_every_placement():
    """The second part turns by exactly 180 degrees about z relative to the first between
    the keys: both ways round are as short, and slerping the world-frame quaternions let
    rounding (the quaternions' signs) choose, so a rigid motion of both keys changed the
    in-between by a quarter of its size. At f = 0.5 the part is turned by 90 degrees about
    its own z axis (either way; the same way for every placement), its centre half-way."""
    pts, tris = cylinder(8, 6)
    n = len(pts)
    part, part_tris = _sheet_part([2.0, 0.0, 0.5])
    centre = part.mean(0)
    half_turn = np.diag([-1.0, -1.0, 1.0])
    v0 = np.r_[pts, part]
    v1 = np.r_[pts, (part - centre) @ half_turn.T + centre + [0.0, 0.5, 0.0]]
    both = np.r_[tris, part_tris + n]
    x = MeshClosure(v0, v1, both, tol=1e-10).solve(0.5)
    main_rot, main_shift = rigid_fit(x[:n], pts)  # back into the keys' frame of the first
    second = x[n:] @ main_rot.T + main_shift
    rel, _ = rigid_fit(part, second)
    assert np.degrees(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1, 1))) == \
        pytest.approx(90.0, abs=1e-6)
    assert abs(rel[2, 2] - 1.0) < 1e-8  # about z
    assert np.allclose(second.mean(0), centre + [0.0, 0.25, 0.0], atol=1e-8)
    assert _follows_rigid_motions(v0, v1, both) < 1e-7


def _curled_sheet(curvature, nx=5, ny=3):
    """A 2 x 1 sheet of nx x ny vertices whose rows (along x) are curled isometrically into
    arcs of ``curvature`` (bent down for negative), and its triangles."""
    x, y = (a.ravel() for a in np.meshgrid(np.linspace(-1, 1, nx), np.linspace(-0.5, 0.5, ny)))
    if curvature == 0.0:
        pts = np.c_[x, y, np.zeros_like(x)]
    else:
        pts = np.c_[np.sin(curvature * x) / curvature, y,
                    (1.0 - np.cos(curvature * x)) / curvature]
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    return pts, np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]


def test_a_part_turning_half_a_turn_while_it_curls_keeps_its_way_round():
    """The second part turns by exactly half a turn about z relative to the first while it
    curls from bent down to bent up (straight at f = 0.5). By symmetry it is turned by
    180 f degrees about z at f, one way for every f: the way was decided in a frame of the
    in-between's own shape, whose normal flips as the rows pass straight, so the part
    jumped from +90 to -99 degrees between f = 0.5 and 0.55."""
    pts, tris = cylinder(8, 6)
    n = len(pts)
    down, sheet_tris = _curled_sheet(-1.2)
    up, _ = _curled_sheet(1.2)
    centre = np.array([3.0, 0.0, 1.5])
    half_turn = np.diag([-1.0, -1.0, 1.0])
    v0 = np.r_[pts, down - down.mean(0) + centre]
    v1 = np.r_[pts, (up - up.mean(0)) @ half_turn.T + centre]
    both = np.r_[tris, sheet_tris + n]
    rng = np.random.default_rng(3)
    ways = set()
    for rot, shift in [(np.eye(3), np.zeros(3)), random_rigid(rng)]:
        mc = MeshClosure(v0 @ rot.T + shift, v1 @ rot.T + shift, both)
        for f in np.linspace(0.1, 0.9, 9):
            x = mc.solve(f)
            main_rot, main_shift = rigid_fit(x[:n], pts @ rot.T + shift)
            part = (x[n:] @ main_rot.T + main_shift) @ rot  # in the unmoved keys' frame
            turn, _ = rigid_fit(down - down.mean(0), part - part.mean(0))
            degrees = np.degrees(np.arctan2(turn[1, 0], turn[0, 0]))
            way = np.sign(degrees)
            assert abs(degrees - way * 180.0 * f) < 1e-3, (f, degrees)
            ways.add(way)
    assert len(ways) == 1


@pytest.mark.parametrize("swap", [False, True])
def test_a_second_part_follows_rigid_motions_when_the_first_is_one_line_in_a_key(swap):
    """The largest part is a strip whose columns collapse onto one line in a key: fitted onto
    the in-between it is free to turn about that line, and the turn (rounding) placed the
    second part, moving the in-between by a third of its size under a rigid motion of both
    keys. The keys still come back (a turn about the line is a rigid motion of the whole)."""
    pts, tris, u, w = strip(6, 3)
    n = len(pts)
    zero = np.zeros_like(u)
    part, part_tris = _sheet_part([2.0, 0.0, 0.5])
    turn = matrix_from_quat(np.array([0.9, 0.3, 0.2, 0.1]) / np.linalg.norm([0.9, 0.3, 0.2, 0.1]))
    v0 = np.r_[rolled(u, w, 2.0), part]
    v1 = np.r_[np.c_[zero, 3.0 * w, zero], part @ turn.T + [-1.0, 0.5, 0.0]]
    v0, v1 = (v1, v0) if swap else (v0, v1)
    both = np.r_[tris, part_tris + n]
    mc = MeshClosure(v0, v1, both)
    assert shape_error(mc.solve(0.0), v0) < 1e-9
    assert shape_error(mc.solve(1.0), v1) < 1e-9
    assert _follows_rigid_motions(v0, v1, both) < 1e-7


def test_solve_is_solve_code_of_target_code_and_a_given_code_is_reached():
    pts, tris = cylinder()
    v0, v1 = pts, skin_bend(pts, np.radians(90))
    v2 = skin_bend(pts, np.radians(60))  # a third pose: its code is not a blend of the keys'
    mc = MeshClosure(v0, v1, tris, tol=1e-12)
    assert np.array_equal(mc.solve(0.4), mc.solve_code(0.4, *mc.target_code(0.4)))
    # the code of another shape, measured independently: side lengths -> in-frame edges,
    # dihedral angles from the shape's own normals
    other = MeshClosure(v2, v2, tris)
    local = local_edges_from_lengths(side_lengths(v2, tris))
    x = mc.solve_code(0.7, local, other.dihedrals(v2))
    assert shape_error(x, v2) < 1e-7
    with pytest.raises(MorphError, match="code"):
        mc.solve_code(0.5, local[:-1], other.dihedrals(v2))


def test_a_rekeyed_closure_solves_as_a_fresh_one():
    """rekeyed(v0, v1) reuses the topology (and the multigrids where the weights come out
    equal: swapped keys) and gives a fresh closure's in-betweens to rounding."""
    v0, quads = cylinder_grid(12, 10, 0.3, 2.0)
    tris = quads_to_triangles(quads)

    def bent(angle):
        th = np.radians(angle) * np.clip(v0[:, 2] / 2.0, 0.0, 1.0) ** 2
        y, z = v0[:, 1], v0[:, 2]
        return np.c_[v0[:, 0], np.cos(th) * y - np.sin(th) * z, np.sin(th) * y + np.cos(th) * z]

    keys = [v0, bent(100.0), bent(230.0)]
    base = MeshClosure(keys[0], keys[1], tris)
    size = np.ptp(v0, axis=0).max()
    for a, b, shared in ((1, 0, True), (1, 2, False), (0, 2, False)):
        again = base.rekeyed(keys[a], keys[b])
        fresh = MeshClosure(keys[a], keys[b], tris)
        assert (again.frame_precond_scalar is base.frame_precond_scalar) == shared
        assert (again.position_precond is base.position_precond) == shared
        assert again._hinge is base._hinge
        for f in (0.0, 0.35, 0.5, 1.0):
            x_again, x_fresh = again.solve(f), fresh.solve(f)
            assert np.allclose(x_again, x_fresh, rtol=0.0, atol=1e-12 * size)
            assert again.last_report == fresh.last_report
    other = quads_to_triangles(quads)[::-1]
    with pytest.raises(MorphError, match="same triangles"):
        MeshClosure(keys[0], keys[2], other, like=base)


def bent_cylinder_closure(**options):
    v0, quads = cylinder_grid(12, 10, 0.3, 2.0)
    tris = quads_to_triangles(quads)
    th = np.radians(150.0) * np.clip(v0[:, 2] / 2.0, 0.0, 1.0) ** 2
    v1 = np.c_[v0[:, 0], np.cos(th) * v0[:, 1] - np.sin(th) * v0[:, 2],
               np.sin(th) * v0[:, 1] + np.cos(th) * v0[:, 2]]
    return MeshClosure(v0, v1, tris, **options)


def test_the_frame_preconditioner_with_its_patch_is_symmetric_and_definite(monkeypatch):
    """The frame preconditioner with a patch solved on its own first and last, measured as
    a matrix (its columns: the images of the unit vectors of the free triangles), is
    symmetric and positive definite: what PCG needs of it. Every triangle may seed the
    patch here, whatever its cost, so that the small mesh has one."""
    monkeypatch.setattr(mesh_closure, "FRAME_PATCH_RESIDUAL", 0.0)
    monkeypatch.setattr(mesh_closure, "FRAME_PATCH_SHARE", 0.02)
    monkeypatch.setattr(mesh_closure, "FRAME_PATCH_BUDGET", np.inf)
    mc = bent_cylinder_closure()
    f = 0.5
    rel = mc.relative_rotations(f)
    full = mc._frame_matrix(rel, mc.pair_weight)
    free = (~mc._fixed_tri).astype(np.float64)
    frames = mc.polar_frames(f)
    gauge = np.ascontiguousarray(np.transpose(frames, (2, 1, 0)))
    residual = -full.matvec(np.ascontiguousarray(np.swapaxes(gauge[:, :2], 0, 1))) * free
    patch = mc._frame_patch(full, residual, free)
    assert patch is not None and 0 < patch[0].size < mc.n_triangles // 2

    def matvec(x):
        return full.matvec(x) * free

    precond = mc._frame_precond(gauge, matvec, free, full.diag, patch=patch)
    rows = np.flatnonzero(np.repeat(free, 3))  # unknowns t * 3 + i of the free triangles
    n = mc.n_triangles
    units = np.zeros((rows.size, 3 * n))
    units[np.arange(rows.size), rows] = 1.0
    images = precond(np.ascontiguousarray(np.swapaxes(units.reshape(-1, n, 3), 1, 2)))
    op = np.swapaxes(images, 1, 2).reshape(rows.size, 3 * n)[:, rows]
    # to the rounding of the float32 multigrid
    assert np.allclose(op, op.T, rtol=0.0, atol=1e-6 * np.abs(op).max())
    assert np.linalg.eigvalsh(0.5 * (op + op.T))[0] > 0
    without = mc._frame_precond(gauge, matvec, free, full.diag)
    other = np.swapaxes(without(np.ascontiguousarray(np.swapaxes(units.reshape(-1, n, 3), 1,
                                                                 2))), 1, 2)
    assert np.abs(other.reshape(rows.size, 3 * n)[:, rows] - op).max() > 1e-3 * np.abs(op).max()


def test_the_frame_patch_changes_the_iterations_not_the_solution(monkeypatch):
    """On the lion at f = 0.5 (frustrated hinges where it stretches most) the frame solve
    takes a patch (when its cost is no object: on so small a mesh the default leaves it out),
    and solves to the frames it solves to without one (to 1e-5: the frames of the
    frustrated triangles are sensitive: a relative residual of 1e-10 moves them by 1e-6)."""

    monkeypatch.setattr(mesh_closure, "FRAME_PATCH_BUDGET", np.inf)
    v0, v1, faces = load_pair("lion")
    mc = MeshClosure(v0, v1, faces, tol=1e-10, frame_maxiter=3000)
    rel = mc.relative_rotations(0.5)
    with_patch = mc.solve_frames(0.5, rel)
    assert mc.last_report["frame_patch_triangles"] > 0
    assert mc.last_report["frames"]["converged"]
    monkeypatch.setattr(mesh_closure, "FRAME_PATCH_RESIDUAL", np.inf)
    mc.last_report = {}
    without = mc.solve_frames(0.5, rel)
    assert mc.last_report["frame_patch_triangles"] == 0
    assert mc.last_report["frames"]["converged"]
    assert np.abs(with_patch - without).max() < 1e-5


def test_the_chained_warm_start_is_the_product_of_the_relative_rotations_along_the_tree():
    """propagated_frames (quaternions of the tree's pairs, conjugated where the tree runs
    against a pair) against the matrix products along the same tree, one level after
    another; at f = 0 the chain is key 0's frames in the anchor's gauge (exact at the keys)."""
    pts, tris = cylinder(12, 20, h=3.0)
    closure = MeshClosure(pts, skin_bend(pts, np.radians(200), h=3.0, width=1.5), tris)
    identity = np.broadcast_to(np.eye(3), (closure.anchor_tris.size, 3, 3))
    for f in (0.0, 0.6):
        rel = closure.relative_rotations(f)
        chained = closure.propagated_frames(identity, rel)
        expected = np.broadcast_to(np.eye(3), chained.shape).copy()
        for child, parent, pair, transposed in closure._tree_levels:
            step = np.where(transposed[:, None, None], np.swapaxes(rel[pair], 1, 2), rel[pair])
            expected[child] = expected[parent] @ step
        assert np.allclose(chained, expected, atol=1e-12)
    anchor = closure.frames0[closure.anchor_tris[closure.tri_comp]]
    rel0 = closure.relative_rotations(0.0)
    assert np.allclose(closure.propagated_frames(identity, rel0),
                       np.swapaxes(anchor, 1, 2) @ closure.frames0, atol=1e-9)


def _warm_starts(closure, f):
    """The frame solve's two candidate starts at f as quaternion rows (polar, chained), in
    the anchors' frames, and their residual norms in float64 (the frame matrix's product)."""
    from addon.core.rotations import quat_conj_rows, quat_mul_rows, rotation_rows

    rel = closure.relative_rotations(f)
    full = closure._frame_matrix(rel, closure.pair_weight)
    free = (~closure._fixed_tri).astype(np.float64)
    polar = closure._polar_quats(f)
    to_anchor = quat_conj_rows(polar[:, closure.anchor_tris])
    polar = quat_mul_rows(np.take(to_anchor, closure.tri_comp, axis=1), polar)
    identity = np.zeros((4, closure.anchor_tris.size))
    identity[0] = 1.0
    chained = closure._propagated_quats(identity, closure._pair_quats(rel))
    norms = [np.linalg.norm(full.matvec(rotation_rows(q)[:2]) * free) for q in (polar, chained)]
    return (polar, chained), norms, rel


@pytest.mark.parametrize("angle, chained_wins", [(60, False), (200, True)])
def test_the_start_weighed_in_float32_is_the_one_float64_residuals_choose(monkeypatch, angle,
                                                                          chained_wins):
    """The frame solve weighs its polar and chained starts by float32 residuals: on a
    cylinder bent 60 degrees the polar start is the better one, bent 200 degrees (past half a
    turn, which the polar frames cannot follow) the chained one, by the float64 residuals;
    the Lie step must start from that one."""
    pts, tris = cylinder(12, 20, h=3.0)
    closure = MeshClosure(pts, skin_bend(pts, np.radians(angle), h=3.0, width=1.5), tris)
    started = []
    real_step = MeshClosure._lie_step
    monkeypatch.setattr(MeshClosure, "_lie_step",
                        lambda self, frames, rel: started.append(frames) or real_step(
                            self, frames, rel))
    for f in (0.3, 0.6):
        starts, norms, rel = _warm_starts(closure, f)
        assert (norms[1] < 0.9 * norms[0]) == chained_wins  # clearly apart
        started.clear()
        closure.solve_frames(f, rel)
        np.testing.assert_allclose(started[0], starts[int(norms[1] < norms[0])], atol=1e-15)


def test_a_lie_step_that_does_not_lower_the_residual_leaves_the_start(monkeypatch):
    """When the Lie step's result is no better than its start (here: made worse, every
    triangle turned by 0.3 radians about an axis of its own), the PCG starts from the start, with its float64
    residual (the reported initial residual is the start's)."""
    from addon.core.rotations import quat_mul_rows

    pts, tris = cylinder(12, 20, h=3.0)
    closure = MeshClosure(pts, skin_bend(pts, np.radians(60), h=3.0, width=1.5), tris)
    axis = np.random.default_rng(3).standard_normal((3, closure.n_triangles))
    axis /= np.linalg.norm(axis, axis=0)
    turn = np.r_[np.full((1, closure.n_triangles), np.cos(0.15)), np.sin(0.15) * axis]
    monkeypatch.setattr(MeshClosure, "_lie_step",
                        lambda self, frames, rel: quat_mul_rows(turn, frames))
    f = 0.4
    starts, norms, rel = _warm_starts(closure, f)
    closure.solve_frames(f, rel)
    scale = np.sqrt(2.0 * closure.n_triangles)
    report = closure.last_report["frames"]
    assert report["converged"]
    assert report["initial_residual"] == pytest.approx(norms[0] / scale, rel=1e-12)


def test_a_pair_half_a_turn_apart_turns_the_lie_step_the_same_way_whatever_the_rounding():
    """The Lie step's disagreement of a pair half a turn apart has w = +-0 by rounding, which
    a rigid motion of the keys changes; both signs must give the same step (the way whose
    axis has its first clearly nonzero component positive, ``anchor.shorter_turn``'s), and
    the pair must still turn the step."""
    pts, tris = cylinder(8, 10, h=3.0)
    closure = MeshClosure(pts, skin_bend(pts, np.radians(60), h=3.0, width=1.5), tris)
    n_tri, n_pairs = closure.n_triangles, closure.pairs.shape[0]
    frames = np.zeros((4, n_tri))
    frames[0] = 1.0
    axis = np.array([0.36, -0.48, 0.8])  # first component positive
    steps = []
    for w, sign in ((1e-17, 1.0), (-1e-17, -1.0)):  # the same rotation, either sign
        rel = np.zeros((4, n_pairs))
        rel[0] = 1.0
        rel[:, 5] = sign * np.r_[abs(w), axis] * np.r_[np.sign(w), 1.0, 1.0, 1.0]
        steps.append(closure._lie_step(frames, rel))
    matrices = [matrix_from_quat(q.T) for q in steps]
    np.testing.assert_allclose(matrices[0], matrices[1], atol=1e-12)
    assert np.abs(matrices[0] - np.eye(3)).max() > 0.1  # the pair did turn its neighbours
    # the way taken: u_l - u_k along +axis (the pair's second triangle turns about it)
    k, l = closure.pairs[5]
    turn_k, turn_l = (steps[0][:, t] * np.sign(steps[0][0, t]) for t in (k, l))
    assert turn_l[1:] @ axis > 0.1 and turn_k[1:] @ axis < -0.1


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


def test_an_overshooting_blend_keeps_the_relative_rotations_intrinsic():
    """A tube whose rings shrink to a twentieth in key 1, blended at f = 1.4 (a timing
    curve that overshoots): the straight blend of a ring side is below zero there. The
    closure bends it up instead (positive, C1 at half the keys' shorter length), so each
    side keeps a direction of its own and the relative rotations, frame to frame, are the
    same in every placement of the keys. Clipped at zero, the turn about such a side came
    from rounding: half a turn apart between placements."""
    tube, quads = cylinder_grid(10, 12, 0.15, 4.0)
    tris = quads_to_triangles(quads)
    squeezed = tube * [0.05, 0.05, 1.0]
    rng = np.random.default_rng(5)
    rels = []
    for _ in range(3):
        rot, shift = random_rigid(rng)
        closure = MeshClosure(tube @ rot.T + shift, squeezed @ rot.T - shift, tris)
        f = 1.4
        assert ((1.0 - f) * closure.lengths0 + f * closure.lengths1).min() < 0.0  # the case
        # above half the knee (half the keys' shorter length), not merely above zero
        shorter = np.minimum(closure.lengths0, closure.lengths1)
        assert (side_lengths_of(closure.local_edges(f)) > 0.24 * shorter).all()
        rels.append(closure.relative_rotations(f))
    for other in rels[1:]:
        assert np.abs(other - rels[0]).max() < 1e-9
    # within [0, 1] the blend is the keys' straight one
    closure = MeshClosure(tube, squeezed, tris)
    want = 0.7 * closure.lengths0 + 0.3 * closure.lengths1
    assert np.abs(side_lengths_of(closure.local_edges(0.3)) - want).max() < 1e-6


def side_lengths_of(local):
    """Side lengths (T, 3) of in-frame edges (T, 2, 3) p1 - p0, p2 - p0 in the order of
    ``side_lengths``: |p1 - p0|, |p2 - p0|, |p2 - p1|."""
    e1, e2 = local[:, 0], local[:, 1]
    return np.linalg.norm(np.stack([e1, e2, e2 - e1], axis=1), axis=2)
