"""Meshes through K keys with closure: two keys, exact keys, C1 side lengths and dihedrals,
rigid invariance, a tube curled through 360 degrees (against per-vertex Catmull-Rom),
cyclic sequences, the horse through several poses."""

import numpy as np
import pytest

from addon.core import MeshKeysBlender, blend_mesh, blend_mesh_keys
from addon.core.errors import MorphError
from addon.core.frames import rigid_fit, unit
from addon.core.mesh_closure import MeshClosure
from addon.core.mesh_measures import measure_key
from addon.core.quality import QualityMeter
from addon.core.topology import triangle_adjacency
from tests.core.keys_checks import derivative_jumps, rigid
from tests.core.poses import load_poses
from tests.shapes import bent_tube_keys, cylinder_grid, quads_to_triangles

AROUND, ALONG, HEIGHT, RADIUS = 10, 31, 4.0, 0.15
TUBE, QUADS = cylinder_grid(AROUND, ALONG, RADIUS, HEIGHT)
TRIS = quads_to_triangles(QUADS)
TIGHT = 1e-10  # closure_tol for derivative checks: the solver's error well below them
UNEVEN = [0.0, 0.3, 0.55, 1.0]


def curl(angle_deg, twist_deg=0.0):
    """The tube curled by ``angle_deg`` along its length (a full circle at 360), its
    cross-sections turned by up to ``twist_deg`` about the axis."""
    x, y, s = TUBE[:, 0], TUBE[:, 1], TUBE[:, 2]
    tw = np.radians(twist_deg) * s / HEIGHT
    x, y = np.cos(tw) * x - np.sin(tw) * y, np.sin(tw) * x + np.cos(tw) * y
    a = np.radians(angle_deg)
    if a == 0.0:
        return np.c_[x, y, s]
    k = a / HEIGHT
    th = k * s
    centre = np.c_[(1 - np.cos(th)) / k, np.zeros_like(s), np.sin(th) / k]
    return centre + x[:, None] * np.c_[np.cos(th), np.zeros_like(s), -np.sin(th)] \
        + y[:, None] * np.array([0.0, 1.0, 0.0])


GENERIC = [curl(0, 0), curl(70, 40), curl(150, -30), curl(200, 60)]

_ADJ = triangle_adjacency(TRIS)


def intrinsic(points):
    """Side lengths of every triangle and signed dihedral angles of every interior edge of
    tube shapes (..., n, 3), straight from the points."""
    p = points[..., TRIS, :]
    sides = np.concatenate([np.linalg.norm(p[..., 1, :] - p[..., 0, :], axis=-1),
                            np.linalg.norm(p[..., 2, :] - p[..., 1, :], axis=-1),
                            np.linalg.norm(p[..., 0, :] - p[..., 2, :], axis=-1)], axis=-1)
    normal = np.cross(p[..., 1, :] - p[..., 0, :], p[..., 2, :] - p[..., 0, :])
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    n0, n1 = normal[..., _ADJ.pairs[:, 0], :], normal[..., _ADJ.pairs[:, 1], :]
    edge = _ADJ.edges[_ADJ.pair_edge]
    e = points[..., edge[:, 1], :] - points[..., edge[:, 0], :]
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    dihedral = np.arctan2(np.sum(np.cross(n0, n1) * e, axis=-1), np.sum(n0 * n1, axis=-1))
    return np.concatenate([sides, dihedral], axis=-1)


def intrinsic_jumps(blender, tk, h=1e-4):
    """Per intrinsic variable, |left - right| of one-sided derivatives at tk, and the
    derivative's scale there."""
    return derivative_jumps(lambda t: intrinsic(blender.at(t)), tk, h)


def size_of(points):
    return float(np.linalg.norm(np.ptp(points, axis=0)))


# --- two keys -----------------------------------------------------------------------------


