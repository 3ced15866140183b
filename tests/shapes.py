"""Test shapes shared by every tier (core, bpy, benchmarks): plain numpy, no bpy.

Importable as ``tests.shapes`` from the repository root (pytest.ini puts it on the path;
the benchmark scripts add it themselves).
"""

import numpy as np


def g2_bezier_spline(t, r, s, cyclic):
    """A cubic Bezier spline that is G2 at every joint, built from a polygon T.

    Each edge T_k T_{k+1} carries the handles of one segment: handle_right of point k at
    ratio r_k and handle_left of point k+1 at ratio s_k (0 < r < s < 1). The point co_k then
    splits its two handles in the ratio sqrt(alpha) : sqrt(gamma), the condition for equal
    curvature vectors on both sides (the complementary-angle construction of 19.7.2, with
    alpha and gamma the positions of the neighbouring handles along the lines through T).

    t: (k, 3) polygon; r, s: (k,) ratios. Returns (k, 3, 3) rows (handle_left, co,
    handle_right). Open splines end at T_0 and T_{k-1} with mirrored end handles.
    """
    t = np.asarray(t, dtype=np.float64)
    tn = np.roll(t, -1, 0)
    spl = np.empty((len(t), 3, 3))
    spl[:, 2] = t + r[:, None] * (tn - t)
    spl[:, 0] = np.roll(t + s[:, None] * (tn - t), 1, 0)
    alpha = (np.roll(s, 1) - np.roll(r, 1)) / (1 - np.roll(s, 1))
    gamma = (s - r) / r
    q = np.sqrt(alpha) / (np.sqrt(alpha) + np.sqrt(gamma))
    spl[:, 1] = spl[:, 0] + q[:, None] * (spl[:, 2] - spl[:, 0])
    if not cyclic:
        spl[0, 1], spl[-1, 1] = t[0], t[-1]
        spl[0, 0], spl[-1, 2] = 2 * t[0] - spl[0, 2], 2 * t[-1] - spl[-1, 0]
    return spl
