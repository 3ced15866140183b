"""Results that rounding must not decide: equal-quality ties in the marching plan, pole
rows of grids, directions along a frame's Z axis or between coincident vertices, straight
3-D keys. Each in-between must move with a rigid motion of both keys."""

import numpy as np
import pytest

from addon import core
from addon.core import marching, surfaces
from tests.core.fuzz_cases import random_rotation, size_of


def _motions(count, seed=0):
    rng = np.random.default_rng(seed)
    return [(random_rotation(rng), rng.normal(size=3) * 3.0) for _ in range(count)]


def _twisted_grid(k, degrees):
    u, v = np.meshgrid(np.arange(k + 1.0), np.arange(k + 1.0), indexing="ij")
    g0 = np.stack([u, v, np.zeros_like(u)], axis=-1)
    a = np.radians(degrees) * u / k  # turned about the centre line along u: symmetric,
    c = k / 2.0  # so mirror-image triangles tie in quality
    g1 = np.stack([u, (v - c) * np.cos(a) + c, (v - c) * np.sin(a)], axis=-1)
    return g0, g1


def test_regular_grid_has_one_plan_under_rigid_motions():
    g0, g1 = _twisted_grid(3, 90.0)
    v0, v1 = g0.reshape(-1, 3), g1.reshape(-1, 3)
    tris = surfaces.grid_faces(4, 4)  # quads (fan triangles)
    plans, worst = set(), 0.0
    ref = core.blend_mesh(v0, v1, tris, 0.5, closure=False)
    for rot, shift in _motions(20):
        b = core.MeshBlender(v0 @ rot.T + shift, v1 @ rot.T + shift, tris, closure=False)
        plans.add(b.plan.parents.tobytes() + b.plan.roots.tobytes())
        worst = max(worst, np.abs(b.at(0.5) - (ref @ rot.T + shift)).max())
    assert len(plans) == 1
    assert worst < 1e-9 * size_of(v0, v1)


def test_equal_qualities_tie_exactly():
    q = marching.triangle_quality(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]),
                                  np.array([[0, 1, 2]]))
    noisy = q * (1 + np.array([-3e-16, 0.0, 2e-16]))
    tied = marching._topological_ties(noisy)
    assert tied[0] == tied[1] == tied[2]
    assert abs(tied[0] - q[0]) <= marching.QUALITY_STEP
    assert marching._topological_ties(np.array([0.0, 1e-17]))[1] == 0.0


@pytest.mark.parametrize("kinds", [("sphere", "box"), ("sphere", "cone"), ("ellipsoid", "cylinder")])
def test_grid_with_a_pole_row_moves_rigidly(kinds):
    g0, g1 = (core.sample_surface(k, 6, 5) for k in kinds)
    assert np.ptp(g0[:, 0], axis=0).max() < 1e-12  # the first column is one point (a pole)
    size = size_of(g0, g1)
    ref = core.blend_grid(g0, g1, 0.4, closure=False, seams="open")
    for rot, shift in _motions(6, seed=1):
        out = core.blend_grid(g0 @ rot.T + shift, g1 @ rot.T + shift, 0.4, closure=False,
                              seams="open")
        assert np.abs(out - (ref @ rot.T + shift)).max() < 1e-9 * size
    for key, t in ((g0, 0.0), (g1, 1.0)):
        assert np.abs(core.blend_grid(g0, g1, t, closure=False, seams="open") - key).max() \
            < 1e-9 * size