@pytest.mark.parametrize("anchor", ["interpolate", "source", "target", "fit"])
def test_two_keys_linear_is_blend_mesh_exactly(anchor):
    t = np.linspace(0.0, 1.0, 5)
    want = blend_mesh(GENERIC[0], GENERIC[2], QUADS, t, anchor=anchor, blend="smoothstep")
    got = blend_mesh_keys(GENERIC[::2], QUADS, t, interpolation="linear", anchor=anchor,
                          blend="smoothstep")
    assert np.array_equal(got, want)


def test_two_keys_linear_welded_seam_is_blend_mesh_exactly():
    """A tube with an unwelded seam column (coincident in every key): welded alike."""
    n = AROUND + 1
    ang = np.arange(n) * 2 * np.pi / AROUND
    z = np.linspace(0, HEIGHT, 9)
    aa, zz = np.meshgrid(ang, z)
    v = np.c_[RADIUS * np.cos(aa).ravel(), RADIUS * np.sin(aa).ravel(), zz.ravel()]
    idx = np.arange(v.shape[0]).reshape(9, n)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4)
    bent = v.copy()
    bent[:, 0] += 0.3 * (v[:, 2] / HEIGHT) ** 2
    t = np.array([0.3, 0.8])
    assert np.array_equal(blend_mesh_keys([v, bent], quads, t, interpolation="linear"),
                          blend_mesh(v, bent, quads, t))


# --- exact keys, smoothness, rigid invariance -----------------------------------------------


@pytest.mark.parametrize("interpolation", ["linear", "smooth"])
def test_keys_are_exact_at_their_times(interpolation):
    blender = MeshKeysBlender(GENERIC, QUADS, times=UNEVEN, interpolation=interpolation)
    out = blender.at(np.array(UNEVEN))
    for k, key in enumerate(GENERIC):
        assert np.abs(out[k] - key).max() < 1e-9 * size_of(key), k


def test_smooth_side_lengths_and_dihedrals_are_c1_at_interior_keys():
    smooth = MeshKeysBlender(GENERIC, QUADS, times=UNEVEN, closure_tol=TIGHT)
    linear = MeshKeysBlender(GENERIC, QUADS, times=UNEVEN, interpolation="linear",
                             closure_tol=TIGHT)
    for tk in UNEVEN[1:-1]:
        jump, scale = intrinsic_jumps(smooth, tk)
        kink, _ = intrinsic_jumps(linear, tk)
        assert jump.max() < 1e-3 * scale, (tk, jump.max(), scale)
        assert kink.max() > 0.1 * scale, tk  # the control: linear has a corner there


def test_rigid_motion_of_each_key_moves_nothing_but_the_placement():
    t = np.array([0.15, 0.45, 0.8])
    plain = MeshKeysBlender(GENERIC, QUADS, closure_tol=TIGHT).at(t)
    moved_keys = [rigid(k, seed) for seed, k in enumerate(GENERIC)]
    moved = MeshKeysBlender(moved_keys, QUADS, closure_tol=TIGHT).at(t)
    size = size_of(GENERIC[0])
    for a, b in zip(plain, moved):
        rot, shift = rigid_fit(a, b)
        assert np.abs(a @ rot.T + shift - b).max() < 1e-7 * size


