"""Seeded random cases for the fuzz suite (``test_fuzz.py``, ``scripts/fuzz_core.py``).

Plain numpy (``np.random.default_rng(seed)``), no Hypothesis: the same cases in every tier
(the numpy2 tier runs Debian's Python, which has no Hypothesis package installed) and a
failing case is named by its engine and seed alone.

Each generator takes a seed and returns a ``Case``: the two keys, a function that blends
them at times t, and what else goes in (faces, options), so that the checks of
``check_case`` can be written once for every engine:

* the keys come back at t = 0 and 1 to ``KEY_REL`` of the size;
* the output is finite and has the keys' shape (with a leading time axis for an array t,
  empty for no times);
* a rigid motion of both keys moves the in-between by the same motion (``RIGID_REL``; with
  the mesh closure on ``RIGID_REL_CLOSURE``, and beyond it the converged solves to
  ``RIGID_REL``);
* no input array is modified;
* a case either gives a result or raises ``MorphError`` (never another exception), and a
  broken input (``broken_cases``) raises ``MorphError`` whose message names the argument.
"""

from dataclasses import dataclass, field

import numpy as np

from addon import core
from addon.core import mesh_closure, surfaces
from addon.core.errors import MorphError

#: Keys reproduced at t = 0 and 1 to this fraction of the size (tol.key_exact).
KEY_REL = 1e-9

#: A rigid motion of both keys moves an in-between by the same motion to this fraction of
#: the size. Not rounding level: an in-between is a nonlinear function of the keys, whose
#: rounding the decode amplifies by its conditioning; 1e-7 lets that through but not a
#: change of plan or chain start, which moves points by a visible fraction of the size.
RIGID_REL = 1e-7

#: The mesh closure's solves stop at a relative residual (``mesh_closure.DEFAULT_TOL``),
#: and two placements of the keys stop at iterates that differ by the rounding the solves
#: amplify (a float32 preconditioner; the repair's passes), so with the closure on (meshes
#: and grids) two placements agree to a multiple of that tolerance, not to rounding.
#: Where they do not even agree to this bar, ``CONVERGED_CLOSURE_TOL`` tells the tolerance
#: from a real non-equivariance (``check_case``).
RIGID_REL_CLOSURE = 20.0 * mesh_closure.DEFAULT_TOL

#: The closure tolerance of a case's ``converged`` run: the solves run until the in-between
#: no longer depends on where they stopped. A choice decided by rounding (a tie, a branch,
#: a warm start that depends on the placement) does not go away as the solves converge, so
#: the converged in-betweens of two placements must agree to ``RIGID_REL``.
CONVERGED_CLOSURE_TOL = 1e-12

BLENDS = ("linear", "smoothstep", "ease_in", "ease_out", "ease_in_out", (0.3, 0.1, 0.6, 1.0))


@dataclass
class Case:
    """One fuzz case: ``run(keys, t)`` blends ``keys`` (a tuple of arrays whose last axis
    holds coordinates) at times t and returns an array of points (..., d)."""

    engine: str
    seed: int
    keys: tuple
    run: object
    dim: int = 3
    extra: tuple = ()  # other input arrays (faces): checked for mutation too
    info: dict = field(default_factory=dict)
    key_check: bool = True  # False where the placement does not end on the keys
    rigid_rel: float = RIGID_REL
    # (time, index of the key) pairs the result must reproduce (K keys: each key at its time)
    key_times: tuple = ((0.0, 0), (1.0, 1))
    rigid_times: tuple = (0.3, 0.5)  # the times the rigid motion is checked at
    # run with the closure's solves converged (closure cases): ``run(keys, t)`` at
    # ``CONVERGED_CLOSURE_TOL``, else None
    converged: object = None
    # curve objects: ``layout(keys, t, blend)`` cuts flat keys into Splines (``_curve_layout``)
    layout: object = None


def size_of(*arrays):
    """The bounding-box diagonal of all points together (the 'size' of the bars)."""
    pts = np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1, a.shape[-1])
                          for a in arrays])
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


def random_rotation(rng, dim=3):
    """A uniformly random proper rotation (dim x dim)."""
    if dim == 2:
        a = rng.uniform(-np.pi, np.pi)
        return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _options(rng, closure_choices=(True, False)):
    return dict(closure=bool(rng.choice(closure_choices)),
                blend=BLENDS[rng.integers(len(BLENDS))],
                anchor=str(rng.choice(["interpolate", "fit", "source", "target"])))


def _key_check(opts):
    # "source" / "target" place every in-between on one key's anchor: the other key's
    # placement is not reproduced (by design)
    return opts.get("anchor", "interpolate") in ("interpolate", "fit")


def _rigid_bar(opts):
    return RIGID_REL_CLOSURE if opts.get("closure") else RIGID_REL


def _converged_run(opts, blend_converged):
    """``blend_converged(keys, t, closure_tol)`` as a case's ``converged`` run where the
    closure is on (``CONVERGED_CLOSURE_TOL``), else None."""
    if not opts.get("closure", True):
        return None
    return lambda keys, t: blend_converged(keys, t, CONVERGED_CLOSURE_TOL)


def _walk(rng, n, dim, turn):
    """A random chain of n points: unit-ish steps whose direction drifts by ``turn``."""
    d = rng.normal(size=dim)
    d /= np.linalg.norm(d)
    pts = [np.zeros(dim)]
    for _ in range(n - 1):
        d = d + turn * rng.normal(size=dim)
        d /= np.linalg.norm(d)
        pts.append(pts[-1] + rng.uniform(0.3, 1.5) * d)
    return np.array(pts)


def _loop(rng, n, dim):
    """A random closed polygon of n points (a star-shaped wobbly ring, bent out of plane)."""
    a = np.sort(rng.uniform(0, 2 * np.pi, n)) if rng.random() < 0.5 else \
        np.arange(n) * 2 * np.pi / n
    r = 1.0 + 0.3 * rng.uniform(-1, 1, n)
    pts = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    if dim == 3:
        pts = np.c_[pts, 0.4 * rng.uniform(-1, 1) * np.sin(2 * a + rng.uniform(0, 6))]
    return pts


