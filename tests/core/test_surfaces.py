"""surfaces (19.1): parametric surfaces on matching grids, seams, shift and flip.

Each kind is checked against an independent description of the same surface (an implicit
equation, a convex solid's face planes, a profile polyline, exact rational conics), never
against the sampler's own formulas. Blender's own NURBS evaluation is compared in
tests/bpy/test_surfaces_blender.py.
"""

import numpy as np
import pytest

from addon.core import flip_grid, quality_report, sample_surface, shift_grid
from addon.core import surfaces as sf
from addon.core.errors import MorphError
from addon.core.topology import unique_edges

TOL = 1e-9
SPACINGS = ("uniform", "arc_length")
SEAMS = ("duplicate", "cyclic")


def hypot_xy(g):
    return np.hypot(g[..., 0], g[..., 1])


def polyline_distance(points2d, polyline, closed=False):
    """Distance of (N, 2) points to a polyline (k, 2): brute force over segments."""
    poly = np.concatenate([polyline, polyline[:1]]) if closed else polyline
    a, b = poly[:-1], poly[1:]
    ab = b - a
    p = points2d[:, None, :]
    t = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1).min(axis=1)


def pyramid_planes(radius, height, sides):
    """Outward unit normals and offsets of a regular pyramid's faces (n . x <= d inside)."""
    ang = 2 * np.pi * np.arange(sides) / sides
    corners = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.full(sides, -height / 2)], 1)
    apex = np.array([0.0, 0.0, height / 2])
    nxt = np.roll(corners, -1, axis=0)
    normals = np.cross(nxt - corners, apex - corners)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = (normals * corners).sum(1)
    return normals, offsets


# ----------------------------------------------------------------------------- on the surface


