"""Quality report of an in-between: how far it is from the keys' intrinsic blend.

An in-between at blend value f should have each edge about ``(1 - f) l0 + f l1`` long, a
total area and (for closed meshes) a volume about the linear blend of the keys', and no
triangle turned inside out. ``quality_report`` measures exactly that, vectorized, and does
not depend on where the in-between is placed or how it is rotated.
"""

from __future__ import annotations

import numpy as np

from .errors import MorphError
from .frames import cross3
from .tolerances import tol
from .topology import triangle_adjacency, triangulate, unique_edges
from .types import Faces, Points, Report


def _triangle_geometry(points, tris):
    """Per triangle: the cross product of two sides (its normal, twice its area long), that
    length, and whether the triangle has a normal at all (not collinear within
    ``tol.normal`` of its sides' squared lengths). One gather of the corners serves all
    three: a report measures them on every frame."""
    return _corner_geometry(points[tris])


def _corner_geometry(p):
    """``_triangle_geometry`` of the gathered corners p (T, 3, 3)."""
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    cross = cross3(u, v)
    length = np.linalg.norm(cross, axis=1)
    scale = np.einsum("ij,ij->i", u, u) + np.einsum("ij,ij->i", v, v)
    return cross, length, length > tol.normal * scale


def _volume(points, tris, corners=None):
    """Signed volume of a closed triangle mesh (divergence theorem, origin-independent).
    ``corners``: ``points[tris]`` when gathered already."""
    p = (points[tris] if corners is None else corners) - points.mean(axis=0)
    return float(np.sum(np.einsum("ij,ij->i", p[:, 0], cross3(p[:, 1], p[:, 2]))) / 6.0)


def _blend_value(f):
    """f as a finite float; MorphError naming it otherwise (NaN edges would vanish into the
    zero-length bucket and report a perfect in-between)."""
    try:
        value = float(f)
    except (TypeError, ValueError):
        raise MorphError(f"quality_report: f must be a number, got {f!r}") from None
    if not np.isfinite(value):
        raise MorphError(f"quality_report: f must be finite, got {value}")
    return value


def _relative_change(value, target):
    return float((value - target) / target) if target > 0 else float(value - target)


def quality_report(points: Points, v0: Points, v1: Points, faces: Faces, f: float) -> Report:
    """Edge-length, area, volume and flip measures of an in-between.

    Parameters
    ----------
    points : (n, 3) the in-between.
    v0, v1 : (n, 3) the keys.
    faces : faces in any spelling of ``topology.as_faces`` (triangles, quads, n-gons).
    f : float, the blend value the in-between was made for.

    Returns a dict:

    - ``edge_rms``, ``edge_max``: RMS and maximum over the faces' edges of the relative
      length deviation ``|l - l_f| / l_f`` with ``l_f = (1 - f) l0 + f l1``;
      ``worst_vertex``: a vertex of the edge of ``edge_max`` (-1 without edges).
    - ``area_change``: relative change of the total area against the keys' linear blend
      (``None`` for edges without faces, ``QualityMeter(..., edges=)``).
    - ``volume_change``: the same for the enclosed volume, for closed meshes (every edge in
      exactly two triangles); ``None`` otherwise.
    - ``flipped``: triangles folded over against their neighbours: a triangle counts when
      more than half of the triangles sharing an edge with it face the opposite way
      (normals at more than 90 degrees) in the in-between while facing the same way in both
      keys. Relative to its neighbours, so a rotated in-between does not count as flipped.
      ``flipped_vertex``: a vertex of the first such triangle (-1 if none).
    - ``zero_edges``, ``zero_edge_max``: edges whose blended length is below
      ``tol.zero_edge`` of the mean (coincident vertices in the keys) are left out of the
      relative measures above; their count, and their largest in-between length relative
      to the mean edge length.
    - ``n_edges``, ``n_triangles``, ``closed``: the sizes measured.

    Raises MorphError for mismatched shapes or non-finite points.
    """
    return QualityMeter(v0, v1, faces).report(points, f)


