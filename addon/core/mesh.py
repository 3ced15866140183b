"""The mesh front door: ``blend_mesh`` and ``MeshBlender`` (prepare once, ``.at(t)`` often).

Pipeline of one in-between at time t, with f = f(t) the blend function's value:

1. ``closure=True`` (the default): ``mesh_closure.MeshClosure(v0, v1, tris).solve(f)``, the
   least-squares in-between over every edge and every pair of adjacent triangles.
   ``closure=False``: the marching intrinsic sets of both keys (``marching.py``; prepared
   once) interpolated at f and decoded, in the main root's frame (19.5.2 as printed).
2. The shape is placed by the anchor (``anchor.place``). The anchor vertex ``anchor_index``
   follows its straight line ("interpolate") or stays where a key has it ("source",
   "target"). The frame is that of the first non-degenerate triangle containing it (origin at
   that vertex, X along the triangle's next corner, Z its normal), measured in the shape and
   in both keys; but with closure, "interpolate" turns the whole shape instead, by the
   slerp of its least-squares rigid fits onto key 0 and onto key 1, so no single triangle
   decides where a character faces (a local defect at the anchor used to turn a whole horse
   by 34 degrees).

Triangles and quads are fan-triangulated for the intrinsic set only; faces of five or more
corners are triangulated around an extra centre vertex (the mean of their corners in each
key: ``topology.triangulate_with_centres``), because a fan's slivers turn erratically when
the n-gon deforms. The result has one position per original vertex and the faces are
untouched.

Coincident vertices (``weld=True``; the default ``weld=None`` welds when closure is on):
vertices that sit at one point in both keys
(``topology.coincident_vertices``: the rows of vertices at a UV sphere's poles, the two
columns of an unwelded seam) are blended as one vertex, so in-betweens keep them together
(no crack along a seam, no pole spreading into a star) and their triangles of zero area drop
out of the solve. Each vertex then gets its key offset from its group's first vertex back,
blended linearly (at most ``weld`` times the size; zero for bit-equal copies), so the keys
still come back exactly. Plain marching (closure off) is not welded by default: a welded
seam or pole hub makes the marching fronts meet on a closed surface, where it tears worse
than the open seam cracks (cylinder to cone: edge RMS 0.15 against 0.014).
``method="linear"`` is the straight-line blend ``(1 - f) v0 + f v1`` (for comparison).
"""

from __future__ import annotations

import numbers

import numpy as np

from . import anchor as anc
from . import frames, marching, parallel
from .blend_functions import blend_function
from .errors import MorphError
from .graph import graph_distances
from .mesh_closure import MeshClosure
from .topology import (
    check_has_faces,
    check_same_topology,
    face_centres,
    triangulate_with_centres,
    weld_groups,
)
from .types import BlendSpec, Faces, Points, Shapes, Times

__all__ = ["MeshBlender", "blend_mesh", "METHODS"]

METHODS = ("msi", "linear")


def _as_keys(v0, v1):
    keys = []
    for name, v in (("first", v0), ("second", v1)):
        raw = np.asarray(v)
        if raw.dtype.kind not in "iuf":  # complex parts would be dropped, strings garbled
            raise MorphError(f"the {name} key must hold real numbers, got dtype {raw.dtype}")
        arr = raw.astype(np.float64)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise MorphError(f"the {name} key must have shape (n, 3), got {arr.shape}")
        finite = np.all(np.isfinite(arr), axis=1)
        if not finite.all():
            raise MorphError(
                f"vertex {int(np.flatnonzero(~finite)[0])} of the {name} key has a non-finite coordinate"
            )
        keys.append(arr)
    if keys[0].shape[0] != keys[1].shape[0]:
        raise MorphError(
            f"the keys have different vertex counts: {keys[0].shape[0]} and {keys[1].shape[0]}"
        )
    return keys


def _rolled(tris, t, c):
    """Triangle t's corners starting from its corner c."""
    return tris[t, [(c + k) % 3 for k in range(3)]]


