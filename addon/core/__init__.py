"""The numeric engine of Intrinsic Morph (numpy only, no bpy).

Every public name is listed in ``_EXPORTS`` with the module that defines it. Modules are
imported on first use, so ``import addon.core`` is cheap (the add-on registers fast) and a
script pays only for the shape types it blends.

Module map:

=====================  ==========================================================
``tolerances``         the one tolerance object ``tol`` (as trimesh's)
``types``              type aliases of the public API (annotations)
``arguments``          argument checks shared by several engines
``blend_functions``    f(t): linear, smoothstep, ease-*, cubic-Bezier timing curve
``frames``             local frames <A, B, C>, spherical coordinates, rotations, planes
``straight_line``      the straight-line in-between (Blender's shape keys), for comparison
``topology``           faces, triangles, edges, adjacency, components, edge chains
``polygon``            planar (19.2) and space (19.3, MSI) polylines: blending, the front door
``polyline_code``      polyline codes: encode, decode, rebuild chains in batches
``polyline_rotations`` the step rotations of a code and their prefix products
``polyline_closure``   closing polygons: the bounded least-squares length correction
``anchor``             where P0 and the initial frame go at time t
``grid``               quad grids (19.4) and Bezier triangle nets (19.5.1)
``marching``           general triangle meshes by marching (19.5.2)
``mesh``               ``blend_mesh``: the mesh front door (marching + closure)
``mesh_measures``      a mesh's triangle frames, side lengths, in-frame edges; solve weights
``degenerate_frames``  where a degenerate triangle gets its frame (a neighbour's, its part's)
``lie_step``           the frame solves' warm-start rule and rotation-averaging step
``mesh_closure``       least-squares closure over all edges of a mesh
``mesh_repair``        the closure's repair where it is worse than the straight line
``shared_multigrids``  multigrids lent between the closures of one mesh (K-key segments)
``quality``            edge-length, area, volume and flip report of an in-between
``bezier``             Bezier spline blending with G1/G2 balancing (19.7)
``nurbs``              Blender's NURBS knots and basis functions
``resample``           free-form curves resampled to matching point counts (19.6)
``surfaces``           parametric surfaces sampled on matching grids (19.1)
``keyframes``          K-key time lines: linear / Catmull-Rom / B-spline weights, cyclic
``polyline_keys``      polylines through K keys
``mesh_keys``          meshes through K keys (with closure)
``grid_keys``          quad grids and Bezier triangle nets through K keys
``spline_keys``        Bezier splines (G1/G2) and curve objects through K keys
=====================  ==========================================================
"""

from importlib import import_module

_EXPORTS = {
    "MorphError": "errors",
    # blend functions
    "blend_function": "blend_functions",
    # polygons
    "blend_polyline": "polygon",
    # meshes
    "blend_mesh": "mesh",
    "MeshBlender": "mesh",
    "blend_grid": "grid_keys",
    "blend_bezier_net": "grid_keys",
    "quality_report": "quality",
    # curves
    "blend_bezier_spline": "spline_keys",
    "bezier_continuity_report": "bezier",
    "resample_polyline": "resample",
    "Spline": "curves",
    "blend_splines": "spline_keys",
    # surfaces
    "sample_surface": "surfaces",
    "shift_grid": "surfaces",
    "flip_grid": "surfaces",
    # more than two keys
    "KeyTimeline": "keyframes",
    "blend_polyline_keys": "polyline_keys",
    "PolylineKeysBlender": "polyline_keys",
    "blend_mesh_keys": "mesh_keys",
    "MeshKeysBlender": "mesh_keys",
    "blend_grid_keys": "grid_keys",
    "GridKeysBlender": "grid_keys",
    "blend_bezier_net_keys": "grid_keys",
    "BezierNetKeysBlender": "grid_keys",
    "blend_bezier_keys": "spline_keys",
    "BezierKeysBlender": "spline_keys",
    "blend_spline_keys": "spline_keys",
    "SplineKeysBlender": "spline_keys",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module_name = _EXPORTS.get(name)
    if module_name is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{module_name}", __name__), name)
    globals()[name] = value  # cache: the next access skips __getattr__
    return value


def __dir__():
    return __all__
