"""Quad grids and Bezier triangle nets through K >= 2 keys.

A grid (or net) through K keys is blended as its quad (triangle) mesh by
``mesh_keys.MeshKeysBlender``: every key encoded once into side lengths and dihedrals, the
codes combined for time t, the combination closed over every edge. Seams and poles are
welded as ``grid.blend_grid`` welds them with closure (``seams="auto"`` or ``"weld"``:
nodes that coincide in every key are blended as one; ``"open"`` keeps them apart).

Two keys with ``interpolation="linear"`` give ``grid.blend_grid`` exactly where that takes
its mesh path (a closed direction, a duplicated seam or a pole line with closure). An open
grid is cut into the same triangles as ``blend_grid``'s lattice and closes to the same shape
(to rounding), but ``blend_grid`` places it by the anchor triangle's frame and this by the
whole shape's turn (``mesh.MeshBlender``'s placement), so the two differ by a rigid motion.

Naming as for the other K-key front doors: ``closed`` is the shape's own closedness (here
the grid directions (along i, along j), ``blend_grid``'s ``cyclic``), ``cyclic`` the key
sequence's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import keyframes as kf
from .errors import MorphError
from .grid import SEAM_MODES, cyclic_pair, grid_plan, grid_quads, grid_triangles, net_plan, net_triangles
from .mesh_keys import MeshKeysBlender
from .types import Points, Shapes, Times

__all__ = ["GridKeysBlender", "blend_grid_keys", "blend_bezier_net_keys"]


class GridKeysBlender:
    """A quad grid through K >= 2 keys; ``.at(t)`` and ``.report`` as ``MeshKeysBlender``.

    Parameters
    ----------
    keys : sequence of K (m + 1, n + 1, 3) arrays (m, n >= 1), or a (K, m + 1, n + 1, 3) array.
    times, interpolation, cyclic : the key sequence (``keyframes.KeyTimeline``).
    closed : (bool, bool), grid directions stored cyclically (``blend_grid``'s ``cyclic``).
    seams : "auto", "weld" or "open" (``blend_grid``).
    options : ``method``, ``closure``, ``blend``, ``anchor``, ``anchor_index`` (flat node
        index i * (n + 1) + j), ``closure_tol`` (``MeshKeysBlender``).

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
        grid_plan(m, n)  # the size checks of the two-key engine
        self.grid_shape = shape
        weld = None if seams != "open" else False
        if seams == "weld":
            weld = True
        # an open grid is cut into the triangles of 19.4's lattice (as blend_grid does), a
        # closed one into the welded quad mesh's
        faces = grid_quads(m, n, closed) if any(closed) else grid_triangles(m, n)
        self.mesh = MeshKeysBlender([a.reshape(-1, 3) for a in arrays], faces,
                                    times=times, interpolation=interpolation, cyclic=cyclic,
                                    weld=weld, **options)

    @property
    def timeline(self):
        return self.mesh.timeline

    @property
    def report(self):
        return self.mesh.report

    def at(self, t):
        out = np.asarray(self.mesh.at(t))
        return out.reshape(out.shape[:-2] + self.grid_shape)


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
    """A Bezier triangle net of ``degree`` through K >= 2 keys at time(s) t.

    ``keys``: K arrays ((degree + 1)(degree + 2) / 2, 3) in ``grid.net_index`` order; the net
    is blended as its triangle mesh (``MeshKeysBlender``; ``options`` as there). Returns
    (N, 3) for a number t, (len(t), N, 3) for an array.
    """
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
        raise MorphError(f"degree must be an integer >= 1, got {degree!r}")
    arrays = kf.check_keys_sequence(keys, "keys")
    count = (degree + 1) * (degree + 2) // 2
    if arrays[0].shape != (count, 3):
        raise MorphError(f"keys: a net of degree {degree} has {count} points (shape "
                         f"({count}, 3)), got {arrays[0].shape}")
    net_plan(int(degree))
    return MeshKeysBlender(arrays, net_triangles(int(degree)), times=times,
                           interpolation=interpolation, cyclic=cyclic, **options).at(t)
