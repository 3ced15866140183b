"""The bake says so when an in-between is worse than the straight line, and where."""

import re

import bpy
import numpy as np
import pytest
from real_meshes import baked_world_shapes, select_pair


def crumpled_sheet_pair():
    """A noisy sheet creased by 100 degrees: its slivers fold in the least squares at some t
    where the straight line's do not (a case the repair cannot fully mend)."""
    n = 12
    u, w = np.meshgrid(np.linspace(-1, 1, 2 * n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    pts = np.c_[u.ravel(), w.ravel(), np.zeros(u.size)]
    idx = np.arange(u.size).reshape(u.shape)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    x = np.maximum(pts[:, 0], 0.0)
    angle = np.radians(100)
    creased = pts.copy()
    creased[:, 0] = np.where(pts[:, 0] > 0, x * np.cos(angle), pts[:, 0])
    creased[:, 2] = np.where(pts[:, 0] > 0, x * np.sin(angle), 0.0)
    rng = np.random.default_rng(0)
    v0 = pts + 0.04 * rng.standard_normal(pts.shape)
    v1 = creased + 0.08 * rng.standard_normal(pts.shape)
    return v0, v1, tris


def mesh_object(name, verts, tris):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in verts], [], [tuple(int(i) for i in t) for t in tris])
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def folds(points, v0, v1, tris):
    """(T,) mask of the triangles folded against their neighbours in ``points`` but in neither
    key (the quality report's rule, written out here: normals of edge neighbours at > 90
    degrees, against more than half of a triangle's neighbours)."""
    def normals(p):
        return np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]])
    edge_owner = {}
    for t, tri in enumerate(tris):
        for k in range(3):
            edge_owner.setdefault(tuple(sorted((tri[k], tri[(k + 1) % 3]))), []).append(t)
    pairs = np.array([o for o in edge_owner.values() if len(o) == 2])
    n, n0, n1 = normals(points), normals(v0), normals(v1)
    facing = lambda m: np.sum(m[pairs[:, 0]] * m[pairs[:, 1]], axis=1)  # noqa: E731
    bad = (facing(n) < 0) & (facing(n0) > 0) & (facing(n1) > 0)
    count = np.bincount(pairs[bad].ravel(), minlength=len(tris))
    degree = np.bincount(pairs.ravel(), minlength=len(tris))
    return 2 * count > degree


def edge_deviations(points, v0, v1, tris, t):
    """The edges (E, 2) of the triangles and their relative length deviations from the
    blend of the keys' lengths, computed here from the positions."""
    edges = np.unique(np.sort(np.r_[tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]],
                              axis=1), axis=0)
    length = lambda p: np.linalg.norm(p[edges[:, 1]] - p[edges[:, 0]], axis=1)  # noqa: E731
    target = (1 - t) * length(v0) + t * length(v1)
    return edges, np.abs(length(points) - target) / target


EDGE_SAID = re.compile(r"an edge (\d+)% longer or shorter than it should be at vertex (\d+) "
                       r"\(the straight line's worst (\d+)%\)")
RMS_SAID = re.compile(r"edges ([\d.]+)% off their length on average \(the straight "
                      r"line's ([\d.]+)%\), most at vertex (\d+)")
FOLDS_SAID = re.compile(r"(\d+) triangles? folded over where the straight line has none, "
                        r"near vertex (\d+)")


def said_by_frame(warning):
    """{frame number: text said of it} of a bake's 'worse than the straight line' warning
    (alone, or the last sentence of the panel's report), and the count of in-betweens it
    says are worse."""
    text = re.split(r"[wW]orse than the straight line ", warning, maxsplit=1)[1]
    text = text.removesuffix(".")
    total = re.search(r" \((\d+) in-betweens in all\)$", text)
    text = text[:total.start()] if total else text
    said = {}
    for clause in text.split("; "):
        frame, what = re.fullmatch(r"at frame (\d+): (.*)", clause).groups()
        said[int(frame)] = what
    return said, int(total.group(1)) if total else 1


