"""The marching plan (19.5.2): traversal rules, exact round trips, degenerate frames."""

import numpy as np
import pytest

from addon.core import marching
from addon.core.errors import MorphError
from addon.core.frames import rigid_fit
from addon.core.topology import triangulate


def quad_grid(m, n, size=1.0):
    """Vertices (flat, z = 0) and quad faces of an m x n cell grid."""
    i, j = np.meshgrid(np.arange(m + 1), np.arange(n + 1), indexing="ij")
    v = np.stack([i.ravel() * size, j.ravel() * size, np.zeros(i.size)], axis=1).astype(float)
    a = (i[:-1, :-1] * (n + 1) + j[:-1, :-1]).ravel()
    return v, np.stack([a, a + 1, a + n + 2, a + n + 1], axis=1)


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def wavy(v, amp=0.7):
    out = v.copy()
    out[:, 2] = amp * np.sin(v[:, 0]) * np.cos(0.7 * v[:, 1])
    return out


def plan_and_keys(m=6, n=9, seed=0):
    v, quads = quad_grid(m, n)
    tris, _ = triangulate(quads)
    rng = np.random.default_rng(seed)
    k0 = v + rng.normal(0, 0.05, v.shape)
    k1 = wavy(k0)
    return tris, k0, k1, marching.plan_mesh(len(v), tris, keys=(k0, k1))


def test_every_vertex_is_placed_once_from_known_vertices():
    tris, k0, k1, plan = plan_and_keys()
    n = len(k0)
    placed = np.concatenate([plan.roots.reshape(-1), plan.order, plan.loose])
    assert sorted(placed.tolist()) == list(range(n))
    known = np.zeros(n, dtype=bool)
    known[plan.roots.reshape(-1)] = True
    tri_set = {tuple(sorted(t)) for t in tris.tolist()}
    for level in range(plan.n_levels):  # brute-force check of the dependency order
        s, e = plan.level_starts[level], plan.level_starts[level + 1]
        par = plan.parents[s:e]
        assert known[par].all(), "a parent is placed on the same or a later level"
        for (a, b, c), d in zip(par.tolist(), plan.order[s:e].tolist()):
            assert tuple(sorted((a, b, c))) in tri_set  # the frame is a mesh triangle
            assert tuple(sorted((c, d))) in {tuple(sorted(x)) for t in tris.tolist()
                                             for x in ((t[0], t[1]), (t[1], t[2]), (t[0], t[2]))}
        known[plan.order[s:e]] = True


def test_levels_are_topology_only_and_parents_symmetric_in_the_keys():
    tris, k0, k1, plan = plan_and_keys()
    # levels and order do not depend on the shapes at all
    rng = np.random.default_rng(5)
    v, _ = quad_grid(6, 9)
    very_different = v * [1.0, 0.4, 1.0] + rng.normal(0, 0.1, v.shape)
    very_different[:, 2] += np.cos(v[:, 1])
    other = marching.plan_mesh(len(k0), tris, keys=(very_different, k1 * 3.0))
    assert np.array_equal(plan.level_starts, other.level_starts)
    for level in range(plan.n_levels):
        s, e = plan.level_starts[level], plan.level_starts[level + 1]
        assert set(plan.order[s:e]) == set(other.order[s:e])
    # parents: the same for swapped keys and for rigid motions of either key
    swapped = marching.plan_mesh(len(k0), tris, keys=(k1, k0))
    moved = marching.plan_mesh(len(k0), tris,
                               keys=(k0 @ random_rotation(rng).T + 3.0, k1 @ random_rotation(rng).T))
    for p in (swapped, moved):
        assert np.array_equal(p.order, plan.order)
        assert np.array_equal(p.parents, plan.parents)
        assert np.array_equal(p.roots, plan.roots)