def anchor_triangle(tris, anchor_index, keys=None):
    """The first triangle containing ``anchor_index`` that is not degenerate in any key
    (quality > ``marching.ROOT_MIN``), rolled so that the anchor vertex comes first. If all
    its triangles are degenerate (a pole of coincident vertices, a collapsed fan), the
    search moves out ring by ring over the edges to the nearest vertex that has a good one
    (its frame is then measured at that vertex); the best one if there is none at all.
    Without keys: the first triangle."""
    hit_t, hit_c = np.nonzero(tris == anchor_index)
    if hit_t.size == 0:
        raise MorphError(
            f"anchor vertex {anchor_index} is in no face; choose a vertex of a face as anchor"
        )
    if keys is None:
        t, c = hit_t[0], hit_c[0]
        return _rolled(tris, t, c)
    def quality(sel):
        return np.min([marching.triangle_quality(k, tris[sel]) for k in keys], axis=0)

    # qualities equal to rounding are equal (all zero in a key that is one line): the
    # fallback is then the first such triangle, by topology, not by rounding noise
    q_hit = marching._topological_ties(quality(hit_t))
    best = int(np.argmax(q_hit))
    fallback = _rolled(tris, hit_t[best], hit_c[best])
    good_hit = np.flatnonzero(q_hit > marching.ROOT_MIN)
    if good_hit.size:  # the common case: only the anchor's own triangles are measured
        t, c = hit_t[good_hit[0]], hit_c[good_hit[0]]
        return _rolled(tris, t, c)
    # the nearest vertex (in rings over the edges) with a good triangle: every triangle
    # measured once and one breadth-first sweep, so a mesh of slivers stays linear
    good = np.flatnonzero(quality(np.arange(tris.shape[0])) > marching.ROOT_MIN)
    if good.size == 0:  # no good triangle at all
        return fallback
    n = int(tris.max()) + 1
    a, b = tris.reshape(-1), tris[:, [1, 2, 0]].reshape(-1)
    dist = graph_distances(np.r_[a, b], np.r_[b, a], n, [anchor_index])
    t_hit = np.repeat(good, 3)
    c_hit = np.tile(np.arange(3), good.size)
    v_hit = tris[good].reshape(-1)
    reach = dist[v_hit] >= 0
    if not reach.any():  # the anchor's part has no good triangle
        return fallback
    t_hit, c_hit, v_hit = t_hit[reach], c_hit[reach], v_hit[reach]
    # nearest ring, then its lowest vertex, then that vertex's lowest good triangle
    pick = np.lexsort((t_hit, v_hit, dist[v_hit]))[0]
    t, c = t_hit[pick], c_hit[pick]
    return _rolled(tris, t, c)


def anchor_frame(points, tri):
    """Anchor point (..., 3) and frame (..., 3, 3) of ``points`` (..., n, 3): origin tri[0],
    X = unit(p[tri[1]] - p[tri[0]]), Z = unit((p[tri[1]] - p[tri[0]]) x (p[tri[2]] - p[tri[0]]))."""
    p = np.asarray(points, dtype=np.float64)
    a, b, c = p[..., tri[0], :], p[..., tri[1], :], p[..., tri[2], :]
    shape = a.shape
    rot, _ = frames.frame_from_points(c.reshape(-1, 3), a.reshape(-1, 3), b.reshape(-1, 3))
    return a, rot.reshape(shape[:-1] + (3, 3))