def test_a_side_that_smooth_weights_drive_below_zero_keeps_an_intrinsic_code():
    """A middle key whose rings are squeezed to a twentieth, nearer the end key: "smooth"
    weights (up to 1.1 on it, -0.2 on the end key) drive its ring sides below zero. They
    come out positive, and the closure's relative rotations of the code (frame to frame, so
    intrinsic) are the same in every placement of the keys. Clipped at zero, a ring side
    had no direction, and the rotation about it was taken from rounding: off by up to a
    half turn between placements."""
    squeezed = curl(0, 40) * [0.05, 0.05, 1.0]
    keys = [rigid(k, i) for i, k in enumerate([curl(0, 0), squeezed, curl(150, -30)])]
    options = dict(times=[0.0, 0.7, 1.0], blend="ease_in_out")
    t = 0.5
    rel, weighted = [], None
    for seed in (None, 10, 11):
        placed = keys if seed is None else [rigid(k, seed) for k in keys]
        blender = MeshKeysBlender(placed, QUADS, **options)
        W, omega, seg, _, f = blender.timeline.weights([t])
        weighted = W[0] @ blender._lengths
        lengths, dihedral = blender.code_at(W[0], omega[0])
        closure = blender.closure_for(seg[0])
        local = closure.local_edges(float(f[0]), lengths)
        rel.append(closure.relative_rotations(float(f[0]), local, dihedral))
        assert lengths.min() > 0.0
    assert weighted.min() < 0.0  # the case: weighted sides below zero
    for other in rel[1:]:
        assert np.abs(other - rel[0]).max() < 1e-9


# --- a limb curled through a full turn -----------------------------------------------------


def centreline(points):
    return points.reshape(points.shape[:-2] + (ALONG, AROUND, 3)).mean(axis=-2)


def test_a_tube_curls_through_360_degrees_keeping_its_length():
    """0 -> 120 -> 240 -> 360 degrees through four keys: the tip's direction turns steadily
    the whole way and the centre line keeps the keys' length; per-vertex Catmull-Rom of the
    same keys cuts the corners and shrinks the limb by more than 10 %."""
    keys = [rigid(curl(a), i) for i, a in enumerate((0, 120, 240, 360))]
    t = np.linspace(0.0, 1.0, 25)
    ours = MeshKeysBlender(keys, QUADS).at(t)
    theirs = MeshKeysBlender(keys, QUADS, method="linear").at(t)

    def length(x):
        return np.linalg.norm(np.diff(centreline(x), axis=-2), axis=-1).sum(axis=-1)

    key_length = length(np.stack(keys))
    assert np.abs(length(ours) - key_length[0]).max() < 2e-3 * key_length[0]
    assert length(theirs).min() < 0.9 * key_length[0]
    # the tip's direction relative to the base's, turning by 360 t (independent of placement)
    c = centreline(ours)
    base, tip = c[:, 1] - c[:, 0], c[:, -1] - c[:, -2]
    normal = np.cross(c[:, ALONG // 3] - c[:, 0], c[:, 2 * ALONG // 3] - c[:, 0])
    normal = np.where((np.linalg.norm(normal, axis=1) > 1e-9)[:, None], normal,
                      np.cross(base, c[:, -1] - c[:, 0]))
    angle = np.unwrap(np.arctan2(np.sum(np.cross(base, tip) * unit(normal), axis=1),
                                 np.sum(base * tip, axis=1)))
    # the curl's bend runs over the rings (ALONG - 1 steps); its tip turns by that share
    share = (ALONG - 2) / (ALONG - 1)
    assert np.abs(np.degrees(angle[1:]) - 360 * t[1:] * share).max() < 3.0
    assert np.all(np.diff(angle) > 0)


# --- cyclic ---------------------------------------------------------------------------------


def test_cyclic_sequence_returns_to_the_first_key_smoothly():
    blender = MeshKeysBlender(GENERIC, QUADS, cyclic=True, closure_tol=TIGHT)
    size = size_of(GENERIC[0])
    for k, tk in enumerate([0.0, 0.25, 0.5, 0.75, 1.0]):
        assert np.abs(blender.at(tk) - GENERIC[k % 4]).max() < 1e-9 * size, k
    jump, scale = intrinsic_jumps(blender, 0.0)
    assert jump.max() < 1e-3 * scale
    near_end = intrinsic(blender.at(0.999))
    assert np.abs(near_end - intrinsic(GENERIC[0])).max() < 2e-3  # the closing segment


# --- real characters ------------------------------------------------------------------------


def test_horse_through_four_poses():
    """Poses 1, 4, 7, 10 of the horse, smooth: the keys come back exactly, and in-betweens
    fold no more triangles than the straight line between their segment's keys and keep the
    edges far closer to the keys' lengths than per-vertex Catmull-Rom does."""
    poses, faces, ids = load_poses("horse")
    keys = [poses[ids.index(i)] for i in (1, 4, 7, 10)]
    blender = MeshKeysBlender(keys, faces)
    size = size_of(keys[0])
    for k, tk in enumerate(np.linspace(0.0, 1.0, 4)):
        assert np.abs(blender.at(tk) - keys[k]).max() < 1e-9 * size, k
    per_vertex = MeshKeysBlender(keys, faces, method="linear")
    for t in (0.5, 5.0 / 6.0):
        x = blender.at(t)
        seg, u = blender.report["times"][0]["segment"], blender.report["times"][0]["u"]
        meter = QualityMeter(keys[seg], keys[seg + 1], faces)
        got = meter.report(x, u)
        line = meter.report((1 - u) * keys[seg] + u * keys[seg + 1], u)
        theirs = meter.report(per_vertex.at(t), u)
        assert got["flipped"] <= line["flipped"], (t, got["flipped"], line["flipped"])
        assert got["edge_rms"] < 0.5 * theirs["edge_rms"], (t, got, theirs)


# --- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, match", [
    (dict(keys=[TUBE]), "at least 2 keys"),
    (dict(keys=[TUBE, TUBE[:-1]]), "key 1 has shape"),
    (dict(keys=[TUBE, TUBE, TUBE], times=[0.0, 0.7, 0.6]), "times must be increasing"),
    (dict(keys=[TUBE, TUBE], interpolation="hermite"), "interpolation: unknown value"),
    (dict(keys=[TUBE, TUBE], closure=False), "closure=False"),
    (dict(keys=[TUBE[:, :2], TUBE[:, :2]]), r"shape \(n, 3\)"),
])
def test_bad_input_names_the_argument(kwargs, match):
    with pytest.raises(MorphError, match=match):
        blend_mesh_keys(faces=QUADS, t=0.5, **kwargs)