def test_a_bake_worse_than_the_straight_line_says_what_where_and_when(empty_scene):
    """The bake's warning names, for each thing worse than the straight line, the frame where
    it is worst and a vertex there; every figure, vertex and count in it is checked against
    the baked shapes measured here, and every in-between worse than the straight line (by
    this direct measure) is counted."""
    v0, v1, tris = crumpled_sheet_pair()
    source, target = mesh_object("Source", v0, tris), mesh_object("Target", v1, tris)
    select_pair(source, target)
    assert bpy.ops.intrinsic_morph.bake(frame_start=1, frame_end=5, count=3,
                                        output="FRAMES") == {"FINISHED"}
    report = bpy.context.scene.intrinsic_morph.report
    assert "Worse than the straight line at frame " in report, report
    said, total = said_by_frame(report)
    shapes = baked_world_shapes(source, "FRAMES", None)
    measured = {}  # frame -> what this test measures of the in-between there
    for frame in (2, 3, 4):
        t = (frame - 1) / 4
        x, line = shapes[frame - 1], (1 - t) * v0 + t * v1
        edges, dev = edge_deviations(x, v0, v1, tris, t)
        _, line_dev = edge_deviations(line, v0, v1, tris, t)
        new = folds(x, v0, v1, tris) & ~folds(line, v0, v1, tris)
        measured[frame] = dict(edges=edges, dev=dev, line_dev=line_dev, new=new)
    worse = [m for m in measured.values()
             if m["dev"].max() > m["line_dev"].max() or m["new"].any()
             or np.mean(m["dev"] ** 2) > np.mean(m["line_dev"] ** 2)]
    assert total == len(worse), report
    # this pair was made for folds the straight line does not have (the repair leaves some)
    assert any(FOLDS_SAID.search(what) for what in said.values()), report
    for frame, what in said.items():
        m = measured[frame]
        if hit := EDGE_SAID.search(what):
            percent, vertex, line_percent = (int(g) for g in hit.groups())
            assert abs(percent - 100 * m["dev"].max()) <= 0.6, report
            assert abs(line_percent - 100 * m["line_dev"].max()) <= 0.6, report
            assert vertex in m["edges"][m["dev"] > m["dev"].max() - 1e-4], report
            # named where it is worst among the in-betweens worse in it
            assert m["dev"].max() >= max(o["dev"].max() for o in measured.values()
                                         if o["dev"].max() > o["line_dev"].max()) - 1e-4
        if hit := RMS_SAID.search(what):
            percent, line_percent = float(hit.group(1)), float(hit.group(2))
            assert abs(percent - 100 * np.sqrt(np.mean(m["dev"] ** 2))) <= 0.06, report
            assert abs(line_percent - 100 * np.sqrt(np.mean(m["line_dev"] ** 2))) <= 0.06
        if hit := FOLDS_SAID.search(what):
            count, vertex = int(hit.group(1)), int(hit.group(2))
            assert count == int(m["new"].sum()) > 0, report
            assert vertex in tris[m["new"]], report
            assert count == max(int(o["new"].sum()) for o in measured.values())


def test_the_warning_says_edges_are_off_on_average_and_where(extension):
    """An in-between whose edges are each within the straight line's worst but off by more on
    average: the warning says so in those words, with the frame, both averages and a
    vertex of its worst edge (figures computed here from the shapes)."""
    import importlib

    bake_mesh = importlib.import_module(extension.module_name + ".blender.bake_mesh")
    n = 6
    u, w = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    v0 = np.c_[u.ravel(), w.ravel(), np.zeros(u.size)]
    v1 = v0 * [1.5, 1.0, 1.0]  # the straight line's diagonals come out short, the rest exact
    idx = np.arange(u.size).reshape(u.shape)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    times = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    lines = [(1 - t) * v0 + t * v1 for t in times]
    middle_line = edge_deviations(lines[2], v0, v1, tris, 0.5)[1]
    positions = np.stack(lines)
    positions[2] = lines[2] * (1.0 + 0.9 * middle_line.max())  # every edge 0.9 x that off
    faces = (tris.ravel(), np.full(len(tris), 3))
    out = bake_mesh.worst_quality(positions, v0, v1, faces, lambda t: t, times,
                                  frame_numbers=np.array([10.0, 11.0, 12.0, 13.0, 14.0]))
    edges, dev = edge_deviations(positions[2], v0, v1, tris, 0.5)
    assert dev.max() <= middle_line.max()  # no edge worse than the straight line's worst
    said, total = said_by_frame(out["warning"])
    assert total == 1 and list(said) == [12], out["warning"]
    hit = RMS_SAID.search(said[12])
    assert hit and not EDGE_SAID.search(said[12]) and not FOLDS_SAID.search(said[12])
    assert float(hit.group(1)) == pytest.approx(100 * np.sqrt(np.mean(dev ** 2)), abs=0.06)
    assert float(hit.group(2)) == pytest.approx(100 * np.sqrt(np.mean(middle_line ** 2)),
                                                abs=0.06)
    assert int(hit.group(3)) in edges[dev > dev.max() - 1e-9]


