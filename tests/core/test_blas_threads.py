"""The engines' preparations and solves never wake numpy's BLAS worker threads.

A 2-D matmul, dot, vdot or norm of a long array reaches OpenBLAS, which then wakes its
worker thread; the worker spins for tens of milliseconds of CPU after every such call
(more than the product is worth, and in Blender nothing can turn it off: numpy is loaded
before the add-on). The core uses einsum or broadcast products there instead
(``frames.rotate_points``, ``frames.long_dot``). Each test runs an engine at a size past
OpenBLAS's thresholds for threading (long vectors, (n, 3) by (3, 3) products with n past
about 3e4) between two settled snapshots of the threads Python did not start
(``tests.core.blas_probe``): a sleeping thread gains no CPU time and no context switches,
so the check is exact on a loaded machine, not a timing. Where the probe cannot see BLAS
threads (not Linux, OPENBLAS_NUM_THREADS=1, a BLAS without worker threads) the tests skip
with that reason, after a control product that does wake them elsewhere.
"""

import numpy as np
import pytest

from addon.core.mesh import MeshBlender
from addon.core.mesh_keys import MeshKeysBlender
from addon.core.polygon import blend_polyline
from addon.core.polyline_keys import blend_polyline_keys
from tests.core import blas_probe
from tests.shapes import bent_tube_keys


@pytest.fixture(scope="module")
def probe():
    """``blas_probe.foreign_work``, once a control shows that it sees BLAS threads wake."""
    if not blas_probe.available():
        pytest.skip("no /proc/self/task: the probe of BLAS threads needs Linux")
    v = np.random.default_rng(0).standard_normal(400_000)
    _, cpu, wakes = blas_probe.foreign_work(lambda: np.dot(v, v))
    if wakes == 0 and cpu == 0.0:
        pytest.skip("np.dot of a long vector woke no thread here (one BLAS thread, or a BLAS "
                    "without workers): nothing to guard against")
    return blas_probe.foreign_work


def assert_no_wakes(probe, fn):
    result, cpu, wakes = probe(fn)
    assert wakes == 0 and cpu == 0.0, (
        f"BLAS threads woke {wakes} time(s), {1e3 * cpu:.1f} ms of their CPU "
        "(a 2-D @ / dot / norm on a long array: use einsum, frames.rotate_points or "
        "frames.long_dot)")
    return result


def test_a_mesh_in_between_of_two_keys_wakes_no_blas_thread(probe):
    """Preparation (weld, frame and position multigrids, the keys' alignment), solves at one
    and at several times and the placement, on 3.2e4 vertices (6.4e4 triangles)."""
    (v0, v1), tris = bent_tube_keys(160, 200, (0.0, 150.0))
    blender = assert_no_wakes(probe, lambda: MeshBlender(v0, v1, tris))
    one = assert_no_wakes(probe, lambda: blender.at(0.5))
    several = assert_no_wakes(probe, lambda: blender.at(np.array([0.25, 0.5])))
    assert blender.last_report["frames"]["converged"]
    assert np.allclose(several[1], one, rtol=0.0, atol=1e-9 * np.ptp(v0, axis=0).max())


def test_a_mesh_through_three_keys_wakes_no_blas_thread(probe):
    keys, tris = bent_tube_keys(100, 100, (0.0, 90.0, 200.0))
    blender = assert_no_wakes(probe, lambda: MeshKeysBlender(keys, tris))
    assert_no_wakes(probe, lambda: blender.at(np.array([0.3, 0.8])))


def test_polylines_of_two_and_three_keys_wake_no_blas_thread(probe):
    s = np.linspace(0.0, 20.0, 30_000)
    p0 = np.c_[np.cos(s), np.sin(s), 0.1 * s]
    p1 = np.c_[np.cos(1.3 * s), np.sin(1.3 * s), 0.05 * s]
    times = np.linspace(0.0, 1.0, 24)
    assert_no_wakes(probe, lambda: blend_polyline(p0, p1, times))
    assert_no_wakes(probe, lambda: blend_polyline_keys([p0, p1, 1.1 * p0], times))
