"""Intrinsic polyline blending (19.2, 19.3): round trip, keys, invariance, lengths, angles."""

import zlib

import numpy as np
import pytest

from addon.core import blend_polyline
from addon.core import frames as fr
from addon.core import polygon as pg
from addon.core import polyline_closure as plz
from addon.core import polyline_code as plc
from addon.core.blend_functions import blend_function
from addon.core.errors import MorphError
from tests.shapes import straight_steps_against_reversals

RNG = np.random.default_rng(2024)
FRAMES = ["transport", "osculating"]


@pytest.fixture(autouse=True)
def _seeded_rng(request):
    """Each test draws its own reproducible random numbers (independent of test order)."""
    global RNG
    RNG = np.random.default_rng(zlib.crc32(request.node.name.encode()))
T5 = np.linspace(0.0, 1.0, 5)


def size_of(p):
    return np.linalg.norm(np.ptp(p, axis=0))


def random_rigid(dim, rng=None):
    rng = RNG if rng is None else rng
    q = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q, rng.normal(size=dim) * 3


def smooth_curve(n, dim, rng=None, closed=False):
    """A wiggly random curve (keys that MSI blends sensibly)."""
    rng = RNG if rng is None else rng
    u = np.linspace(0, 2 * np.pi, n, endpoint=not closed)
    coeff = rng.normal(size=(4, dim)) / np.arange(1, 5)[:, None]
    pts = sum(np.outer(np.cos((k + 1) * u + k), coeff[k]) for k in range(4))
    if closed:  # a wobbly ring: pairs of them close without negative lengths
        pts = 0.3 * pts
        pts[:, :2] += 3 * np.stack([np.cos(u), np.sin(u)], 1)
    return pts


def key_pair(n, dim, closed, wiggly=True):
    """Two keys: random curves (open) or a ring and a deformed, moved copy (closed).

    ``wiggly=False`` gives a convex, gently tilted ring: the chapter's osculating frames
    flip at every inflection of a wiggly ring, and their in-betweens then often cannot be
    closed by edge lengths (see test_dense_ring_with_noise_blends_robustly...).
    """
    p0 = smooth_curve(n, dim, closed=closed)
    if not closed:
        return p0, smooth_curve(n, dim)
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    if not wiggly:
        p0 = np.stack([3 * np.cos(u), 2 * np.sin(u), 0.6 * np.cos(2 * u)], 1)[:, :dim]
    r, t = random_rigid(dim)
    p1 = p0 * (1 + (0.25 if wiggly else 0.08) * np.cos(3 * u + RNG.uniform(0, 6)))[:, None]
    if not wiggly:
        p1 = p1 * RNG.uniform(0.8, 1.25, dim)
    if wiggly:
        p1 = p1 + 0.05 * smooth_curve(n, dim, closed=True)
    return p0, p1 @ r.T + t


def kabsch_residual(a, b):
    """max distance after the best rigid alignment of a onto b (independent check)."""
    r, t = fr.rigid_fit(a, b)
    return np.max(np.linalg.norm(a @ r.T + t - b, axis=1))


# --- round trip ---------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("anchor_index", [0, 5, -1])
@pytest.mark.parametrize("frame", FRAMES)
def test_round_trip_exact(dim, closed, anchor_index, frame):
    p = RNG.normal(size=(60, dim))
    code = plc.encode_polyline(p, closed=closed, anchor_index=anchor_index, frame=frame)
    back = plc.decode_polyline(code)
    assert np.max(np.abs(back - p)) < 1e-13 * size_of(p)
    assert np.all(code.theta > -np.pi) and np.all(code.theta <= np.pi)
    if dim == 3:
        assert abs(code.phi[0]) < 1e-12  # the first step is planar (19.3.1 step 1)


@pytest.mark.parametrize("frame", FRAMES)
def test_round_trip_degenerate_runs_and_repeated_vertices(frame):
    p = RNG.normal(size=(300, 3))
    # a nearly straight run with noise near the collinear threshold, exact collinear points,
    # reversals and runs of repeated vertices
    p[50:250] = p[50] + np.linspace(0, 1, 200)[:, None] * [1.0, 2.0, 0.5]
    p[60:120] += 1e-11 * RNG.normal(size=(60, 3))
    p[130:134] = p[130]
    p[200] = p[198]  # reversal: 199 -> 200 goes back
    p[0:3] = p[0]  # repeated at the start
    code = plc.encode_polyline(p, frame=frame)
    assert code.degenerate.any() and (~code.degenerate).any()
    back = plc.decode_polyline(code)
    assert np.all(np.isfinite(code.theta)) and np.all(np.isfinite(code.phi))
    assert np.max(np.abs(back - p)) < 1e-12 * size_of(p)


