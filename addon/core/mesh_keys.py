"""Meshes through K >= 2 keys: :func:`blend_mesh_keys` and :class:`MeshKeysBlender`.

The mesh closure (``mesh_closure.MeshClosure``) rebuilds an in-between from two intrinsic
variables: each triangle's three side lengths and each interior edge's signed dihedral
angle. Here every key is encoded once into those variables, the dihedrals unwrapped along
the key sequence (each within pi of the previous key's: the shorter arc between consecutive
keys), and the codes are combined with the weights of ``keyframes.KeyTimeline`` (side
lengths kept positive where smooth weights overshoot: ``keyframes.positive_lengths``). The
combined code is closed by the ``MeshClosure`` of the segment's two keys, which supplies
what only a pair of keys has: the warm start and gauge (each triangle's polar rotation
between them), the straight line and the repair's reference, at the segment's local blend
value f. With ``interpolation="linear"`` the closure's own two-key blend is used, so two
keys give ``mesh.blend_mesh`` exactly.

Placement with ``anchor="interpolate"`` turns the whole shape, as ``mesh.MeshBlender``
does, but by ``keyframes.blend_rotations`` of its least-squares rigid fits onto the keys
(the slerp of the segment's two fits for "linear", a C1 spline otherwise); the anchor
vertex goes to the weighted combination of its key positions. "source" and "target" keep
the first and the last key's anchor frame; "fit" fits the in-between onto the weighted
combination of the keys' positions.

``method="linear"`` combines the vertex positions with the same weights: straight lines
between keys, or per-vertex Catmull-Rom / B-splines, what DCC tools do (for comparison:
limbs shrink between the keys).

Memory: a segment's closure is built when a time in it is asked for; the ``closure_cache``
latest ones are kept (a bake in time order builds each once). A new segment's closure is the
latest one re-keyed (``MeshClosure.rekeyed``): what depends on the topology only is shared,
and so are a frame and a position multigrid built with the blender from all keys
(``MeshClosure.shared_preconditioners(keys)``: edge weights of the keys' mean side lengths,
pair weights the geometric mean of each key's; kept for the blender's life), so no segment
is favoured. They precondition every segment's solves, which then need no multigrid build
of their own; a segment whose weights stray far from them (``shared_multigrids.
OWN_MULTIGRID_SPREAD``: a strongly bent limb's) builds one of its own matrix on their
aggregates instead (``shared_multigrids.stray_multigrid``), as its PCG would otherwise need many
times the iterations. The preconditioner only changes the rounding of a
converged solve, and which one a segment takes depends on its keys and all keys alone, so a
frame comes out the same whichever segments were solved before it. What a closure measures
on one key alone (``mesh_measures.measure_key``: with its dihedral angles, measured with
the code) is kept for the latest keys, so a key that ends one segment and starts the next is
measured once; so is what a segment's quality meter measures on it (``QualityMeter(like=)``).
At a key's own time the in-between is that key (its code is the key's), without a solve.
"""

from __future__ import annotations

import numbers
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from . import anchor as anc
from . import frames as fr
from . import keyframes as kf
from . import marching
from .errors import MorphError
from .mesh import METHODS, anchor_frame, anchor_triangle, key_report, whole_shape_turns
from .mesh_closure import MeshClosure
from .mesh_measures import measure_key, side_lengths, triangle_frames
from .quality import QualityMeter
from .tolerances import tol
from .topology import check_has_faces, face_centres, triangulate_with_centres, weld_groups
from .types import Faces, Points, Shapes, Times

__all__ = ["MeshKeysBlender", "blend_mesh_keys"]


