"""Shared tolerances of the numeric core.

One module so that every shape type agrees on what "degenerate" means (the model is
trimesh's ``tol``). Lengths are relative to the size of the shape unless named ``ABS``.
"""

#: Below this |sin| of the angle between two edges, three points count as collinear and the
#: local frame of definition 19.3.1 is undefined (the text reuses the previous frame).
COLLINEAR_SIN = 1e-9

#: Edges shorter than this fraction of the shape's size count as repeated vertices
#: (the epsilon rule of 19.3.1 spreads them apart before encoding).
COINCIDENT_REL = 1e-12

#: Keys are reproduced at t = 0 and 1 to this relative error (the tests' bar).
KEY_EXACT_REL = 1e-9

#: Relative singular-value cutoff of the small closure systems (planar polygons make the
#: 3x3 closure matrix singular: we solve in the plane instead of dividing by ~0).
CLOSURE_RCOND = 1e-10