@pytest.mark.parametrize("spacing", SPACINGS)
@pytest.mark.parametrize("seam", SEAMS)
class TestOnSurface:
    def test_cylinder(self, spacing, seam):
        g = sample_surface("cylinder", 12, 5, radius=1.5, height=3.0, spacing=spacing, seam=seam)
        assert g.shape == (13, 6, 3) and g.dtype == np.float64
        assert np.abs(hypot_xy(g) - 1.5).max() < TOL
        assert np.isclose(g[..., 2].min(), -1.5) and np.isclose(g[..., 2].max(), 1.5)

    def test_capped_cylinder_is_the_closed_solid_boundary(self, spacing, seam):
        g = sample_surface("cylinder", 12, 9, radius=0.7, height=2.0, caps=True,
                           spacing=spacing, seam=seam)
        sdf = np.maximum(hypot_xy(g) - 0.7, np.abs(g[..., 2]) - 1.0)  # convex solid
        assert np.abs(sdf).max() < TOL
        assert np.allclose(g[:, 0], [0, 0, -1]) and np.allclose(g[:, -1], [0, 0, 1])

    @pytest.mark.parametrize("caps", [False, True])
    def test_cone(self, spacing, seam, caps):
        r, h = 1.2, 2.5
        g = sample_surface("cone", 10, 8, radius=r, height=h, caps=caps, spacing=spacing, seam=seam)
        # signed distance to the infinite cone through the base rim and the apex
        lateral = (hypot_xy(g) - r * (h / 2 - g[..., 2]) / h) * h / np.hypot(h, r)
        base = -h / 2 - g[..., 2]
        if caps:
            assert np.abs(np.maximum(lateral, base)).max() < TOL
        else:
            assert np.abs(lateral).max() < TOL and base.max() < TOL
        assert np.allclose(g[:, -1], [0, 0, h / 2])  # apex

    @pytest.mark.parametrize("caps", [False, True])
    def test_pyramid(self, spacing, seam, caps):
        r, h, k = 1.0, 1.5, 5
        g = sample_surface("pyramid", 10, 6, radius=r, height=h, sides=k, caps=caps,
                           spacing=spacing, seam=seam).reshape(-1, 3)
        normals, offsets = pyramid_planes(r, h, k)
        lateral = (g @ normals.T - offsets).max(axis=1)
        base = -h / 2 - g[:, 2]
        if caps:
            assert np.abs(np.maximum(lateral, base)).max() < TOL
        else:
            assert np.abs(lateral).max() < TOL and base.max() < TOL

    def test_box(self, spacing, seam):
        size = np.array([2.0, 1.0, 3.0])
        g = sample_surface("box", 16, 9, size=size, spacing=spacing, seam=seam)
        sdf = (np.abs(g) - size / 2).max(axis=-1)
        assert np.abs(sdf).max() < TOL
        # every face is sampled: the extreme coordinates are reached
        assert np.allclose(np.abs(g).reshape(-1, 3).max(0), size / 2)

    def test_ellipsoid(self, spacing, seam):
        a, b, c = 1.0, 2.0, 0.5
        g = sample_surface("ellipsoid", 10, 7, a=a, b=b, c=c, spacing=spacing, seam=seam)
        q = g / np.array([a, b, c])
        value = (q ** 2).sum(-1) - 1.0
        grad = np.linalg.norm(2 * q / np.array([a, b, c]), axis=-1)
        assert np.abs(value / grad).max() < TOL  # first-order distance
        assert np.allclose(g[:, 0], [0, 0, -c]) and np.allclose(g[:, -1], [0, 0, c])

    def test_sphere(self, spacing, seam):
        g = sample_surface("sphere", 8, 6, radius=2.0, spacing=spacing, seam=seam)
        assert np.abs(np.linalg.norm(g, axis=-1) - 2.0).max() < TOL

    def test_torus(self, spacing, seam):
        g = sample_surface("torus", 12, 8, major_radius=2.0, minor_radius=0.5,
                           spacing=spacing, seam=seam)
        d = np.hypot(hypot_xy(g) - 2.0, g[..., 2]) - 0.5
        assert np.abs(d).max() < TOL

    def test_hyperbolic_paraboloid(self, spacing, seam):
        g = sample_surface("hyperbolic_paraboloid", 6, 7, a=1.0, b=2.0, size=(3.0, 4.0),
                           spacing=spacing, seam=seam)
        x, y, z = np.moveaxis(g, -1, 0)
        assert np.abs(z - (x ** 2 - y ** 2 / 4.0)).max() < TOL
        assert np.isclose(x.min(), -1.5) and np.isclose(y.max(), 2.0)

    def test_ruled_twisted_circles_give_a_hyperboloid(self, spacing, seam):
        radius, twist = 1.3, 1.1

        def circle(z, phase):
            return lambda t: np.stack([radius * np.cos(2 * np.pi * t + phase),
                                       radius * np.sin(2 * np.pi * t + phase),
                                       np.full_like(t, z)], axis=1)
        g = sample_surface("ruled", 12, 6, curve0=circle(-1.0, 0.0), curve1=circle(1.0, twist),
                           closed=True, spacing=spacing, seam=seam)
        # x^2 + y^2 = R^2 (1 + cos a)/2 + R^2 (1 - cos a)/2 z^2  (derived from the rulings)
        expected = radius * np.sqrt((1 + np.cos(twist)) / 2 + (1 - np.cos(twist)) / 2 * g[..., 2] ** 2)
        assert np.abs(hypot_xy(g) - expected).max() < TOL

    def test_revolution_of_the_gourd_profile(self, spacing, seam):
        profile = sf.gourd_profile(count=41, height=2.0)
        g = sample_surface("revolution", 12, 30, profile=profile, spacing=spacing, seam=seam)
        rz = np.stack([hypot_xy(g), g[..., 2]], -1).reshape(-1, 2)
        assert polyline_distance(rz, profile).max() < TOL
        assert np.allclose(g[:, 0], [0, 0, -1]) and np.allclose(g[:, -1], [0, 0, 1])

    def test_revolution_of_a_closed_profile(self, spacing, seam):
        profile = sf.tyre_profile(count=48)
        g = sample_surface("revolution", 12, 20, profile=profile, closed=True,
                           spacing=spacing, seam=seam)
        rz = np.stack([hypot_xy(g), g[..., 2]], -1).reshape(-1, 2)
        assert polyline_distance(rz, profile, closed=True).max() < TOL

    def test_nurbs_sphere_is_exact(self, spacing, seam):
        """Rational quadratic arcs (weights sqrt(2)/2 at the corners) are exact circles."""
        g = sample_surface("nurbs", 12, 8, spacing=spacing, seam=seam, **nurbs_sphere(1.7))
        assert np.abs(np.linalg.norm(g, axis=-1) - 1.7).max() < TOL


