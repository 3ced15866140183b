"""frames: local frames, spherical coordinates, quaternions, prefix products, rigid fit."""

import numpy as np
import pytest

from addon.core import frames as fr
from addon.core.errors import MorphError

RNG = np.random.default_rng(7)


def random_rotations(n, rng=RNG):
    q = rng.normal(size=(n, 4))
    return fr.matrix_from_quat(q / np.linalg.norm(q, axis=1, keepdims=True))


def test_unit_keeps_zero_vectors():
    v = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])
    u = fr.unit(v)
    assert np.allclose(u[0], [0.6, 0.8, 0.0])
    assert np.array_equal(u[1], [0.0, 0.0, 0.0])


def test_frame_from_points_definition():
    a, b, c = (RNG.normal(size=(500, 3)) for _ in range(3))
    r, valid = fr.frame_from_points(a, b, c)
    assert valid.all()
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    # X along C - B, Z along (B - A) x (C - B), Y = Z x X, right-handed orthonormal
    assert np.allclose(np.cross(x, c - b), 0.0, atol=1e-12)
    assert np.all(np.sum(x * (c - b), axis=1) > 0)
    n = np.cross(b - a, c - b)
    assert np.allclose(np.cross(z, n), 0.0, atol=1e-12)
    assert np.all(np.sum(z * n, axis=1) > 0)
    assert np.allclose(y, np.cross(z, x), atol=1e-15)
    assert np.allclose(np.swapaxes(r, 1, 2) @ r, np.eye(3), atol=1e-14)
    assert np.allclose(np.linalg.det(r), 1.0)
    # B - A lies in the frame's XY plane
    assert np.allclose(np.sum((b - a) * z, axis=1), 0.0, atol=1e-12)


def test_frame_from_points_degenerate_is_flagged_and_finite():
    a = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 1, 1]], float)
    b = np.array([[1, 0, 0], [1, 0, 0], [0, 0, 0], [1, 1, 1]], float)
    c = np.array([[2, 0, 0], [0, 0, 0], [1, 0, 0], [1, 1, 1]], float)  # collinear, back, zero
    r, valid = fr.frame_from_points(a, b, c)
    assert not valid.any()
    assert np.all(np.isfinite(r))
    assert np.allclose(np.swapaxes(r, 1, 2) @ r, np.eye(3), atol=1e-14)
    assert np.allclose(r[0, :, 0], [1, 0, 0]) and np.allclose(r[1, :, 0], [-1, 0, 0])


def test_spherical_round_trip_and_ranges():
    v = RNG.normal(size=(10000, 3)) * RNG.random((10000, 1)) * 5
    rho, theta, phi = fr.to_spherical(v)
    assert np.all(theta > -np.pi) and np.all(theta <= np.pi)
    assert np.all(np.abs(phi) <= np.pi / 2)
    assert np.allclose(fr.from_spherical(rho, theta, phi), v, atol=1e-14 * 5)
    # the convention: theta from X toward Y, phi toward Z
    assert np.allclose(fr.from_spherical(2.0, np.pi / 2, 0.0), [0, 2, 0])
    assert np.allclose(fr.from_spherical(1.0, 0.3, np.pi / 2), [0, 0, 1])
    _, th, _ = fr.to_spherical(np.array([[-1.0, -0.0, 0.0]]))
    assert th[0] == np.pi


def test_quaternion_matrix_round_trip_including_half_turns():
    r = random_rotations(1000)
    half = fr.matrix_from_quat(np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1],
                                         [0, 1, 1, 0]], float))
    r = np.concatenate([r, half, np.eye(3)[None]])
    q = fr.quat_from_matrix(r)
    assert np.all(q[:, 0] >= 0)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    assert np.allclose(fr.matrix_from_quat(q), r, atol=1e-14)


def test_quat_mul_composes_like_matrices():
    a = fr.quat_from_matrix(random_rotations(200))
    b = fr.quat_from_matrix(random_rotations(200))
    lhs = fr.matrix_from_quat(fr.quat_mul(a, b))
    rhs = fr.matrix_from_quat(a) @ fr.matrix_from_quat(b)
    assert np.allclose(lhs, rhs, atol=1e-14)
    assert np.allclose(fr.quat_mul(a, fr.quat_conj(a)), [1, 0, 0, 0], atol=1e-15)


