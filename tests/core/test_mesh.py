"""blend_mesh / MeshBlender: keys, rigid invariance, a flipped plane, a bend, errors."""

import numpy as np
import pytest

from addon.core import MeshBlender, blend_mesh
from addon.core.errors import MorphError
from addon.core.frames import rigid_fit


def mixed_mesh(m=5, n=6):
    """A grid of quads with one hexagon (two quads merged) and one quad split in triangles."""
    i, j = np.meshgrid(np.arange(m + 1), np.arange(n + 1), indexing="ij")
    v = np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1).astype(float) * 0.5
    faces = []
    for a_i in range(m):
        for a_j in range(n):
            a = a_i * (n + 1) + a_j
            faces.append([a, a + 1, a + n + 2, a + n + 1])
    hexagon = [0, 1, 2, n + 3, n + 2, n + 1]  # cells (0, 0) and (0, 1) merged
    faces = [f for f in faces if f[0] not in (0, 1)] + [hexagon]
    split = faces.pop(5)
    faces += [[split[0], split[1], split[2]], [split[0], split[2], split[3]]]
    return v, faces


def bent(v, angle, length):
    """Bend the plane z = 0 along y into a circular arc of the given angle (isometric)."""
    if angle == 0:
        return v.copy()
    radius = length / angle
    th = v[:, 1] / radius
    out = v.copy()
    out[:, 1] = radius * np.sin(th)
    out[:, 2] = radius * (1.0 - np.cos(th))
    return out


def random_rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def shape_error(a, b):
    rot, shift = rigid_fit(a, b)
    return np.abs(a @ rot.T + shift - b).max()


@pytest.fixture
def keys():
    v, faces = mixed_mesh()
    k0 = v + np.random.default_rng(0).normal(0, 0.03, v.shape)
    k1 = bent(k0, 2.0, 3.0) @ random_rotation(1).T + np.array([1.0, 2.0, 3.0])
    return k0, k1, faces


@pytest.mark.parametrize("anchor", ["interpolate", "source", "target", "fit"])
def test_keys_exact_with_quads_and_ngons(keys, anchor):
    k0, k1, faces = keys
    out = blend_mesh(k0, k1, faces, np.array([0.0, 1.0]), closure=False, anchor=anchor)
    assert out.shape == (2,) + k0.shape
    scale = np.abs(k0).max()
    if anchor in ("interpolate", "fit"):
        assert np.abs(out[0] - k0).max() < 1e-9 * scale
        assert np.abs(out[1] - k1).max() < 1e-9 * scale
    # every mode reproduces the key shapes
    assert shape_error(out[0], k0) < 1e-9 * scale
    assert shape_error(out[1], k1) < 1e-9 * scale


def test_keys_exact_triangles_only():
    v, faces = mixed_mesh()
    from addon.core.topology import triangulate
    tris, _ = triangulate(faces)
    k1 = bent(v, 1.0, 3.0)
    out = blend_mesh(v, k1, tris, [0.0, 1.0], closure=False)
    assert np.abs(out[0] - v).max() < 1e-12 and np.abs(out[1] - k1).max() < 1e-12


def test_in_between_invariant_under_rigid_motions_of_either_key(keys):
    k0, k1, faces = keys
    base = blend_mesh(k0, k1, faces, 0.4, closure=False)
    moved0 = k0 @ random_rotation(7).T - 5.0
    moved1 = k1 @ random_rotation(8).T + np.array([0.0, 9.0, 0.0])
    for a, b in ((moved0, k1), (k0, moved1), (moved0, moved1)):
        assert shape_error(blend_mesh(a, b, faces, 0.4, closure=False), base) < 1e-9


def test_flipped_plane_keeps_its_area():
    v, faces = mixed_mesh()
    flip = np.diag([1.0, -1.0, -1.0])  # 180 degrees about the x axis
    v1 = v @ flip.T
    from addon.core.topology import triangulate
    tris, _ = triangulate(faces)

    def area(p):
        a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
        return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()

    msi = blend_mesh(v, v1, faces, 0.5, closure=False)
    lin = blend_mesh(v, v1, faces, 0.5, method="linear")
    assert np.isclose(area(msi), area(v), rtol=1e-9)
    assert area(lin) < 1e-12  # the straight-line blend collapses it onto the x axis
    assert shape_error(msi, v) < 1e-9


