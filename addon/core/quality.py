"""Quality report of an in-between: how far it is from the keys' intrinsic blend.

An in-between at blend value f should have each edge about ``(1 - f) l0 + f l1`` long, a
total area and (for closed meshes) a volume about the linear blend of the keys', and no
triangle turned inside out. ``quality_report`` measures exactly that, vectorized, and does
not depend on where the in-between is placed or how it is rotated.
"""

import numpy as np

from .errors import MorphError
from .topology import triangle_adjacency, triangulate, unique_edges

#: Expected edge lengths below this fraction of the mean count as zero-length edges.
ZERO_EDGE_REL = 1e-9


def _areas_normals(points, tris):
    p = points[tris]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return 0.5 * np.linalg.norm(cross, axis=1), cross


def _volume(points, tris):
    """Signed volume of a closed triangle mesh (divergence theorem, origin-independent)."""
    p = points[tris] - points.mean(axis=0)
    return float(np.sum(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2]))) / 6.0)


def _relative_change(value, target):
    return float((value - target) / target) if target > 0 else float(value - target)


def quality_report(points, v0, v1, faces, f):
    """Edge-length, area, volume and flip measures of an in-between.

    Parameters
    ----------
    points : (n, 3) the in-between.
    v0, v1 : (n, 3) the keys.
    faces : faces in any spelling of ``topology.as_faces`` (triangles, quads, n-gons).
    f : float, the blend value the in-between was made for.

    Returns a dict:

    - ``edge_rms``, ``edge_max``: RMS and maximum over the faces' edges of the relative
      length deviation ``|l - l_f| / l_f`` with ``l_f = (1 - f) l0 + f l1``.
    - ``area_change``: relative change of the total area against the keys' linear blend.
    - ``volume_change``: the same for the enclosed volume, for closed meshes (every edge in
      exactly two triangles); ``None`` otherwise.
    - ``flipped``: triangles folded over against their neighbours: a triangle counts when
      more than half of the triangles sharing an edge with it face the opposite way
      (normals at more than 90 degrees) in the in-between while facing the same way in both
      keys. Relative to its neighbours, so a rotated in-between does not count as flipped.
    - ``zero_edges``, ``zero_edge_max``: edges whose blended length is below
      ``ZERO_EDGE_REL`` of the mean (coincident vertices in the keys) are left out of the
      relative measures above; their count, and their largest in-between length relative
      to the mean edge length.
    - ``n_edges``, ``n_triangles``, ``closed``: the sizes measured.

    Raises MorphError for mismatched shapes or non-finite points.
    """
    points = np.asarray(points, dtype=np.float64)
    v0 = np.asarray(v0, dtype=np.float64)
    v1 = np.asarray(v1, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape != v0.shape or v0.shape != v1.shape:
        raise MorphError(f"quality_report: points and keys must all be (n, 3), got "
                         f"{points.shape}, {v0.shape}, {v1.shape}")
    if not np.all(np.isfinite(points)):
        bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
        raise MorphError(f"quality_report: vertex {bad} of the in-between is not finite")
    f = float(f)
    n = points.shape[0]
    edges = unique_edges(faces, n)
    tris, _ = triangulate(faces, n)

    def lengths(p):
        return np.linalg.norm(p[edges[:, 1]] - p[edges[:, 0]], axis=1)

    target = (1.0 - f) * lengths(v0) + f * lengths(v1)
    actual = lengths(points)
    # edges of (near) zero length in both keys (poles, unwelded seams, collapsed faces)
    # have no relative deviation: they are measured against the mean edge length instead
    mean_len = float(target.mean()) if target.size else 0.0
    ok = target > ZERO_EDGE_REL * mean_len
    rel = np.abs(actual[ok] - target[ok]) / target[ok]
    edge_rms = float(np.sqrt(np.mean(rel * rel))) if rel.size else 0.0
    edge_max = float(rel.max()) if rel.size else 0.0
    zero = ~ok
    zero_max = float(actual[zero].max()) / mean_len if zero.any() and mean_len > 0 else 0.0

    area, normal = _areas_normals(points, tris)
    area0, normal0 = _areas_normals(v0, tris)
    area1, normal1 = _areas_normals(v1, tris)
    area_change = _relative_change(area.sum(), (1.0 - f) * area0.sum() + f * area1.sum())

    adj = triangle_adjacency(tris)
    closed = bool(adj.edges.shape[0] > 0 and np.all(adj.edge_triangle_count == 2))
    volume_change = None
    if closed:
        vol_target = (1.0 - f) * _volume(v0, tris) + f * _volume(v1, tris)
        volume_change = _relative_change(abs(_volume(points, tris)), abs(vol_target))

    flipped = 0
    pairs = adj.pairs
    if pairs.size:
        def facing(nrm):
            return np.einsum("ij,ij->i", nrm[pairs[:, 0]], nrm[pairs[:, 1]])

        folded = (facing(normal) < 0) & (facing(normal0) > 0) & (facing(normal1) > 0)
        n_tri = tris.shape[0]
        deg = np.bincount(pairs.reshape(-1), minlength=n_tri)
        bad = np.bincount(pairs[folded].reshape(-1), minlength=n_tri)
        flipped = int(np.count_nonzero(2 * bad > deg))
    return {
        "edge_rms": edge_rms,
        "edge_max": edge_max,
        "area_change": area_change,
        "volume_change": volume_change,
        "flipped": flipped,
        "zero_edges": int(np.count_nonzero(zero)),
        "zero_edge_max": zero_max,
        "n_edges": int(edges.shape[0]),
        "n_triangles": int(tris.shape[0]),
        "closed": closed,
    }
