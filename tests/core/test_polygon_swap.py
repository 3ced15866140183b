"""Swapping the keys: blend(p1, p0, 1 - t) is blend(p0, p1, t) for 3-D polylines, open and
closed, with both frame conventions. With transport frames the pair's start frames used to
be fitted one onto the other (key 1 turned to match key 0), which moved the swapped
in-between by up to the size; each key now takes half the turn.

Without closure the swap is exact to rounding at every f. With closure it is too, except
where lengths within the bounds cannot close the chain (see ``plz.bounded_closure``):
there the lengths depend on where the dual iteration stops, and one closed osculating pair
of this test set moves by 4.5 % of its size at f = 0.5 (not at the times tested here)."""

import numpy as np
import pytest

from addon import core
from tests.core.fuzz_cases import _deform, _loop, _walk, size_of


@pytest.mark.parametrize("frame", ["transport", "osculating"])
@pytest.mark.parametrize("closed", [False, True])
def test_swapped_keys_give_the_same_in_between(frame, closed):
    rng = np.random.default_rng(17)
    worst = 0.0
    for _ in range(40):
        n = int(rng.integers(3, 25))
        p0 = _loop(rng, n, 3) if closed else _walk(rng, n, 3, rng.uniform(0.05, 1.0))
        p1 = _deform(rng, p0, rng.uniform(0, 1)) if rng.random() < 0.6 else \
            (_loop(rng, n, 3) if closed else _walk(rng, n, 3, rng.uniform(0.05, 1.0)))
        t = np.array([0.2, 0.5, 0.7])
        a = core.blend_polyline(p0, p1, t, closed=closed, frame=frame)
        b = core.blend_polyline(p1, p0, 1.0 - t, closed=closed, frame=frame)
        worst = max(worst, np.abs(a - b).max() / size_of(p0, p1))
    assert worst < 1e-9
