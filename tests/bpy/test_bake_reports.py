"""The bake says so when an in-between is worse than the straight line, and where."""

import bpy
import numpy as np
from real_meshes import baked_world_shapes, select_pair


def crumpled_sheet_pair():
    """A noisy sheet creased by 100 degrees: at some t its in-between is worse than the
    straight line's (an edge further off its length; slivers that fold)."""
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
    """Triangles folded against their neighbours in ``points`` but in neither key (the
    quality report's rule, written out here: normals of edge neighbours at > 90 degrees)."""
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
    return int(np.count_nonzero(2 * count > degree))


def worst_edge(points, v0, v1, tris, t):
    """The largest relative deviation of an edge's length from its blended length
    (1 - t) l0 + t l1 (the quality report's rule, written out here) and that edge's ends."""
    edges = np.unique(np.sort(np.r_[tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]], axis=1),
                      axis=0)
    length = lambda p: np.linalg.norm(p[edges[:, 1]] - p[edges[:, 0]], axis=1)  # noqa: E731
    target = (1 - t) * length(v0) + t * length(v1)
    deviation = np.abs(length(points) - target) / target
    worst = int(np.argmax(deviation))
    return float(deviation[worst]), set(edges[worst].tolist())


def test_a_bake_worse_than_the_straight_line_says_so(empty_scene):
    v0, v1, tris = crumpled_sheet_pair()
    source, target = mesh_object("Source", v0, tris), mesh_object("Target", v1, tris)
    select_pair(source, target)
    assert bpy.ops.intrinsic_morph.bake(frame_start=1, frame_end=5, count=3,
                                        output="FRAMES") == {"FINISHED"}
    report = bpy.context.scene.intrinsic_morph.report
    assert "worse than the straight line at frame 2" in report, report
    # the frame it names (t = 0.25, the second baked shape) is worse than the straight line
    # at the same t in what the message says, measured here from the baked shape
    x = baked_world_shapes(source, "FRAMES", None)[1]
    t = 0.25
    line = (1 - t) * v0 + t * v1
    said = 0
    if "folded triangles" in report:
        said += 1
        assert folds(x, v0, v1, tris) > folds(line, v0, v1, tris)
        vertex = int(report.split("near vertex ")[1].split()[0].rstrip(")"))
        assert 0 <= vertex < len(v0)
    if "off its length" in report:
        said += 1
        got, ends = worst_edge(x, v0, v1, tris, t)
        line_worst, _ = worst_edge(line, v0, v1, tris, t)
        assert got > line_worst
        percent = int(report.split("an edge ")[1].split("%")[0])
        assert abs(percent - 100 * got) <= 1, (percent, got)
        line_percent = int(report.split("(straight line ")[1].split("%")[0])
        assert abs(line_percent - 100 * line_worst) <= 1, (line_percent, line_worst)
        vertex = int(report.split("at vertex ")[1].split()[0].rstrip(")"))
        assert vertex in ends, (vertex, ends)
    assert said, report


def test_a_bake_no_worse_than_the_straight_line_has_no_warning(empty_scene):
    v0, v1, tris = crumpled_sheet_pair()
    v1 = v0 + np.array([0.5, 0.0, 0.0])  # a plain move: the in-between is exact
    source, target = mesh_object("Source", v0, tris), mesh_object("Target", v1, tris)
    select_pair(source, target)
    assert bpy.ops.intrinsic_morph.bake(frame_start=1, frame_end=5, count=3,
                                        output="FRAMES") == {"FINISHED"}
    assert "worse than the straight line" not in bpy.context.scene.intrinsic_morph.report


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