@pytest.mark.parametrize("degrees", [90, 180, 270, 360])
def test_bend_in_between_is_the_half_bend(degrees):
    # an independent ground truth: the analytic bend at half the angle
    m, n, length = 10, 40, 4.0
    i, j = np.meshgrid(np.arange(m + 1), np.arange(n + 1), indexing="ij")
    v = np.stack([i.ravel() / m, j.ravel() * length / n, np.zeros(i.size)], axis=1)
    a = (i[:-1, :-1] * (n + 1) + j[:-1, :-1]).ravel()
    quads = np.stack([a, a + 1, a + n + 2, a + n + 1], axis=1)
    angle = np.radians(degrees)
    k1, half = bent(v, angle, length), bent(v, angle / 2, length)
    msi = shape_error(blend_mesh(v, k1, quads, 0.5, closure=False), half) / length
    lin = shape_error(blend_mesh(v, k1, quads, 0.5, method="linear"), half) / length
    assert msi < 0.01
    assert msi < 0.1 * lin


def test_blender_reuses_its_preparation():
    v, faces = mixed_mesh()
    k1 = bent(v, 1.5, 3.0)
    mb = MeshBlender(v, k1, faces, closure=False)
    a = mb.at(0.25)
    b = mb.at(np.array([0.25, 0.75]))
    assert np.array_equal(a, b[0])
    assert mb.plan.n_levels >= 1 and mb.at(0.25).shape == v.shape


def test_t_scalar_and_array_and_blend_function():
    v, faces = mixed_mesh()
    k1 = bent(v, 1.5, 3.0)
    lin_mid = blend_mesh(v, k1, faces, 0.5, method="linear")
    assert np.allclose(lin_mid, 0.5 * (v + k1))
    smooth = blend_mesh(v, k1, faces, 0.25, method="linear", blend="smoothstep")
    f = 0.25 * 0.25 * (3 - 2 * 0.25)
    assert np.allclose(smooth, (1 - f) * v + f * k1)


def test_errors_for_mismatched_keys_and_faces():
    v, faces = mixed_mesh()
    with pytest.raises(MorphError, match="different vertex counts: 42 and 41"):
        blend_mesh(v, v[:-1], faces, 0.5, closure=False)
    other = [list(f) for f in faces]
    other[3] = other[3][::-1]
    with pytest.raises(MorphError, match="face 3 uses different vertices"):
        blend_mesh(v, v, faces, 0.5, closure=False, faces1=other)
    with pytest.raises(MorphError, match="face 0 uses vertex 99"):
        blend_mesh(v, v, [[0, 1, 99]], 0.5, closure=False)
    with pytest.raises(MorphError, match="unknown method"):
        blend_mesh(v, v, faces, 0.5, method="spline")
    with pytest.raises(MorphError, match="anchor_index 100 is out of range"):
        blend_mesh(v, v, faces, 0.5, closure=False, anchor_index=100)
    loose = np.vstack([v, [[9.0, 9.0, 9.0]]])
    with pytest.raises(MorphError, match="anchor vertex 42 is in no face"):
        blend_mesh(loose, loose, faces, 0.5, closure=False, anchor_index=42)
    with pytest.raises(MorphError, match="shape"):
        blend_mesh(v[:, :2], v[:, :2], faces, 0.5)


def test_loose_vertex_and_second_component_follow_rigidly():
    v, faces = mixed_mesh()
    offset = len(v)
    faces2 = faces + [[offset + a for a in f] for f in faces]
    k0 = np.vstack([v, v + [0.0, 0.0, 2.0], [[5.0, 0.0, 0.0]]])
    rot = random_rotation(3)
    k1 = k0 @ rot.T  # a rigid motion of everything
    out = blend_mesh(k0, k1, faces2, 0.5, closure=False)
    assert shape_error(out, k0) < 1e-9  # nothing deforms


def test_closure_hook_keeps_the_keys():
    v, faces = mixed_mesh(3, 3)
    v = v + np.random.default_rng(2).normal(0, 0.03, v.shape)  # no collinear n-gon corners
    k1 = bent(v, 1.0, 1.5)
    out = blend_mesh(v, k1, faces, [0.0, 1.0], closure=True)
    assert np.abs(out[0] - v).max() < 1e-6 and np.abs(out[1] - k1).max() < 1e-6


def capped_cylinder(segments=12, radius=0.3, half_height=2.0):
    """Blender's default cylinder: two rings, quads around, one n-gon cap at each end."""
    a = 2 * np.pi * np.arange(segments) / segments
    ring = np.c_[radius * np.cos(a), radius * np.sin(a)]
    v = np.concatenate([np.c_[ring, np.full(segments, -half_height)],
                        np.c_[ring, np.full(segments, half_height)]])
    i = np.arange(segments)
    j = (i + 1) % segments
    sides = np.stack([i, j, j + segments, i + segments], 1).tolist()
    caps = [list(range(segments))[::-1], list(range(segments, 2 * segments))]
    return v, sides + caps