class MeshKeysBlender:
    """A mesh through K >= 2 keys: encodes every key once, then ``.at(t)`` per frame.

    Parameters
    ----------
    keys : sequence of K (n, 3) arrays (one vertex order), or a (K, n, 3) array.
    faces : faces in any spelling of ``topology.as_faces``.
    times : (K,) increasing key times in [0, 1]; evenly spaced when None.
    interpolation : "linear", "smooth" (default) or "bspline" (``keyframes``).
    cyclic : bool, the last key runs back into the first.
    method : "msi" (closure; default) or "linear" (per-vertex, for comparison).
    closure : must be True for "msi" (plain marching has no K-key form).
    blend, anchor, anchor_index, weld, closure_tol : as in ``mesh.MeshBlender``; "source"
        and "target" mean the first and the last key.
    closure_cache : how many segments' closures to keep (default 1: a closure holds several
        kB per vertex, and a bake in time order needs each segment's once).

    ``.at(t)``: (n, 3) for a number, (len(t), n, 3) for a 1-D array. ``.report``: per time
    of the latest ``.at`` (``times``, a list) the segment, u, f, the closure's solver figures
    and the quality figures of the result (``quality.QualityMeter.against_line`` between the
    segment's two keys at f: edge RMS and worst edge against the keys' blended lengths,
    folds, and the straight line's figures beside them), measured when first read.

    Raises
    ------
    MorphError
        Fewer than 2 keys, keys of different shapes, times not increasing, an unknown
        interpolation, method or anchor, closure=False with "msi", and what ``MeshBlender``
        rejects.
    """

    def __init__(self, keys, faces, *, times=None, interpolation="smooth", cyclic=False,
                 method="msi", closure=True, blend="linear", anchor="interpolate",
                 anchor_index=0, weld=None, closure_tol=None, closure_cache=1):
        arrays = kf.check_keys_sequence(keys, "keys")
        if arrays[0].ndim != 2 or arrays[0].shape[1] != 3:
            raise MorphError(f"keys: each key must have shape (n, 3), got {arrays[0].shape}")
        self.timeline = kf.KeyTimeline(len(arrays), times, interpolation, cyclic, blend)
        if method not in METHODS:
            raise MorphError(f"method: unknown value {method!r}; use one of {', '.join(METHODS)}")
        if not isinstance(closure, (bool, np.bool_)):
            raise MorphError(f"closure must be True or False, got {closure!r}")
        if method == "msi" and not closure:
            raise MorphError("closure=False (plain marching) is only available for two keys "
                             "(mesh.MeshBlender); K keys are blended with closure")
        if closure_tol is not None and not (isinstance(closure_tol, numbers.Real)
                                            and np.isfinite(closure_tol) and closure_tol > 0):
            raise MorphError(f"closure_tol must be a positive number, got {closure_tol!r}")
        if not (weld is None or isinstance(weld, (bool, np.bool_, numbers.Real))):
            raise MorphError(f"weld must be None, True, False or a tolerance, got {weld!r}")
        self.method, self.closure_tol = method, closure_tol
        self.anchor_mode = anc.check_anchor_mode(anchor)
        self._unit = fr.power_of_two_unit(*arrays)
        if self._unit != 1.0:
            arrays = [a / self._unit for a in arrays]
        n = arrays[0].shape[0]
        if isinstance(anchor_index, bool) or not isinstance(anchor_index, (int, np.integer)):
            raise MorphError(f"anchor_index must be an integer, got {anchor_index!r}")
        if not 0 <= int(anchor_index) < n:
            raise MorphError(f"anchor_index {anchor_index} is out of range 0..{n - 1}")
        self.anchor_index = int(anchor_index)
        self.n_original = n
        self.tris, centre_faces = triangulate_with_centres(faces, n)
        if method == "msi":
            check_has_faces(self.tris)
        if centre_faces.size:
            arrays = [np.concatenate([v, face_centres(v, faces, centre_faces)]) for v in arrays]
        self.keys = arrays
        self.faces = faces
        self._report, self._last = {}, None
        self._meter = None  # the latest segment's quality meter (``report``)
        if method == "linear":
            self._stack = np.stack([a[:n] for a in arrays])
            return
        self._weld(True if weld is None else weld)
        self.anchor_tri = anchor_triangle(self._tris, self._anchor, self._keys)
        self._key_anchors = [tuple(anchor_frame(v, self.anchor_tri)) + (v,) for v in self._keys]
        self._closures = OrderedDict()
        self._cache_size = max(1, int(closure_cache))
        # what a closure measures on one key alone, for the latest keys: a segment's first
        # key is the previous segment's last, measured once for both
        self._measures = OrderedDict()
        self._key_dihedrals = None  # each key's, once measured (below)
        kwargs = {} if self.closure_tol is None else {"tol": float(self.closure_tol)}
        template = MeshClosure(self._keys[0], self._keys[1], self._tris, **kwargs,
                               key_measures=(self._measure(0), self._measure(1)))
        # multigrids of weights from all keys, shared by every segment's closure (one whose
        # keys stray far from them builds one of its own matrix): no segment is favoured, and
        # a frame does not depend on which segments were solved before it
        self._preconditioners = (template.shared_preconditioners(self._keys) if self.count > 2
                                 else template.shared_preconditioners())
        # the code of every key: side lengths per triangle, dihedral angle per adjacent pair
        self._lengths = np.stack([side_lengths(v, self._tris).reshape(-1) for v in self._keys])
        # combined side lengths are kept above zero below this knee: a fraction of the
        # shortest length of each side in the keys where its triangle has a shape (a
        # degenerate triangle's zero side is taken from its segment's keys by the closure)
        defined = defined_triangles(self._keys, self._tris)
        shortest = np.where(np.repeat(defined, 3, axis=1), self._lengths, np.inf).min(axis=0)
        self._length_knee = kf.LENGTH_KNEE * np.where(np.isfinite(shortest), shortest, 0.0)
        # in each key's triangle frames (measured once for all its pairs: a third of the
        # frames per pair, the same angles to the bit), those of the keys measured already
        # taken from their measures
        dihedrals = np.stack([template.dihedrals(v, self._measures[k].frames
                                                 if k in self._measures
                                                 else triangle_frames(v, self._tris))
                              for k, v in enumerate(self._keys)])
        # each key's own (not unwrapped): a segment's closure takes them instead of measuring
        # its keys' hinges again
        self._key_dihedrals = dihedrals
        for key, measures in self._measures.items():
            self._measures[key] = measures._replace(dihedrals=dihedrals[key])
        self._closures[0] = (template.rekeyed(self._keys[0], self._keys[1],
                                              preconditioners=self._preconditioners,
                                              key_measures=(self._measure(0), self._measure(1)))
                             if self.count > 2 else template)
        # the code combines each angle a key does not define from the nearest key that does
        # (the segments' closures keep the keys' own angles above: they slerp such pairs)
        dihedrals = dihedrals_where_defined(dihedrals, self._keys, self._tris, template.pairs,
                                            self.timeline, defined)
        del template
        # a hinge folded flat (+-180 degrees) has its sign by rounding, which a rigid motion
        # of the keys changes: taken as +180 degrees, and keys half a turn apart unwrapped by
        # the marching code's tie rule, as a segment's closure takes its two keys' angles
        dihedrals = np.where(dihedrals < marching.HALF_TURN_TIE - np.pi,
                             dihedrals + 2.0 * np.pi, dihedrals)
        self._dihedrals, self._dihedral_period = kf.unwrap_sequence(
            dihedrals, self.timeline.cyclic, half_turns=True)
        self._anchor_points = np.stack([a[0] for a in self._key_anchors])
        self._anchor_qualities = [anc.anchor_quality(v, self.anchor_tri) for v in self._keys]
        self._key_stack = np.stack(self._keys)

    @property
    def count(self):
        return len(self.keys)

    def _weld(self, weld):
        """The solve's mesh: vertices coinciding in every key merged, their offsets kept
        (``mesh.MeshBlender._weld`` over all keys)."""
        n = self.keys[0].shape[0]
        uniq, inv, tris = weld_groups(self.keys, self.tris, self.anchor_index, weld)
        self.welded = uniq.size < n
        self._expand = inv
        self._keys = [k[uniq] for k in self.keys] if self.welded else list(self.keys)
        self._tris = tris
        self._anchor = int(inv[self.anchor_index])
        self._offsets = (np.stack([k - w[inv] for k, w in zip(self.keys, self._keys)])
                         if self.welded else None)

    def _segment_keys(self, seg):
        return int(seg), int((seg + 1) % self.count)

    def _measure(self, key):
        """``mesh_measures.measure_key`` of key ``key``, kept for the keys of the latest
        segments (those of the cached closures and the next one's)."""
        if key in self._measures:
            self._measures.move_to_end(key)
            return self._measures[key]
        dihedrals = self._key_dihedrals
        measures = measure_key(self._keys[key], self._tris,
                               dihedrals=None if dihedrals is None else dihedrals[key])
        self._measures[key] = measures
        while len(self._measures) > 2 * self._cache_size + 1:
            self._measures.popitem(last=False)
        return measures

    def closure_for(self, seg):
        """The ``MeshClosure`` of segment ``seg``'s two keys (built on first use)."""
        seg = int(seg)
        if seg in self._closures:
            self._closures.move_to_end(seg)
            return self._closures[seg]
        a, b = self._segment_keys(seg)
        # the segments share the topology: re-key the latest closure (one is always kept)
        closure = next(reversed(self._closures.values())).rekeyed(
            self._keys[a], self._keys[b], preconditioners=self._preconditioners,
            key_measures=(self._measure(a), self._measure(b)))
        self._closures[seg] = closure
        while len(self._closures) > self._cache_size:
            self._closures.popitem(last=False)
        return closure

    @staticmethod
    def _key_of_weights(w):
        """The key whose weight is exactly 1 with all others 0 (the time is that key's), or
        None."""
        used = np.flatnonzero(w != 0.0)
        return int(used[0]) if used.size == 1 and w[used[0]] == 1.0 else None

    def code_at(self, w, omega):
        """Target code (side lengths (T_tri, 3), dihedrals (P,)) of key weights w (K,): the
        weighted keys' codes, side lengths kept positive (``keyframes.positive_lengths``)."""
        used = np.flatnonzero(w != 0.0)
        # weighted sums as einsum: a vector-matrix product would wake BLAS threads
        lengths = kf.positive_lengths(np.einsum("k,kj->j", w[used], self._lengths[used]),
                                      self._length_knee)
        dihedral = (np.einsum("k,kj->j", w[used], self._dihedrals[used])
                    + omega * self._dihedral_period)
        return lengths.reshape(-1, 3), dihedral

    def at(self, t):
        """In-betweens at time(s) t: (n, 3) for a number, (len(t), n, 3) for a 1-D array."""
        times, scalar = kf.as_times_array(t)
        W, omega, seg, u, f = self.timeline.weights(times)
        if self.method == "linear":
            out = np.einsum("tk,kni->tni", W, self._stack)
            out = out * self._unit if self._unit != 1.0 else out
            return out[0] if scalar else out
        linear = self.timeline.interpolation == "linear"
        out = np.empty((times.size, self.n_original, 3))
        reports = []
        for i in range(times.size):  # loop over times
            key = self._key_of_weights(W[i])
            if key is not None:
                # the code is that key's own (its dihedrals up to whole turns, which give
                # the same rotations): the solve gives the key, as for two keys
                # (``mesh.key_of_blend``), in another placement, which ``_place`` undoes
                shape, solved = self._keys[key], key_report(f[i], key)
            else:
                closure = self.closure_for(seg[i])
                if linear:
                    shape = closure.solve(float(f[i]))
                else:
                    shape = closure.solve(float(f[i]), target=self.code_at(W[i], omega[i]))
                solved = closure.last_report
            reports.append(dict(solved, segment=int(seg[i]), u=float(u[i]), f=float(f[i])))
            placed = self._place(shape[None], W[i:i + 1], omega[i:i + 1], seg[i:i + 1],
                                 u[i:i + 1], f[i:i + 1])
            if self.welded:
                off = self._offsets
                a, b = self._segment_keys(seg[i])
                offset = ((1.0 - f[i]) * off[a] + f[i] * off[b]) if linear else \
                    np.einsum("k,kni->ni", W[i], off)
                placed = placed[:, self._expand] + offset
            out[i] = placed[0, :self.n_original]
        self._report, self._last = {"times": reports}, out.copy()
        if self._unit != 1.0:
            out = out * self._unit
        return out[0] if scalar else out

    @property
    def report(self):
        """Figures of the latest ``.at`` (see the class docstring); quality added on first
        read, so a bake that does not look pays nothing for it."""
        if self._last is not None:
            meters = {}
            n = self.n_original
            for entry, shape in zip(self._report["times"], self._last):  # loop over times
                a, b = self._segment_keys(entry["segment"])
                if (a, b) not in meters:
                    # the segments share the faces, and neighbours a key: like= the latest
                    # meter measures neither again
                    self._meter = QualityMeter(self.keys[a][:n], self.keys[b][:n], self.faces,
                                               like=self._meter)
                    meters[(a, b)] = self._meter
                quality = meters[(a, b)].against_line(shape, entry["f"])
                entry["quality"] = {k: v for k, v in quality.items()
                                    if k not in ("n_edges", "n_triangles", "closed")}
            self._last = None
        return self._report

    def _place(self, shapes, W, omega, seg, u, f):
        """Shapes (1, m, 3) in the segment's closure placement moved by the anchor mode."""
        a, b = self._segment_keys(seg[0])
        ka, kb = self._key_anchors[a], self._key_anchors[b]
        linear = self.timeline.interpolation == "linear"
        if self.anchor_mode == "interpolate":
            if linear:
                rot = whole_shape_turns(shapes, ka[2], kb[2], f)
                to_point, _ = anc.anchor_targets("interpolate", ka[0], ka[1], kb[0], kb[1], f)
            else:
                used = np.flatnonzero(W[0] != 0.0)
                quats = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (self.count, 1))
                for j, rot_j in self._settled_fits(shapes, set(used.tolist()), a, b).items():
                    quats[j] = fr.quat_from_matrix(rot_j)
                rot = fr.matrix_from_quat(kf.blend_rotations(quats, W, seg, u, self.count,
                                                             self.timeline.cyclic))
                to_point = W @ self._anchor_points
            point = shapes[:, self.anchor_tri[0]]
            return fr.rotate_points(shapes - point[:, None, :], rot) + to_point[:, None, :]
        if self.anchor_mode == "fit":
            if linear:
                return anc.fit_to_linear_blend(shapes, ka[2], kb[2], f)
            target = np.einsum("tk,kni->tni", W, self._key_stack)
            rot, shift = fr.rigid_fit(shapes, target)
            return np.einsum("tij,tnj->tni", rot, shapes) + shift[:, None, :]
        # an anchor triangle without a frame in a key (a key that is one line): placed by the
        # rigid fit onto the mode's key, as ``mesh.MeshBlender`` does; where that fit is free
        # to turn about the line, the turn nearest the fit onto the keys' weighted blend
        mode, key, _, _ = anc.frameless_fallback(
            self.anchor_mode, self._key_anchors[0], self._key_anchors[-1],
            self._anchor_qualities)
        if mode == "fit":  # key: the mode's key
            blend = np.einsum("tk,kni->tni", W, self._key_stack)[0]
            return anc.fit_to_linear_blend(shapes, key[2], key[2], f, (blend, blend))
        key = self._key_anchors[0 if self.anchor_mode == "source" else -1]
        point, frame = anchor_frame(shapes, self.anchor_tri)
        rot = key[1] @ np.swapaxes(frame, -1, -2)
        return fr.rotate_points(shapes - point[:, None, :], rot) + key[0]

    def _settled_fits(self, shapes, used, a, b):
        """Rigid fits {key: (3, 3)} of the shape (1, m, 3) onto the keys in play (``used``
        and the segment's a, b). A fit onto a key that is one line is free to turn about
        the line: settled (``anchor.settle_free_fits``) to the turn nearest the fit onto the
        other key of the segment, as ``mesh.whole_shape_turns`` settles the two keys', and
        a neighbour's to the nearer segment key's, so rounding never chooses."""
        fits = self._plain_fits(shapes[0], sorted(used | {a, b}))
        if fits is not None:
            return fits

        def fit(j):
            return fr.rigid_fit(shapes[0], self._keys[j])[0][None]

        def settled(j, rot, reference):
            return anc.settle_free_fits(rot, shapes, self._keys[j], reference)

        fit_b = fit(b)
        fits = {a: settled(a, fit(a), fit_b)}
        fits[b] = settled(b, fit_b, fits[a])
        for j in sorted(used - {a, b}):  # the stencil's other keys (at most 4)
            before = (a - j) % self.count <= (j - b) % self.count
            fits[j] = settled(j, fit(j), fits[a if before else b])
        return {j: rot[0] for j, rot in fits.items()}

    def _plain_fits(self, shape, keys):
        """Rotations {key: (3, 3)} of the least-squares rigid fits of ``shape`` (m, 3) onto
        the ``keys`` (Kabsch, as ``frames.rigid_fit``), or None when one of them is free to
        turn about a line (``anchor.settle_free_fits``'s test), which ``_settled_fits``
        settles. One centring of the shape and one cross-covariance per key serve both the
        fit and the test (``rigid_fit`` and the test each centred both again)."""
        src = shape - shape.mean(axis=0)
        fits = {}
        for j in keys:  # the stencil's keys (at most 4)
            key = self._keys[j]
            cov = src.T @ (key - key.mean(axis=0))  # sum a b^T, a on the shape, b on the key
            u, sing, vt = np.linalg.svd(cov)
            if not (sing[0] > 0.0 and sing[1] > tol.collinear_sin * sing[0]):
                return None
            turn = vt.T @ u.T
            if np.linalg.det(turn) < 0.0:  # a reflection: the smallest direction turned back
                turn = vt.T @ (np.array([1.0, 1.0, -1.0])[:, None] * u.T)
            fits[j] = turn
        return fits


