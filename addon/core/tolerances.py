"""The numeric core's tolerances, in one object (the model is trimesh's ``tol``).

Every engine asks ``tol`` what counts as zero, collinear, planar, coincident or degenerate,
so that polylines, meshes, grids and curves agree. Lengths are relative to the size of the
shape. Algorithm settings (solver tolerances, block sizes, iteration counts) stay with their
algorithm; these are the thresholds that decide geometric questions.
"""

from dataclasses import dataclass


@dataclass
class Tolerances:
    #: Below this |sin| of the angle between two edges three points are collinear and the
    #: local frame of definition 19.3.1 is undefined (the previous frame is reused).
    collinear_sin: float = 1e-9
    #: Edges shorter than this fraction of the shape's size are repeated vertices (the
    #: epsilon rule of 19.3.1 spreads them apart for directions).
    coincident: float = 1e-12
    #: Keys are reproduced at t = 0 and 1 to this relative error (the tests' bar).
    key_exact: float = 1e-9
    #: Relative singular-value cutoff of the small closure systems (a planar polygon makes
    #: the 3x3 closure matrix singular: it is solved in the plane instead of dividing by ~0).
    closure_rcond: float = 1e-10
    #: Both keys within this distance (relative to their size) of one plane are coplanar.
    planar: float = 1e-9
    #: Marching frame edges (an intrinsic length, the same in encoding and decoding) below
    #: this fraction of the shape's scale count as zero: coincident vertices decode a few
    #: ulps apart, and a frame built on that noise would differ between encode and decode.
    edge_floor: float = 1e-10
    #: Vertices closer than this fraction of the key's size in every key are one point
    #: (welding): float32 noise of an unwelded seam stays far below it.
    weld: float = 1e-6
    #: Two grid lines closer than this (relative to the grid's size) are one duplicated
    #: seam; loose enough for grids that went through Blender's float32 coordinates.
    seam: float = 1e-6
    #: Expected edge lengths below this fraction of the mean are zero-length edges in the
    #: quality report.
    zero_edge: float = 1e-9
    #: Triangles with |e1 x e2| at most this fraction of |e1|^2 + |e2|^2 (a sliver, or
    #: coincident corners at a pole) have no normal: its direction is rounding noise, which a
    #: rigid motion changes, so they take no part in the fold test.
    normal: float = 1e-9
    #: The quality report calls a worst edge worse than the straight line's only beyond this
    #: relative (and absolute) margin: rounding must not raise a warning at the keys.
    line_margin: float = 1e-6
    #: Triangles of lower shape quality (about the smallest height over the longest side) in
    #: either key are degenerate in the mesh closure: their own frame is not trusted.
    degenerate_quality: float = 1e-6
    #: A key's Bezier joint is G1 below this tangent angle (radians) and G2 below this
    #: relative difference of the curvature vectors: loose enough for Blender's float32
    #: data; the balanced in-betweens are exact whatever the tolerance.
    g1_angle: float = 1e-5
    g2_curvature: float = 1e-4
    #: Bezier handles shorter than this fraction of the spline size are zero (no tangent).
    handle_length: float = 1e-9
    #: Below this |sin| the two inner-handle lines of a G2 joint are parallel (zero
    #: curvature): their meeting point is at infinity and the joint falls back to G1.
    parallel_sin: float = 1e-6
    #: t may exceed [0, 1] by this much (rounding of frame / fps); it is clipped.
    t_slack: float = 1e-9


#: The one instance every module reads.
tol = Tolerances()