def test_share_polar_angles_takes_the_defined_key():
    s0 = np.array([[1.0, 2.5, np.pi / 2], [1e-20, 1.0, 0.3], [1.0, 0.1, 0.2]])
    s1 = np.array([[1.0, -0.7, 0.4], [2.0, -1.2, -0.6], [1.0, 0.4, np.pi / 2]])
    a, b = marching.share_polar_angles(s0, s1, floor0=1e-12, floor1=1e-12)
    assert a[0, 1] == -0.7 and a[0, 2] == s0[0, 2]  # along Z: theta from key 1
    assert a[1, 1] == -1.2 and a[1, 2] == -0.6  # coincident: both angles from key 1
    assert b[2, 1] == 0.1  # key 1 along Z: theta from key 0
    np.testing.assert_array_equal(a[:, 0], s0[:, 0])
    for k, s in ((a, s0), (b, s1)):  # the points themselves do not move (beyond the floor)
        np.testing.assert_allclose(surfaces_points(k), surfaces_points(s), atol=1e-12)


def surfaces_points(s):
    from addon.core import frames

    return frames.from_spherical(s[:, 0], s[:, 1], s[:, 2])


def test_mesh_with_coincident_vertices_moves_rigidly():
    g = core.sample_surface("sphere", 5, 6)  # poles and a seam: coincident vertices
    v0, faces = surfaces.grid_mesh(g)
    a = np.radians(200.0) * (v0[:, 2] - v0[:, 2].min()) / np.ptp(v0[:, 2])
    v1 = np.c_[np.cos(a) * v0[:, 0] - np.sin(a) * v0[:, 1],
               np.sin(a) * v0[:, 0] + np.cos(a) * v0[:, 1], 1.5 * v0[:, 2]]
    ref = core.blend_mesh(v0, v1, faces, 0.3, closure=False)
    for rot, shift in _motions(6, seed=2):
        out = core.blend_mesh(v0 @ rot.T + shift, v1 @ rot.T + shift, faces, 0.3,
                              closure=False)
        assert np.abs(out - (ref @ rot.T + shift)).max() < 1e-9 * size_of(v0, v1)


def test_straight_keys_off_one_plane_turn_in_their_common_normal():
    p0 = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    p1 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 2.0, 1.0]])  # another plane
    mid = core.blend_polyline(p0, p1, 0.5)
    d = mid[-1] - mid[0]
    np.testing.assert_allclose(d / np.linalg.norm(d), [np.sqrt(0.5), np.sqrt(0.5), 0.0],
                               atol=1e-12)
    for rot, shift in _motions(5, seed=3):
        out = core.blend_polyline(p0 @ rot.T + shift, p1 @ rot.T + shift, 0.5)
        np.testing.assert_allclose(out, mid @ rot.T + shift, atol=1e-12)


def test_half_turn_theta_ties_go_one_way_whatever_the_rounding():
    # a direction folding back (theta = pi) against a straight continuation (theta = 0):
    # rounding gives pi or -pi, and a rigid motion of the keys changes the rounding
    ulp = 4e-16
    turns = [marching.shortest_angle(a0, a1) for a0, a1 in
             ((np.pi, 0.0), (-np.pi, 0.0), (np.pi - ulp, 0.0), (-np.pi + ulp, 0.0),
              (np.pi, ulp), (np.pi, -ulp))]
    np.testing.assert_allclose(turns, turns[0], atol=1e-14)
    assert abs(abs(turns[0]) - np.pi) < 1e-14
    # the swapped pair turns back along the same way (its midpoint is the same direction)
    rng = np.random.default_rng(5)
    a0 = np.r_[rng.uniform(-np.pi, np.pi, 50), 0.0, np.pi / 2, -np.pi / 2, np.pi]
    for a1 in (a0 + np.pi, a0 - np.pi, a0 + np.pi + ulp, a0 + rng.uniform(-3, 3, a0.size)):
        forward = marching.shortest_angle(a0, a1)
        np.testing.assert_allclose(marching.shortest_angle(a1, a0), -forward, atol=1e-12)
        np.testing.assert_allclose(np.cos(a0 + forward), np.cos(a1), atol=1e-12)
        np.testing.assert_allclose(np.sin(a0 + forward), np.sin(a1), atol=1e-12)