@pytest.mark.parametrize("frame,n", [("transport", 1_000_000), ("osculating", 100_000)])
def test_round_trip_many_points(frame, n):
    steps = RNG.normal(size=(n, 3))
    p = np.cumsum(steps, axis=0) * 1e-3
    back = plc.decode_polyline(plc.encode_polyline(p, frame=frame))
    assert np.max(np.abs(back - p)) < 1e-9 * size_of(p)


def test_repeated_edge_direction_is_the_spreading_chord():
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 2, 0]], float)
    rho, d = plc.chain_edges(p, False, size_of(p))
    assert np.array_equal(rho, [1, 0, 0, 2])
    # 19.3.1: P'_i = P_i + eps (P_{i-1} - P_i), P'_{i+k} = P_{i+k} + eps (P_{i+k+1} - P_{i+k})
    eps = 1e-3
    chord = (p[3] + eps * (p[4] - p[3])) - (p[1] + eps * (p[0] - p[1]))
    assert np.allclose(d[1], chord / np.linalg.norm(chord))
    assert np.allclose(d[2], d[1])


# --- keys and invariance ------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("anchor", ["interpolate", "fit", "source", "target"])
@pytest.mark.parametrize("frame", FRAMES)
def test_keys_reproduced(dim, closed, anchor, frame):
    p0 = smooth_curve(40, dim, closed=closed)
    r, t = random_rigid(dim)
    p1 = smooth_curve(40, dim, closed=closed) @ r.T + t
    out = blend_polyline(p0, p1, np.array([0.0, 1.0]), closed=closed, anchor=anchor,
                         anchor_index=7, blend="ease_in_out", frame=frame)
    if anchor != "target":
        assert np.max(np.abs(out[0] - p0)) < 1e-9 * size_of(p0)
    if anchor != "source":
        assert np.max(np.abs(out[1] - p1)) < 1e-9 * size_of(p1)
    if anchor == "source":  # key 1's shape at key 0's anchor
        assert kabsch_residual(out[1], p1) < 1e-9 * size_of(p1)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("anchor", ["interpolate", "fit"])
@pytest.mark.parametrize("frame", FRAMES)
def test_rigid_motion_of_a_key_moves_the_inbetween_rigidly(dim, closed, anchor, frame):
    p0, p1 = key_pair(50, dim, closed, wiggly=frame == "transport")
    t = np.array([0.3, 0.6])
    base = blend_polyline(p0, p1, t, closed=closed, anchor=anchor, frame=frame)
    for which in (0, 1):
        r, tr = random_rigid(dim)
        q0 = p0 @ r.T + tr if which == 0 else p0
        q1 = p1 @ r.T + tr if which == 1 else p1
        moved = blend_polyline(q0, q1, t, closed=closed, anchor=anchor, frame=frame)
        for k in range(len(t)):
            assert kabsch_residual(moved[k], base[k]) < 1e-9 * size_of(p0)