class MeshBlender:
    """Blend two keys of one mesh; prepare once, then ``.at(t)`` for any number of times.

    Parameters
    ----------
    v0, v1 : (n, 3) array_like
        The keys (same vertex order).
    faces : faces in any spelling of ``topology.as_faces`` (triangles, quads, n-gons).
    method : "msi" (marching intrinsic, 19.5.2) or "linear" (straight lines).
    closure : bool
        Least-squares closure over all edges (``core.mesh_closure``).
    blend : blend function spec (``blend_functions.blend_function``).
    anchor : "interpolate", "source", "target" or "fit" (``anchor.ANCHOR_MODES``).
    anchor_index : int
        The anchor vertex; it must belong to a face.
    faces1 : optional
        The second key's faces, when they come separately; they must equal ``faces``.
    weld : None, bool or float
        Blend vertices that coincide in both keys as one (see the module docstring): True
        uses the relative tolerance ``tol.weld``, a float is that tolerance
        (relative to each key's bounding-box diagonal), False blends every vertex apart;
        None (default): True with closure, False without.
    closure_tol : float, optional
        Relative residual at which the closure's solves stop (default
        ``mesh_closure.DEFAULT_TOL``); smaller is slower and closer to the exact
        least-squares in-between.

    Raises
    ------
    MorphError
        For keys of different vertex counts, different faces, bad indices, no faces (msi),
        an unknown method/anchor/blend, or an anchor vertex in no face. Nothing is modified.
    """

    def __init__(self, v0: Points, v1: Points, faces: Faces, *, method: str = "msi",
                 closure: bool = True, blend: BlendSpec = "linear", anchor: str = "interpolate",
                 anchor_index: int = 0, faces1: Faces | None = None,
                 weld: bool | float | None = None, closure_tol: float | None = None) -> None:
        self.v0, self.v1 = _as_keys(v0, v1)
        # keys of extreme size (1e150) are scaled by a power of two (exact) into range
        self._unit = frames.power_of_two_unit(self.v0, self.v1)
        if self._unit != 1.0:
            self.v0, self.v1 = self.v0 / self._unit, self.v1 / self._unit
        n = self.v0.shape[0]
        if faces1 is not None:
            check_same_topology(faces, faces1)
        # n-gons get a centre vertex for the intrinsic set (slivers of a fan blow up);
        # the keys carry the centres after the original vertices, ``at`` drops them.
        self.n_original = n
        self.tris, centre_faces = triangulate_with_centres(faces, n)
        if method == "msi":
            check_has_faces(self.tris)
        if centre_faces.size:
            self.v0, self.v1 = (np.concatenate([v, face_centres(v, faces, centre_faces)])
                                for v in (self.v0, self.v1))
        if closure_tol is not None and not (isinstance(closure_tol, numbers.Real)
                                            and np.isfinite(closure_tol) and closure_tol > 0):
            raise MorphError(f"closure_tol must be a positive number, got {closure_tol!r}")
        if not isinstance(closure, (bool, np.bool_)):
            raise MorphError(f"closure must be True or False, got {closure!r}")
        if not (weld is None or isinstance(weld, (bool, np.bool_, numbers.Real))):
            raise MorphError(f"weld must be None, True, False or a tolerance, got {weld!r}")
        self.closure_tol = closure_tol
        if method not in METHODS:
            raise MorphError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
        self.method = method
        self.f = blend_function(blend)
        self.anchor_mode = anc.check_anchor_mode(anchor)
        if isinstance(anchor_index, bool) or not isinstance(anchor_index, (int, np.integer)):
            raise MorphError(f"anchor_index must be an integer, got {anchor_index!r}")
        if not 0 <= int(anchor_index) < n:
            raise MorphError(f"anchor_index {anchor_index} is out of range 0..{n - 1}")
        self.anchor_index = int(anchor_index)
        self.closure = bool(closure)
        self._workspace = {}
        self._closure = None
        self._key_report = None
        if method == "linear":
            return
        self._weld(self.closure if weld is None else weld)
        k0, k1 = self._keys
        self.anchor_tri = anchor_triangle(self._tris, self._anchor, (k0, k1))
        self._key_anchors = [
            tuple(x for x in anchor_frame(v, self.anchor_tri)) + (v,) for v in (k0, k1)
        ]
        self._anchor_qualities = [anc.anchor_quality(v, self.anchor_tri) for v in (k0, k1)]
        if self.closure:
            # the closure needs no marching: its warm start is each triangle's own rotation
            self.plan = self.codes = None
            self._closure = self._make_closure()
            return
        self.plan = marching.plan_mesh(k0.shape[0], self._tris, keys=(k0, k1),
                                       anchor_vertex=self._anchor)
        # the two keys' intrinsic sets are independent: side by side on two threads
        self.codes = marching.share_polar_codes(*parallel.map_tasks(
            lambda key: marching.encode(self.plan, key), (k0, k1), size=k0.shape[0]))
        self._interpolator = marching.Interpolator(*self.codes)

    def _make_closure(self):
        kwargs = {} if self.closure_tol is None else {"tol": float(self.closure_tol)}
        return MeshClosure(*self._keys, self._tris, **kwargs)

    @property
    def last_report(self):
        """The closure's solver figures of the latest in-between (iterations, residuals, the
        repaired region; ``key_report`` at a key); empty without closure."""
        if self._closure is None:
            return {}
        return dict(self._key_report if self._key_report is not None
                    else self._closure.last_report)

    def _weld(self, weld):
        """The solve's mesh: coincident vertices merged (``weld``), their offsets kept."""
        n = self.n_vertices
        uniq, inv, tris = weld_groups((self.v0, self.v1), self.tris, self.anchor_index, weld)
        self.welded = uniq.size < n
        self._expand = inv  # vertex -> its group's row in the solve
        self._keys = (self.v0[uniq], self.v1[uniq]) if self.welded else (self.v0, self.v1)
        self._tris = tris
        self._anchor = int(inv[self.anchor_index])
        self._offsets = (self.v0 - self._keys[0][inv], self.v1 - self._keys[1][inv]) \
            if self.welded else None

    @property
    def n_vertices(self):
        """Vertices of the solve's mesh: the original ones, then the n-gons' centres."""
        return self.v0.shape[0]

    def _solve_shape(self, f):
        if self._closure is not None:
            key = key_of_blend(f)
            self._key_report = None if key is None else key_report(f, key)
            if key is not None:
                # the closure's solve there is the key itself (its warm start is exact,
                # so its PCG stops at once; tests/core/test_mesh_keys_exact.py compares them):
                # in another placement, which the anchor modes below do not depend on
                return self._keys[key]
            return self._closure.solve(float(f))
        code = self._interpolator.at(float(f))
        return marching.decode(self.plan, code, self._workspace)

    def shape_at(self, f):
        """The in-between at blend value ``f`` (a float, already f(t)) before placement:
        the closure's solve, or plain marching without closure. (n, 3); welded vertices
        share a position."""
        shape = self._solve_shape(f)
        shape = shape[self._expand] if self.welded else shape
        return shape[:self.n_original] * self._unit

    def at(self, t: Times) -> Shapes:
        """In-betweens at time(s) t in [0, 1]: (n, 3) for a scalar, (len(t), n, 3) for an array."""
        out = self._at(t)
        return out * self._unit if self._unit != 1.0 else out

    def _at(self, t):
        scalar = np.ndim(t) == 0
        if np.ndim(t) > 1:
            raise MorphError(f"t must be a number or a 1-D array of times, got shape {np.shape(t)}")
        fs = np.atleast_1d(np.asarray(self.f(t), dtype=np.float64)).reshape(-1)
        if self.method == "linear" or fs.size == 0:
            v0, v1 = self.v0[:self.n_original], self.v1[:self.n_original]
            out = (1.0 - fs)[:, None, None] * v0 + fs[:, None, None] * v1
            return out[0] if scalar else out
        shapes = np.stack([self._solve_shape(f) for f in fs])  # loop over times
        k0, k1 = self._key_anchors
        mode, line_reference = self.anchor_mode, None
        if not (mode == "interpolate" and self._closure is not None):
            # an anchor triangle without a frame in a key: placed by the rigid fit
            mode, k0, k1, line_reference = anc.frameless_fallback(mode, k0, k1,
                                                                  self._anchor_qualities)
        if mode == "interpolate" and self._closure is not None:
            # the whole shape's orientation, not one triangle's: a local defect cannot turn it
            rot = whole_shape_turns(shapes, k0[2], k1[2], fs)
            point = shapes[:, self.anchor_tri[0]]
            to_point, _ = anc.anchor_targets("interpolate", k0[0], k0[1], k1[0], k1[1], fs)
            out = frames.rotate_points(shapes - point[:, None, :], rot) + to_point[:, None, :]
        elif mode == "fit":
            out = anc.fit_to_linear_blend(shapes, k0[2], k1[2], fs, line_reference)
        else:
            # anchor.place's motion
            point, frame = anchor_frame(shapes, self.anchor_tri)
            to_point, to_frame = anc.anchor_targets(mode, k0[0], k0[1], k1[0], k1[1], fs)
            rot = to_frame @ np.swapaxes(frame, -1, -2)
            out = frames.rotate_points(shapes - point[:, None, :], rot) + to_point[:, None, :]
        if self.welded:  # back to every vertex, each with its own (tiny) key offset
            off0, off1 = self._offsets
            out = out[:, self._expand] + ((1.0 - fs)[:, None, None] * off0
                                          + fs[:, None, None] * off1)
        out = out[:, :self.n_original]  # the n-gons' centres served the solve only
        return out[0] if scalar else out