@pytest.mark.parametrize("kinds, shape, seams", [
    (("box", "torus"), (2, 6), "open"),  # lattice: directions half a turn apart
    (("sphere", "torus"), (6, 3), "open"),
    (("torus", "box"), (2, 4), "open"),  # and the anchor frames half a turn apart
    (("sphere", "torus"), (6, 3), "weld"),  # welded mesh: marching frames half a turn apart
])
def test_grid_with_half_turn_ties_moves_rigidly(kinds, shape, seams):
    # a 3-row box is flat and folds back on itself; a 3-row torus is two flat rings: between
    # the keys, directions and frames turn by exactly half a turn, either way as short
    g0, g1 = (core.sample_surface(k, *shape) for k in kinds)
    size = size_of(g0, g1)
    ref = core.blend_grid(g0, g1, 0.3, closure=False, seams=seams)
    for rot, shift in _motions(8, seed=4):
        out = core.blend_grid(g0 @ rot.T + shift, g1 @ rot.T + shift, 0.3, closure=False,
                              seams=seams)
        assert np.abs(out - (ref @ rot.T + shift)).max() < 1e-9 * size


def test_frames_half_a_turn_apart_interpolate_the_same_way_after_a_rigid_motion():
    from addon.core import anchor

    r0 = np.eye(3)
    r1 = np.diag([-1.0, -1.0, 1.0])  # half a turn about Z: either way round is as short
    ref = anchor.interpolate_frames(r0, r1, [0.0, 0.25, 1.0])
    np.testing.assert_allclose(ref[0], r0, atol=1e-15)
    np.testing.assert_allclose(ref[2], r1, atol=1e-12)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)  # a quarter of the way: 45 degrees about Z
    assert np.isclose(abs(ref[1][0, 0]), c) and np.isclose(abs(ref[1][1, 0]), s)
    for rot, _ in _motions(20, seed=6):
        out = anchor.interpolate_frames(rot @ r0, rot @ r1, [0.0, 0.25, 1.0])
        np.testing.assert_allclose(out, rot @ ref, atol=1e-9)


@pytest.mark.parametrize("kinds", [("torus", "cylinder"), ("cylinder", "torus")])
@pytest.mark.parametrize("anchor", ["interpolate", "source", "target", "fit"])
@pytest.mark.parametrize("closure", [True, False])
@pytest.mark.parametrize("anchor_index", [3, 6])
def test_key_that_is_one_line_is_placed_by_the_other_key(kinds, anchor, closure, anchor_index):
    """A 3 x 3 torus grid is four points on one line: its triangles have no frames and a
    rigid fit onto it is free to turn about the line; so is a fit of an in-between onto the
    flat 3 x 3 cylinder where their second directions are square to each other. The
    placement must still move with a rigid motion of both keys (the free turn comes from
    the fit onto the other key)."""
    g0, g1 = (core.sample_surface(k, 2, 2) for k in kinds)
    line = g0 if kinds[0] == "torus" else g1
    centred = line.reshape(-1, 3) - line.reshape(-1, 3).mean(axis=0)
    assert np.linalg.svd(centred, compute_uv=False)[1] < 1e-12  # one line indeed
    size = size_of(g0, g1)
    kw = dict(closure=closure, anchor=anchor, anchor_index=anchor_index)
    ref = core.blend_grid(g0, g1, [0.3, 0.6], **kw)
    assert np.isfinite(ref).all()
    bar = 1e-4 if closure else 1e-9
    for rot, shift in _motions(6, seed=7):
        out = core.blend_grid(g0 @ rot.T + shift, g1 @ rot.T + shift, [0.3, 0.6], **kw)
        assert np.abs(out - (ref @ rot.T + shift)).max() < bar * size