def test_fit_anchor_does_not_depend_on_anchor_index():
    p0 = smooth_curve(30, 3)
    p1 = smooth_curve(30, 3)
    outs = [blend_polyline(p0, p1, 0.4, anchor="fit", anchor_index=a) for a in (0, 11, 29)]
    assert np.allclose(outs[0], outs[1], atol=1e-10) and np.allclose(outs[0], outs[2], atol=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_interpolate_anchor_moves_anchor_vertex_on_a_line(dim):
    p0 = smooth_curve(30, dim)
    p1 = smooth_curve(30, dim) + 5.0
    t = np.linspace(0, 1, 7)
    f = blend_function("smoothstep")(t)
    out = blend_polyline(p0, p1, t, anchor_index=12, blend="smoothstep")
    expect = (1 - f)[:, None] * p0[12] + f[:, None] * p1[12]
    assert np.allclose(out[:, 12], expect, atol=1e-12)


# --- lengths, closure ---------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_open_chain_edge_lengths_are_interpolated_exactly(dim):
    p0 = RNG.normal(size=(80, dim))
    p1 = RNG.normal(size=(80, dim))
    t = np.linspace(0, 1, 9)
    f = blend_function((0.2, 0.7, 0.4, 1.0))(t)
    out = blend_polyline(p0, p1, t, blend=(0.2, 0.7, 0.4, 1.0))
    rho0 = np.linalg.norm(np.diff(p0, axis=0), axis=1)
    rho1 = np.linalg.norm(np.diff(p1, axis=0), axis=1)
    got = np.linalg.norm(np.diff(out, axis=1), axis=2)
    expect = (1 - f)[:, None] * rho0 + f[:, None] * rho1
    assert np.max(np.abs(got - expect)) < 1e-12


def kkt_closure(lengths, dirs):
    """Independent solve of min sum s^2/l^2 s.t. sum (l + s) d = 0: the bordered system."""
    m, dim = dirs.shape
    a = np.zeros((m + dim, m + dim))
    a[:m, :m] = np.diag(2.0 / lengths**2)
    a[:m, m:] = dirs
    a[m:, :m] = dirs.T
    rhs = np.concatenate([np.zeros(m), -(lengths[:, None] * dirs).sum(0)])
    return np.linalg.lstsq(a, rhs, rcond=None)[0][:m]


@pytest.mark.parametrize("dim,planar,frame", [(3, False, "transport"), (3, True, "transport"),
                                              (3, False, "osculating"),
                                              (3, True, "osculating"), (2, True, None)])
def test_closure_matches_independent_kkt_solve(dim, planar, frame):
    kw = {} if frame is None else dict(frame=frame)
    p0, p1 = key_pair(24, dim, True, wiggly=frame != "osculating")
    if planar and dim == 3:
        p1 = p1 - p1.mean(0)
        p1 = p1 @ np.linalg.svd(p1)[2].T  # into the xy plane
        p0[:, 2] = 0.0
        p1[:, 2] = 0.0

        def area(p):
            return np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        if area(p0) * area(p1) < 0:  # same sense of rotation, else 3-D may flip one over
            p1[:, 1] *= -1.0
    t = np.array([0.25, 0.5, 0.8])
    open_ = blend_polyline(p0, p1, t, closed=True, closure=False, **kw)
    closed = blend_polyline(p0, p1, t, closed=True, **kw)
    size = size_of(p0)
    start = pg.closed_chain_start(p0, p1, frame or "transport")  # the chain's first vertex
    for k in range(len(t)):
        # the raw reconstruction: chain P_s..P_{s-1} plus the edge that should return to P_s
        chain, _ = plc.reconstruct_chain(*interp_code(p0, p1, t[k], frame or "transport",
                                                     start))
        edges = np.diff(chain, axis=0)
        lengths = np.linalg.norm(edges, axis=1)
        dirs = edges / lengths[:, None]
        gap = np.linalg.norm(edges.sum(0))
        assert gap > 1e-6 * size  # there is something to close
        s_ref = kkt_closure(lengths, dirs)
        s, rem = plz.closure_correction(lengths[None], dirs[None])
        assert np.max(np.abs(s[0] - s_ref)) < 1e-9 * size
        assert np.linalg.norm(rem) < 1e-12 * size
        # the returned polygon closes, and its edges are the corrected ones
        ring = np.vstack([closed[k], closed[k][:1]])
        e = np.diff(ring, axis=0)
        assert np.linalg.norm(e.sum(0)) < 1e-9 * size
        assert np.allclose(np.roll(np.linalg.norm(e, axis=1), -start), lengths + s_ref,
                           atol=1e-9 * size)
        # closure=False leaves the gap: its last point does not return to P_0
        assert not np.allclose(open_[k], closed[k])
        if planar and dim == 3:
            assert np.max(np.abs(closed[k][:, 2])) < 1e-12


def interp_code(p0, p1, f, frame, start=None):
    c0, c1 = pg.encode_pair(p0, p1, True, 0, frame, start=start)
    rho = (1 - f) * c0.rho + f * c1.rho
    theta = pg._interpolate_angle(c0.theta, c1.theta, f)
    if c0.dim == 2:
        return rho, theta, None, None, frame
    phi = (1 - f) * c0.phi + f * c1.phi
    return rho, theta, phi, c0.twist if f < 0.5 else c1.twist, frame


def test_a_chain_lengths_cannot_close_is_closed_by_turning_its_edges():
    # three edges along +x cannot close by lengths: the unbounded least squares makes one
    # negative, the bounded one stops at the bounds and the edges turn until it closes
    lengths = np.array([[1.0, 1.0, 0.1]])
    dirs = np.array([[[1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]]])
    s, _ = plz.closure_correction(lengths, dirs)
    assert np.any(lengths + s < 0)
    lo, hi = 0.5 * lengths[0], 2.0 * lengths[0]
    x, rem = plz.bounded_closure(lengths, dirs, lo, hi)
    assert np.all((x >= lo) & (x <= hi)) and np.linalg.norm(rem) > 0.1
    chain = np.concatenate([[[0.0, 0, 0]], np.cumsum(lengths[0][:, None] * dirs[0], 0)])
    chain[1:, 1] += [0.1, 0.15, 0.1]  # a little off the line, so it has a plane to turn in
    closed = plz.close_chains(chain[None], 2.0, np.array([0.5]), bounds=(lo, hi))[0]
    assert np.linalg.norm(closed[-1] - closed[0]) < 1e-12
    new = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    assert np.all(new >= lo * (1 - 1e-9)) and np.all(new <= hi * (1 + 1e-9))


# --- Sederberg's failures of the straight-line blend --------------------------------------


@pytest.mark.parametrize("dim,frame", [(2, None), (3, "transport"), (3, "osculating")])
def test_bent_bar_keeps_its_length(dim, frame):
    n = 21
    u = np.linspace(0, 1, n)
    straight = np.zeros((n, dim))
    straight[:, 0] = u * np.pi
    bent = np.zeros((n, dim))
    bent[:, 0] = np.sin(u * np.pi)
    bent[:, 1] = 1 - np.cos(u * np.pi)  # a half circle of the same length (pi)
    rho = np.linalg.norm(np.diff(straight, axis=0), axis=1)
    t = np.linspace(0, 1, 11)
    out = blend_polyline(straight, bent, t, **({} if frame is None else dict(frame=frame)))
    edge = np.linalg.norm(np.diff(out, axis=1), axis=2)
    rho_bent = np.linalg.norm(np.diff(bent, axis=0), axis=1)
    f = t[:, None]
    assert np.allclose(edge, (1 - f) * rho + f * rho_bent, atol=1e-12)
    # the turning is spread evenly: the end direction turns from 0 to 180 degrees linearly
    end_dir = out[:, -1] - out[:, -2]
    angle = np.arctan2(end_dir[:, 1], end_dir[:, 0])
    start_dir = out[:, 1] - out[:, 0]
    turn = np.unwrap(angle - np.arctan2(start_dir[:, 1], start_dir[:, 0]))
    assert np.allclose(turn, t * np.pi * (n - 2) / (n - 1), atol=1e-9)
    # the straight-line blend shrinks the bar (so the test can fail)
    lin = (1 - f)[..., None] * straight + f[..., None] * bent
    assert np.linalg.norm(np.diff(lin[5], axis=0), axis=1).sum() < 0.8 * np.pi


@pytest.mark.parametrize("dim,frame", [(2, None), (3, "transport"), (3, "osculating")])
def test_half_turn_does_not_pass_through_a_point(dim, frame):
    p0 = smooth_curve(30, dim, closed=True)
    p0 -= p0.mean(0)
    rot = -np.eye(dim)
    if dim == 3:
        rot[2, 2] = 1.0  # half turn about z
    p1 = p0 @ rot.T
    t = np.linspace(0, 1, 9)
    out = blend_polyline(p0, p1, t, closed=True, **({} if frame is None else dict(frame=frame)))
    for k in range(len(t)):
        assert kabsch_residual(out[k], p0) < 1e-9 * size_of(p0)  # same shape all the time
    lin = 0.5 * (p0 + p1)
    assert size_of(lin[:, :2]) < 1e-12  # the straight-line blend collapses (onto the z axis)


def test_theta_uses_the_shorter_difference():
    # turn of +170 degrees in key 0 and -170 in key 1 at vertex 2: they meet at 180
    a = np.radians(170)
    def chain(turn):
        d0 = np.array([1.0, 0.0])
        d1 = np.array([np.cos(turn), np.sin(turn)])
        return np.array([[0, -1.0], [0, 0], d0, d0 + d1 * 0.7, d0 + d1 * 0.7 + [0, 0.3]])
    p0, p1 = chain(a), chain(-a)
    mid = blend_polyline(p0, p1, 0.5)
    e1 = mid[3] - mid[2]
    e0 = mid[2] - mid[1]
    turn = np.arctan2(e0[0] * e1[1] - e0[1] * e1[0], np.dot(e0, e1))  # 2-D cross
    assert abs(abs(turn) - np.pi) < 1e-9
    # the same for a 3-D chain
    p0_3 = np.c_[p0, np.zeros(len(p0))]
    p1_3 = np.c_[p1, np.zeros(len(p1))]
    mid3 = blend_polyline(p0_3, p1_3, 0.5, anchor="fit")
    e1, e0 = mid3[3] - mid3[2], mid3[2] - mid3[1]
    assert np.dot(e0, e1) / np.linalg.norm(e0) / np.linalg.norm(e1) < -0.999999


# --- degenerate configurations: no NaN, no jump -------------------------------------------


def continuity_ok(p0, p1, **kw):
    ts = np.array([0.0, 1e-7, 0.5, 0.5 + 1e-7, 1 - 1e-7, 1.0])
    out = blend_polyline(p0, p1, ts, **kw)
    assert np.all(np.isfinite(out))
    size = max(size_of(p0), size_of(p1))
    for a, b in ((0, 1), (2, 3), (4, 5)):
        assert np.max(np.abs(out[a] - out[b])) < 1e-4 * size, (a, b)
    return out


@pytest.mark.parametrize("frame", FRAMES)
def test_collinear_points_in_one_key_no_jump_next_to_it(frame):
    p1 = smooth_curve(30, 3)
    p0 = p1.copy()
    p0[10:20] = p0[10] + np.linspace(0, 1, 10)[:, None] * (p0[19] - p0[10])  # straight run
    assert plc.encode_polyline(p0, frame="osculating").degenerate.any()
    continuity_ok(p0, p1, frame=frame)
    continuity_ok(p1, p0, frame=frame)


@pytest.mark.parametrize("frame", FRAMES)
def test_straight_bar_to_3d_curve_no_jump(frame):
    n = 25
    p0 = np.c_[np.linspace(0, 3, n), np.zeros(n), np.zeros(n)]
    p1 = smooth_curve(n, 3)
    continuity_ok(p0, p1, frame=frame)
    continuity_ok(p1, p0, anchor="fit", frame=frame)


@pytest.mark.parametrize("frame", FRAMES)
def test_pole_and_reversal_no_nan(frame):
    # edges perpendicular to the previous plane (phi = +-90 degrees) and reversals
    p0 = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 1, 2], [1, 1, 1.5],
                   [2, 1, 1.5], [2, 1, 0.5]], float)
    p1 = p0 + 0.05 * RNG.normal(size=p0.shape)
    code = plc.encode_polyline(p0, frame=frame)
    assert np.isclose(np.abs(code.phi[1]), np.pi / 2)
    out = continuity_ok(p0, p1, frame=frame)
    assert np.allclose(out[0], p0, atol=1e-12)