def nurbs_circle():
    """8 control points (x, y) and weights of the unit circle, Blender's primitive layout."""
    w = np.sqrt(0.5)
    xy = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]], float)
    return xy, np.array([1, w, 1, w, 1, w, 1, w])


def nurbs_sphere(radius):
    """Tensor product of the cyclic circle (u) and a half circle pole to pole (v)."""
    cxy, cw = nurbs_circle()
    w = np.sqrt(0.5)
    prof = np.array([[0, -1], [1, -1], [1, 0], [1, 1], [0, 1]], float)  # (r, z)
    pw = np.array([1, w, 1, w, 1])
    pts = np.concatenate([cxy[:, None, :] * prof[None, :, :1],
                          np.broadcast_to(prof[None, :, 1:], (8, 5, 1))], axis=-1) * radius
    return dict(points=pts, weights=cw[:, None] * pw[None, :], order_u=3, order_v=3,
                endpoint_u=True, endpoint_v=True, bezier_u=True, bezier_v=True, cyclic_u=True)


def test_bezier_reproduces_a_bilinear_function():
    """Bernstein polynomials have linear precision: the net of (x, y, xy) gives (u, v, uv)."""
    p, q = 3, 4
    x, y = np.meshgrid(np.linspace(0, 1, p + 1), np.linspace(0, 1, q + 1), indexing="ij")
    net = np.stack([x, y, x * y], -1)
    g = sample_surface("bezier", 6, 5, points=net)
    u, v = np.meshgrid(np.linspace(0, 1, 7), np.linspace(0, 1, 6), indexing="ij")
    assert np.abs(g - np.stack([u, v, u * v], -1)).max() < TOL


def test_bezier_matches_de_casteljau():
    rng = np.random.default_rng(3)
    net = rng.normal(size=(4, 3, 3))
    g = sample_surface("bezier", 4, 4, points=net)
    u = np.linspace(0, 1, 5)
    # de Casteljau along u then v (loops over the degree only)
    rows = np.broadcast_to(net, (5,) + net.shape).copy()  # (u, i, j, 3)
    while rows.shape[1] > 1:
        rows = (1 - u)[:, None, None, None] * rows[:, :-1] + u[:, None, None, None] * rows[:, 1:]
    curves = np.broadcast_to(rows[:, 0][:, None], (5, 5) + rows.shape[2:]).copy()  # (u, v, j, 3)
    while curves.shape[2] > 1:
        curves = (1 - u)[None, :, None, None] * curves[:, :, :-1] + u[None, :, None, None] * curves[:, :, 1:]
    assert np.abs(g - curves[:, :, 0]).max() < TOL


# ----------------------------------------------------------------------------- closed directions


CLOSED_CASES = [
    ("cylinder", dict(radius=1.0, height=2.0), (True, False)),
    ("cone", dict(caps=True), (True, False)),
    ("box", dict(size=(1, 2, 3)), (True, False)),
    ("ellipsoid", dict(a=1, b=2, c=3), (True, False)),
    ("torus", dict(major_radius=1, minor_radius=0.3), (True, True)),
    ("hyperbolic_paraboloid", {}, (False, False)),
    ("revolution", dict(profile=sf.tyre_profile(), closed=True), (True, True)),
    ("nurbs", nurbs_sphere(1.0), (True, False)),
]


