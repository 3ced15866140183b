"""Checks the K-key engine tests share: one-sided derivatives at a key (continuity) and a
seeded rigid motion of a key (invariance)."""

import numpy as np

from addon.core.frames import matrix_from_quat, unit


def one_sided(a, h):
    """Second-order one-sided derivatives (left, right) at the middle of five samples taken
    at -2h .. 2h."""
    return (3 * a[2] - 4 * a[1] + a[0]) / (2 * h), (-3 * a[2] + 4 * a[3] - a[4]) / (2 * h)


def derivative_jumps(values_at, tk, h=1e-4):
    """|left - right| of the one-sided derivatives of ``values_at(t)`` (samples along the
    first axis) at tk, and the scale of the derivative there."""
    left, right = one_sided(values_at(tk + h * np.arange(-2, 3)), h)
    return np.abs(left - right), np.abs(left).max()


def rigid(points, seed):
    """``points`` moved by the rigid motion drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    return points @ matrix_from_quat(unit(rng.normal(size=4))).T + rng.normal(size=3)
