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


def cylinder_grid(n_around, n_along, radius, height):
    """An open tube along z from 0 to ``height``: ``n_along`` rings of ``n_around`` vertices
    (vertex ``ring * n_around + k`` at angle ``2 pi k / n_around``), quads around.

    Returns (verts (n_around * n_along, 3), quads (n_around * (n_along - 1), 4)).
    """
    ang = np.arange(n_around) * 2.0 * np.pi / n_around
    z = np.linspace(0.0, height, n_along)
    aa, zz = np.meshgrid(ang, z)
    verts = np.c_[radius * np.cos(aa).ravel(), radius * np.sin(aa).ravel(), zz.ravel()]
    idx = np.arange(n_around * n_along).reshape(n_along, n_around)
    nxt = np.roll(idx, -1, axis=1)
    quads = np.stack([idx[:-1], nxt[:-1], nxt[1:], idx[1:]], axis=-1).reshape(-1, 4)
    return verts, quads


def bent_tube_keys(n_around, n_along, angles_deg, radius=0.3, height=4.0):
    """Keys of a ``cylinder_grid`` tube bent by each angle (degrees) about x within a short
    region of its middle (smooth skinning weights: a logistic step along z), one key per
    angle (0 gives the straight tube): the inner side of a strong bend shortens many times.

    Returns (keys, a list of (n, 3); triangles (T, 3))."""
    tube, quads = cylinder_grid(n_around, n_along, radius, height)
    w = 1.0 / (1.0 + np.exp(-(tube[:, 2] - height / 2) / (height / 12)))
    y, z = tube[:, 1], tube[:, 2] - height / 2
    keys = []
    for angle in angles_deg:
        th = np.radians(angle) * w
        keys.append(np.c_[tube[:, 0], np.cos(th) * y - np.sin(th) * z,
                          np.sin(th) * y + np.cos(th) * z + height / 2])
    return keys, quads_to_triangles(quads)


def quads_to_triangles(quads):
    """Each quad (a, b, c, d) as triangles (a, b, c), then all (a, c, d): (2 Q, 3)."""
    quads = np.asarray(quads)
    return np.r_[quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]


def icosphere(level):
    """The unit icosphere: an icosahedron whose triangles are split in four ``level`` times,
    new vertices pushed onto the sphere. Returns (verts (V, 3), tris (T, 3)), outward
    normals; level 4: 2562 vertices."""
    g = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g],
                  [0, -1, -g], [0, 1, -g], [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]],
                 dtype=np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    v /= np.linalg.norm(v, axis=1)[:, None]
    for _ in range(level):
        edges = np.sort(np.r_[f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        inv = inv.reshape(-1) + len(v)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        v = np.r_[v, mid / np.linalg.norm(mid, axis=1)[:, None]]
        a, b, c = inv.reshape(3, -1)  # midpoints of edges (0, 1), (1, 2), (2, 0)
        f = np.r_[np.c_[f[:, 0], a, c], np.c_[a, f[:, 1], b], np.c_[c, b, f[:, 2]],
                  np.c_[a, b, c]]
    return v, f


def straight_steps_against_reversals():
    """A closed wobbly ring with two straight steps (vertices 3 and 8 on the segments of
    their neighbours) and a polygon folded onto one line that reverses at 3, 5 and 8: at
    vertices 3 and 8 one key goes straight on and the other folds back, half a turn apart."""
    n = 12
    a = np.arange(n) * 2 * np.pi / n
    loop = np.c_[np.cos(a), np.sin(a), 0.3 * np.sin(2 * a + 1.0)]
    loop[3] = 0.5 * (loop[2] + loop[4])
    loop[8] = 0.4 * loop[7] + 0.6 * loop[9]
    along = np.array([0.0, 1.0, 2.0, 3.0, 2.5, 2.0, 3.0, 4.0, 5.0, 4.0, 3.0, 1.5])
    return loop, along[:, None] * np.array([0.5, 0.8, 0.25]) / np.linalg.norm([0.5, 0.8, 0.25])