@pytest.mark.parametrize("kind,params,closed", CLOSED_CASES)
def test_closed_directions_really_close(kind, params, closed):
    assert sf.closed_directions(kind, **params) == closed
    surf = sf.make_surface(kind, **params)
    v = np.linspace(*surf.v_range, 7)
    u = np.linspace(*surf.u_range, 7)
    # the surface itself closes: the two ends of a closed parameter range are the same points
    gap_u = np.abs(surf.evaluate(surf.u_range[0], v) - surf.evaluate(surf.u_range[1], v)).max()
    gap_v = np.abs(surf.evaluate(u, surf.v_range[0]) - surf.evaluate(u, surf.v_range[1])).max()
    assert (gap_u < 1e-12) == closed[0] and (gap_v < 1e-12) == closed[1]

    dup = sample_surface(kind, 8, 6, seam="duplicate", **params)
    for axis in (0, 1):
        first, last = np.take(dup, 0, axis), np.take(dup, -1, axis)
        assert np.array_equal(first, last) == closed[axis]
        assert sf.seam_duplicated(dup, axis) == closed[axis]

    cyc = sample_surface(kind, 8, 6, seam="cyclic", **params)
    for axis in (0, 1):
        if closed[axis]:  # no repeated line; the wrap-around step is like the others
            steps = np.linalg.norm(np.diff(np.concatenate(
                [cyc, np.take(cyc, [0], axis)], axis=axis), axis=axis), axis=-1)
            wrap = np.take(steps, -1, axis)
            inner = np.take(steps, np.arange(steps.shape[axis] - 1), axis)
            assert not sf.seam_duplicated(cyc, axis)
            assert wrap.max() <= 1.5 * inner.max() and wrap.max() > 0.5 * inner.max()


def test_poles_are_not_seams():
    g = sample_surface("sphere", 8, 6)
    assert not sf.seam_duplicated(g, 1)  # south pole line vs north pole line
    # a "seam" made of one repeated point is a pole, not a seam
    pole_line = np.repeat(g[:1, :1], 3, axis=0)
    assert not sf.seam_duplicated(np.concatenate([pole_line, pole_line], 1), 0)


def test_grid_mesh_welds_seams_into_a_torus():
    g = sample_surface("torus", 10, 6)
    verts, faces = sf.grid_mesh(g, weld=(True, True))
    assert verts.shape == (60, 3) and faces.shape == (60, 4)
    edges = unique_edges(faces)
    assert len(verts) - len(edges) + len(faces) == 0  # Euler characteristic of a torus
    # welded vertices are the same points as the cyclic sampling's
    vc, fc = sf.grid_mesh(sample_surface("torus", 9, 5, seam="cyclic"), cyclic=(True, True))
    assert vc.shape == verts.shape and np.array_equal(fc, faces)


def test_grid_mesh_without_weld_keeps_an_open_grid():
    g = sample_surface("cylinder", 8, 3)
    verts, faces = sf.grid_mesh(g)
    assert verts.shape == (9 * 4, 3) and faces.shape == (8 * 3, 4)
    with pytest.raises(MorphError, match="cannot weld direction v"):
        sf.grid_mesh(g, weld=(False, True))


def test_grid_faces_point_outwards():
    g = sample_surface("ellipsoid", 8, 6, a=1, b=2, c=1.5)
    verts, faces = sf.grid_mesh(g, weld=(True, False))
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    centre = verts[faces[:, :3]].mean(1)
    good = np.linalg.norm(normal, axis=1) > 1e-12  # skip the degenerate pole triangles
    assert np.all((normal * centre).sum(1)[good] > 0)


# ----------------------------------------------------------------------------- arc length


def test_arc_length_spacing_evens_out_the_steps():
    # a straight profile whose points crowd at the bottom: index spacing is uneven
    z = np.linspace(0, 1, 9) ** 3 * 2 - 1
    profile = np.stack([np.ones_like(z), z], 1)
    uni = sample_surface("revolution", 8, 16, profile=profile)
    arc = sample_surface("revolution", 8, 16, profile=profile, spacing="arc_length")
    step_uni = np.linalg.norm(np.diff(uni[0], axis=0), axis=1)
    step_arc = np.linalg.norm(np.diff(arc[0], axis=0), axis=1)
    assert step_uni.max() / step_uni.min() > 3
    assert step_arc.max() / step_arc.min() < 1.01
    assert np.isclose(step_arc.sum(), 2.0)


