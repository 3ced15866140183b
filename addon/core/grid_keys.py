"""Quad grids and Bezier triangle nets through K >= 2 keys: the engines behind
``blend_grid`` and ``blend_bezier_net`` (their two-key front doors, at the end).

``interpolation="linear"``: each segment is the two-key blend of its keys, prepared once
per segment: the lattice algorithm of 19.4 / 19.5.1 (``grid.LatticeBlender``), or for a grid
with a closed direction (cyclic, or with closure a duplicated seam or a pole line in every
key) the welded quad mesh (``mesh.MeshBlender``). "smooth" and "bspline": the grid (net) is
blended as its quad (triangle) mesh by ``mesh_keys.MeshKeysBlender``: every key encoded
once into side lengths and dihedrals, the codes combined for time t, the combination closed
over every edge. Seams and poles are welded as ``blend_grid`` welds them with closure
(``seams="auto"`` or ``"weld"``: nodes that coincide in every key are blended as one;
``"open"`` keeps them apart). An open grid or net is then placed as its "linear" segments
place it (``_LatticePlacement``: by the anchor triangle's frame, not by the whole shape's
turn that ``MeshKeysBlender`` uses), so switching the interpolation changes how the shape
moves between the keys, not where it stands.

Naming as for the other K-key front doors: ``closed`` is the shape's own closedness (here
the grid directions (along i, along j), ``blend_grid``'s ``cyclic``), ``cyclic`` the key
sequence's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import anchor as anc
from . import frames as fr
from . import keyframes as kf
from .arguments import cyclic_pair
from .blend_functions import check_unit_times
from .errors import MorphError
from .grid import (
    SEAM_MODES,
    LatticeBlender,
    check_key_pair,
    duplicated_seams,
    grid_plan,
    grid_quads,
    grid_triangles,
    has_pole_line,
    net_plan,
    net_triangles,
)
from .mesh import MeshBlender, anchor_frame, anchor_triangle
from .mesh_keys import MeshKeysBlender
from .types import BlendSpec, Points, Shapes, Times

__all__ = ["GridKeysBlender", "BezierNetKeysBlender", "blend_grid_keys", "blend_bezier_net_keys",
           "blend_grid", "blend_bezier_net"]


class _LatticeKeys:
    """What grids and nets share: the key timeline and, per segment of a "linear" sequence,
    the two-key engine of its keys (built when first asked for); otherwise (and for "source"
    / "target" anchors through more than two keys, which mean the first and the last key)
    the mesh through all keys (``MeshKeysBlender``)."""

    def _setup(self, arrays, times, interpolation, cyclic, options, mesh_faces, mesh_weld,
               pair_engine, lattice_tris=None):
        self.timeline = kf.KeyTimeline(len(arrays), times, interpolation, cyclic,
                                       options.get("blend", "linear"))
        mode = anc.check_anchor_mode(options.get("anchor", "interpolate"))
        end_anchor = mode in ("source", "target")
        self.keys = [a.reshape(-1, 3) for a in arrays]
        self._pair_engine, self._pairs, self.mesh = pair_engine, {}, None
        self._report = {}
        self._placement = None
        if self.timeline.interpolation == "linear" and not (len(arrays) > 2 and end_anchor):
            self._pair(0)  # the options are checked now, not at the first frame
            return
        self.mesh = MeshKeysBlender(self.keys, mesh_faces, times=times,
                                    interpolation=interpolation, cyclic=cyclic,
                                    weld=mesh_weld, **options)
        if lattice_tris is not None and options.get("method", "msi") == "msi":
            self._placement = _LatticePlacement(self.keys, lattice_tris, mode,
                                                self.mesh.anchor_index, self.timeline)

    def _pair(self, seg):
        seg = int(seg)
        if seg not in self._pairs:
            k = len(self.keys)
            self._pairs[seg] = self._pair_engine(self.keys[seg], self.keys[(seg + 1) % k])
        return self._pairs[seg]

    @property
    def report(self):
        return self.mesh.report if self.mesh is not None else self._report

    def _at_flat(self, t):
        """In-betweens (T, N, 3) (or (N, 3) for a number t)."""
        if self.mesh is not None:
            out = np.asarray(self.mesh.at(t))
            if self._placement is None:
                return out
            times, scalar = kf.as_times_array(t)
            out = self._placement.place(out.reshape((len(times),) + out.shape[-2:]), times)
            return out[0] if scalar else out
        times, scalar = kf.as_times_array(t)
        _, _, seg, _, f = self.timeline.weights(times)
        out = np.empty((len(times),) + self.keys[0].shape)
        for s in np.unique(seg):  # loop over segments
            sel = seg == s
            pair = self._pair(s)
            out[sel] = pair.at_f(f[sel])
            self._report = pair.report
        return out[0] if scalar else out


class _LatticePlacement:
    """Where an open lattice's in-betweens through all keys go: by the rule of its "linear"
    segments (``grid.LatticeBlender``), so that switching the interpolation changes the
    motion between the keys, not where the shape stands.

    The anchor frame is that of the anchor triangle (``mesh.anchor_triangle``: the first
    triangle of ``anchor_index`` with a frame in every key; P_00, P_01, P_10 by default).
    "interpolate": the anchor node on the weighted combination of the keys' anchor nodes,
    the frame by ``keyframes.blend_rotations`` of the keys' anchor frames (the slerp of a
    segment's keys for linear weights, C1 for "smooth"); "source" / "target": the first /
    the last key's anchor; "fit": the rigid fit onto the weighted combination of the keys
    (the straight line for linear weights). An anchor triangle without a frame in some key
    places by the fit, as the lattice does (``anchor.frameless_fallback``).
    """

    def __init__(self, keys, tris, mode, anchor_index, timeline):
        self.keys, self.timeline = np.stack(keys), timeline
        self.tri = anchor_triangle(tris, anchor_index, keys)
        frameless = min(anc.anchor_quality(k, self.tri) for k in keys) <= anc.ANCHOR_FRAMELESS
        self.mode = "fit" if frameless else mode
        # "source" / "target" without a frame: the fit onto that key alone
        self.fit_key = {"source": 0, "target": len(keys) - 1}.get(mode) if frameless else None
        points, frames = anchor_frame(self.keys, self.tri)
        self.points, self.frames = points, frames
        self.quats = fr.quat_from_matrix(frames)

    def place(self, shapes, times):
        """The in-betweens ``shapes`` (T, N, 3) in any placement, placed at ``times``."""
        W, _, seg, u, _ = self.timeline.weights(times)
        if self.mode == "fit":
            blend = np.einsum("tk,kni->tni", W, self.keys)
            if self.fit_key is None:
                rot, shift = fr.rigid_fit(shapes, blend)
            else:
                # onto that key at every time; a key that is one line leaves the fit free to
                # turn about the line: the turn nearest the fit onto the keys' blend
                key = np.broadcast_to(self.keys[self.fit_key], shapes.shape)
                rot = anc.settle_free_fits(fr.rigid_fit(shapes, key)[0], shapes, key,
                                           fr.rigid_fit(shapes, blend)[0])
                shift = key.mean(axis=1) - np.einsum("tij,tj->ti", rot, shapes.mean(axis=1))
            return np.einsum("tij,tnj->tni", rot, shapes) + shift[:, None, :]
        T = len(times)
        if self.mode == "interpolate":
            to_point = W @ self.points
            to_frame = fr.matrix_from_quat(kf.blend_rotations(
                self.quats, W, seg, u, self.timeline.count, self.timeline.cyclic))
        else:
            k = 0 if self.mode == "source" else -1
            to_point = np.broadcast_to(self.points[k], (T, 3))
            to_frame = np.broadcast_to(self.frames[k], (T, 3, 3))
        point, frame = anchor_frame(shapes, self.tri)
        return anc.move_rigidly(shapes, point, frame, to_point, to_frame)


class _MeshPair:
    """Two keys of a closed or welded grid as its quad mesh (``mesh.MeshBlender``), asked
    for blend values (the key timeline applies the blend function)."""

    def __init__(self, blender):
        self.blender = blender

    @property
    def report(self):
        return dict(getattr(self.blender, "last_report", None) or {})

    def at_f(self, fs):
        return np.asarray(self.blender.at(np.asarray(fs, dtype=np.float64)))


class SegmentedMeshKeys(_LatticeKeys):
    """A mesh through K >= 2 keys whose "linear" segments are two-key blends of
    ``mesh.MeshBlender`` (so two keys give ``mesh.blend_mesh``, ``closure=False`` included);
    "smooth" and "bspline" as ``MeshKeysBlender``. ``.at(t)``: (n, 3) or (len(t), n, 3).
    (A cyclic NURBS surface's control net: ``spline_keys``.)"""

    def __init__(self, keys, faces, *, times=None, interpolation="smooth", cyclic=False,
                 weld=None, **options):
        arrays = kf.check_keys_sequence(keys, "keys")
        pair_options = {k: v for k, v in options.items() if k != "blend"}

        def pair_engine(a, b):
            return _MeshPair(MeshBlender(a, b, faces, weld=weld, **pair_options))
        self._setup(arrays, times, interpolation, cyclic, options, faces, weld, pair_engine)

    def at(self, t):
        return self._at_flat(t)


class GridKeysBlender(_LatticeKeys):
    """A quad grid through K >= 2 keys; ``.at(t)`` per frame, ``.report``.

    Parameters
    ----------
    keys : sequence of K (m + 1, n + 1, 3) arrays (m, n >= 1), or a (K, m + 1, n + 1, 3) array.
    times, interpolation, cyclic : the key sequence (``keyframes.KeyTimeline``).
    closed : (bool, bool), grid directions stored cyclically (``blend_grid``'s ``cyclic``).
    seams : "auto", "weld" or "open" (``blend_grid``).
    options : ``method``, ``closure``, ``blend``, ``anchor``, ``anchor_index`` (flat node
        index i * (n + 1) + j), ``closure_tol`` (``MeshKeysBlender``).

    ``interpolation="linear"``: each segment is the two-key blend of its keys, by algorithm
    19.4.1 on the lattice (``grid.LatticeBlender``: marching along anti-diagonals, the mesh
    closure on the triangulated cells, placed by the anchor triangle's frame), or, where a
    direction is closed (``closed``, or with closure / ``seams="weld"`` a duplicated seam or
    a pole line in every key), as the welded quad mesh (``mesh.MeshBlender``); two keys
    give ``blend_grid``, which is this. "smooth" and "bspline" blend the grid as its mesh
    through all keys (``MeshKeysBlender``, with closure); an open grid placed by the anchor
    triangle as the lattice places it (two keys: "smooth" gives the "linear" in-betweens).

    ``.at(t)``: (m + 1, n + 1, 3) for a number, (len(t), m + 1, n + 1, 3) for an array.
    Raises MorphError naming the argument (keys of different shapes, bad times, ...).
    """

    def __init__(self, keys, *, times=None, interpolation="smooth", cyclic=False,
                 closed=(False, False), seams="auto", **options):
        arrays = kf.check_keys_sequence(keys, "keys")
        shape = arrays[0].shape
        if len(shape) != 3 or shape[2] != 3:
            raise MorphError(f"keys: grids must have shape (m + 1, n + 1, 3), got {shape}")
        if seams not in SEAM_MODES:
            raise MorphError(f"seams must be one of {', '.join(SEAM_MODES)}, got {seams!r}")
        closed = cyclic_pair(closed, "closed")
        m, n = shape[0] - 1, shape[1] - 1
        plan = grid_plan(m, n)  # the size checks first
        self.grid_shape = shape
        closure = options.get("closure", True)
        method = options.get("method", "msi")
        # seams and poles go to the welded mesh only with closure: plain marching on a
        # closed surface or from a pole's hub is worse than the lattice (``blend_grid``)
        weld = seams == "weld" or (seams == "auto" and bool(closure))
        pairs = list(zip(arrays, arrays[1:]))
        seam = tuple(all(duplicated_seams(a, b)[axis] for a, b in pairs) for axis in (0, 1)) \
            if weld else (False, False)
        pole = weld and all(has_pole_line(a, b) for a, b in pairs)
        pair_options = {k: v for k, v in options.items() if k != "blend"}
        if method == "msi" and (any(closed) or any(seam) or pole):
            quads = grid_quads(m, n, closed)

            def pair_engine(a, b):
                return _MeshPair(MeshBlender(a, b, quads, weld=True, **pair_options))
            lattice = None
        else:
            tris = lattice = grid_triangles(m, n)

            def pair_engine(a, b):
                return LatticeBlender(a, b, plan, tris, **pair_options)
        mesh_weld = None if seams != "open" else False
        if seams == "weld":
            mesh_weld = True
        # for the mesh through all keys an open grid is cut into the triangles of 19.4's
        # lattice, a closed one into the welded quad mesh's
        faces = grid_quads(m, n, closed) if any(closed) else grid_triangles(m, n)
        self._setup(arrays, times, interpolation, cyclic, options, faces, mesh_weld,
                    pair_engine, lattice)

    def at(self, t):
        out = self._at_flat(t)
        return out.reshape(out.shape[:-2] + self.grid_shape)


class BezierNetKeysBlender(_LatticeKeys):
    """A Bezier triangle net of ``degree`` through K >= 2 keys; ``.at(t)``, ``.report``.

    ``keys``: K arrays ((degree + 1)(degree + 2) / 2, 3) in ``grid.net_index`` order.
    ``interpolation="linear"``: each segment by the lattice algorithm of 19.5.1
    (``grid.LatticeBlender``; two keys give ``blend_bezier_net``, which is this); "smooth"
    and "bspline": the net's triangle mesh through all keys (``MeshKeysBlender``; options
    as there). ``.at(t)``: (N, 3) for a number t, (len(t), N, 3) for an array.
    """

    def __init__(self, keys, degree, *, times=None, interpolation="smooth", cyclic=False,
                 **options):
        if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
            raise MorphError(f"degree must be an integer >= 1, got {degree!r}")
        arrays = kf.check_keys_sequence(keys, "keys")
        count = (degree + 1) * (degree + 2) // 2
        if arrays[0].shape != (count, 3):
            raise MorphError(f"keys: a net of degree {degree} has {count} points (shape "
                             f"({count}, 3)), got {arrays[0].shape}")
        plan = net_plan(int(degree))
        tris = net_triangles(int(degree))
        pair_options = {k: v for k, v in options.items() if k != "blend"}

        def pair_engine(a, b):
            return LatticeBlender(a, b, plan, tris, **pair_options)
        self._setup(arrays, times, interpolation, cyclic, options, tris, None, pair_engine,
                    tris)

    def at(self, t):
        return self._at_flat(t)


def blend_grid_keys(keys: Sequence[Points], t: Times, *, times: Points | None = None,
                    interpolation: str = "smooth", cyclic: bool = False,
                    closed: tuple[bool, bool] = (False, False), seams: str = "auto",
                    **options) -> Shapes:
    """A quad grid through K >= 2 keys at time(s) t: ``GridKeysBlender(keys, ...).at(t)``."""
    return GridKeysBlender(keys, times=times, interpolation=interpolation, cyclic=cyclic,
                           closed=closed, seams=seams, **options).at(t)


def blend_bezier_net_keys(keys: Sequence[Points], degree: int, t: Times, *,
                          times: Points | None = None, interpolation: str = "smooth",
                          cyclic: bool = False, **options) -> Shapes:
    """A Bezier triangle net of ``degree`` through K >= 2 keys at time(s) t:
    ``BezierNetKeysBlender(keys, degree, ...).at(t)``."""
    return BezierNetKeysBlender(keys, degree, times=times, interpolation=interpolation,
                                cyclic=cyclic, **options).at(t)


# --- the two-key front doors ---------------------------------------------------------


def blend_grid(g0: Points, g1: Points, t: Times, *, method: str = "msi", closure: bool = True,
               blend: BlendSpec = "linear", anchor: str = "interpolate", anchor_index: int = 0,
               cyclic: tuple[bool, bool] = (False, False), seams: str = "auto") -> Shapes:
    """In-between(s) of two quad grids (19.4): the two-key front door of
    ``GridKeysBlender`` (``interpolation="linear"``, ``closed`` = ``cyclic``).

    Parameters
    ----------
    g0, g1 : (m + 1, n + 1, 3) arrays, m, n >= 1
    t : scalar or array of times in [0, 1]
    method, closure, blend, anchor : as for ``mesh.blend_mesh`` (closure runs the mesh
        closure on the grid's triangulated cells).
    anchor_index : int
        Flat node index i * (n + 1) + j; the default 0 is P_00 with the chapter's anchor
        frame (P_00, P_01, P_10).
    cyclic : (bool, bool)
        Directions (along i, along j) stored cyclically: line m is followed by line 0 (no
        duplicate line), so the cells joining them are blended too.
    seams : "auto", "weld" or "open"
        "weld", or "auto" with closure: a direction whose first and last lines coincide in both keys
        (:func:`duplicated_seams`, a surface of revolution sampled with its seam repeated)
        is closed: the two lines are blended as one and coincide in every in-between (up to
        the keys' own gap there, blended), and a line that is one point in both keys
        (:func:`has_pole_line`) stays one point. "open", or "auto" without closure: the
        chapter's grid as printed: seams are two boundary lines and may crack, pole nodes may spread
        apart. (Plain marching on the welded surface tears worse where its fronts meet
        than the printed grid cracks: cylinder to cone edge RMS 0.15 against 0.014.)

    Closed directions (cyclic, or seams with closure) have no anti-diagonal order, so such
    grids are blended as the welded quad mesh (``mesh.MeshBlender``, coincident nodes as
    one); otherwise by algorithm 19.4.1.

    Returns
    -------
    (m + 1, n + 1, 3) for a scalar t, (len(t), m + 1, n + 1, 3) for an array.
    """
    g0, g1 = check_key_pair(g0, g1, "blend_grid")
    if g0.ndim != 3 or g0.shape[2] != 3:
        raise MorphError(f"blend_grid: grids must have shape (m + 1, n + 1, 3), got {g0.shape}")
    if seams not in SEAM_MODES:
        raise MorphError(f"blend_grid: seams must be one of {', '.join(SEAM_MODES)}, got {seams!r}")
    cyclic = cyclic_pair(cyclic, "blend_grid")
    times, scalar = check_unit_times(t, "blend_grid")
    out = GridKeysBlender([g0, g1], interpolation="linear", closed=cyclic, seams=seams,
                          method=method, closure=closure, blend=blend, anchor=anchor,
                          anchor_index=anchor_index).at(times)
    return out[0] if scalar else out


def blend_bezier_net(p0: Points, p1: Points, degree: int, t: Times, *, method: str = "msi",
                     closure: bool = True, blend: BlendSpec = "linear",
                     anchor: str = "interpolate", anchor_index: int = 0) -> Shapes:
    """In-between(s) of two Bezier triangle nets of degree n (19.5.1): the two-key front
    door of ``BezierNetKeysBlender`` (``interpolation="linear"``).

    Parameters
    ----------
    p0, p1 : ((n + 1)(n + 2) / 2, 3) arrays of P_{i,j,k}, lexicographic in (i, j) with
        k = n - i - j (see the module docstring and :func:`net_index`).
    degree : int >= 1
    t, method, closure, blend, anchor : as for :func:`blend_grid`.
    anchor_index : int
        Flat index; the default 0 is P_{0,0,n} with the frame (P_{0,0,n}, P_{0,1,n-1},
        P_{1,0,n-1}).

    Returns
    -------
    (N, 3) for a scalar t, (len(t), N, 3) for an array, in the same point order.
    """
    p0, p1 = check_key_pair(p0, p1, "blend_bezier_net")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)):
        raise MorphError(f"blend_bezier_net: degree must be an integer, got {degree!r}")
    count = (degree + 1) * (degree + 2) // 2
    if p0.ndim != 2 or p0.shape != (count, 3):
        raise MorphError(
            f"blend_bezier_net: a net of degree {degree} has {count} points (shape ({count}, 3)), "
            f"got {p0.shape}"
        )
    times, scalar = check_unit_times(t, "blend_bezier_net")
    out = BezierNetKeysBlender([p0, p1], int(degree), interpolation="linear", method=method,
                               closure=closure, blend=blend, anchor=anchor,
                               anchor_index=anchor_index).at(times)
    return out[0] if scalar else out
