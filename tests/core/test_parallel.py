"""core.parallel: tasks on threads give what the plain loop gives, errors included."""

import threading

import numpy as np
import pytest

from addon.core import MeshBlender, MorphError, parallel
from tests.shapes import cylinder_grid


@pytest.fixture
def threaded(monkeypatch):
    """Threads for any size (the real threshold keeps small test meshes inline)."""
    monkeypatch.setattr(parallel, "MIN_PARALLEL_SIZE", 0)
    monkeypatch.delenv("INTRINSIC_MORPH_THREADS", raising=False)
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 8)


def test_map_tasks_runs_on_threads_and_keeps_order(threaded):
    names = parallel.map_tasks(lambda k: (k, threading.current_thread().name), range(2), size=1)
    assert [k for k, _ in names] == [0, 1]
    assert all(name != threading.main_thread().name for _, name in names)


def test_thread_count_by_cpus_and_environment(monkeypatch):
    monkeypatch.delenv("INTRINSIC_MORPH_THREADS", raising=False)
    for cpus, threads in ((1, 1), (2, 1), (3, 1), (4, 2), (64, 2)):
        monkeypatch.setattr(parallel.os, "cpu_count", lambda: cpus)
        assert parallel.thread_count() == threads
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: None)  # unknown
    assert parallel.thread_count() == 1
    monkeypatch.setenv("INTRINSIC_MORPH_THREADS", "2")
    assert parallel.thread_count() == 2


def test_small_tasks_and_single_thread_run_inline(monkeypatch):
    main = threading.main_thread().name
    assert parallel.map_tasks(lambda k: threading.current_thread().name, [0, 1], size=10) == [main] * 2
    monkeypatch.setenv("INTRINSIC_MORPH_THREADS", "1")
    assert parallel.thread_count() == 1
    big = parallel.MIN_PARALLEL_SIZE
    assert parallel.map_tasks(lambda k: threading.current_thread().name, [0, 1], size=big) == [main] * 2
    monkeypatch.setenv("INTRINSIC_MORPH_THREADS", "junk")
    assert parallel.thread_count() == 1


def test_errors_propagate_from_threads(threaded):
    def fail(k):
        if k == 1:
            raise MorphError("vertex 3 has a non-finite coordinate")
        return k

    with pytest.raises(MorphError, match="vertex 3"):
        parallel.map_tasks(fail, [0, 1], size=1)
    job = parallel.Background(1, fail, 1)
    with pytest.raises(MorphError, match="vertex 3"):
        job.result()
    with parallel.Background(1, lambda: threading.current_thread().name) as job:
        assert job.result() != threading.main_thread().name


def test_threaded_mesh_blender_equals_single_threaded(threaded, monkeypatch):
    v0, faces = cylinder_grid(12, 9, 1.0, 3.0)
    v1 = v0 * np.array([1.5, 0.7, 1.0]) + 0.1 * np.sin(v0[:, [2, 0, 1]])
    on = MeshBlender(v0, v1, faces, closure=False)
    monkeypatch.setenv("INTRINSIC_MORPH_THREADS", "1")
    off = MeshBlender(v0, v1, faces, closure=False)
    for a, b in zip(on.codes, off.codes):
        np.testing.assert_array_equal(a.local, b.local)
    np.testing.assert_array_equal(on.plan.parents, off.plan.parents)
    np.testing.assert_array_equal(on.at(0.4), off.at(0.4))