def test_arc_length_on_a_box_rim_is_even():
    # perimeter 10 in 20 steps of 0.5: the corners (0.5, 4.5, 5.5, 9.5 from the +x face
    # middle) fall on grid points, so chords equal arcs
    g = sample_surface("box", 20, 9, size=(4.0, 1.0, 1.0), spacing="arc_length")
    steps = np.linalg.norm(np.diff(g[:, 4], axis=0), axis=1)  # a horizontal line on the sides
    assert steps.max() / steps.min() < 1.02
    uni = sample_surface("box", 20, 9, size=(4.0, 1.0, 1.0))
    steps = np.linalg.norm(np.diff(uni[:, 4], axis=0), axis=1)
    assert steps.max() / steps.min() > 3  # each half side gets the same parameter span


# ----------------------------------------------------------------------------- shift and flip


def point_rows(g):
    return np.unique(g.reshape(-1, 3), axis=0)


def neighbourhoods(g, cyclic=(False, False)):
    """Edges and quads as sets of coordinate tuples (so the numbering does not matter)."""
    verts, faces = sf.grid_mesh(g, cyclic=cyclic)
    key = [tuple(p) for p in verts.tolist()]
    quads = {frozenset(key[k] for k in f) for f in faces.tolist()}
    edges = {frozenset((key[a], key[b])) for a, b in unique_edges(faces).tolist()}
    return edges, quads


SHIFT_CASES = [
    ("torus", dict(major_radius=1, minor_radius=0.4), "duplicate", 3, 2),
    ("torus", dict(major_radius=1, minor_radius=0.4), "cyclic", -2, 5),
    ("cylinder", dict(radius=1, height=1), "duplicate", 5, 0),
    ("ellipsoid", dict(a=1, b=2, c=3), "cyclic", 4, 0),
    ("revolution", dict(profile=sf.gourd_profile()), "duplicate", 7, 0),
]


@pytest.mark.parametrize("kind,params,seam,du,dv", SHIFT_CASES)
def test_shift_changes_the_correspondence_and_nothing_else(kind, params, seam, du, dv):
    g = sample_surface(kind, 10, 8, seam=seam, **params)
    cyclic = tuple(c and seam == "cyclic" for c in sf.closed_directions(kind, **params))
    s = shift_grid(g, du, dv, cyclic=cyclic)
    assert s.shape == g.shape and not np.array_equal(s, g)
    assert np.array_equal(point_rows(s), point_rows(g))
    assert neighbourhoods(s, cyclic) == neighbourhoods(g, cyclic)
    # the new start vertex is the old vertex (du, dv)
    assert np.array_equal(s[0, 0], g[du % (g.shape[0] - (seam == "duplicate")),
                                      dv % (g.shape[1] - (seam == "duplicate"))])
    assert np.array_equal(shift_grid(s, -du, -dv, cyclic=cyclic), g)
    if seam == "duplicate":
        assert np.array_equal(s[0], s[-1])  # the seam stays duplicated
        full = g.shape[0] - 1
    else:
        full = g.shape[0]
    assert np.array_equal(shift_grid(g, full, 0, cyclic=cyclic), g)  # a whole turn


@pytest.mark.parametrize("kind,params,seam", [
    ("torus", dict(major_radius=1, minor_radius=0.4), "duplicate"),
    ("torus", dict(major_radius=1, minor_radius=0.4), "cyclic"),
    ("hyperbolic_paraboloid", {}, "duplicate"),
    ("cone", dict(caps=True), "cyclic"),
])
@pytest.mark.parametrize("axis", [0, 1, "u", "v"])
def test_flip_changes_the_correspondence_and_nothing_else(kind, params, seam, axis):
    g = sample_surface(kind, 9, 7, seam=seam, **params)
    cyclic = tuple(c and seam == "cyclic" for c in sf.closed_directions(kind, **params))
    f = flip_grid(g, axis, cyclic=cyclic)
    assert not np.array_equal(f, g)
    assert np.array_equal(point_rows(f), point_rows(g))
    assert neighbourhoods(f, cyclic) == neighbourhoods(g, cyclic)
    assert np.array_equal(flip_grid(f, axis, cyclic=cyclic), g)
    a = {"u": 0, "v": 1}.get(axis, axis)
    closed = sf.closed_directions(kind, **params)[a]
    # closed directions keep their start line, open ones swap their ends
    first = np.take(f, 0, a)
    assert np.array_equal(first, np.take(g, 0 if closed else -1, a))