def test_root_is_central():
    v, quads = quad_grid(10, 10)
    tris, _ = triangulate(quads)
    plan = marching.plan_mesh(len(v), tris)
    r0 = plan.roots[0, 0]
    i, j = divmod(int(r0), 11)
    assert 3 <= i <= 7 and 3 <= j <= 7
    assert plan.n_levels <= 12  # from a corner it would be about 20


@pytest.mark.parametrize("key", [0, 1])
def test_round_trip_is_exact_up_to_rigid_motion(key):
    tris, k0, k1, plan = plan_and_keys()
    p = (k0, k1)[key]
    out = marching.decode(plan, marching.encode(plan, p))
    rot, shift = rigid_fit(out, p)
    assert np.abs(out @ rot.T + shift - p).max() < 1e-12


def test_intrinsics_invariant_under_rigid_motion():
    tris, k0, k1, plan = plan_and_keys()
    rng = np.random.default_rng(2)
    moved = k1 @ random_rotation(rng).T + np.array([4.0, -2.0, 7.0])
    a, b = marching.encode(plan, k1), marching.encode(plan, moved)
    assert np.allclose(a.local, b.local, atol=1e-12)


def test_degenerate_frames_give_no_nan_and_exact_keys():
    # an exactly flat, regular grid has collinear vertex triples; add a zero-area triangle
    v, quads = quad_grid(4, 5)
    tris, _ = triangulate(quads)
    k0 = v.copy()
    k0[7] = 0.5 * (k0[6] + k0[8])  # makes some triangles around 7 degenerate
    k0[8] = k0[7]  # and a zero-length edge
    k1 = wavy(v)
    plan = marching.plan_mesh(len(v), tris, keys=(k0, k1))
    c0, c1 = marching.encode(plan, k0), marching.encode(plan, k1)
    for f in (0.0, 0.3, 0.5, 1.0):
        out = marching.decode(plan, marching.interpolate(c0, c1, f))
        assert np.all(np.isfinite(out))
    for code, key in ((c0, k0), (c1, k1)):
        out = marching.decode(plan, code)
        rot, shift = rigid_fit(out, key)
        assert np.abs(out @ rot.T + shift - key).max() < 1e-10


def test_components_loose_vertices_and_bowtie():
    # two separate triangles strips, a bowtie (two triangles sharing only vertex 0) and
    # two loose vertices
    tris = np.array([[0, 1, 2], [0, 3, 4], [5, 6, 7], [6, 8, 7]])
    rng = np.random.default_rng(1)
    k0 = rng.normal(size=(11, 3))
    k1 = rng.normal(size=(11, 3))
    plan = marching.plan_mesh(11, tris, keys=(k0, k1), anchor_vertex=5)
    assert set(plan.loose.tolist()) == {9, 10}
    assert plan.roots[0, 0] in (5, 6, 7, 8)  # the anchor's component is the main one
    assert plan.roots.shape[0] == 2
    for key in (k0, k1):
        out = marching.decode(plan, marching.encode(plan, key))
        rot, shift = rigid_fit(out, key)
        assert np.abs(out @ rot.T + shift - key).max() < 1e-12


def test_nonmanifold_edge_is_marched_across():
    tris = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [2, 1, 5]])
    rng = np.random.default_rng(4)
    k0, k1 = rng.normal(size=(6, 3)), rng.normal(size=(6, 3))
    plan = marching.plan_mesh(6, tris, keys=(k0, k1))
    assert plan.loose.size == 0
    out = marching.decode(plan, marching.encode(plan, k1))
    rot, shift = rigid_fit(out, k1)
    assert np.abs(out @ rot.T + shift - k1).max() < 1e-12


def test_errors_name_the_problem():
    tris = np.array([[0, 1, 2]])
    with pytest.raises(MorphError, match="no faces"):
        marching.plan_mesh(3, np.zeros((0, 3), int))
    with pytest.raises(MorphError, match="anchor vertex 3 is in no face"):
        marching.plan_mesh(4, tris, anchor_vertex=3)
    plan = marching.plan_mesh(3, tris)
    bad = np.zeros((3, 3))
    bad[1, 2] = np.nan
    with pytest.raises(MorphError, match="vertex 1"):
        marching.encode(plan, bad)