def test_free_fits_turn_to_the_fit_nearest_the_reference():
    from addon.core import anchor

    rng = np.random.default_rng(8)
    b = np.array([0.0, 0.6, 0.8])
    line = np.outer(np.linspace(-1, 2, 5), b)  # a key that is one line
    shapes = rng.normal(size=(4, 5, 3))
    fits = np.stack([random_rotation(rng) for _ in range(4)])
    reference = np.stack([random_rotation(rng) for _ in range(4)])
    out = anchor.settle_free_fits(fits, shapes, line, reference)
    # each is a turn about the line of the original fit (so it fits as well), and by brute
    # force over the turns about the line the one nearest the reference
    np.testing.assert_allclose(np.einsum("i,kij->kj", b, out), np.einsum("i,kij->kj", b, fits),
                               atol=1e-12)
    cross = np.array([[0, -b[2], b[1]], [b[2], 0, -b[0]], [-b[1], b[0], 0]])
    phis = np.linspace(-np.pi, np.pi, 3601)
    turns = [np.outer(b, b) + np.cos(p) * (np.eye(3) - np.outer(b, b)) + np.sin(p) * cross
             for p in phis]
    for k in range(4):
        best = min(np.linalg.norm(t @ fits[k] - reference[k]) for t in turns)
        assert np.linalg.norm(out[k] - reference[k]) <= best + 1e-6
    plane = np.c_[rng.normal(size=(6, 2)), np.zeros(6)]  # a generic plane: unchanged
    np.testing.assert_array_equal(
        anchor.settle_free_fits(fits[:1], plane[None] + 0.0, plane @ random_rotation(rng).T,
                                reference[:1]), fits[:1])


def test_collinear_triangles_have_quality_zero_after_a_rigid_motion():
    """Three points on one line have quality 0 exactly (area 0); the edge products'
    |u|^2 |v|^2 - (u.v)^2 leaves ~1e-8 after a rigid motion, about the tie step
    ``QUALITY_STEP``, so the plan's ties went by rounding (fuzz grid seed 4535: a torus
    key that is one line). Non-degenerate triangles keep the formula's value, checked
    against the cross product directly."""
    rng = np.random.default_rng(5)
    line = np.outer([0.0, 0.5, 2.0, -1.25, 0.75], [1.0, 0.0, 0.0])
    tris = np.array([[0, 1, 2], [1, 3, 4], [0, 3, 2], [4, 2, 1]])
    for rot, shift in _motions(20):
        q = marching.triangle_quality(line @ rot.T + shift, tris)
        assert np.all(q <= 1e-15), q
    pts = rng.normal(size=(30, 3))
    tris = rng.integers(0, 30, size=(200, 3))
    tris = tris[(tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])]
    direct = [core.anchor.anchor_quality(pts, t) for t in tris]
    np.testing.assert_allclose(marching.triangle_quality(pts, tris), direct, rtol=1e-9, atol=1e-15)


def _code_numbers(code):
    """A code's numbers with angles as unit complex numbers and quaternions up to sign
    (theta = pi and -pi, q and -q are the same turn)."""
    def sign_free(q):  # (k, 4) rows: the sign making the largest component positive
        q = np.asarray(q)
        return q * np.sign(q[np.arange(q.shape[0]), np.argmax(np.abs(q), axis=1)])[:, None]

    spherical = [code.local, code.root_offset]
    return np.concatenate([x for s in spherical for x in
                           (s[:, 0], np.cos(s[:, 1]), np.sin(s[:, 1]), s[:, 2])]
                          + [code.root_shape.ravel(), sign_free(code.turn.T).ravel(),
                             sign_free(code.root_rotation).ravel()])


