"""Batched rotations of the mesh closure, against the general conventions of ``frames``."""

import numpy as np

from addon.core.anchor import shorter_turn
from addon.core.frames import matrix_from_quat
from addon.core.rotations import (
    quat_rows_exp,
    quat_rows_from_matrix,
    rotation_log_rows,
    rotations_from_two_rows,
)


def test_rotations_from_two_rows_is_the_polar_factor():
    """The two rows become the nearest orthonormal pair (thin SVD U V^T), the third their
    cross product: a proper rotation."""
    rng = np.random.default_rng(1)
    q = rng.standard_normal((50, 4))
    rot = matrix_from_quat(q / np.linalg.norm(q, axis=1, keepdims=True))
    rows = rot[:, :2] + 0.2 * rng.standard_normal((50, 2, 3))
    out = rotations_from_two_rows(rows)
    u, _, vt = np.linalg.svd(np.swapaxes(rows, 1, 2), full_matrices=False)  # (50, 3, 2)
    nearest = np.swapaxes(u @ vt, 1, 2)
    assert np.allclose(out[:, :2], nearest, atol=1e-10)
    assert np.allclose(out @ np.swapaxes(out, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(out), 1.0)
    degenerate = rotations_from_two_rows(np.zeros((1, 2, 3)))
    assert np.allclose(degenerate, np.eye(3))


def test_quaternion_rows_of_rotations_at_every_angle():
    """quat_rows_from_matrix turns rotations back into quaternions of the same rotation,
    near and at half turns (where the trace formula alone loses its accuracy) as well."""
    rng = np.random.default_rng(3)
    axes = rng.standard_normal((40, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    angles = np.r_[np.zeros(4), 1e-9, rng.uniform(0, np.pi, 25), np.pi - 1e-9,
                   np.full(9, np.pi)]
    quats = np.c_[np.cos(angles / 2), np.sin(angles / 2)[:, None] * axes]
    rotations = matrix_from_quat(quats)
    back = quat_rows_from_matrix(rotations)
    assert back.shape == (4, 40)
    assert np.allclose(np.linalg.norm(back, axis=0), 1.0)
    assert np.allclose(matrix_from_quat(back.T), rotations, atol=1e-12)


def test_rotation_log_is_axis_times_angle_and_exp_inverts_it():
    """The log of a rotation built from an axis and an angle in [0, pi], given as quaternion
    rows of either sign, is that axis times that angle (at a half turn up to the axis'
    sign); exp turns it back into the rotation."""
    rng = np.random.default_rng(5)
    angles = np.r_[0.0, 1e-8, rng.uniform(0, np.pi, 40), np.pi - 1e-7, np.full(14, np.pi)]
    axes = rng.standard_normal((angles.size, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    quats = np.c_[np.cos(angles / 2), np.sin(angles / 2)[:, None] * axes]
    signs = np.where(rng.random(angles.size) < 0.5, -1.0, 1.0)  # q and -q: one rotation
    log = rotation_log_rows(np.ascontiguousarray((signs[:, None] * quats).T)).T
    want = axes * angles[:, None]
    half = angles == np.pi
    assert np.allclose(log[~half], want[~half], atol=1e-7)
    assert np.allclose(np.abs(np.einsum("ij,ij->i", log[half], axes[half])), np.pi)
    back = quat_rows_exp(np.ascontiguousarray(log.T))
    assert np.allclose(matrix_from_quat(back.T), matrix_from_quat(quats), atol=1e-7)


def test_rotation_log_takes_one_way_round_at_half_a_turn_whatever_the_rounding():
    """Half a turn with w = +-0 by rounding (a rigid motion of the keys flips it): either
    sign of the quaternion gives the same rotation vector, the one anchor.shorter_turn's
    quaternion gives (its axis' first clearly nonzero component positive)."""
    rng = np.random.default_rng(11)
    axes = rng.standard_normal((30, 3))
    axes[:10, 0] = 0.0  # the first component zero: the second decides
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    for w in (1e-17, -1e-17, 0.0):
        quats = np.c_[np.full(30, w), axes]
        logs = [rotation_log_rows(np.ascontiguousarray((s * quats).T)).T for s in (1.0, -1.0)]
        np.testing.assert_array_equal(logs[0], logs[1])
        way = shorter_turn(quats)[:, 1:]
        np.testing.assert_allclose(logs[0], np.pi * way, atol=1e-12)