def defined_triangles(keys, tris):
    """(K, T) bool: the triangles with a shape in each key (quality at least
    ``tol.degenerate_quality``, as the closure's test of a degenerate triangle)."""
    return np.stack([marching.triangle_quality(v, tris) >= tol.degenerate_quality
                     for v in keys])


def dihedrals_where_defined(dihedrals, keys, tris, pairs, timeline, defined=None):
    """Key dihedrals (K, P) with each angle a key does not define taken from the nearest key
    (in key time; the earlier one at a tie) that does: a pair with a degenerate triangle
    (``tol.degenerate_quality``; every pair of a key that is one line) has no hinge, and
    its measured angle is rounding noise, which a rigid motion of the keys changes. A
    segment's closure replaces such pairs of its own keys by the keys' slerped relative
    rotations, but a smooth code also weights its neighbours' keys. Angles defined in no
    key are left as measured (every closure slerps those pairs). Unchanged (the same
    array) when every key defines every angle. ``defined``: ``defined_triangles(keys,
    tris)`` if already known."""
    good = defined_triangles(keys, tris) if defined is None else defined
    defined = (good[:, pairs[:, 0]] & good[:, pairs[:, 1]] if pairs.size
               else np.zeros((len(keys), 0), dtype=bool))
    if defined.all():
        return dihedrals
    out = dihedrals.copy()
    times = timeline.times
    for j in np.flatnonzero(~defined.all(axis=1)):  # loop over keys with undefined angles
        gap = np.abs(times - times[j])
        if timeline.cyclic:
            gap = np.minimum(gap, 1.0 - gap)
        order = np.lexsort((np.arange(times.size), gap))  # nearest first, earlier at ties
        missing = ~defined[j]
        for i in order[1:]:  # loop over keys
            take = missing & defined[i]
            out[j, take] = dihedrals[i, take]
            missing &= ~take
    return out


def blend_mesh_keys(keys: Sequence[Points], faces: Faces, t: Times, *,
                    times: Points | None = None, interpolation: str = "smooth",
                    cyclic: bool = False, **options) -> Shapes:
    """A mesh through K >= 2 keys at time(s) t: ``MeshKeysBlender(keys, faces, ...).at(t)``.

    ``options``: ``method``, ``closure``, ``blend``, ``anchor``, ``anchor_index``, ``weld``,
    ``closure_tol`` (as in ``mesh.MeshBlender``). See :class:`MeshKeysBlender`.
    """
    return MeshKeysBlender(keys, faces, times=times, interpolation=interpolation,
                           cyclic=cyclic, **options).at(t)