def test_shift_of_an_open_direction_is_refused():
    g = sample_surface("cylinder", 8, 4)
    with pytest.raises(MorphError, match="dv=1 but direction v is open"):
        shift_grid(g, 0, 1)
    with pytest.raises(MorphError, match="du=2 but direction u is open"):
        shift_grid(sample_surface("hyperbolic_paraboloid", 4, 4), 2, 0)
    with pytest.raises(MorphError, match="axis"):
        flip_grid(g, 2)
    with pytest.raises(MorphError, match="shape"):
        shift_grid(np.zeros((4, 3)), 1)


# ----------------------------------------------------------------------------- bad parameters


@pytest.mark.parametrize("kind,params,pattern", [
    ("cylinder", dict(radius=-1.0), "radius must be positive"),
    ("cylinder", dict(height=0.0), "height must be positive"),
    ("cone", dict(radius=float("nan")), "radius must be positive"),
    ("sphere", dict(radius=-2), "radius must be positive"),
    ("ellipsoid", dict(b=-1), "b must be positive"),
    ("torus", dict(minor_radius=-0.1), "minor_radius must be positive"),
    ("torus", dict(major_radius=1, minor_radius=2), "minor_radius 2.0 must be smaller"),
    ("box", dict(size=(1, -1, 1)), "size must be positive"),
    ("box", dict(size=(1, 1)), "size must be 3 numbers"),
    ("pyramid", dict(sides=2), "sides must be an integer >= 3"),
    ("cylinder", dict(radiuss=1), "unknown parameter 'radiuss'"),
    ("ruled", dict(curve0=np.zeros((3, 3))), "missing parameter 'curve1'"),
    ("ruled", dict(curve0=np.zeros((3, 3)), curve1=np.zeros((1, 3))), "curve1 needs at least 2"),
    ("revolution", dict(profile=np.zeros((4, 5))), r"profile must be an array of shape"),
    ("nurbs", dict(points=np.zeros((3, 3, 3)), order_u=4), "order_u = 4 exceeds the 3"),
    ("nurbs", dict(points=np.zeros((4, 4, 3)), weights=-np.ones((4, 4))), "weights must be positive"),
    ("nurbs", dict(points=np.zeros((4, 4, 3)), bezier_u=True, cyclic_u=True),
     "more control point"),
])
def test_bad_parameters_name_the_parameter(kind, params, pattern):
    with pytest.raises(MorphError, match=pattern):
        sample_surface(kind, 4, 4, **params)


@pytest.mark.parametrize("m,n,pattern", [(1, 4, "m must be an integer >= 2, got 1"),
                                         (4, 0, "n must be an integer >= 2, got 0"),
                                         (2.5, 4, "m must be an integer"),
                                         (4, True, "n must be an integer")])
def test_grid_size_below_two_is_refused(m, n, pattern):
    with pytest.raises(MorphError, match=pattern):
        sample_surface("cylinder", m, n)


def test_unknown_kind_and_options():
    with pytest.raises(MorphError, match="unknown surface kind 'blob'.*cylinder"):
        sample_surface("blob", 4, 4)
    with pytest.raises(MorphError, match="spacing"):
        sample_surface("cylinder", 4, 4, spacing="chord")
    with pytest.raises(MorphError, match="seam"):
        sample_surface("cylinder", 4, 4, seam="weld")
    assert issubclass(MorphError, ValueError)


