"""The fast paths of the polygon engine agree with the general ones they shortcut.

* The direct transport encode (``plc._encode_transport_rows``: the step axes' angles as
  a running product of unit complex numbers, in blocks) against the general encode that
  builds the transported frames as quaternions (the path taken when the direct one
  declines).
* The prefix product of quaternions as complex pairs (``frames.prefix_product_pairs``)
  against a running product of float quaternions.
"""

import zlib

import numpy as np
import pytest

from addon.core import blend_polyline
from addon.core import frames as fr
from addon.core import polygon as pg
from addon.core import polyline_code as plc
from addon.core import polyline_rotations as plr


@pytest.fixture
def rng(request):
    return np.random.default_rng(zlib.crc32(request.node.name.encode()))


def general_encode(monkeypatch, points, **kw):
    """The code by the general path (the direct transport encode switched off)."""
    with monkeypatch.context() as m:
        m.setattr(plc, "_encode_transport_rows", lambda *args, **kwargs: None)
        return plc.encode_polyline(points, **kw)


def wiggly_chain(rng, n):
    return np.cumsum(rng.normal(size=(n, 3)) * 0.3 + [1.0, 0.0, 0.0], axis=0)


def with_straight_runs(p, starts, length=6):
    """p with exactly collinear runs (turns of rounding size) at the given vertices."""
    p = p.copy()
    for s in starts:
        p[s:s + length] = p[s] + np.outer(np.arange(length), p[s] - p[s - 1])
    return p


def assert_codes_close(a, b, tol):
    assert a.steps is not None and b.steps is None  # a: direct path, b: general path
    # angles of nearly straight steps are ill-conditioned: compare the unit step vectors
    sa = np.stack(pg.step_rows(a), -1)
    sb = fr.from_spherical(1.0, b.theta, b.phi)
    np.testing.assert_allclose(sa, sb, rtol=0, atol=tol)
    np.testing.assert_allclose(a.rho, b.rho, rtol=0, atol=0)
    np.testing.assert_allclose(a.start_frame, b.start_frame, rtol=0, atol=tol)
    np.testing.assert_allclose(a.anchor_frame, b.anchor_frame, rtol=0, atol=tol)
    assert np.array_equal(a.degenerate, b.degenerate) and a.free == b.free


@pytest.mark.parametrize("block", [plc.ENCODE_BLOCK, 7])
@pytest.mark.parametrize("kw", [{}, {"anchor_index": -1}, {"anchor_index": 23},
                                {"closed": True, "anchor_index": 5}])
def test_direct_transport_encode_equals_the_frame_encode(monkeypatch, rng, block, kw):
    monkeypatch.setattr(plc, "ENCODE_BLOCK", block)
    # straight runs at the start, inside, and across block ends (block 7)
    p = with_straight_runs(wiggly_chain(rng, 60), [1, 13, 33])
    p[:3] = p[0] + np.outer(np.arange(3), [1.0, 0.1, 0.2])
    direct = plc.encode_polyline(p, **kw)
    assert_codes_close(direct, general_encode(monkeypatch, p, **kw), 1e-13)
    np.testing.assert_allclose(plc.decode_polyline(direct), p, rtol=0, atol=1e-12)


def test_direct_encode_declines_reversals_and_straight_chains(monkeypatch):
    line = np.outer(np.arange(5.0), [1.0, 2.0, 0.5])
    reversal = np.array([[0, 0, 0], [1, 0, 0], [2, 0.5, 0], [1, 0, 0], [1, 2, 1.0]])  # back along itself
    for p in (line, reversal):
        code = plc.encode_polyline(p)
        assert code.steps is None
        np.testing.assert_allclose(plc.decode_polyline(code), p, rtol=0, atol=1e-12)


def test_long_chain_of_collinear_triples_round_trips_to_rounding(rng):
    """A Bezier control polygon after the G1 snap: every third turn is rounding noise. The
    direct encode measures those turns against the carried axis, so the key comes back to
    rounding over 3 * 10^4 points (taking the noise axes at face value lost ~1e-10)."""
    k = 10_000
    a = np.linspace(0, 40 * np.pi, k)
    co = np.stack([np.cos(a), np.sin(a), 0.05 * a], 1) + 0.01 * rng.normal(size=(k, 3))
    tangent = rng.normal(size=(k, 3)) * 0.02 + np.gradient(co, axis=0)
    lengths = rng.uniform(0.2, 0.4, (k, 2))
    hl = co - lengths[:, :1] * tangent
    hr = co + lengths[:, 1:] * tangent
    chain = np.stack([hl, co, hr], 1).reshape(-1, 3)
    code = plc.encode_polyline(chain)
    assert code.steps is not None
    size = np.linalg.norm(np.ptp(chain, axis=0))
    np.testing.assert_allclose(plc.decode_polyline(code), chain, rtol=0, atol=1e-12 * size)
    other = chain + 0.1 * np.sin(np.arange(len(chain)) / 50.0)[:, None]
    out = blend_polyline(chain, other, [0.0, 1.0])
    np.testing.assert_allclose(out[0], chain, rtol=0, atol=1e-12 * size)
    np.testing.assert_allclose(out[1], other, rtol=0, atol=1e-12 * size)


@pytest.mark.parametrize("n,times", [(1, 1), (2, 3), (63, 1), (64, 2), (1000, 5), (70_001, 2)])
def test_prefix_of_complex_pairs_equals_a_running_product(rng, n, times):
    q = fr.unit(rng.normal(size=(times, n, 4)) + [2.0, 0.0, 0.0, 0.0])
    got = fr.quat_from_pairs(fr.prefix_product_pairs(fr.quat_to_pairs(q)))
    ref = np.empty_like(q)
    running = np.tile([1.0, 0.0, 0.0, 0.0], (times, 1))
    for k in range(n):  # reference: one float quaternion product per step
        running = fr.unit(fr.quat_mul(running, q[:, k]))
        ref[:, k] = running
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)
    along_axis_0 = fr.quat_prefix_product(np.swapaxes(q, 0, 1))
    np.testing.assert_allclose(np.swapaxes(along_axis_0, 0, 1), ref, rtol=0, atol=1e-13)


def test_step_quaternions_keep_their_layout():
    theta = np.array([[0.3, -2.0, np.pi], [1e-12, 0.5, -0.1]])
    phi = np.array([[0.1, 0.2, -0.3], [0.0, 1.2, 1e-13]])
    for frame in plr.FRAME_KINDS:
        q, degenerate = plr.step_quaternions(theta, phi, frame=frame)
        assert q.shape == (2, 3, 4) and degenerate.shape == (2, 3)
        # Q(s) e1 = s: the rotations take e1 onto the step vectors
        s = fr.from_spherical(1.0, theta, phi)
        np.testing.assert_allclose(fr.matrix_from_quat(q)[..., 0], s, rtol=0, atol=1e-15)
