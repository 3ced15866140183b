"""The one exception type of the core.

``MorphError`` is a ``ValueError``: callers that only know Python's built-ins still catch it,
and the bpy layer reports ``str(err)`` to the user verbatim, so messages must say what is
wrong and where (vertex, edge, spline index).
"""


class MorphError(ValueError):
    """Input the engine cannot blend, or a result it refuses to return."""
