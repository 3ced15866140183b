"""Checks of arguments shared by several engines, with messages that name the argument."""

from .errors import MorphError


def cyclic_pair(cyclic, caller=None):
    """``cyclic`` (or any flag pair) as two booleans (u, v); MorphError otherwise, its
    message prefixed by ``caller`` when given."""
    try:
        pair = tuple(bool(c) for c in cyclic)
    except TypeError:
        pair = ()
    if len(pair) != 2:
        prefix = f"{caller}: " if caller else ""
        raise MorphError(f"{prefix}cyclic must be two booleans (u, v), got {cyclic!r}")
    return pair