def _deform(rng, p, amount):
    """p moved smoothly (a random bend) plus a little noise, then turned rigidly."""
    dim = p.shape[1]
    c = p.mean(axis=0)
    q = p - c
    scale = size_of(p) or 1.0
    k = rng.normal(size=(dim, dim)) * amount / scale
    q = q + np.sin(q @ k) * scale * amount * 0.3 + amount * 0.05 * scale * rng.normal(size=q.shape)
    return q @ random_rotation(rng, dim).T + rng.normal(size=dim)


# --- generators -------------------------------------------------------------------------------


def polyline_case(seed):
    rng = np.random.default_rng(seed)
    dim = int(rng.choice([2, 3]))
    closed = bool(rng.random() < 0.4)
    n = int(rng.integers(3 if closed else 2, 30)) if rng.random() < 0.8 else (3 if closed else 2)
    # turn 0: a straight key (its frame about the line comes from the other key)
    turn = 0.0 if rng.random() < 0.1 else rng.uniform(0.05, 1.0)
    p0 = _loop(rng, n, dim) if closed else _walk(rng, n, dim, turn)
    p1 = _deform(rng, p0, rng.uniform(0.0, 1.0)) if rng.random() < 0.7 else \
        (_loop(rng, n, dim) if closed else _walk(rng, n, dim, rng.uniform(0.0, 1.0)))
    opts = _options(rng)
    opts.update(closed=closed, frame=str(rng.choice(["transport", "osculating"])),
                anchor_index=int(rng.integers(-n, n)))

    def run(keys, t):
        return core.blend_polyline(keys[0], keys[1], t, **opts)

    return Case("polyline", seed, (p0, p1), run, dim=dim, info=opts, key_check=_key_check(opts))


def _sheet(rng, m, n):
    """An (m+1) x (n+1) grid of a wavy sheet, nodes jittered."""
    u, v = np.meshgrid(np.linspace(0, rng.uniform(1, 3), m + 1),
                       np.linspace(0, rng.uniform(1, 3), n + 1), indexing="ij")
    h = 0.3 * np.sin(rng.uniform(0, 3) * u + rng.uniform(0, 6)) * np.cos(rng.uniform(0, 3) * v)
    g = np.stack([u, v, h], axis=-1)
    return g + 0.02 * rng.normal(size=g.shape)


def _twist_bend(rng, p, degrees):
    """p twisted about its z axis by up to ``degrees`` along z, then bent in x-z."""
    z = p[:, 2]
    zn = (z - z.min()) / max(np.ptp(z), 1e-12)
    a = np.radians(degrees) * zn * rng.uniform(-1, 1)
    c, s = np.cos(a), np.sin(a)
    return np.c_[c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1], z]


def mesh_case(seed):
    rng = np.random.default_rng(seed)
    kind = str(rng.choice(["sheet", "tube", "sphere", "strip"]))
    if kind == "sheet":
        g = _sheet(rng, int(rng.integers(1, 8)), int(rng.integers(1, 8)))
        v0, faces = surfaces.grid_mesh(g)
    elif kind == "tube":
        from tests.shapes import cylinder_grid

        v0, faces = cylinder_grid(int(rng.integers(3, 10)), int(rng.integers(2, 8)),
                                  rng.uniform(0.2, 1.0), rng.uniform(0.5, 3.0))
    elif kind == "sphere":
        g = core.sample_surface("sphere", int(rng.integers(3, 8)), int(rng.integers(3, 8)))
        v0, faces = surfaces.grid_mesh(g)
    else:
        g = _sheet(rng, int(rng.integers(6, 20)), 1)
        v0, faces = surfaces.grid_mesh(g)
    if rng.random() < 0.5:  # triangles instead of quads
        faces = np.r_[faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]]
    v0 = np.asarray(v0, dtype=np.float64)
    v1 = _twist_bend(rng, v0, rng.uniform(0, 360)) if rng.random() < 0.5 else v0
    v1 = _deform(rng, v1, rng.uniform(0.0, 0.5))
    opts = _options(rng)
    opts["anchor_index"] = int(rng.integers(v0.shape[0]))
    faces = np.ascontiguousarray(faces, dtype=np.int64)

    def run(keys, t):
        return core.blend_mesh(keys[0], keys[1], faces, t, **opts)

    def converged(keys, t, closure_tol):
        return core.blend_mesh(keys[0], keys[1], faces, t, closure_tol=closure_tol, **opts)

    return Case("mesh", seed, (v0, v1), run, extra=(faces,), info=dict(opts, kind=kind),
                key_check=_key_check(opts), rigid_rel=_rigid_bar(opts),
                converged=_converged_run(opts, converged))