def test_degenerate_root_gets_a_frame_that_moves_with_the_key():
    """A plan rooted at a triangle that is collinear in the key (here from topology alone:
    no keys to choose by) roots a frame on the geometry, not on a world axis: the key's
    intrinsic code, relative by definition, is then the same after a rigid motion of the
    key, and it still decodes back to the key."""
    u, v = np.meshgrid(np.arange(5.0), np.arange(5.0), indexing="ij")
    g = np.stack([u, v, 0.4 * np.sin(u) * np.cos(0.7 * v)], axis=-1).reshape(-1, 3)
    tris = surfaces.grid_faces(5, 5)
    tris = np.concatenate([tris[:, [0, 1, 2]], tris[:, [0, 2, 3]]])
    plan = marching.plan_mesh(g.shape[0], tris)
    r0, r1, r2 = plan.roots[0]
    key = g.copy()
    key[r2] = key[r0] + 0.7 * (key[r1] - key[r0])  # the root triangle on one line
    assert core.anchor.anchor_quality(key, plan.roots[0]) < 1e-12
    ref = marching.encode(plan, key)
    back = marching.decode(plan, ref)
    assert np.allclose(np.linalg.norm(back[:, None] - back[None], axis=-1),
                       np.linalg.norm(key[:, None] - key[None], axis=-1), atol=1e-12)
    for rot, shift in _motions(10, seed=3):
        moved = marching.encode(plan, key @ rot.T + shift)
        np.testing.assert_allclose(_code_numbers(moved), _code_numbers(ref), atol=1e-9)


def _hinge(wing):
    """Two triangles on the hinge 0 -> 1 along X: triangle 0 below it (y < 0), triangle 1
    reaching to ``wing``."""
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.3, -1.2, 0.0], wing])
    return v, np.array([[0, 1, 2], [1, 0, 3]])


def test_a_hinge_folded_flat_has_one_dihedral_whatever_the_rounding():
    # folded flat (the wing lies on the other triangle's side: 180 degrees): the sign of the
    # dihedral is rounding, which a rigid motion of the keys changes; against a key opened
    # a quarter turn the sign decides whether the hinge counts as passing the fold
    from addon.core.mesh_closure import MeshClosure

    v0, tris = _hinge([0.5, -1.0, 0.0])
    v1, _ = _hinge([0.5, 0.0, -1.0])
    for rot, shift in _motions(30, seed=9):
        c = MeshClosure(v0 @ rot.T + shift, v1 @ rot.T + shift, tris)
        assert c.dihedral0[0] == pytest.approx(np.pi, abs=1e-12)
        assert c._ambiguous.tolist() == MeshClosure(v0, v1, tris)._ambiguous.tolist()


def test_a_hinge_half_a_turn_apart_opens_one_way_whatever_the_rounding():
    # flat (0 degrees) to folded flat (180): either way round is as short; the in-between
    # opens the hinge to 90 degrees, on one side for every placement of the keys and for
    # the swapped keys alike
    from addon.core.mesh_closure import MeshClosure

    v0, tris = _hinge([0.5, 1.0, 0.0])
    v1, _ = _hinge([0.5, -1.0, 0.0])
    sides = set()
    for rot, shift in (_motions(30, seed=10) + [(np.eye(3), np.zeros(3))]):
        for a, b, f in ((v0, v1, 0.5), (v1, v0, 0.5)):
            out = MeshClosure(a @ rot.T + shift, b @ rot.T + shift, tris).solve(f)
            # back onto key 0's fixed triangle (its three vertices) to read the wing
            fit_rot, fit_shift = core.frames.rigid_fit(out[:3], v0[:3])
            wing = out[3] @ fit_rot.T + fit_shift
            # the isometric in-between: the wing turned a quarter turn about the hinge
            assert abs(wing[0] - 0.5) < 1e-6 and abs(wing[1]) < 1e-6
            assert abs(abs(wing[2]) - 1.0) < 1e-6
            sides.add(bool(wing[2] > 0))
    assert len(sides) == 1