def simple_deform_bend(v, degrees, extent):
    """Blender's Simple Deform "Bend" about Z (its formula): x is rolled onto a circle in the
    xy plane, by ``degrees`` over ``extent`` (the object's size along the deform axis)."""
    factor = np.radians(degrees) / extent
    theta = v[:, 0] * factor
    y = v[:, 1] - 1.0 / factor
    return np.c_[-y * np.sin(theta), y * np.cos(theta) + 1.0 / factor, v[:, 2]]


def bent_capped_cylinder():
    """The QA pair: Blender's default cylinder scaled (0.3, 0.3, 2), bent 120 degrees; the
    bend curls and squashes the 12-gon caps."""
    unit, faces = capped_cylinder(radius=1.0, half_height=1.0)
    scale = np.array([0.3, 0.3, 2.0])
    return unit * scale, simple_deform_bend(unit, 120, 2.0) * scale, faces


@pytest.mark.parametrize("closure", [False, True])
def test_ngon_caps_bend_without_exploding(closure):
    # A 12-gon cap fan-triangulated from one corner is a spray of slivers that turn
    # erratically when the bend squashes the cap: this pair had edges 19x their length
    # (closure) and 58x (marching). With centre vertices it stays near the straight line's 10 %.
    from addon.core import quality_report

    v0, v1, faces = bent_capped_cylinder()
    mid = blend_mesh(v0, v1, faces, 0.5, closure=closure)
    report = quality_report(mid, v0, v1, faces, 0.5)
    assert np.isfinite(mid).all()
    assert report["edge_max"] < 0.5 and report["flipped"] == 0
    for t, key in ((0.0, v0), (1.0, v1)):
        np.testing.assert_allclose(blend_mesh(v0, v1, faces, t, closure=closure), key,
                                   atol=1e-9 * 4.0)


def test_ngon_result_does_not_depend_on_the_first_corner():
    # The centre triangulation is the same whichever corner a face lists first, so the
    # closure's least-squares in-between is too (plain marching's tree follows the order),
    # up to the choice of the anchor triangle the frame solve holds: ties in the dual graph's
    # centre go by triangle index, and a relaxed least squares held at another triangle
    # differs by a little more than a rotation (here 2e-4 of the size).
    v0, v1, faces = bent_capped_cylinder()
    turned = faces[:-2] + [face[5:] + face[:5] for face in faces[-2:]]
    a = blend_mesh(v0, v1, faces, 0.5, closure_tol=1e-12)
    b = blend_mesh(v0, v1, turned, 0.5, closure_tol=1e-12)
    size = np.linalg.norm(np.ptp(v0, axis=0))
    np.testing.assert_allclose(a, b, atol=1e-3 * size)
    # and the linear blend is 20 times further off, so the comparison can fail
    assert np.abs(a - 0.5 * (v0 + v1)).max() > 20 * np.abs(a - b).max()


def test_cone_with_ngon_base_blends():
    # Blender's default cone: an apex over a 32-vertex ring, one 32-gon base. The ring is one
    # BFS level whose neighbour lists repeat vertices: more entries than the mesh has
    # vertices (a BFS buffer sized by the vertex count once failed here).
    k = 32
    a = 2 * np.pi * np.arange(k) / k
    v0 = np.r_[np.c_[np.cos(a), np.sin(a), np.full(k, -1.0)], [[0.0, 0.0, 1.0]]]
    faces = [[i, (i + 1) % k, k] for i in range(k)] + [list(range(k))[::-1]]
    v1 = v0.copy()
    v1[:, 0] += 0.3 * (v0[:, 2] + 1.0) ** 2  # bend the tip over
    for closure in (False, True):
        out = blend_mesh(v0, v1, faces, np.array([0.0, 0.5, 1.0]), closure=closure)
        assert np.isfinite(out).all()
        np.testing.assert_allclose(out[0], v0, atol=1e-9)
        np.testing.assert_allclose(out[2], v1, atol=1e-9)


def _anchor_triangle_by_rings(tris, anchor, good):
    """Reference: walk rings of vertices outward from the anchor; in the first ring with a
    good triangle take its lowest vertex, then that vertex's lowest good triangle."""
    ring, seen = {anchor}, {anchor}
    while ring:
        hits = sorted((v, t) for t in np.flatnonzero(good) for v in tris[t] if v in ring)
        if hits:
            v, t = hits[0]
            c = list(tris[t]).index(v)
            return tris[t, [(c + k) % 3 for k in range(3)]]
        nxt = {int(w) for t in tris for v in t if v in ring for w in t} - seen
        seen |= nxt
        ring = nxt
    return None