def mesh_parts_case(seed):
    """``mesh_case``'s mesh with more parts: a second component (a small sheet beside it,
    moving on its own), loose vertices (in no face; a faceless edge's ends are such
    vertices too) and, sometimes, a lone face."""
    base = mesh_case(seed)
    rng = np.random.default_rng(seed + 15485863)
    v0, v1 = base.keys
    faces = base.extra[0]
    size = size_of(v0, v1) or 1.0
    n = v0.shape[0]
    parts0, parts1, more = [v0], [v1], []
    if rng.random() < 0.8:  # a second component
        g = _sheet(rng, int(rng.integers(1, 4)), int(rng.integers(1, 4)))
        w0, f2 = surfaces.grid_mesh(g)
        w0 = np.asarray(w0, dtype=np.float64) * 0.3 * size + rng.normal(size=3) * size
        w1 = _deform(rng, w0, rng.uniform(0, 0.5)) + rng.normal(size=3) * 0.5 * size
        if faces.shape[1] == 3:
            f2 = np.r_[f2[:, [0, 1, 2]], f2[:, [0, 2, 3]]]
        more.append(np.asarray(f2, dtype=np.int64) + sum(len(p) for p in parts0))
        parts0.append(w0)
        parts1.append(w1)
    if rng.random() < 0.3:  # a lone face (a triangle or a quad, as the mesh's faces)
        k = faces.shape[1]
        w0 = rng.normal(size=(k, 3)) * 0.3 * size + rng.normal(size=3) * size
        w1 = _deform(rng, w0, 0.3)
        more.append(np.arange(k)[None] + sum(len(p) for p in parts0))
        parts0.append(w0)
        parts1.append(w1)
    k = int(rng.integers(1, 6))  # loose vertices
    w0 = rng.normal(size=(k, 3)) * size
    parts0.append(w0)
    parts1.append(w0 + rng.normal(size=(k, 3)) * 0.5 * size if rng.random() < 0.7 else w0)
    v0, v1 = np.concatenate(parts0), np.concatenate(parts1)
    faces = np.ascontiguousarray(np.concatenate([faces] + more), dtype=np.int64)
    opts = dict(base.info)
    kind = opts.pop("kind")
    opts["anchor_index"] = int(rng.integers(n))  # a vertex of a face

    def run(keys, t):
        return core.blend_mesh(keys[0], keys[1], faces, t, **opts)

    def converged(keys, t, closure_tol):
        return core.blend_mesh(keys[0], keys[1], faces, t, closure_tol=closure_tol, **opts)

    return Case("mesh_parts", seed, (v0, v1), run, extra=(faces,), info=dict(opts, kind=kind),
                key_check=_key_check(opts), rigid_rel=_rigid_bar(opts),
                converged=_converged_run(opts, converged))


def _grid_converged(opts):
    """``blend_grid``'s engine with a closure tolerance (the front door takes none)."""
    rest = {k: v for k, v in opts.items() if k != "seams"}

    def converged(keys, t, closure_tol):
        return core.GridKeysBlender(list(keys), interpolation="linear",
                                    seams=opts.get("seams", "auto"), closure_tol=closure_tol,
                                    **rest).at(t)
    return converged


def grid_case(seed):
    rng = np.random.default_rng(seed)
    if rng.random() < 0.5:
        m, n = int(rng.integers(1, 7)), int(rng.integers(1, 7))
        g0 = _sheet(rng, m, n)
        g1 = _deform(rng, g0.reshape(-1, 3), rng.uniform(0, 0.6)).reshape(g0.shape)
        kinds = ("sheet", "sheet")
    else:
        m, n = int(rng.integers(2, 7)), int(rng.integers(2, 7))
        kinds = tuple(str(k) for k in rng.choice(["sphere", "box", "cylinder", "cone",
                                                  "ellipsoid", "torus"], 2))
        g0, g1 = (core.sample_surface(k, m, n) for k in kinds)
        g1 = (g1.reshape(-1, 3) @ random_rotation(rng).T).reshape(g1.shape)
    opts = _options(rng)
    opts.update(anchor_index=int(rng.integers(g0.shape[0] * g0.shape[1])),
                seams=str(rng.choice(["auto", "weld", "open"])))

    def run(keys, t):
        return core.blend_grid(keys[0], keys[1], t, **opts)

    return Case("grid", seed, (g0, g1), run, info=dict(opts, kinds=kinds),
                key_check=_key_check(opts), rigid_rel=_rigid_bar(opts),
                converged=_converged_run(opts, _grid_converged(opts)))


def bezier_net_case(seed):
    rng = np.random.default_rng(seed)
    degree = int(rng.integers(1, 6))
    pts = []
    for i in range(degree + 1):
        for j in range(degree + 1 - i):
            pts.append([i / degree, j / degree, 0.0])
    p0 = np.array(pts) * rng.uniform(0.5, 3)
    p0[:, 2] = 0.3 * rng.normal(size=len(pts))
    p0 += 0.03 * rng.normal(size=p0.shape)
    p1 = _deform(rng, p0, rng.uniform(0, 0.6))
    opts = _options(rng)
    opts["anchor_index"] = int(rng.integers(len(pts)))

    def run(keys, t):
        return core.blend_bezier_net(keys[0], keys[1], degree, t, **opts)

    def converged(keys, t, closure_tol):
        # blend_bezier_net's engine (it takes no closure_tol itself)
        return core.BezierNetKeysBlender(list(keys), degree, interpolation="linear",
                                         closure_tol=closure_tol, **opts).at(t)

    return Case("bezier_net", seed, (p0, p1), run, info=dict(opts, degree=degree),
                key_check=_key_check(opts), rigid_rel=_rigid_bar(opts),
                converged=_converged_run(opts, converged))


def _bezier(rng, k, cyclic):
    from tests.shapes import g2_bezier_spline

    poly = _loop(rng, k, 3) if cyclic else _walk(rng, k, 3, rng.uniform(0.1, 0.8))
    if rng.random() < 0.5:  # G2 at every joint
        r = rng.uniform(0.15, 0.4, k)
        s = rng.uniform(0.6, 0.85, k)
        return g2_bezier_spline(poly, r, s, cyclic)
    co = poly
    h = 0.3 * rng.normal(size=(k, 3))
    if rng.random() < 0.5:  # aligned handles (G1)
        return np.stack([co - h, co, co + h * rng.uniform(0.5, 2, (k, 1))], axis=1)
    return np.stack([co - h, co, co + 0.3 * rng.normal(size=(k, 3))], axis=1)


def bezier_spline_case(seed):
    rng = np.random.default_rng(seed)
    cyclic = bool(rng.random() < 0.4)
    k = int(rng.integers(3 if cyclic else 2, 10))
    s0 = _bezier(rng, k, cyclic)
    s1 = _bezier(rng, k, cyclic) if rng.random() < 0.4 else \
        _deform(rng, s0.reshape(-1, 3), rng.uniform(0, 0.6)).reshape(s0.shape)
    opts = dict(cyclic=cyclic, method=str(rng.choice(["msi", "msi", "linear"])),
                continuity=[None, "G1", "G2"][rng.integers(3)],
                closure=bool(rng.random() < 0.7), blend=BLENDS[rng.integers(len(BLENDS))])

    def run(keys, t):
        return core.blend_bezier_spline(keys[0], keys[1], t, **opts)

    return Case("bezier_spline", seed, (s0, s1), run, info=opts)