def key_of_blend(f):
    """0 or 1 when the blend value f is exactly that key's (its code is then the key's own,
    and the closure's solve gives the key: its warm start, each triangle's polar rotation
    and the straight line at f, is the key, with zero residual), else None."""
    f = float(f)
    return 0 if f == 0.0 else 1 if f == 1.0 else None


def key_report(f, key):
    """The ``last_report`` of an in-between that is key ``key`` itself: no iteration, no
    residual, nothing repaired (what the closure's solve reports there)."""
    exact = {"iterations": 0, "converged": True, "initial_residual": 0.0, "residual": 0.0}
    return {"f": float(f), "key": int(key), "repaired_triangles": 0, "unfolded_vertices": 0,
            "frames": dict(exact), "positions": dict(exact)}


def whole_shape_turns(shapes, key0, key1, fs):
    """Per shape (m, n, 3) at blend value fs (m,), the rotation (m, 3, 3) that turns it
    between the keys' orientations: the slerp of the least-squares rigid fits of the shape
    onto key 0 and onto key 1. No single triangle decides it; at f = 0 and 1 it is the fit
    onto that key (exact for a congruent shape, even when the other key is flat)."""
    to0 = frames.rigid_fit(shapes, np.broadcast_to(key0, shapes.shape))[0]
    to1 = frames.rigid_fit(shapes, np.broadcast_to(key1, shapes.shape))[0]
    # a fit free to turn about an axis (a key that is one line): the other key's decides;
    # both free (both keys lines), the second turns nearest the first as settled, so that
    # the turn between them is the smallest taking one key's line onto the other's
    to0 = anc.settle_free_fits(to0, shapes, key0, to1)
    to1 = anc.settle_free_fits(to1, shapes, key1, to0)
    return frames.matrix_from_quat(frames.quat_slerp(frames.quat_from_matrix(to0),
                                                     frames.quat_from_matrix(to1), fs))


def blend_mesh(v0: Points, v1: Points, faces: Faces, t: Times, *, method: str = "msi",
               closure: bool = True, blend: BlendSpec = "linear", anchor: str = "interpolate",
               anchor_index: int = 0, faces1: Faces | None = None,
               weld: bool | float | None = None, closure_tol: float | None = None) -> Shapes:
    """In-between(s) of two keys of a mesh: ``MeshBlender(...).at(t)``.

    See :class:`MeshBlender` for the parameters; t is a scalar (-> (n, 3)) or an array of
    times (-> (len(t), n, 3)).
    """
    return MeshBlender(v0, v1, faces, method=method, closure=closure, blend=blend,
                       anchor=anchor, anchor_index=anchor_index, faces1=faces1, weld=weld,
                       closure_tol=closure_tol).at(t)