def convex_arc(n, rng=None):
    """A planar chain turning left at every vertex, by random amounts."""
    rng = RNG if rng is None else rng
    turns = rng.uniform(0.02, 0.2, n - 2)
    alpha = np.concatenate([[0.0], np.cumsum(turns)]) + rng.uniform(-np.pi, np.pi)
    steps = rng.uniform(0.5, 1.5, n - 1)[:, None] * np.stack([np.cos(alpha), np.sin(alpha)], 1)
    return np.vstack([[0.0, 0.0], np.cumsum(steps, 0)])


@pytest.mark.parametrize("frame,curves", [("osculating", "convex"), ("transport", "convex"),
                                          ("transport", "wiggly")])
def test_planar_3d_keys_match_the_planar_algorithm(frame, curves):
    # MSI frames of a planar chain without inflections all have Z = the plane normal, so
    # theta is the signed turning angle of 19.2 and MSI reduces to the planar algorithm;
    # transported frames keep Z = the normal also through inflections
    if curves == "convex":
        p0, p1 = convex_arc(30), convex_arc(30)
    else:  # with inflections; p1 near p0 so that 3-D does not prefer p1's mirror image
        p0 = smooth_curve(30, 2)
        p1 = p0 + 0.3 * smooth_curve(30, 2)
    t = np.array([0.3, 0.7])
    flat = blend_polyline(p0, p1, t, anchor="fit")
    space = blend_polyline(np.c_[p0, np.zeros(30)], np.c_[p1, np.zeros(30)], t, anchor="fit",
                           frame=frame)
    for k in range(2):
        assert kabsch_residual(space[k], np.c_[flat[k], np.zeros(30)]) < 1e-9