def splines_case(seed):
    rng = np.random.default_rng(seed)
    kinds = [str(k) for k in rng.choice(["POLY", "NURBS", "BEZIER"], int(rng.integers(1, 3)))]
    key0, key1, sizes = [], [], []
    for kind in kinds:
        cyclic = bool(rng.random() < 0.4)
        k = int(rng.integers(3 if cyclic or kind == "NURBS" else 2, 9))
        if kind == "BEZIER":
            a = _bezier(rng, k, cyclic)
            b = _deform(rng, a.reshape(-1, 3), rng.uniform(0, 0.6)).reshape(a.shape)
        else:
            a = _loop(rng, k, 3) if cyclic else _walk(rng, k, 3, 0.5)
            b = _deform(rng, a, rng.uniform(0, 0.6))
        key0.append((kind, cyclic, a))
        key1.append((kind, cyclic, b))
        sizes.append(a.size)
    opts = dict(method=str(rng.choice(["msi", "msi", "linear"])), closure=bool(rng.random() < 0.7),
                blend=BLENDS[rng.integers(len(BLENDS))],
                continuity=[None, "G1", "G2"][rng.integers(3)])
    layout = _curve_layout(key0, sizes)

    def run(keys, t):
        return layout(keys, t, lambda ks, tt: core.blend_splines(ks[0], ks[1], tt, **opts)[0])

    flat0 = np.concatenate([a.reshape(-1, 3) for _, _, a in key0])
    flat1 = np.concatenate([a.reshape(-1, 3) for _, _, a in key1])
    return Case("splines", seed, (flat0, flat1), run, info=dict(opts, kinds=kinds),
                layout=layout)