def test_anchor_triangle_moves_out_to_the_nearest_good_triangle():
    """A strip whose triangles near the anchor are collapsed in key 1: the anchor frame comes
    from the nearest good triangle, as a ring-by-ring walk finds it (one sweep, not a scan of
    every triangle per ring: a 25000 x 3 strip of slivers took 82 s)."""
    from addon.core import marching
    from addon.core.mesh import anchor_triangle

    rng = np.random.default_rng(4)
    n_len, n_wid = 30, 3
    u, w = np.meshgrid(np.arange(n_len, dtype=float), np.arange(n_wid, dtype=float), indexing="ij")
    v0 = np.c_[u.ravel(), w.ravel(), np.zeros(u.size)]
    idx = np.arange(u.size).reshape(u.shape)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    for trial in range(5):
        v1 = v0.copy()
        cut = 8 + 3 * trial
        v1[: cut * n_wid, 1] = 0.0  # the first columns collapse onto a line in key 1
        anchor = int(rng.integers(0, cut * n_wid))
        good = np.minimum(marching.triangle_quality(v0, tris),
                          marching.triangle_quality(v1, tris)) > marching.ROOT_MIN
        expected = _anchor_triangle_by_rings(tris, anchor, good)
        got = anchor_triangle(tris, anchor, (v0, v1))
        assert expected is not None and np.array_equal(got, expected), (trial, got, expected)


@pytest.mark.parametrize("kwargs, t, message", [
    ({"closure": "no"}, 0.5, "closure must be True or False"),
    ({"weld": "yes"}, 0.5, "weld must be"),
    ({"closure_tol": "x"}, 0.5, "closure_tol must be a positive number"),
    ({}, "abc", "time t must be a real number"),
    ({}, None, "time t must be a real number"),
    ({}, 0.5 + 0.1j, "time t must be a real number"),
    ({}, np.zeros((2, 2)), "1-D array of times"),
    ({"blend": lambda t: np.r_[t, t]}, np.array([0.2, 0.4]), "one value per time"),
])
def test_bad_options_and_times_are_named(kwargs, t, message):
    """Each used to pass silently or end in a raw numpy error (closure='no' read as True)."""
    v, faces = mixed_mesh()
    with pytest.raises(MorphError, match=message):
        blend_mesh(v, bent(v, 1.0, 3.0), faces, t, **kwargs)


@pytest.mark.parametrize("bad", ["complex", "strings"])
def test_keys_that_are_not_real_numbers_are_named(bad):
    v, faces = mixed_mesh()
    key = v.astype(complex) + 1e-3j if bad == "complex" else v.astype(str)
    with pytest.raises(MorphError, match="the second key must hold real numbers"):
        blend_mesh(v, key, faces, 0.5)


def test_no_times_give_no_in_betweens():
    """t = [] gives an empty stack of the right shape, as the other engines do."""
    from addon.core.grid_keys import blend_grid

    v, faces = mixed_mesh()
    assert MeshBlender(v, bent(v, 1.0, 3.0), faces).at(np.array([])).shape == (0,) + v.shape
    g = np.random.default_rng(0).random((4, 5, 3))
    assert blend_grid(g, 1.1 * g, np.array([])).shape == (0, 4, 5, 3)
    assert blend_grid(g, 1.1 * g, np.array([]), closure=False).shape == (0, 4, 5, 3)


@pytest.mark.parametrize("scale", [1e150, 1e-150])
def test_keys_of_extreme_size_blend_like_unit_ones(scale):
    """Squared coordinates of 1e150 overflow ('SVD did not converge' at 1e150): the keys are
    scaled by a power of two into range and the in-between scaled back."""
    v, faces = mixed_mesh()
    k1 = bent(v, 1.0, 3.0)
    ref = blend_mesh(v, k1, faces, np.array([0.0, 0.5, 1.0]))
    out = blend_mesh(v * scale, k1 * scale, faces, np.array([0.0, 0.5, 1.0])) / scale
    assert np.isfinite(out).all()
    assert np.abs(out - ref).max() < 1e-8 * np.ptp(v, axis=0).max()


def test_extreme_overshoot_of_the_timing_curve_is_named():
    v, faces = mixed_mesh()
    with pytest.raises(MorphError, match="timing curve y1 = 1e"):
        blend_mesh(v, bent(v, 1.0, 3.0), faces, 0.5, blend=(0.1, 1e308, 0.5, 1e308))