# --- shapes and errors --------------------------------------------------------------------


def test_output_shapes():
    p0 = RNG.normal(size=(10, 3))
    p1 = RNG.normal(size=(10, 3))
    assert blend_polyline(p0, p1, 0.5).shape == (10, 3)
    assert blend_polyline(p0, p1, [0.5]).shape == (1, 10, 3)
    assert blend_polyline(p0[:, :2], p1[:, :2], np.linspace(0, 1, 4)).shape == (4, 10, 2)
    assert blend_polyline(p0[:2], p1[:2], 0.5).shape == (2, 3)


@pytest.mark.parametrize("kwargs,match", [
    (dict(p1=np.zeros((9, 3))), "differ"),
    (dict(p1=np.ones((10, 2))), "differ"),
    (dict(p0=np.full((10, 3), np.nan)), "not finite"),
    (dict(p0=np.zeros((10, 3))), "zero-length"),
    (dict(closed=True, p0=np.eye(3)[:2], p1=np.eye(3)[1:]), "at least 3"),
    (dict(p0=np.ones((1, 3)), p1=np.ones((1, 3))), "at least 2"),
    (dict(anchor="middle"), "anchor"),
    (dict(anchor_index=10), "out of range"),
    (dict(blend="bounce"), "blend"),
    (dict(blend=(1.5, 0, 0, 1)), "x1"),
    (dict(t=1.5), r"\[0, 1\]"),
    (dict(t=[[0.5]]), "1-D"),
    (dict(p0=np.zeros((10, 4))), "shape"),
])
def test_bad_input_raises_clear_errors(kwargs, match):
    args = dict(p0=RNG.normal(size=(10, 3)), p1=RNG.normal(size=(10, 3)), t=0.5)
    args.update(kwargs)
    p0, p1, t = args.pop("p0"), args.pop("p1"), args.pop("t")
    with pytest.raises(MorphError, match=match):
        blend_polyline(p0, p1, t, **args)


