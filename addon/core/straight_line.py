"""The straight-line in-between, v0 + f(t) (v1 - v0): what Blender's shape keys do.

The engine offers it beside the intrinsic methods so that a bake can be compared with what
the user would get without this extension, with the same timing f(t).
"""

import numpy as np


class LinearBlender:
    """Straight-line in-betweens of two keys of one shape (any array shape).

    ``blend`` is f(t) (``core.blend_functions.blend_function``); ``.at(t)`` for one time.
    """

    def __init__(self, v0, v1, blend):
        self.v0 = np.asarray(v0, dtype=np.float64)
        self.delta = np.asarray(v1, dtype=np.float64) - self.v0
        self.blend = blend

    def at(self, t):
        return self.v0 + float(self.blend(t)) * self.delta