class QualityMeter:
    """``quality_report`` prepared for one key pair: the keys' edges, lengths, areas,
    normals, adjacency and volumes are measured once, ``report(points, f)`` measures one
    in-between (a bake reports every frame against the same keys).

    ``edges`` (E, 2), for shapes without faces (a ring or chain of edges morphed as a
    polygon): the edges measured instead of the faces' (no area, volume or folds then).
    What depends on the faces alone can be handed in instead of measured again (the same
    figures): ``adjacency``, ``topology.triangle_adjacency`` of the faces' triangles; or
    ``like``, a meter of the same faces between other keys, whose edges, triangles and
    adjacency are taken. With ``triangles`` True, ``faces`` are validated (T, 3) int64
    triangles (a ``MeshClosure``'s) and ``adjacency`` theirs: both are kept as they are, and
    the edges are the adjacency's (the same sorted distinct edges), not copies.
    """

    def __init__(self, v0, v1, faces, edges=None, *, adjacency=None, like=None,
                 triangles=False):
        self.v0 = np.asarray(v0, dtype=np.float64)
        self.v1 = np.asarray(v1, dtype=np.float64)
        if self.v0.ndim != 2 or self.v0.shape[1] != 3 or self.v0.shape != self.v1.shape:
            raise MorphError(f"quality_report: the keys must both be (n, 3), got "
                             f"{self.v0.shape}, {self.v1.shape}")
        for name, key in (("v0", self.v0), ("v1", self.v1)):
            if not np.all(np.isfinite(key)):
                bad = int(np.flatnonzero(~np.isfinite(key).all(axis=1))[0])
                raise MorphError(f"quality_report: vertex {bad} of the key {name} is not finite")
        n = self.v0.shape[0]
        if like is not None:
            if not isinstance(like, QualityMeter) or like.v0.shape != self.v0.shape:
                raise MorphError(f"quality_report: like= must be a QualityMeter of keys "
                                 f"{self.v0.shape}, got {type(like).__name__}")
            self.edges, self.tris = like.edges, like.tris
        elif edges is not None:
            edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
            if edges.size and (edges.min() < 0 or edges.max() >= n):
                raise MorphError(f"quality_report: edges must index the {n} vertices")
            self.edges = np.unique(np.sort(edges, axis=1), axis=0)
            self.tris = np.zeros((0, 3), dtype=np.int64)
        elif triangles and adjacency is not None:
            self.edges, self.tris = adjacency.edges, faces
        else:
            self.edges = unique_edges(faces, n)
            self.tris, _ = triangulate(faces, n)
        if like is not None:
            self.closed, self.pairs = like.closed, like.pairs
        else:
            adj = triangle_adjacency(self.tris) if adjacency is None else adjacency
            self.closed = bool(adj.edges.shape[0] > 0 and np.all(adj.edge_triangle_count == 2))
            self.pairs = adj.pairs
        # what each key alone gives; a key that is one of like's (the key two neighbouring
        # segments of a K-key bake share) is taken from it, measured once
        self._key_parts = tuple(self._key_part(key, like) for key in (self.v0, self.v1))
        (self.lengths0, self.area0, facing0, shaped0, volume0), \
            (self.lengths1, self.area1, facing1, shaped1, volume1) = self._key_parts
        self.volumes = (volume0, volume1) if self.closed else None
        if self.pairs.size:
            # pairs of neighbours facing the same way in both keys (may fold in between)
            self.same_in_keys = facing0 & facing1
            shaped = shaped0 & shaped1
            self.same_in_keys &= shaped[self.pairs[:, 0]] & shaped[self.pairs[:, 1]]
            self.degree = np.bincount(self.pairs.reshape(-1), minlength=self.tris.shape[0])

    def _key_part(self, key, like=None):
        """Of one key: its edges' lengths (E,), triangle areas (T,), whether each adjacent
        pair faces the same way (P,), whether each triangle has a normal (T,), and its
        volume (closed meshes; else None). Taken from ``like`` when ``key`` equals one of its
        keys (the figures are those of the same key)."""
        if like is not None:
            for own, part in zip((like.v0, like.v1), like._key_parts):
                if own is key or np.array_equal(own, key):
                    return part
        normal, length, shaped = _triangle_geometry(key, self.tris)
        facing = (self._facing(normal, length) > 0) if self.pairs.size else None
        volume = _volume(key, self.tris) if self.closed else None
        return self._lengths(key), 0.5 * length, facing, shaped, volume

    def _lengths(self, p):
        return np.linalg.norm(p[self.edges[:, 1]] - p[self.edges[:, 0]], axis=1)

    def _blended_lengths(self, f):
        """The edges' lengths the in-between at blend value f should have."""
        f = float(f)
        return (1.0 - f) * self.lengths0 + f * self.lengths1

    def _facing(self, normals, lengths):
        """Cosine of the angle between neighbours' normals (``lengths``: the normals' own),
        snapped to 0 within ``tol.normal``: neighbours at right angles (a box's edge) are
        then neither facing the same way nor folded, instead of either by rounding (a rigid
        motion flipped it)."""
        first, second = self.pairs[:, 0], self.pairs[:, 1]
        dot = np.einsum("ij,ij->i", normals[first], normals[second])
        scale = lengths[first] * lengths[second]
        return np.where(np.abs(dot) > tol.normal * scale, dot, 0.0)

    def _checked(self, points):
        points = np.asarray(points, dtype=np.float64)
        if points.shape != self.v0.shape:
            raise MorphError(f"quality_report: points and keys must all be (n, 3), got "
                             f"{points.shape}, {self.v0.shape}, {self.v1.shape}")
        if not np.all(np.isfinite(points)):
            bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
            raise MorphError(f"quality_report: vertex {bad} of the in-between is not finite")
        return points

    def edge_deviation(self, points, f):
        """Per edge of ``self.edges``: the relative length deviation ``|l - l_f| / l_f`` (E,)
        and the mask of edges it is defined for (blended length not (near) zero)."""
        target = self._blended_lengths(f)
        actual = self._lengths(points)
        # edges of (near) zero length in both keys (poles, unwelded seams, collapsed faces)
        # have no relative deviation: they are measured against the mean edge length instead
        mean_len = float(target.mean()) if target.size else 0.0
        ok = target > tol.zero_edge * mean_len
        rel = np.zeros(target.shape)
        rel[ok] = np.abs(actual[ok] - target[ok]) / target[ok]
        return rel, ok

    def folded_triangles(self, points):
        """(T,) mask of triangles folded over against their neighbours in ``points`` (more
        than half of their edge neighbours at more than 90 degrees) while not in the keys."""
        return self._folded(_triangle_geometry(points, self.tris))

    def _folded(self, geometry):
        """``folded_triangles`` of the ``_triangle_geometry`` of an in-between."""
        if not self.pairs.size:
            return np.zeros(self.tris.shape[0], dtype=bool)
        normals, lengths, shaped = geometry
        folded = (self._facing(normals, lengths) < 0) & self.same_in_keys & \
            shaped[self.pairs[:, 0]] & shaped[self.pairs[:, 1]]
        bad = np.bincount(self.pairs[folded].reshape(-1), minlength=self.tris.shape[0])
        return 2 * bad > self.degree

    def _edge_figures(self, points, f):
        """RMS and maximum of the relative edge deviations, the index of the worst edge (-1
        without edges), and the mask of the edges measured (``edge_deviation``)."""
        rel_all, ok = self.edge_deviation(points, f)
        rel = rel_all[ok]
        if not rel.size:
            return 0.0, 0.0, -1, ok
        worst_edge = int(np.flatnonzero(ok)[np.argmax(rel)])
        return float(np.sqrt(np.mean(rel * rel))), float(rel.max()), worst_edge, ok

    def report(self, points, f):
        """The dict of ``quality_report`` for the in-between ``points`` made at blend ``f``."""
        return self._measure(self._checked(points), _blend_value(f))[0]

    def _measure(self, points, f):
        """``report`` of checked points, and the (T,) mask of its folded triangles."""
        edge_rms, edge_max, worst_edge, ok = self._edge_figures(points, f)
        zero = ~ok
        zero_max = 0.0
        if zero.any():
            mean_len = float(self._blended_lengths(f).mean())
            if mean_len > 0:
                zero_max = float(self._lengths(points)[zero].max()) / mean_len

        corners = points[self.tris]
        geometry = _corner_geometry(corners)
        area = 0.5 * geometry[1]
        area_change = (_relative_change(area.sum(),
                                        (1.0 - f) * self.area0.sum() + f * self.area1.sum())
                       if self.tris.shape[0] else None)
        volume_change = None
        if self.closed:
            vol_target = (1.0 - f) * self.volumes[0] + f * self.volumes[1]
            volume_change = _relative_change(abs(_volume(points, self.tris, corners)),
                                             abs(vol_target))

        folded = self._folded(geometry)
        flipped = int(np.count_nonzero(folded))
        return {
            "edge_rms": edge_rms,
            "edge_max": edge_max,
            "worst_vertex": int(self.edges[worst_edge, 0]) if worst_edge >= 0 else -1,
            "area_change": area_change,
            "volume_change": volume_change,
            "flipped": flipped,
            "flipped_vertex": int(self.tris[np.argmax(folded), 0]) if flipped else -1,
            "zero_edges": int(np.count_nonzero(zero)),
            "zero_edge_max": zero_max,
            "n_edges": int(self.edges.shape[0]),
            "n_triangles": int(self.tris.shape[0]),
            "closed": self.closed,
        }, folded

    def against_line(self, points, f):
        """``report(points, f)`` with the straight line's figures at the same f beside it:
        ``line_edge_rms``, ``line_edge_max``, ``line_flipped``, and ``worse_than_line``, a
        list of what is worse, empty when nothing is: ``"worst edge"`` (the largest edge
        deviation above the straight line's), ``"edge rms"`` (the RMS above the straight
        line's), ``"folds"`` (triangles folded where the straight line has none folded).

        ``new_folds`` counts the triangles folded here but not in the straight line, and
        ``flipped_vertex`` is then a vertex of the first of those (the place to look at),
        not of a fold the straight line has as well: a fold the straight line lacks is
        worse even when the straight line folds as many triangles elsewhere.

        Of the straight line only what these need is measured (its edges and folds, not
        its area or volume): a bake asks this of every frame."""
        points = self._checked(points)
        f = _blend_value(f)
        out, folded = self._measure(points, f)
        straight = (1.0 - f) * self.v0 + f * self.v1
        line_rms, line_max, _, _ = self._edge_figures(straight, f)
        line_folded = self.folded_triangles(straight)
        out["line_edge_rms"] = line_rms
        out["line_edge_max"] = line_max
        out["line_flipped"] = int(np.count_nonzero(line_folded))
        new = folded & ~line_folded
        out["new_folds"] = int(np.count_nonzero(new))
        if out["new_folds"]:
            out["flipped_vertex"] = int(self.tris[np.argmax(new), 0])
        worse = []
        if _beyond(out["edge_max"], line_max):
            worse.append("worst edge")
        if _beyond(out["edge_rms"], line_rms):
            worse.append("edge rms")
        if out["new_folds"]:
            worse.append("folds")
        out["worse_than_line"] = worse
        return out


def _beyond(value, line_value):
    """Whether a deviation is worse than the straight line's beyond ``tol.line_margin``
    (relative and absolute: rounding of an exact in-between is not worse)."""
    return value > line_value * (1.0 + tol.line_margin) + tol.line_margin