def test_osculating_frames_flip_at_inflections_transport_does_not():
    """Why transport is the default: with definition 19.3.1 a planar pair whose turns change
    sense is not blended like the planar algorithm (the frames flip), with transport it is."""
    p0, p1 = smooth_curve(30, 2), smooth_curve(30, 2)
    flat = blend_polyline(p0, p1, 0.5, anchor="fit")
    z = np.zeros(30)
    osc = blend_polyline(np.c_[p0, z], np.c_[p1, z], 0.5, anchor="fit", frame="osculating")
    assert kabsch_residual(osc, np.c_[flat, z]) > 1e-3


def test_dense_ring_with_noise_blends_robustly_with_transport_frames():
    n = 4000
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    base = np.stack([np.cos(u), np.sin(u), 0.1 * np.sin(3 * u)], 1) * 100.0
    p1 = base * (1 + 0.2 * np.cos(2 * u))[:, None]
    noisy = base + 1e-4 * RNG.normal(size=base.shape)  # 1e-6 of the size
    clean = blend_polyline(base, p1, 0.5, closed=True)
    out = blend_polyline(noisy, p1, 0.5, closed=True)
    assert np.max(np.abs(out - clean)) < 1e-2  # noise of 1e-4 moves the in-between little
    # the chapter's osculating frames are at the mercy of the noise on nearly straight steps
    osc = blend_polyline(noisy, p1, 0.5, closed=True, closure=False, frame="osculating")
    assert np.max(np.abs(osc - clean)) > 1.0


def test_unknown_frame_kind():
    p = RNG.normal(size=(5, 3))
    with pytest.raises(MorphError, match="frame"):
        blend_polyline(p, p, 0.5, frame="frenet")


@pytest.mark.parametrize("dim", [2, 3])
def test_closed_anchor_index_rotates_the_chain_and_keeps_keys(dim):
    p0, p1 = key_pair(30, dim, True)
    for a in (0, 13, -2):
        code = plc.encode_polyline(p0, closed=True, anchor_index=a)
        assert code.order[0] == a % 30 and code.order[-1] == a % 30
        out = blend_polyline(p0, p1, [0.0, 0.5, 1.0], closed=True, anchor_index=a)
        assert np.allclose(out[0], p0, atol=1e-9) and np.allclose(out[2], p1, atol=1e-9)
        f = 0.5
        assert np.allclose(out[1][a], (1 - f) * p0[a] + f * p1[a], atol=1e-12)
        ring = np.vstack([out[1], out[1][:1]])
        assert np.linalg.norm(np.diff(ring, axis=0).sum(0)) < 1e-9 * size_of(p0)