def test_report_gives_each_times_segment_and_quality_against_the_line():
    blender = MeshKeysBlender(GENERIC, QUADS, times=UNEVEN)
    x = blender.at(np.array([0.15, 0.4]))
    report = blender.report["times"]
    assert [r["segment"] for r in report] == [0, 1]
    assert np.allclose([r["u"] for r in report], [0.5, 0.4])
    # independent: the meter of the segment's keys on the returned shapes
    for r, shape, (a, b) in zip(report, x, ((0, 1), (1, 2))):
        want = QualityMeter(GENERIC[a], GENERIC[b], QUADS).report(shape, r["f"])
        assert r["quality"]["edge_rms"] == pytest.approx(want["edge_rms"], rel=1e-9)
        assert r["quality"]["edge_rms"] < r["quality"]["line_edge_rms"]


@pytest.mark.parametrize("anchor", ["interpolate", "fit"])
def test_smooth_placement_is_c1_at_interior_keys(anchor):
    """Positions, not only the shape: the whole-shape turn (a C1 spline of the fits onto
    the keys) or the fit onto the weighted keys add no corner at the keys."""
    keys = [rigid(k, i) for i, k in enumerate(GENERIC)]
    h = 1e-4
    for interpolation, bound in (("smooth", 1e-4), ("linear", None)):
        blender = MeshKeysBlender(keys, QUADS, times=UNEVEN, anchor=anchor,
                                  interpolation=interpolation, closure_tol=TIGHT)
        for tk in UNEVEN[1:-1]:
            jumps, scale = derivative_jumps(blender.at, tk, h)
            jump = jumps.max()
            if bound is None:
                assert jump > 0.1 * scale  # the control
            else:
                assert jump < bound * scale, (anchor, tk, jump)