def _curve_layout(spec, sizes):
    """``layout(keys, t, blend)``: each flat key (N, 3) cut into the Splines of ``spec``
    ((kind, cyclic, points) per spline), ``blend(key lists, t)`` run on them, and its frames'
    points flattened back: (N, 3) for a number t, (len(t), N, 3) for an array."""
    offsets = np.cumsum([0] + sizes)

    def splines(flat):
        out = []
        for (kind, cyclic, a), lo in zip(spec, offsets):
            pts = flat[lo // 3:(lo + a.size) // 3].reshape(a.shape)
            w = np.linspace(0.5, 2.0, len(a)) if kind == "NURBS" else None
            out.append(core.Spline(kind=kind, points=pts, cyclic=cyclic, weights=w))
        return out

    def layout(keys, t, blend):
        frames = blend([splines(k) for k in keys], t)
        rows = [np.concatenate([s.points.reshape(-1, 3) for s in fr])
                for fr in (frames if np.ndim(t) else [frames])]
        if np.ndim(t) == 0:
            return rows[0]
        return np.stack(rows) if rows else np.zeros((0,) + keys[0].shape)
    return layout


def _unit_vector(v):
    return v / np.linalg.norm(v)


def _collapsed(rng, g):
    """A grid like g (m + 1, n + 1, 3) in which no triangle has a frame: each row collapsed
    to a point of one curve, or each column to a point of one line."""
    if rng.random() < 0.5:
        curve = np.broadcast_to(g[:, :1], g.shape)
        return curve + 0.3 * np.sin(np.arange(g.shape[0]))[:, None, None] * [0.0, 0.0, 1.0]
    steps = np.cumsum(rng.uniform(0.2, 1.0, g.shape[1]))
    line = steps[None, :, None] * _unit_vector(rng.normal(size=3))
    return np.broadcast_to(line, g.shape).copy()


def degenerate_case(seed):
    """Keys in which few or no triangles have a frame, which ordinary keys never give: a
    surface sampled 2 x n or m x 2 (a 2 x 2 torus is four points on one line, a 2 x 2
    sphere is flat with doubled poles) or a grid whose rows or columns collapse in one key,
    as a grid (``blend_grid``) or as a mesh with a second part that turns by exactly half a
    turn relative to the first (``blend_mesh``)."""
    rng = np.random.default_rng(seed)
    opts = _options(rng, closure_choices=(True, True, False))
    kinds = ("sphere", "box", "cylinder", "cone", "ellipsoid", "torus")
    m, n = (2, int(rng.integers(2, 5))) if rng.random() < 0.5 else (int(rng.integers(2, 5)), 2)
    if rng.random() < 0.6:
        g0, g1 = (core.sample_surface(str(k), m, n) for k in rng.choice(kinds, 2))
    else:
        g0 = _sheet(rng, m, n)
        g1 = _collapsed(rng, g0)
        if rng.random() < 0.5:
            g0, g1 = g1, g0
    g1 = (g1.reshape(-1, 3) @ random_rotation(rng).T).reshape(g1.shape) * rng.uniform(0.5, 2)
    if rng.random() < 0.5:
        opts.update(anchor_index=int(rng.integers(g0.shape[0] * g0.shape[1])),
                    seams=str(rng.choice(["auto", "weld", "open"])))

        def run(keys, t):
            return core.blend_grid(keys[0], keys[1], t, **opts)

        return Case("degenerate", seed, (g0, g1), run, info=dict(opts, kind="grid"),
                    key_check=_key_check(opts), rigid_rel=_rigid_bar(opts),
                    converged=_converged_run(opts, _grid_converged(opts)))
    v0, faces = surfaces.grid_mesh(g0)
    v1 = np.asarray(g1, dtype=np.float64).reshape(-1, 3)
    v0 = np.asarray(v0, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    size = size_of(v0, v1) or 1.0
    w0, f2 = surfaces.grid_mesh(_sheet(rng, 1, 2))
    w0 = np.asarray(w0, dtype=np.float64) * 0.3 * size + rng.normal(size=3) * size
    centre = w0.mean(axis=0)
    axis = _unit_vector(rng.normal(size=3))
    half_turn = 2.0 * np.outer(axis, axis) - np.eye(3)
    w1 = (w0 - centre) @ half_turn.T + centre + rng.normal(size=3) * 0.3 * size
    v0, v1 = np.r_[v0, w0], np.r_[v1, w1]
    faces = np.ascontiguousarray(np.r_[faces, np.asarray(f2, dtype=np.int64) + len(g0.reshape(-1, 3))])
    opts["anchor_index"] = int(rng.integers(g0.shape[0] * g0.shape[1]))

    def run(keys, t):
        return core.blend_mesh(keys[0], keys[1], faces, t, **opts)

    def converged(keys, t, closure_tol):
        return core.blend_mesh(keys[0], keys[1], faces, t, closure_tol=closure_tol, **opts)

    return Case("degenerate", seed, (v0, v1), run, extra=(faces,), info=dict(opts, kind="mesh"),
                key_check=_key_check(opts), rigid_rel=_rigid_bar(opts),
                converged=_converged_run(opts, converged))


def _line_key(rng, key):
    """``key`` flattened onto one straight line (every triangle degenerate): its points
    projected onto a random direction, laid along another, anywhere."""
    along = key @ _unit_vector(rng.normal(size=3))
    return along[:, None] * _unit_vector(rng.normal(size=3)) + rng.normal(size=3)


def _pinched_key(rng, key):
    """``key`` with a patch of vertices (a random vertex and its nearest few) moved onto one
    point: the patch's triangles are degenerate in this key only."""
    centre = key[rng.integers(len(key))]
    near = np.argsort(np.linalg.norm(key - centre, axis=1), kind="stable")
    out = key.copy()
    out[near[:int(rng.integers(2, max(3, len(key) // 4)))]] = centre
    return out


def mesh_keys_case(seed):
    """A mesh through K = 3..5 keys (``blend_mesh_keys``): ``mesh_case``'s mesh and its two
    keys with deformations between and beyond them, sometimes a key that is one straight
    line or has a pinched patch of degenerate triangles; linear, smooth or B-spline, open or
    cyclic, any anchor, key times evenly spaced or random."""
    base = mesh_case(seed)
    rng = np.random.default_rng(seed + 2750159)
    v0, v1 = base.keys
    faces = base.extra[0]
    count = int(rng.integers(3, 6))
    keys = [v0]
    for k in range(1, count - 1):  # loop over the middle keys
        f = k / (count - 1)
        keys.append(_deform(rng, (1 - f) * v0 + f * v1, rng.uniform(0.0, 0.3)))
    keys.append(v1)
    special, draw = "plain", rng.random()
    if draw < 0.45:
        j = int(rng.integers(count))
        line = draw < 0.3
        keys[j] = (_line_key if line else _pinched_key)(rng, keys[j])
        special = f"{'line' if line else 'pinched'} key {j}"
    interpolation = str(rng.choice(["linear", "smooth", "bspline"]))
    cyclic = bool(rng.random() < 0.3)
    opts = dict(interpolation=interpolation, cyclic=cyclic,
                blend=BLENDS[rng.integers(len(BLENDS))],
                anchor=str(rng.choice(["interpolate", "fit", "source", "target"])),
                anchor_index=int(rng.integers(v0.shape[0])))
    if rng.random() < 0.5:
        span = rng.uniform(0.5, 0.95) if cyclic else 1.0
        inner = np.sort(rng.uniform(0.05, 0.95, count - 2)) * span
        times = np.r_[0.0, inner, span]
        if np.all(np.diff(times) > 0.02):
            opts["times"] = times.tolist()
    times = np.asarray(opts.get("times", np.arange(count) / (count if cyclic else count - 1)))
    if interpolation == "bspline":  # approximating: only an open sequence's ends are kept
        key_times = () if cyclic else ((0.0, 0), (1.0, count - 1))
    else:
        key_times = tuple((float(t), j) for j, t in enumerate(times))
        if cyclic:
            key_times += ((1.0, 0),) if times[0] == 0.0 else ()

    def run(keys, t):
        return core.blend_mesh_keys(list(keys), faces, t, **opts)

    def converged(keys, t, closure_tol):
        return core.blend_mesh_keys(list(keys), faces, t, closure_tol=closure_tol, **opts)

    return Case("mesh_keys", seed, tuple(keys), run, extra=(faces,),
                info=dict(opts, kind=base.info["kind"], special=special, count=count),
                key_check=_key_check(opts), rigid_rel=RIGID_REL_CLOSURE, key_times=key_times,
                rigid_times=(0.15, 0.3, 0.5, 0.8), converged=_converged_run(opts, converged))


def polyline_keys_case(seed):
    """A polyline through K = 3..4 keys (``blend_polyline_keys``): ``polyline_case``'s chain
    and its two keys with deformations between them, sometimes a key that is one straight
    line (a closed one folded onto it); linear, smooth or B-spline, open or cyclic."""
    base = polyline_case(seed)
    rng = np.random.default_rng(seed + 31)
    p0, p1 = base.keys
    dim = p0.shape[-1]
    count = int(rng.integers(3, 5))
    keys = [p0]
    for k in range(1, count - 1):  # loop over the middle keys
        f = k / (count - 1)
        keys.append(_deform(rng, (1 - f) * p0 + f * p1, 0.2))
    keys.append(p1)
    special = "plain"
    if rng.random() < 0.4:
        j = int(rng.integers(count))
        steps = np.r_[0.0, rng.uniform(0.2, 1.0, len(p0) - 1)]
        keys[j] = np.cumsum(steps)[:, None] * _unit_vector(rng.normal(size=dim))
        special = f"line key {j}"
    interpolation = str(rng.choice(["linear", "smooth", "bspline"]))
    cyclic = bool(rng.random() < 0.3)
    opts = dict(base.info, interpolation=interpolation, cyclic=cyclic)
    times = np.arange(count) / (count if cyclic else count - 1)
    if interpolation == "bspline":  # approximating: only an open sequence's ends are kept
        key_times = () if cyclic else ((0.0, 0), (1.0, count - 1))
    else:
        key_times = tuple((float(t), j) for j, t in enumerate(times))
        key_times += ((1.0, 0),) if cyclic else ()

    def run(keys, t):
        return core.blend_polyline_keys(list(keys), t, **opts)

    closure = opts.get("closed") and opts.get("closure", True)
    return Case("polyline_keys", seed, tuple(keys), run, dim=dim,
                info=dict(opts, special=special, count=count), key_check=_key_check(opts),
                rigid_rel=RIGID_REL_CLOSURE if closure else RIGID_REL, key_times=key_times,
                rigid_times=(0.15, 0.3, 0.5, 0.8))


def _key_times(count, cyclic, interpolation, times=None):
    """(time, key) pairs a K-key sequence reproduces: every key at its time for "linear" and
    "smooth" (a cyclic sequence's first key at 1 too, when it sits at 0), an open "bspline"
    sequence its end keys only (it approximates the others)."""
    times = np.arange(count) / (count if cyclic else count - 1) if times is None else \
        np.asarray(times)
    if interpolation == "bspline":
        return () if cyclic else ((0.0, 0), (1.0, count - 1))
    out = tuple((float(t), j) for j, t in enumerate(times))
    return out + ((1.0, 0),) if cyclic and times[0] == 0.0 else out


def _sequence_options(rng, count):
    """Interpolation, cyclic flag and (sometimes) uneven key times of a K-key case."""
    interpolation = str(rng.choice(["linear", "smooth", "bspline"]))
    cyclic = bool(rng.random() < 0.3)
    opts = dict(interpolation=interpolation, cyclic=cyclic)
    if rng.random() < 0.4:
        span = rng.uniform(0.5, 0.95) if cyclic else 1.0
        times = np.r_[0.0, np.sort(rng.uniform(0.05, 0.95, count - 2)) * span, span]
        if np.all(np.diff(times) > 0.02):
            opts["times"] = times.tolist()
    return opts


def grid_keys_case(seed):
    """A quad grid through K = 3..4 keys (``blend_grid_keys``): ``grid_case``'s two keys with
    deformations between them, sometimes a key whose rows or columns collapse (no triangle
    has a frame), one that is one straight line or one with a pinched patch; linear, smooth
    or B-spline, an open or cyclic key sequence; sometimes a grid closed along i (a
    cylinder, cone, sphere or box stored with ``seam="cyclic"``, or a torus closed both
    ways), any anchor. Closure off only where K keys allow it (linear segments, anchored
    by their own keys)."""
    base = grid_case(seed)
    rng = np.random.default_rng(seed + 4256249)
    g0, g1 = base.keys
    opts = {k: v for k, v in base.info.items() if k != "kinds"}
    closed = (False, False)
    if rng.random() < 0.25:  # surfaces stored cyclically (no duplicated seam line)
        kind = str(rng.choice(["cylinder", "cone", "sphere", "box", "torus"]))
        m, n = int(rng.integers(3, 7)), int(rng.integers(2, 6))
        g0 = core.sample_surface(kind, m, n, seam="cyclic")
        g1 = (_deform(rng, g0.reshape(-1, 3), rng.uniform(0, 0.5))).reshape(g0.shape)
        closed = (True, kind == "torus")
        opts["anchor_index"] = int(rng.integers(g0.shape[0] * g0.shape[1]))
    count = int(rng.integers(3, 5))
    keys = [g0]
    for k in range(1, count - 1):  # loop over the middle keys
        f = k / (count - 1)
        mid = (1 - f) * g0 + f * g1
        keys.append(_deform(rng, mid.reshape(-1, 3), rng.uniform(0.0, 0.3)).reshape(g0.shape))
    keys.append(g1)
    special, draw = "plain", rng.random()
    if draw < 0.4:
        j = int(rng.integers(count))
        if draw < 0.15:
            keys[j] = _collapsed(rng, keys[j])
            special = f"collapsed key {j}"
        elif draw < 0.25:
            keys[j] = _line_key(rng, keys[j].reshape(-1, 3)).reshape(g0.shape)
            special = f"line key {j}"
        else:
            keys[j] = _pinched_key(rng, keys[j].reshape(-1, 3)).reshape(g0.shape)
            special = f"pinched key {j}"
    opts.update(_sequence_options(rng, count), closed=closed)
    if not opts["closure"] and (opts["interpolation"] != "linear"
                                or opts["anchor"] in ("source", "target")):
        opts["closure"] = True  # plain marching has no K-key form (MeshKeysBlender)

    def run(keys, t):
        return core.blend_grid_keys(list(keys), t, **opts)

    def converged(keys, t, closure_tol):
        return core.blend_grid_keys(list(keys), t, closure_tol=closure_tol, **opts)

    return Case("grid_keys", seed, tuple(keys), run,
                info=dict(opts, kinds=base.info["kinds"], special=special, count=count),
                key_check=_key_check(opts), rigid_rel=_rigid_bar(opts),
                key_times=_key_times(count, opts["cyclic"], opts["interpolation"],
                                     opts.get("times")),
                rigid_times=(0.15, 0.3, 0.5, 0.8), converged=_converged_run(opts, converged))


def _straight_bezier(rng, shape):
    """A Bezier spline (k, 3, 3) whose control points all lie on one line, in order."""
    steps = np.cumsum(rng.uniform(0.1, 0.6, shape[0] * 3))
    return steps.reshape(shape[:2])[..., None] * _unit_vector(rng.normal(size=3)) \
        + rng.normal(size=3)


def spline_keys_case(seed):
    """Curves through K = 3..4 keys: half the seeds a bare Bezier spline
    (``blend_bezier_keys``, ``bezier_spline_case``'s keys), half a curve object of POLY,
    NURBS and Bezier splines (``blend_spline_keys``, ``splines_case``'s), with
    deformations between the two keys; sometimes a key that is one straight line; linear,
    smooth or B-spline, an open or cyclic key sequence, cyclic splines as the two-key cases
    draw them, G1 / G2 balancing or none."""
    rng = np.random.default_rng(seed + 9369319)
    bare = bool(rng.random() < 0.5)
    base = (bezier_spline_case if bare else splines_case)(seed)
    k0, k1 = base.keys
    count = int(rng.integers(3, 5))
    keys = [k0]
    for k in range(1, count - 1):  # loop over the middle keys
        f = k / (count - 1)
        mid = ((1 - f) * k0 + f * k1).reshape(-1, 3)
        keys.append(_deform(rng, mid, rng.uniform(0.0, 0.3)).reshape(k0.shape))
    keys.append(k1)
    special = "plain"
    if rng.random() < 0.3:
        j = int(rng.integers(count))
        if bare:
            keys[j] = _straight_bezier(rng, k0.shape)
        else:
            keys[j] = _line_key(rng, keys[j])
        special = f"line key {j}"
    seq = _sequence_options(rng, count)
    if bare:
        opts = dict(base.info)
        opts["closed"] = opts.pop("cyclic")

        def run(keys, t):
            return core.blend_bezier_keys(list(keys), t, **seq, **opts)
    else:
        opts = {k: v for k, v in base.info.items() if k != "kinds"}
        layout = base.layout

        def run(keys, t):
            return layout(keys, t, lambda ks, tt: core.blend_spline_keys(ks, tt, **seq,
                                                                           **opts))
    info = dict(base.info, **seq, bare=bare, special=special, count=count)
    return Case("spline_keys", seed, tuple(keys), run, info=info, layout=base.layout,
                key_times=_key_times(count, seq["cyclic"], seq["interpolation"],
                                     seq.get("times")),
                rigid_times=(0.15, 0.3, 0.5, 0.8))


GENERATORS = {
    "polyline": polyline_case,
    "mesh": mesh_case,
    "mesh_parts": mesh_parts_case,
    "grid": grid_case,
    "bezier_net": bezier_net_case,
    "bezier_spline": bezier_spline_case,
    "splines": splines_case,
    "degenerate": degenerate_case,
    "mesh_keys": mesh_keys_case,
    "polyline_keys": polyline_keys_case,
    "grid_keys": grid_keys_case,
    "spline_keys": spline_keys_case,
}


# --- checks -----------------------------------------------------------------------------------


def _run(case, keys, t):
    """The case's result at t as an array, or the MorphError it raised (other exceptions
    propagate: they are bugs)."""
    try:
        return np.asarray(case.run(keys, t), dtype=np.float64)
    except MorphError as err:
        return err


def check_case(case, *, rigid=True):
    """Failures of one case, as a list of strings (empty: it passed). A valid case that
    raises MorphError is reported as a failure too (valid keys must blend)."""
    fails = []
    keys = tuple(np.asarray(k, dtype=np.float64) for k in case.keys)
    copies = [k.copy() for k in keys] + [np.array(e, copy=True) for e in case.extra]
    size = size_of(*keys) or 1.0
    times = np.unique(np.r_[0.0, 0.3, 0.5, 1.0, [t for t, _ in case.key_times],
                            case.rigid_times])

    def at(t):
        return int(np.flatnonzero(times == t)[0])

    out = _run(case, keys, times)
    if isinstance(out, MorphError):
        return [f"refused valid keys: {out}"]
    if out.shape != (times.size,) + keys[0].shape:
        fails.append(f"shape {out.shape}, expected {(times.size,) + keys[0].shape}")
        return fails
    if not np.isfinite(out).all():
        fails.append("non-finite output")
        return fails
    empty = _run(case, keys, np.zeros(0))
    if isinstance(empty, MorphError) or empty.shape != (0,) + keys[0].shape:
        fails.append(f"no times: {empty if isinstance(empty, MorphError) else empty.shape}")
    one = _run(case, keys, 0.5)
    if isinstance(one, MorphError) or one.shape != keys[0].shape:
        fails.append(f"scalar t: {one if isinstance(one, MorphError) else one.shape}")
    elif np.max(np.abs(one - out[at(0.5)])) > KEY_REL * size:
        fails.append("scalar t differs from the same t in an array")
    if case.key_check:
        for t, j in case.key_times:
            err = np.max(np.abs(out[at(t)] - keys[j])) / size
            if err > KEY_REL:
                fails.append(f"key {j} at t={t:g} off by {err:.2e} of the size")
    for c, k in zip(copies, list(keys) + [np.asarray(e) for e in case.extra]):
        if not np.array_equal(c, k):
            fails.append("an input was modified")
    if rigid:
        rng = np.random.default_rng(case.seed + 7919)
        rot = random_rotation(rng, case.dim)
        shift = rng.normal(size=case.dim) * size
        moved = tuple(k @ rot.T + shift for k in keys)
        rigid_at = [at(t) for t in case.rigid_times]
        out_m = _run(case, moved, times[rigid_at])
        if isinstance(out_m, MorphError):
            fails.append(f"refused the keys after a rigid motion: {out_m}")
        else:
            err = np.max(np.abs(out_m - (out[rigid_at] @ rot.T + shift))) / size
            if not err <= case.rigid_rel:
                fails += _rigid_beyond_the_bar(case, keys, moved, times[rigid_at], rot,
                                               shift, size, err)
    return fails


def _rigid_beyond_the_bar(case, keys, moved, times, rot, shift, size, err):
    """Failures of a case whose two placements disagree by ``err`` (of the size), more than
    its bar. A closure case is run again with its solves converged: if the two placements'
    converged in-betweens agree to ``RIGID_REL``, the disagreement was where the default
    solves stopped (it vanishes as they converge), not a choice decided by rounding."""
    if case.converged is None:
        return [f"not rigid-equivariant: {err:.2e} of the size"]
    plain, turned = (_converged(case, k, times) for k in (keys, moved))
    if isinstance(plain, MorphError) or isinstance(turned, MorphError):
        return [f"not rigid-equivariant: {err:.2e} of the size; converged: refused"]
    conv = np.max(np.abs(turned - (plain @ rot.T + shift))) / size
    if not conv <= RIGID_REL:
        return [f"not rigid-equivariant: {err:.2e} of the size, {conv:.2e} converged"]
    return []


def _converged(case, keys, t):
    try:
        return np.asarray(case.converged(keys, t), dtype=np.float64)
    except MorphError as err:
        return err


#: What a broken input's error must mention (any of these words, case-insensitive).
BROKEN = {
    "nan_key0": ("key 0", "source", "vertex", "point", "nan", "finite"),
    "nan_key1": ("key 1", "target", "vertex", "point", "nan", "finite"),
    "t_nan": ("t ", "t=", "time"),
    "t_str": ("t ", "t=", "time"),
    "t_2d": ("t ", "t=", "time", "shape"),
    "short_key1": ("key", "shape", "count", "points", "differ", "vertices"),
    "complex_key0": ("key 0", "complex", "real", "source"),
}


def broken_keys(case, what, rng):
    """The case's keys and time with one thing broken (``BROKEN``)."""
    keys = [np.array(k, dtype=np.float64, copy=True) for k in case.keys]
    t = 0.5
    if what in ("nan_key0", "nan_key1"):
        k = keys[0 if what == "nan_key0" else 1]
        k.reshape(-1)[rng.integers(k.size)] = rng.choice([np.nan, np.inf, -np.inf])
    elif what == "t_nan":
        t = np.nan
    elif what == "t_str":
        t = "abc"
    elif what == "t_2d":
        t = np.full((2, 2), 0.5)
    elif what == "short_key1":
        keys[1] = keys[1][:-1]
    elif what == "complex_key0":
        keys[0] = keys[0] + 1j
    return tuple(keys), t


def check_broken(case, what, rng):
    """Failures (list of str) of one broken input: it must raise MorphError naming it."""
    keys, t = broken_keys(case, what, rng)
    try:
        case.run(keys, t)
    except MorphError as err:
        msg = str(err).lower()
        if not any(w in msg for w in BROKEN[what]):
            return [f"{what}: MorphError does not name the argument: {err}"]
        return []
    except Exception as err:  # noqa: BLE001 - any other exception is the finding
        return [f"{what}: {type(err).__name__}: {err}"]
    return [f"{what}: accepted"]


# --- quality_report ---------------------------------------------------------------------------

QUALITY_FIGURES = ("edge_rms", "edge_max", "area_change", "volume_change", "flipped",
                   "zero_edge_max")


def check_quality(seed):
    """Failures of ``quality_report`` on a fuzzed mesh (``mesh_case``'s keys, an in-between
    off the straight line): finite figures, the same figures after a rigid motion of all
    three shapes, inputs unchanged, and NaN keys or f named."""
    case = mesh_case(seed)
    rng = np.random.default_rng(seed + 104729)
    v0, v1 = case.keys
    faces = case.extra[0]
    f = float(rng.uniform(0, 1))
    size = size_of(v0, v1) or 1.0
    pts = (1 - f) * v0 + f * v1 + 0.05 * size * rng.normal(size=v0.shape)
    copies = [a.copy() for a in (pts, v0, v1, faces)]
    fails = []
    rep = core.quality_report(pts, v0, v1, faces, f)
    for name in QUALITY_FIGURES:
        value = rep[name]
        if value is not None and not np.isfinite(value):
            fails.append(f"quality {name} is not finite: {value}")
    if any(not np.array_equal(c, a) for c, a in zip(copies, (pts, v0, v1, faces))):
        fails.append("quality_report modified an input")
    rot, shift = random_rotation(rng), rng.normal(size=3) * size
    moved = core.quality_report(*(a @ rot.T + shift for a in (pts, v0, v1)), faces, f)
    for name in QUALITY_FIGURES:
        a, b = rep[name], moved[name]
        if (a is None) != (b is None) or (a is not None and not np.isclose(a, b, rtol=1e-6,
                                                                             atol=1e-9)):
            fails.append(f"quality {name} changes under a rigid motion: {a} vs {b}")
    for what, args, words in (
            ("f = nan", (pts, v0, v1, faces, np.nan), ("f",)),
            ("NaN in the in-between", (np.where(np.arange(pts.size).reshape(pts.shape) == 0,
                                                np.nan, pts), v0, v1, faces, f),
             ("point", "vertex", "finite", "nan")),
            ("NaN in key 1", (pts, v0, np.where(np.arange(v1.size).reshape(v1.shape) == 1,
                                                np.nan, v1), faces, f),
             ("key", "vertex", "finite", "nan"))):
        try:
            core.quality_report(*args)
        except MorphError as err:
            if not any(w in str(err).lower() for w in words):
                fails.append(f"quality, {what}: MorphError does not name it: {err}")
        except Exception as err:  # noqa: BLE001 - any other exception is the finding
            fails.append(f"quality, {what}: {type(err).__name__}: {err}")
        else:
            fails.append(f"quality, {what}: accepted")
    return fails


def run_all(n_cases, first_seed=0, engines=None, broken=True, seeds=None):
    """{engine: {seed: failures}} over ``n_cases`` seeds per engine from ``first_seed`` (the
    long run), or over the given ``seeds`` (a failure found before)."""
    out = {}
    seeds = range(first_seed, first_seed + n_cases) if seeds is None else list(seeds)
    for engine in engines or list(GENERATORS) + ["quality"]:
        found = {}
        for seed in seeds:
            if engine == "quality":
                fails = check_quality(seed)
            else:
                case = GENERATORS[engine](seed)
                fails = check_case(case)
                if broken:
                    rng = np.random.default_rng(seed)
                    for what in broken_inputs(engine, case):
                        fails += check_broken(case, what, rng)
            if fails:
                found[seed] = fails
        out[engine] = found
    return out


def broken_inputs(engine, case=None):
    """The ``BROKEN`` inputs that apply to an engine's case (a curve object's keys are cut
    into splines by the case itself (``Case.layout``), so a short key is the case's error,
    not the engine's)."""
    cut = engine == "splines" or (case is not None and case.layout is not None)
    return [w for w in BROKEN if not (cut and w == "short_key1")]