def test_source_and_target_anchors_hold_the_anchor_still():
    p0, p1 = key_pair(25, 3, False)
    t = np.linspace(0, 1, 4)
    src = blend_polyline(p0, p1, t, anchor="source", anchor_index=4)
    tgt = blend_polyline(p0, p1, t, anchor="target", anchor_index=4)
    assert np.allclose(src[:, 4], p0[4], atol=1e-12)
    assert np.allclose(tgt[:, 4], p1[4], atol=1e-12)
    mid = blend_polyline(p0, p1, t, anchor="fit")
    for k in range(len(t)):  # same shape, other placement
        assert kabsch_residual(src[k], mid[k]) < 1e-9 and kabsch_residual(tgt[k], mid[k]) < 1e-9


def test_repeated_vertices_in_one_key_2d_and_3d():
    for dim in (2, 3):
        p1 = smooth_curve(20, dim)
        p0 = p1.copy()
        p0[7:10] = p0[7]  # three coincident points in key 0 only
        out = continuity_ok(p0, p1)
        assert np.allclose(out[0], p0, atol=1e-12)
        assert np.allclose(out[-1], p1, atol=1e-9)


def test_lists_and_callable_blend_accepted():
    p0 = [[0, 0], [1, 0], [2, 1]]
    p1 = [[0, 0], [1, 1], [1, 2]]
    a = blend_polyline(p0, p1, 0.5, blend=lambda t: t * t)
    b = blend_polyline(p0, p1, 0.25)
    assert np.allclose(a, b)


def test_polyline_blender_encodes_once_and_matches_the_facade():
    p0, p1 = key_pair(40, 3, True)
    blender = pg.PolylineBlender(p0, p1, closed=True, blend="smoothstep", anchor_index=3)
    t = np.linspace(0, 1, 6)
    batch = blender.at(t)
    for k, tk in enumerate(t):
        one = blend_polyline(p0, p1, tk, closed=True, blend="smoothstep", anchor_index=3)
        assert np.allclose(blender.at(tk), one, atol=1e-12)
        assert np.allclose(batch[k], one, atol=1e-12)
    with pytest.raises(MorphError):
        blender.at(1.5)
    with pytest.raises(MorphError, match="differ"):
        pg.PolylineBlender(p0, p1[:-1])


def test_nearly_flat_polygon_closes_and_out_of_plane_remainder_is_spread():
    # a ring whose edges rise by 1e-7 each: M's out-of-plane eigenvalue is ~1e-14 of the
    # largest, below tol.closure_rcond, so the pseudo-inverse cannot close the 1e-5 rise
    n = 100
    u = np.linspace(0, 2 * np.pi, n + 1)
    chain = np.stack([np.cos(u), np.sin(u), 1e-7 * np.arange(n + 1)], 1)
    chain[-1, :2] = chain[0, :2] + [0.01, -0.02]  # an in-plane gap as well
    edges = np.diff(chain, axis=0)
    lengths = np.linalg.norm(edges, axis=1)
    s, rem = plz.closure_correction(lengths[None], (edges / lengths[:, None])[None])
    assert np.linalg.norm(rem) > 1e-6  # the rise is left over ...
    closed = plz.close_chains(chain[None], 2.0, np.array([0.5]))[0]
    assert np.linalg.norm(closed[-1] - closed[0]) < 1e-12  # ... and spread: it closes
    assert np.allclose(np.linalg.norm(np.diff(closed, axis=0), axis=1), lengths + s[0],
                       atol=1e-6)


@pytest.mark.parametrize("kwargs", [{"closure": "no"}, {"closed": "yes"}])
def test_flags_that_are_not_booleans_are_named(kwargs):
    """closure='no' used to read as True."""
    from addon.core.errors import MorphError

    p = np.random.default_rng(1).random((6, 3))
    name = next(iter(kwargs))
    with pytest.raises(MorphError, match=f"{name} must be True or False"):
        blend_polyline(p, 1.1 * p, 0.5, **kwargs)


def _random_rigid(rng):
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    return q * np.sign(np.linalg.det(q)), rng.standard_normal(3)