def test_theta_takes_the_shorter_turn():
    assert np.isclose(marching.shortest_angle(np.radians(170), np.radians(-170)), np.radians(20))
    s0 = np.array([[1.0, np.radians(170), 0.0]])
    s1 = np.array([[1.0, np.radians(-170), 0.0]])
    mid = marching.lerp_spherical(s0, s1, 0.5)
    assert np.isclose(np.cos(mid[0, 1]), -1.0)  # meets at 180 degrees, not at 0


def test_all_frames_degenerate_in_one_key():
    # key 0: every vertex on one line (all triangles collinear); key 1: a proper strip.
    n = 12
    tris = np.array([[i, i + 1, i + 2] if i % 2 == 0 else [i + 1, i, i + 2] for i in range(n - 2)])
    k0 = np.stack([np.arange(n) * 0.5, np.zeros(n), np.zeros(n)], axis=1)
    k1 = np.stack([np.arange(n) * 0.5, (np.arange(n) % 2) * 0.7, np.sin(np.arange(n))], axis=1)
    plan = marching.plan_mesh(n, tris, keys=(k0, k1))
    c0, c1 = marching.encode(plan, k0), marching.encode(plan, k1)
    for f in np.linspace(0, 1, 5):
        assert np.all(np.isfinite(marching.decode(plan, marching.interpolate(c0, c1, f))))
    for code, key in ((c0, k0), (c1, k1)):
        out = marching.decode(plan, code)
        rot, shift = rigid_fit(out, key)
        assert np.abs(out @ rot.T + shift - key).max() < 1e-10


def test_interpolator_equals_interpolate():
    tris, k0, k1, plan = plan_and_keys()
    c0, c1 = marching.encode(plan, k0), marching.encode(plan, k1)
    fast = marching.Interpolator(c0, c1)
    for f in (0.0, 0.37, 1.0):
        a, b = fast.at(f), marching.interpolate(c0, c1, f)
        assert np.allclose(a.local[:, [0, 2]], b.local[:, [0, 2]], atol=1e-14)
        assert np.allclose(np.cos(a.local[:, 1]), np.cos(b.local[:, 1]), atol=1e-14)
        assert np.allclose(np.sin(a.local[:, 1]), np.sin(b.local[:, 1]), atol=1e-14)
        assert np.allclose(marching.decode(plan, a), marching.decode(plan, b), atol=1e-12)


def test_interpolator_takes_the_short_way_across_the_cut():
    """Local angles that pass +-pi between the keys (3.0 -> -3.0 radians) meet at pi, the
    short way (0.28 radians of turn), not at 0 (the long way, 6 radians): written out here
    as the shorter signed difference, independently of the module's helper."""
    tris, k0, k1, plan = plan_and_keys()
    c0, c1 = marching.encode(plan, k0), marching.encode(plan, k1)
    pick = np.arange(0, c0.local.shape[0] - 1, 3)
    c0.local[pick, 1], c1.local[pick, 1] = 3.0, -3.0
    c0.local[pick + 1, 1], c1.local[pick + 1, 1] = -2.9, 3.1
    for f in (0.25, 0.5, 0.8):
        theta = marching.Interpolator(c0, c1).at(f).local[:, 1]
        for rows, a, b in ((pick, 3.0, -3.0), (pick + 1, -2.9, 3.1)):
            step = (b - a + np.pi) % (2 * np.pi) - np.pi  # shorter signed difference
            expected = a + f * step
            assert np.allclose(np.cos(theta[rows]), np.cos(expected), atol=1e-12)
            assert np.allclose(np.sin(theta[rows]), np.sin(expected), atol=1e-12)