def test_n_gons_get_their_centres_for_the_solve_only():
    """Pentagon caps (a centre vertex each inside) as in MeshBlender: two keys linear are
    blend_mesh exactly; through four keys the keys come back with the original vertices."""
    a = np.linspace(0, 2 * np.pi, 6)[:-1]
    ring = np.c_[np.cos(a), np.sin(a), np.zeros(5)]
    v = np.vstack([ring, ring + [0, 0, 1], ring + [0, 0, 2]])
    faces = ([list(range(5))[::-1]]
             + [[r + i, r + (i + 1) % 5, r + 5 + (i + 1) % 5, r + 5 + i] for r in (0, 5)
                for i in range(5)]
             + [list(range(10, 15))])

    def bend(deg):
        th = np.radians(deg) * v[:, 2] / 2
        return np.c_[v[:, 0] * np.cos(th) + v[:, 2] * np.sin(th), v[:, 1],
                     -v[:, 0] * np.sin(th) + v[:, 2] * np.cos(th)]

    keys = [bend(d) for d in (0, 30, 70, 90)]
    t = np.linspace(0, 1, 5)
    assert np.array_equal(blend_mesh_keys(keys[:2], faces, t, interpolation="linear"),
                          blend_mesh(keys[0], keys[1], faces, t))
    out = MeshKeysBlender(keys, faces).at(np.linspace(0, 1, 4))
    assert out.shape == (4, 15, 3)
    assert max(np.abs(out[k] - keys[k]).max() for k in range(4)) < 1e-9


def test_bspline_starts_and_ends_at_the_end_keys_and_smooths_the_middle():
    blender = MeshKeysBlender(GENERIC, QUADS, times=UNEVEN, interpolation="bspline")
    out = blender.at(np.array(UNEVEN))
    size = size_of(GENERIC[0])
    assert np.abs(out[0] - GENERIC[0]).max() < 1e-9 * size
    assert np.abs(out[-1] - GENERIC[-1]).max() < 1e-9 * size
    # approximating: an interior key is passed near, not through
    assert 1e-6 * size < np.abs(out[1] - GENERIC[1]).max() < 0.2 * size


# --- segments share multigrids built from all keys -----------------------------------------


BENT, BENT_TRIS = bent_tube_keys(16, 60, [0, 90, 180, 270])


@pytest.mark.parametrize("keys, faces", [(GENERIC, QUADS), (BENT, BENT_TRIS)],
                         ids=["curls", "sharp bend"])
@pytest.mark.parametrize("interpolation", ["smooth", "linear"])
def test_frames_do_not_depend_on_the_order_segments_are_solved_in(interpolation, keys, faces):
    # mid-segment times of all three segments; one closure kept, so closures are rebuilt
    # (the sharp bend's last segment builds multigrids of its own, the others share)
    t = np.array([0.1, 0.25, 0.45, 0.6, 0.8, 0.95])
    forward = MeshKeysBlender(keys, faces, interpolation=interpolation)
    in_order = np.stack([forward.at(float(x)) for x in t])
    rng = np.random.default_rng(3)
    for order in (np.arange(t.size)[::-1], rng.permutation(t.size), np.array([4, 0, 5, 1, 3, 2])):
        other = MeshKeysBlender(keys, faces, interpolation=interpolation)
        shuffled = np.empty_like(in_order)
        for i in order:
            shuffled[i] = other.at(float(t[i]))
        assert np.array_equal(shuffled, in_order), order
    # the same frames asked for in one call (one pass over the segments in time order)
    assert np.array_equal(MeshKeysBlender(keys, faces, interpolation=interpolation).at(t),
                          in_order)