@pytest.mark.parametrize("closed", [False, True])
def test_coplanar_keys_in_3d_blend_as_the_planar_algorithm(closed):
    """Keys in one plane, given as 3-D points (and then moved together rigidly), blend exactly
    as the 2-D algorithm of 19.2 on their plane coordinates: a left turn blending into a right
    one stays in the plane (it used to leave it by half the size for half of random pairs)."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        k = int(rng.integers(3, 9))
        a, b = rng.random((k, 2)) * 2, rng.random((k, 2)) * 2
        rot, shift = _random_rigid(rng)
        lift = lambda p: np.c_[p, np.zeros(len(p))] @ rot.T + shift  # noqa: E731
        try:
            flat = blend_polyline(a, b, np.array([0.3, 0.5]), closed=closed)
        except MorphError:  # the closure refuses some random closed pairs: so must 3-D
            with pytest.raises(MorphError, match="closure correction failed"):
                blend_polyline(lift(a), lift(b), np.array([0.3, 0.5]), closed=closed)
            continue
        got = blend_polyline(lift(a), lift(b), np.array([0.3, 0.5]), closed=closed)
        expected = np.stack([lift(s) for s in flat])
        assert np.abs(got - expected).max() < 1e-9, k


def test_two_straight_keys_turn_in_their_plane():
    """A segment along x blending into one along y: halfway it points along (1, 1) / sqrt 2
    in their plane (a free chain's frame used to be arbitrary: (0.5, 0.5, -0.707))."""
    out = blend_polyline([[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [0, 1, 0]], 0.5)
    assert np.allclose(out[1], [np.sqrt(0.5), np.sqrt(0.5), 0.0], atol=1e-12)


def assert_follows_rigid_motions(p0, p1, t, options, motions, size):
    """blend_polyline of the keys p0, p1 moved by each of ``motions`` random rigid motions is
    the in-between moved by it, to 1e-9 of ``size``."""
    plain = blend_polyline(p0, p1, t, **options)
    for seed in range(motions):  # loop over rigid motions
        rng = np.random.default_rng(seed)
        rot = fr.matrix_from_quat(fr.unit(rng.normal(size=4)))
        shift = rng.normal(size=3)
        moved = blend_polyline(p0 @ rot.T + shift, p1 @ rot.T + shift, t, **options)
        assert np.abs(moved - (plain @ rot.T + shift)).max() < 1e-9 * size, seed


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("anchor_index", [0, 4, -1])
def test_a_folded_closed_key_turns_like_the_other_key(frame, anchor_index):
    """A closed polygon folded onto one line takes its turn about the line from the other
    key: its anchor frame's Z is the other key's anchor Z made perpendicular to the line (a
    direct projection), also where that frame's X is the closing edge, which runs back
    against the chain's first edge (anchor_index -1); and a rigid motion of both keys moves
    the in-between by that motion."""
    n = 10
    a = np.arange(n) * 2 * np.pi / n
    loop = np.c_[np.cos(a), np.sin(a), 0.3 * np.sin(2 * a + 1.0)]
    direction = fr.unit(np.array([0.5, 0.8, 0.25]))
    folded = np.cumsum(np.r_[0.0, np.linspace(0.3, 1.0, n - 1)])[:, None] * direction
    options = dict(closed=True, closure=False, frame=frame, anchor_index=anchor_index)
    c_folded, c_loop = pg.encode_pair(folded, loop, True, anchor_index, frame,
                                      start=pg.closed_chain_start(folded, loop, frame))
    assert c_folded.free and not c_loop.free
    line = c_folded.anchor_frame[:, 0]
    expected = fr.unit(c_loop.anchor_frame[:, 2] - np.dot(c_loop.anchor_frame[:, 2], line) * line)
    assert np.abs(c_folded.anchor_frame[:, 2] - expected).max() < 1e-12
    t = np.array([0.3, 0.5, 0.8])
    assert_follows_rigid_motions(folded, loop, t, options, motions=3, size=size_of(loop))


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("closure", [True, False])
def test_a_step_half_a_turn_apart_turns_the_same_way_after_a_rigid_motion(frame, closure):
    """Where a step goes straight on in one key and folds back in the other, both ways
    round are as short and the reversal's theta is +-pi by rounding: the way must come from
    the keys (the mesh engines' shortest_angle rule), so a rigid motion of both keys moves
    the in-between by that motion (the way flipped with the motion: 1.4 to 2.8 units)."""
    loop, folded = straight_steps_against_reversals()
    options = dict(closed=True, closure=closure, frame=frame)
    t = np.array([0.2, 0.4, 0.5, 0.7])
    assert_follows_rigid_motions(loop, folded, t, options, motions=16, size=size_of(loop))


@pytest.mark.parametrize("scale", [1e200, 1e-200])
def test_polylines_of_extreme_size_blend_like_unit_ones(scale):
    """They were refused as 'all points coincide' (squared lengths over- or underflowed)."""
    p = np.random.default_rng(0).random((6, 3))
    ref = blend_polyline(p, 1.1 * p, 0.5)
    assert np.abs(blend_polyline(p * scale, 1.1 * p * scale, 0.5) / scale - ref).max() < 1e-12