def test_profiles_are_documented_shapes():
    gourd = sf.gourd_profile(count=101, height=3.0)
    assert gourd.shape == (101, 2) and gourd[0, 0] == 0 and gourd[-1, 0] == 0
    assert np.isclose(gourd[:, 1].min(), -1.5) and np.isclose(gourd[:, 1].max(), 1.5)
    r = gourd[:, 0]
    turns = np.nonzero(np.diff(np.sign(np.diff(r))))[0] + 1  # interior extrema of r
    assert len(turns) == 3  # lower bulb, waist, upper bulb
    lower, waist, upper = r[turns]
    assert lower > upper > waist > 0
    tyre = sf.tyre_profile(count=64, major_radius=1.0, minor_radius=0.3)
    assert tyre.shape == (64, 2) and tyre[:, 0].min() > 0.6
    assert np.isclose(tyre[0, 0], tyre[:, 0].min()) and tyre[1, 1] < 0  # inner equator, down
    area = 0.5 * np.sum(tyre[:, 0] * np.roll(tyre[:, 1], -1) - np.roll(tyre[:, 0], -1) * tyre[:, 1])
    assert area > 0  # counter-clockwise in (r, z): outward normals


def test_gourd_to_tyre_blends_without_crack():
    """The pair of colour plate 19.6.1 as the sample scene builds it (u welded, v open)."""
    g0 = sample_surface("revolution", 24, 16, profile=sf.gourd_profile(), pole_offset=0.01)
    g1 = sample_surface("revolution", 24, 16, profile=sf.tyre_profile(), closed=True,
                        pole_offset=0.01)
    assert sf.common_seams(g0, g1) == (True, False)
    out = sf.blend_surface_grids(g0, g1, [0.0, 0.25, 0.5, 0.75, 1.0])
    assert np.abs(out[0] - g0).max() < 1e-9 and np.abs(out[-1] - g1).max() < 1e-9
    assert np.array_equal(out[:, 0], out[:, -1])  # the common u seam stays closed
    faces = sf.grid_faces(25, 17)
    for k, t in enumerate([0.25, 0.5, 0.75], start=1):
        report = quality_report(out[k].reshape(-1, 3), g0.reshape(-1, 3), g1.reshape(-1, 3),
                                faces, t)
        assert report["edge_rms"] < 0.15 and report["flipped"] == 0, (t, report)


def test_ruled_between_polylines_of_different_counts():
    """Each curve is uniform in its own point index; rulings join equal parameters."""
    c0 = np.array([[0, 0, 0], [1, 0, 0], [2, 1, 0]], float)            # 2 segments
    c1 = np.array([[0, 0, 1], [1, 0, 1], [2, 0, 1], [3, 0, 1], [4, 1, 1]], float)  # 4 segments
    g = sample_surface("ruled", 4, 3, curve0=c0, curve1=c1)
    # u = i/4: curve0 at index i/2, curve1 at index i
    c0_at = np.array([c0[0], (c0[0] + c0[1]) / 2, c0[1], (c0[1] + c0[2]) / 2, c0[2]])
    v = np.linspace(0, 1, 4)[None, :, None]
    assert np.abs(g - ((1 - v) * c0_at[:, None] + v * c1[:, None])).max() < TOL


def test_revolution_of_a_3d_profile_rotates_the_points_about_z():
    profile = np.array([[1.0, 0.5, -1.0], [0.5, 1.0, 0.0], [1.0, 0.0, 1.0]])
    g = sample_surface("revolution", 8, 2, profile=profile)
    assert np.abs(hypot_xy(g[:, ::1]) - np.hypot(profile[:, 0], profile[:, 1])).max() < TOL
    assert np.abs(g[..., 2] - profile[:, 2]).max() < TOL
    angle = np.arctan2(g[2, :, 1], g[2, :, 0]) - np.arctan2(profile[:, 1], profile[:, 0])
    assert np.allclose(np.mod(angle, 2 * np.pi), np.pi / 2)  # i = 2 of 8: a quarter turn


