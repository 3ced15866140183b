"""Type aliases of the public engine API (annotations only; the functions check at run time).

Arrays are numpy array-likes; the shapes are in each function's docstring.
"""

from __future__ import annotations

from typing import Callable, Sequence, Union

import numpy as np
import numpy.typing as npt

#: Points of one key: (n, 2) or (n, 3) for polylines and meshes, (m+1, n+1, 3) for grids,
#: (k, 3, 3) for a Bezier spline (handle_left, co, handle_right per point).
Points = npt.ArrayLike
#: One time (a float: the result has the key's shape) or several (a 1-D array: one more axis).
Times = Union[float, npt.ArrayLike]
#: f(t): a name ("linear", "smoothstep", "ease_in", "ease_out", "ease_in_out"), the four
#: numbers of a CSS cubic-bezier, or a callable.
BlendSpec = Union[str, Sequence[float], Callable[[np.ndarray], np.ndarray]]
#: Faces of a mesh: a list of index sequences, an (F, k) array or Blender's
#: (loop vertex indices, loop totals) pair.
Faces = Union[Sequence[Sequence[int]], npt.ArrayLike, tuple]
#: A result: one shape for one time, a stack of shapes for several.
Shapes = np.ndarray
#: A quality report (see ``quality.quality_report``).
Report = dict