def test_segment_closures_solve_to_the_tolerance_of_fresh_closures():
    blender = MeshKeysBlender(GENERIC, QUADS, interpolation="linear")
    tight_blender = MeshKeysBlender(GENERIC, QUADS, interpolation="linear", closure_tol=TIGHT)
    shared = blender.closure_for(0).shared_preconditioners()
    # the blender's multigrids are of all keys' weights, not of the first segment's
    tris = blender.closure_for(0).tris  # the blender's own triangulation of the quads
    all_keys = MeshClosure(GENERIC[0], GENERIC[1], tris).shared_preconditioners(GENERIC)
    assert np.allclose(shared.position_weight, all_keys.position_weight, rtol=1e-12, atol=0)
    assert np.allclose(shared.frame_weight, all_keys.frame_weight, rtol=1e-12, atol=0)
    size = size_of(GENERIC[0])
    for seg in (2, 1, 0):
        closure = blender.closure_for(seg)
        # the blender's multigrids, not ones of its own keys (these keys stray little)
        assert closure.shared_preconditioners().frame is shared.frame
        assert closure.shared_preconditioners().position is shared.position
        fresh = MeshClosure(closure.v0, closure.v1, closure.tris)
        exact = MeshClosure(closure.v0, closure.v1, closure.tris, tol=1e-12)
        tight = tight_blender.closure_for(seg)
        for f in (0.3, 0.7):
            reference = exact.solve(f)
            fresh_error = np.abs(fresh.solve(f) - reference).max()
            error = np.abs(closure.solve(f) - reference).max()
            assert error <= 5.0 * max(fresh_error, fresh.tol * size), (seg, f)
            # converged tightly, the preconditioner leaves no trace
            assert np.abs(tight.solve(f) - reference).max() < 1e-8 * size, (seg, f)


def test_shared_preconditioners_must_come_from_a_closure_of_the_same_mesh():
    closure = MeshClosure(GENERIC[0], GENERIC[1], TRIS)
    with pytest.raises(MorphError, match="preconditioners"):
        MeshClosure(GENERIC[0], GENERIC[1], TRIS, preconditioners=(1, 2))
    other = MeshClosure(GENERIC[0][:-AROUND], GENERIC[1][:-AROUND],
                        TRIS[~(TRIS >= TUBE.shape[0] - AROUND).any(1)])
    with pytest.raises(MorphError, match="preconditioners"):
        closure.rekeyed(GENERIC[1], GENERIC[2], preconditioners=other.shared_preconditioners())


def test_a_key_measured_once_gives_the_closure_a_fresh_measure_gives():
    """Segments share their keys' measures (``measure_key``): a closure built on measures
    taken before, by another segment, is the closure measured afresh, bit for bit; and the
    blender measures a key shared by two segments once."""
    first, second = BENT[1], BENT[2]
    measured = (measure_key(first, BENT_TRIS), measure_key(second, BENT_TRIS))
    earlier = MeshClosure(BENT[0], first, BENT_TRIS, key_measures=(
        measure_key(BENT[0], BENT_TRIS), measured[0]))
    fresh = MeshClosure(first, second, BENT_TRIS)
    for closure in (MeshClosure(first, second, BENT_TRIS, key_measures=measured),
                    earlier.rekeyed(first, second, key_measures=measured)):
        for name in ("lengths0", "lengths1", "frames0", "pair_weight", "dihedral0", "dihedral1",
                     "_edge_weight"):
            assert np.array_equal(getattr(closure, name), getattr(fresh, name)), name
        for f in (0.3, 0.8):
            assert np.array_equal(closure.solve(f), fresh.solve(f)), f
    # the measures are not changed by the closures that used them
    assert np.array_equal(measured[0].frames, measure_key(first, BENT_TRIS).frames)
    blender = MeshKeysBlender(BENT, BENT_TRIS)
    blender.closure_for(1)
    assert blender.closure_for(2).lengths0 is blender._measure(2).lengths  # key 2, measured once
    with pytest.raises(MorphError, match="key_measures"):
        MeshClosure(first, second, BENT_TRIS, key_measures=measured[:1])