def test_a_bake_no_worse_than_the_straight_line_has_no_warning(empty_scene):
    v0, v1, tris = crumpled_sheet_pair()
    v1 = v0 + np.array([0.5, 0.0, 0.0])  # a plain move: the in-between is exact
    source, target = mesh_object("Source", v0, tris), mesh_object("Target", v1, tris)
    select_pair(source, target)
    assert bpy.ops.intrinsic_morph.bake(frame_start=1, frame_end=5, count=3,
                                        output="FRAMES") == {"FINISHED"}
    report = bpy.context.scene.intrinsic_morph.report
    assert report.startswith("Edges off by"), report
    assert "worse than the straight line" not in report.lower(), report


def chain_object(name, points):
    mesh = bpy.data.meshes.new(name)
    edges = [(i, i + 1) for i in range(len(points) - 1)]
    mesh.from_pydata([tuple(p) for p in points], edges, [])
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def test_a_planar_three_vertex_chain_stays_in_its_plane(empty_scene):
    """A faceless chain turning left blended into one turning right (all in z = 0): every
    baked shape key stays in the plane, as the planar algorithm of 19.2 has it."""
    source = chain_object("Source", [(0, 0, 0), (1, 0, 0), (1.5, 0.8, 0)])
    target = chain_object("Target", [(0, 0, 0), (1, 0, 0), (1.9, -0.2, 0)])
    select_pair(source, target)
    assert bpy.ops.intrinsic_morph.bake(frame_start=1, frame_end=5, count=3,
                                        output="SHAPE_KEYS") == {"FINISHED"}
    shapes = baked_world_shapes(source, "SHAPE_KEYS", None)
    assert len(shapes) == 5
    assert np.abs(shapes[:, :, 2]).max() < 1e-6
    # and the middle one turns between the two: its last point between the keys' last
    assert 1.5 < shapes[2][2, 0] < 1.9 and -0.2 < shapes[2][2, 1] < 0.8


def test_a_two_vertex_chain_bakes(empty_scene):
    """One edge is one chain (it used to be refused as 'not one chain')."""
    source = chain_object("Source", [(0, 0, 0), (1, 0, 0)])
    target = chain_object("Target", [(0, 0, 0), (0, 1, 0)])
    select_pair(source, target)
    assert bpy.ops.intrinsic_morph.bake(frame_start=1, frame_end=5, count=3,
                                        output="SHAPE_KEYS") == {"FINISHED"}
    shapes = baked_world_shapes(source, "SHAPE_KEYS", None)
    assert np.allclose(shapes[2][1], [np.sqrt(0.5), np.sqrt(0.5), 0.0], atol=1e-5)


def test_a_faceless_mesh_of_two_chains_is_refused_saying_what_is_supported(empty_scene):
    """Two separate chains of edges in one object are not one polyline: the bake names the
    object, says what is wrong and what it can morph, and changes nothing."""
    import pytest

    def two_chains(name, lift):
        mesh = bpy.data.meshes.new(name)
        points = [(0, 0, 0), (1, 0, lift), (2, 0, 0), (0, 2, 0), (1, 2, lift), (2, 2, 0)]
        mesh.from_pydata(points, [(0, 1), (1, 2), (3, 4), (4, 5)], [])
        obj = bpy.data.objects.new(name, mesh)
        bpy.context.scene.collection.objects.link(obj)
        return obj

    source, target = two_chains("Source", 0.0), two_chains("Target", 0.5)
    select_pair(source, target)
    before = (len(bpy.data.objects), len(bpy.data.meshes), source.data.shape_keys)
    with pytest.raises(RuntimeError, match="'Source' has no faces, and its edges and vertices "
                                           "make 2 separate pieces: .*one chain or one ring"):
        bpy.ops.intrinsic_morph.bake(frame_start=1, frame_end=5, count=3, output="SHAPE_KEYS")
    assert (len(bpy.data.objects), len(bpy.data.meshes), source.data.shape_keys) == before


def test_a_nan_target_vertex_is_named_and_nothing_changes(empty_scene):
    """A straight-line bake used to blame 'the in-between'; every method now names the
    object and the vertex, and the scene is left as it was."""
    import pytest

    v0, v1, tris = crumpled_sheet_pair()
    v1 = v1.copy()
    v1[7, 2] = np.nan
    source, target = mesh_object("Source", v0, tris), mesh_object("Target", v1, tris)
    select_pair(source, target)
    before = (len(bpy.data.objects), len(bpy.data.meshes), source.data.shape_keys)
    for method in ("LINEAR", "MSI"):
        with pytest.raises(RuntimeError, match="'Target': vertex 7 has a non-finite coordinate"):
            bpy.ops.intrinsic_morph.bake(frame_start=1, frame_end=5, count=3, method=method,
                                         output="SHAPE_KEYS")
        assert (len(bpy.data.objects), len(bpy.data.meshes), source.data.shape_keys) == before