def test_polar_half_turns_are_chosen_by_the_shape():
    # a 3-row torus is two flat rings folded onto each other: some triangles turn by exactly
    # half a turn from it to a cone, and their polar warm start must turn one way however
    # the keys are placed
    from addon.core.grid import grid_triangles
    from addon.core.mesh_closure import MeshClosure

    g0, g1 = core.sample_surface("torus", 2, 5), core.sample_surface("cone", 2, 5)
    v0, v1, tris = g0.reshape(-1, 3), g1.reshape(-1, 3), grid_triangles(2, 5)
    ref = MeshClosure(v0, v1, tris)
    half = ref._polar[0]
    assert np.any(np.abs(half - np.pi / 2) < 1e-9)  # the ties are there
    frames = ref.polar_frames(0.3)
    for rot, shift in _motions(20, seed=11):
        moved = MeshClosure(v0 @ rot.T + shift, v1 @ rot.T + shift, tris)
        np.testing.assert_allclose(moved.polar_frames(0.3), rot @ frames, atol=1e-9)


def test_degenerate_pairs_slerp_a_half_turn_one_way():
    # a pair with a degenerate triangle slerps the keys' relative rotations; half a turn
    # apart, the quaternion's sign (rounding of w = +-0) must not pick the way
    from addon.core.mesh_closure import MeshClosure

    v, tris = _hinge([0.5, 0.0, 0.0])  # the wing triangle is a segment: degenerate
    closure = MeshClosure(v, v + [0.0, 0.0, 0.1], tris)
    assert closure._slerp_pairs.tolist() == [0]
    identity = np.array([[1.0, 0.0, 0.0, 0.0]])
    turns = []
    for w in (1e-17, -1e-17):
        closure._slerp_q = (identity, np.array([[w, 0.0, 0.6, 0.8]]))  # half a turn
        turns.append(closure.relative_rotations(0.5)[0])
    np.testing.assert_allclose(turns[0], turns[1], atol=1e-12)
    # a quarter turn about the axis (0, 0.6, 0.8) or its opposite: the rule's way
    axis = np.array([0.0, 0.6, 0.8])
    np.testing.assert_allclose(turns[0] @ axis, axis, atol=1e-12)
    assert abs(np.trace(turns[0]) - 1.0) < 1e-12


def test_a_warm_start_as_good_within_rounding_does_not_replace_the_first(monkeypatch):
    # the frame solve starts from the polar frames or the chained relative rotations,
    # whichever has the lower residual; one lower by rounding alone must not win
    from addon.core import mesh_closure
    from addon.core.grid import grid_triangles
    from addon.core.mesh_closure import MeshClosure
    from addon.core.rotations import quat_conj_rows, quat_mul_rows

    g0, g1 = core.sample_surface("cylinder", 4, 5), core.sample_surface("torus", 4, 5)
    closure = MeshClosure(g0.reshape(-1, 3), g1.reshape(-1, 3), grid_triangles(4, 5))
    f = 0.4
    # the warm starts are quaternion rows (4, T) in the anchors' frames
    polar = closure._polar_quats(f)
    to_anchor = quat_conj_rows(polar[:, closure.anchor_tris])
    first = quat_mul_rows(np.take(to_anchor, closure.tri_comp, axis=1), polar)
    # the same frames as the chained start, whose matrices are lower in residual by a
    # factor of the size of float32's rounding (the starts are weighed in float32)
    chained = first.copy()
    monkeypatch.setattr(MeshClosure, "_propagated_quats", lambda self, anchor_q, rel_q: chained)
    real_rows = mesh_closure.rotation_rows
    scaled = []
    monkeypatch.setattr(mesh_closure, "rotation_rows",
                        lambda q: (scaled.append(q) or real_rows(q) * (1.0 - 3e-7))
                        if q is chained else real_rows(q))
    started = []
    real_step = MeshClosure._lie_step
    monkeypatch.setattr(MeshClosure, "_lie_step",
                        lambda self, frames, rel: started.append(frames) or real_step(
                            self, frames, rel))
    closure.solve_frames(f, closure.relative_rotations(f))
    assert len(scaled) == 1  # the chained start was weighed
    assert started[0] is not chained
    np.testing.assert_array_equal(started[0], first)