def test_pole_offset_replaces_poles_by_tiny_rings_on_the_surface():
    exact = sample_surface("ellipsoid", 8, 6, a=1, b=2, c=3)
    g = sample_surface("ellipsoid", 8, 6, a=1, b=2, c=3, pole_offset=0.01)
    q = g / np.array([1.0, 2.0, 3.0])
    assert np.abs((q ** 2).sum(-1) - 1).max() < 1e-12  # still on the surface
    for end in (0, -1):
        ring = np.linalg.norm(g[:, end, :2], axis=-1)
        # 1 % of the latitude step pi/6, times the largest equatorial semi-axis (b = 2)
        assert np.all(ring > 0) and ring.max() < 1.001 * 2 * np.sin(0.01 * np.pi / 6)
    assert np.array_equal(g[:, 1:-1], exact[:, 1:-1])  # only the pole lines move
    cone = sample_surface("cone", 8, 4, pole_offset=0.1)  # the apex only, not the base rim
    assert np.array_equal(cone[:, 0], sample_surface("cone", 8, 4)[:, 0])
    assert np.ptp(cone[:, -1], axis=0).max() > 0
    torus = sample_surface("torus", 8, 4, pole_offset=0.2)  # nothing to move
    assert np.array_equal(torus, sample_surface("torus", 8, 4))
    with pytest.raises(MorphError, match="pole_offset"):
        sample_surface("sphere", 4, 4, pole_offset=0.5)


@pytest.mark.parametrize("kinds", [
    (("torus", dict(major_radius=1.0, minor_radius=0.3)),
     ("torus", dict(major_radius=1.6, minor_radius=0.5))),
    (("cylinder", dict(radius=0.6, height=2.0)), ("cone", dict(radius=1.0, height=1.5))),
])
@pytest.mark.parametrize("seam", SEAMS)
def test_blended_grids_have_no_crack_at_common_seams(kinds, seam):
    (k0, p0), (k1, p1) = kinds
    g0 = sample_surface(k0, 16, 8, seam=seam, pole_offset=0.05, **p0)
    g1 = shift_grid(sample_surface(k1, 16, 8, seam=seam, pole_offset=0.05, **p1), 3, 0,
                    cyclic=(seam == "cyclic", False))
    cyclic = tuple(seam == "cyclic" and c for c in sf.closed_directions(k1, **p1))
    out = sf.blend_surface_grids(g0, g1, [0.0, 0.3, 0.7, 1.0], cyclic=cyclic)
    assert out.shape == (4,) + g0.shape
    assert np.abs(out[0] - g0).max() < 1e-9 and np.abs(out[-1] - g1).max() < 1e-9
    closed = sf.common_seams(g0, g1, cyclic=cyclic)
    for axis in (0, 1):
        if closed[axis] and not cyclic[axis]:  # duplicated seam: the two lines coincide
            assert np.array_equal(np.take(out, 0, axis + 1), np.take(out, -1, axis + 1))
    # the in-between is a sound surface: edge lengths follow the keys' blend, nothing folds
    weld = tuple(c and not cy for c, cy in zip(closed, cyclic))
    v0, faces = sf.grid_mesh(g0, weld=weld, cyclic=cyclic)
    v1, _ = sf.grid_mesh(g1, weld=weld, cyclic=cyclic)
    mid, _ = sf.grid_mesh(out[1], weld=weld, cyclic=cyclic)
    report = quality_report(mid, v0, v1, faces, 0.3)
    assert report["edge_rms"] < 0.05 and report["flipped"] == 0


def test_nurbs_grid_and_pointwise_evaluation_agree():
    rng = np.random.default_rng(5)
    surf = sf.make_surface("nurbs", points=rng.normal(size=(6, 5, 3)),
                           weights=rng.uniform(0.5, 2, (6, 5)), order_u=3, order_v=4,
                           cyclic_u=True, endpoint_v=True)
    u = np.linspace(*surf.u_range, 9)
    v = np.linspace(*surf.v_range, 7)
    grid = surf.evaluate(u[:, None], v[None, :])  # the tensor shortcut
    uu, vv = np.meshgrid(u, v, indexing="ij")
    assert np.abs(grid - surf.evaluate(uu, vv)).max() < 1e-12  # the pointwise path


def test_a_seam_survives_a_float32_round_trip():
    g = sample_surface("torus", 12, 8, major_radius=3.0, minor_radius=1.0)
    g32 = g.astype(np.float32).astype(np.float64)
    g32[-1] += 2e-7  # last-bit noise, as from a mesh that was edited and snapped back
    assert sf.seam_duplicated(g32, 0) and sf.seam_duplicated(g32, 1)
    assert np.allclose(shift_grid(g32, 2, 1)[0, 0], g32[2, 1])