def test_slerp_constant_speed_and_ends():
    q0 = fr.quat_from_matrix(random_rotations(50))
    q1 = fr.quat_from_matrix(random_rotations(50))
    assert np.allclose(fr.quat_slerp(q0, q1, 0.0), q0, atol=1e-15)
    end = fr.quat_slerp(q0, q1, 1.0)
    assert np.allclose(np.abs(np.sum(end * q1, axis=1)), 1.0, atol=1e-14)
    # angles to the ends are t and (1 - t) times the full angle (independent: via matrices)
    def angle(qa, qb):
        m = fr.matrix_from_quat(qa).transpose(0, 2, 1) @ fr.matrix_from_quat(qb)
        return np.arccos(np.clip((np.trace(m, axis1=1, axis2=2) - 1) / 2, -1, 1))
    full = angle(q0, q1)
    for t in (0.25, 0.5, 0.8):
        qt = fr.quat_slerp(q0, q1, t)
        assert np.allclose(angle(q0, qt), t * full, atol=1e-7)
        assert np.allclose(angle(qt, q1), (1 - t) * full, atol=1e-7)
    # nearly equal quaternions: no NaN
    tiny = fr.quat_slerp(q0, q0 + 1e-17, 0.3)
    assert np.all(np.isfinite(tiny)) and np.allclose(tiny, q0)
    # t as an array broadcasts against a batch
    assert fr.quat_slerp(q0[0], q1[0], np.linspace(0, 1, 5)).shape == (5, 4)


@pytest.mark.parametrize("n", [1, 2, 7, 100, 1001, 20000])
def test_prefix_product_matches_sequential(n):
    q = fr.quat_from_matrix(random_rotations(n))
    got = fr.quat_prefix_product(q)
    ref = np.empty_like(q)
    acc = np.array([1.0, 0, 0, 0])
    for k in range(n):  # reference: plain loop of matrix products
        acc = fr.quat_mul(acc, q[k])
        ref[k] = acc
    m_got = fr.matrix_from_quat(got)
    m_ref = fr.matrix_from_quat(ref)
    assert np.max(np.abs(m_got - m_ref)) < 1e-12 * max(1, np.sqrt(n))


def test_rigid_fit_recovers_motion_and_is_proper():
    for dim in (2, 3):
        src = RNG.normal(size=(40, dim))
        q = np.linalg.qr(RNG.normal(size=(dim, dim)))[0]
        if np.linalg.det(q) < 0:
            q[:, 0] *= -1
        t = RNG.normal(size=dim)
        dst = src @ q.T + t
        r, tt = fr.rigid_fit(src, dst)
        assert np.allclose(r, q, atol=1e-12) and np.allclose(tt, t, atol=1e-12)
        # a mirrored target: the fit stays a rotation (det = +1), not the reflection
        mirror = src * np.r_[-1.0, np.ones(dim - 1)]
        r, _ = fr.rigid_fit(src, mirror)
        assert np.isclose(np.linalg.det(r), 1.0)


def test_rigid_fit_batched_and_weighted():
    src = RNG.normal(size=(5, 30, 3))
    rots = random_rotations(5)
    dst = np.einsum("bij,bnj->bni", rots, src) + RNG.normal(size=(5, 1, 3))
    r, t = fr.rigid_fit(src, dst)
    assert np.allclose(r, rots, atol=1e-12)
    # weights: zero weight points are ignored (an outlier does not move the fit)
    src1 = src[0]
    dst1 = dst[0].copy()
    dst1[3] += 100.0
    w = np.ones(30)
    w[3] = 0.0
    r1, _ = fr.rigid_fit(src1, dst1, w)
    assert np.allclose(r1, rots[0], atol=1e-12)
    with pytest.raises(MorphError):
        fr.rigid_fit(src1, dst1[:5])
    with pytest.raises(MorphError):
        fr.rigid_fit(src1, dst1, np.zeros(30))


def test_prefix_product_runs_along_axis_0_with_extra_axes():
    q = fr.quat_from_matrix(random_rotations(3000 * 3)).reshape(3000, 3, 4)
    got = fr.quat_prefix_product(q)
    for j in range(3):
        ref = fr.quat_prefix_product(np.ascontiguousarray(q[:, j]))
        assert np.allclose(np.abs(np.sum(got[:, j] * ref, axis=1)), 1.0, atol=1e-12)
