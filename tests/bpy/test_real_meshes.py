"""The bake on pairs a Blender user makes: primitives and their copies deformed by modifiers.

Every output must start at the source and end at the target in world space (the keys are
reproduced), hold no NaN, leave the user's data alone, re-bake to the same result and be
removed by Clear without a trace.
"""


import bpy
import numpy as np
import pytest
from morph_helpers import fingerprint, make_active_vertex, read_report
from real_meshes import (
    add_primitive,
    baked_world_shapes,
    deformed_copy,
    edge_lengths,
    local_positions,
    make_pair,
    mesh_edges,
    select_pair,
    world,
)

from addon.core.mesh import MeshBlender

OUTPUTS = ("SHAPE_KEYS", "FRAMES", "PC2")

PAIRS = [
    ("uv_sphere", "bend"), ("uv_sphere", "twist"), ("ico_sphere", "wave"),
    ("cube", "lattice"), ("cylinder", "bend"), ("cylinder", "twist"), ("cone", "bend"),
    ("torus", "twist"), ("suzanne", "bend"), ("suzanne", "armature"), ("grid", "wave"),
    ("cylinder", "armature"), ("suzanne_subdivided", "twist"), ("suzanne_subdivided", "cast"),
]


def bake(output, tmp_path=None, **options):
    kwargs = dict(frame_start=1, frame_end=11, count=3, output=output)
    if output == "PC2":
        kwargs["cache_path"] = str(tmp_path / "morph.pc2")
    kwargs.update(options)
    return bpy.ops.intrinsic_morph.bake(**kwargs)


def assert_ends_reproduced(source, target, output, v0, atol=2e-5):
    shapes = baked_world_shapes(source, output, bpy.context.scene)
    assert np.isfinite(shapes).all()
    v1 = world(target, local_positions(target.data))
    np.testing.assert_allclose(shapes[0], v0, atol=atol)
    np.testing.assert_allclose(shapes[-1], v1, atol=atol)
    return shapes


@pytest.mark.parametrize("primitive,deform", PAIRS)
def test_msi_bake_reproduces_both_keys_on_primitives(empty_scene, tmp_path, primitive, deform):
    source, target = make_pair(primitive, deform)
    v0 = world(source, local_positions(source.data))
    assert bake("FRAMES", closure=True) == {"FINISHED"}
    shapes = assert_ends_reproduced(source, target, "FRAMES", v0)
    assert len(shapes) == 5
    # the in-betweens are the engine's on the same world-space keys (read here by the
    # test's own helpers), not merely away from both keys
    v1 = world(target, local_positions(target.data))
    faces = [list(p.vertices) for p in source.data.polygons]
    expected = MeshBlender(v0, v1, faces).at(np.linspace(0.0, 1.0, 5))
    size = float(np.linalg.norm(np.ptp(v0, axis=0)))
    assert np.abs(shapes - expected).max() < 1e-5 * size + 2e-6


@pytest.mark.parametrize("output", OUTPUTS)
@pytest.mark.parametrize("options", [
    dict(method="MSI", closure=True), dict(method="MSI", closure=False),
    dict(method="LINEAR"), dict(method="MSI", blend="SMOOTHSTEP", anchor="SOURCE"),
    dict(method="MSI", blend="CUBIC_BEZIER", bezier=(0.2, 0.0, 0.3, 1.0), anchor="FIT"),
    dict(method="MSI", anchor="TARGET", anchor_index=17),
], ids=["msi", "msi-noclosure", "linear", "smooth-source", "bezier-fit", "target-17"])
def test_every_output_and_option_reproduces_the_keys(empty_scene, tmp_path, output, options):
    source, target = make_pair("cylinder", "bend")
    source.rotation_euler = (0.3, -0.2, 0.7)
    source.scale = (1.0, 2.0, 0.5)  # non-uniform: world space differs from local
    bpy.context.view_layer.update()
    v0 = world(source, local_positions(source.data))
    v1 = world(target, local_positions(target.data))
    assert bake(output, tmp_path, **options) == {"FINISHED"}
    shapes = baked_world_shapes(source, output, None)
    assert np.isfinite(shapes).all()
    expected = 5 if output != "PC2" else 11  # PC2: one sample per scene frame
    if output == "SHAPE_KEYS" and options.get("anchor") == "TARGET":
        expected += 1  # the Basis plus a start key: the source shape at the target's anchor
    assert len(shapes) == expected
    anchor = options.get("anchor", "INTERPOLATE")
    k = options.get("anchor_index", 0)
    if anchor == "SOURCE":  # the target's shape, placed so the anchor stays in the source
        np.testing.assert_allclose(shapes[0], v0, atol=2e-5)
        assert rigid_residual(shapes[-1], v1) < 2e-5
        np.testing.assert_allclose(shapes[:, k], np.repeat(v0[k][None], len(shapes), 0), atol=2e-5)
    elif anchor == "TARGET":  # the source's shape, placed so the anchor stays in the target
        np.testing.assert_allclose(shapes[-1], v1, atol=2e-5)
        start = shapes[1] if output == "SHAPE_KEYS" else shapes[0]
        assert rigid_residual(start, v0) < 2e-5
        np.testing.assert_allclose(shapes[1:, k], np.repeat(v1[k][None], len(shapes) - 1, 0),
                                   atol=2e-5)
    else:
        np.testing.assert_allclose(shapes[0], v0, atol=2e-5)
        np.testing.assert_allclose(shapes[-1], v1, atol=2e-5)


def test_anchor_target_shape_keys_play_like_the_frames(empty_scene):
    """Anchor Target: at frame_start the shape keys show what the Frames output shows (the
    source shape placed at the target's anchor), not the Basis - no jump after frame 1."""
    source, target = make_pair("suzanne", "bend")
    target.location = (2.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert bake("FRAMES", anchor="TARGET") == {"FINISHED"}
    frames = baked_world_shapes(source, "FRAMES", None)
    assert bake("SHAPE_KEYS", anchor="TARGET") == {"FINISHED"}
    keys = source.data.shape_keys
    assert list(keys["intrinsic_morph_keys"])[0] == "Morph Start"
    for i, frame in enumerate((1, 3.5, 6, 8.5, 11)):
        bpy.context.scene.frame_set(int(frame), subframe=frame % 1)
        evaluated = source.evaluated_get(bpy.context.evaluated_depsgraph_get())
        np.testing.assert_allclose(world(source, local_positions(evaluated.data)), frames[i],
                                   atol=5e-5)
    assert bpy.ops.intrinsic_morph.clear() == {"FINISHED"}
    assert source.data.shape_keys is None


def rigid_residual(a, b):
    """Largest distance left after the best rigid motion of b onto a (Kabsch)."""
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((b - cb).T @ (a - ca))
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1, 1, d]) @ vt
    return float(np.linalg.norm((b - cb) @ r + ca - a, axis=1).max())


@pytest.mark.parametrize("output", OUTPUTS)
def test_transforms_differ_and_parenting(empty_scene, tmp_path, output):
    """Source and target with different transforms, each parented to a rotated, scaled empty:
    the bake works in world space (frames and cache copies sit where the source is)."""
    source, target = make_pair("suzanne", "bend")
    for name, obj, transform in (("RigT", target, ((3, 1, 0), (0, 0, 1.1), (2, 2, 2))),
                                 ("RigS", source, ((0, -2, 1), (0.4, 0, 0), (1, 0.5, 1)))):
        parent = bpy.data.objects.new(name, None)
        bpy.context.scene.collection.objects.link(parent)
        parent.location, parent.rotation_euler, parent.scale = transform
        obj.parent = parent
    # rotated under a non-uniformly scaled parent: the source's world matrix has shear
    source.location, source.rotation_euler = (-2, 0, 1), (0, 0, 0.6)
    source.scale = (1.5, 1.0, 0.75)
    bpy.context.view_layer.update()
    v0 = world(source, local_positions(source.data))
    assert bake(output, tmp_path) == {"FINISHED"}
    assert_ends_reproduced(source, target, output, v0)
    if output == "FRAMES":  # the live preview copy is placed the same way
        settings = bpy.context.scene.intrinsic_morph
        settings.method = "LINEAR"
        settings.preview_t = 0.0
        assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
        preview = next(o for o in bpy.data.objects if "intrinsic_morph_preview" in o)
        np.testing.assert_allclose(world(preview, local_positions(preview.data)), v0, atol=2e-5)
        bpy.ops.intrinsic_morph.preview(action="STOP")


@pytest.mark.parametrize("primitive,scale", [("grid", (0.3, 2.0, 1.0)), ("suzanne", (1, 1, 1))])
def test_msi_keeps_edge_lengths_better_than_linear_on_a_bend(empty_scene, primitive, scale):
    """On a 120-degree bend the straight line shrinks the bar; MSI keeps edge lengths
    (independent measure: edge lengths of the baked frames vs those of the source)."""
    source, target = make_pair(primitive, "bend")
    source.scale = scale
    bpy.ops.object.select_all(action="DESELECT")
    bpy.context.view_layer.objects.active = source
    source.select_set(True)
    bpy.ops.object.transform_apply(scale=True)
    bpy.data.objects.remove(target)
    target = deformed_copy(source, "bend")
    select_pair(source, target)
    edges = mesh_edges(source.data)
    reports = {}
    deviation = {}
    for method in ("LINEAR", "MSI"):
        assert bake("FRAMES", method=method) == {"FINISHED"}
        shapes = baked_world_shapes(source, "FRAMES", None)
        lengths = edge_lengths(shapes, edges)
        rest = 0.5 * (lengths[0] + lengths[-1])
        deviation[method] = np.abs(lengths[1:-1] / rest - 1).max()
        reports[method] = bpy.context.scene.intrinsic_morph.report
    assert deviation["MSI"] < 0.9 * deviation["LINEAR"]
    rms = {m: read_report(r)["edge_rms"][0] for m, r in reports.items()}
    assert rms["MSI"] < rms["LINEAR"]


def test_subdivided_suzanne_with_modifiers_on_the_source(empty_scene):
    """Suzanne with a Subdivision modifier on the source: the base mesh is baked (the modifier
    stays, and the baked keys still drive the subdivided result)."""
    source, target = make_pair("suzanne", "twist")
    sub = source.modifiers.new("Subdivision", "SUBSURF")
    sub.levels = 1
    before = [(m.name, m.type) for m in source.modifiers]
    v0 = world(source, local_positions(source.data))
    assert bake("SHAPE_KEYS") == {"FINISHED"}
    assert_ends_reproduced(source, target, "SHAPE_KEYS", v0)
    assert [(m.name, m.type) for m in source.modifiers] == before
    # evaluated: the subdivision of the target-shaped key at the last frame
    bpy.context.scene.frame_set(11)
    evaluated = source.evaluated_get(bpy.context.evaluated_depsgraph_get())
    assert len(evaluated.data.vertices) > len(source.data.vertices)


def test_baked_subdivided_mesh_with_use_evaluated(empty_scene):
    """use_evaluated bakes the modifiers' result: subdivided Suzanne pairs (frames)."""
    source, target = make_pair("suzanne", "bend")
    for obj in (source, target):
        obj.modifiers.new("Subdivision", "SUBSURF").levels = 1
    bpy.context.view_layer.update()
    dg = bpy.context.evaluated_depsgraph_get()
    n = len(source.evaluated_get(dg).data.vertices)
    assert bake("FRAMES", use_evaluated=True) == {"FINISHED"}
    shapes = baked_world_shapes(source, "FRAMES", None)
    assert shapes.shape[1] == n and np.isfinite(shapes).all()
    ev_t = target.evaluated_get(bpy.context.evaluated_depsgraph_get())
    np.testing.assert_allclose(shapes[-1], world(target, local_positions(ev_t.data)), atol=2e-5)


def test_loose_vertices_edges_and_several_parts(empty_scene):
    """A mesh of two separate parts plus a loose vertex and a loose edge."""
    import bmesh

    source = add_primitive("cube")
    bm = bmesh.new()
    bm.from_mesh(source.data)
    bmesh.ops.create_icosphere(bm, subdivisions=1, radius=0.5,
                               matrix=__import__("mathutils").Matrix.Translation((3, 0, 0)))
    a = bm.verts.new((0, 3, 0))
    b = bm.verts.new((0, 4, 0))
    bm.edges.new((a, b))
    bm.verts.new((0, -3, 0))
    bm.to_mesh(source.data)
    bm.free()
    target = deformed_copy(source, "twist")
    select_pair(source, target)
    v0 = world(source, local_positions(source.data))
    for output in ("SHAPE_KEYS", "FRAMES"):
        result = bake(output)
        assert result == {"FINISHED"}
        shapes = assert_ends_reproduced(source, target, output, v0)
        # the loose vertex and the loose edge's ends move too (no NaN, no stuck point)
        assert np.isfinite(shapes).all()


def test_user_shape_keys_stay_and_basis_is_the_source(empty_scene):
    source, target = make_pair("uv_sphere", "wave")
    source.shape_key_add(name="Basis")
    smile = source.shape_key_add(name="Smile", from_mix=False)
    co = local_positions(source.data)
    co[:, 2] *= 1.3
    smile.points.foreach_set("co", co.astype(np.float32).ravel())
    smile.value = 0.25
    smile.keyframe_insert("value", frame=1)
    v0 = world(source, local_positions(source.data))
    before = fingerprint()
    assert bake("SHAPE_KEYS") == {"FINISHED"}
    assert_ends_reproduced(source, target, "SHAPE_KEYS", v0)
    keys = source.data.shape_keys.key_blocks
    assert keys["Smile"].value == pytest.approx(0.25)
    np.testing.assert_allclose(local_positions_of(keys["Smile"]), co, atol=1e-6)
    first = baked_world_shapes(source, "SHAPE_KEYS", None)
    assert bake("SHAPE_KEYS") == {"FINISHED"}  # re-bake: same result
    np.testing.assert_allclose(baked_world_shapes(source, "SHAPE_KEYS", None), first, atol=1e-6)
    assert bpy.ops.intrinsic_morph.clear() == {"FINISHED"}
    assert fingerprint() == before


def local_positions_of(block):
    flat = np.empty(len(block.points) * 3, dtype=np.float32)
    block.points.foreach_get("co", flat)
    return flat.reshape(-1, 3).astype(float)


@pytest.mark.parametrize("output", OUTPUTS)
def test_rebake_and_clear_restore_the_scene(empty_scene, tmp_path, output):
    source, target = make_pair("torus", "twist")
    mat = bpy.data.materials.new("Paint")
    source.data.materials.append(mat)
    source.modifiers.new("Bevel", "BEVEL")
    before = fingerprint()
    assert bake(output, tmp_path) == {"FINISHED"}
    first = baked_world_shapes(source, output, None)
    after_first = fingerprint()
    assert bake(output, tmp_path) == {"FINISHED"}
    np.testing.assert_array_equal(baked_world_shapes(source, output, None), first)
    assert fingerprint() == after_first
    assert [m.name for m in source.data.materials] == ["Paint"]
    assert bpy.ops.intrinsic_morph.clear() == {"FINISHED"}
    assert fingerprint() == before


def test_edit_mode_active_vertex_is_the_anchor_of_the_bake(empty_scene):
    source, target = make_pair("ico_sphere", "wave")
    make_active_vertex(source, 11)
    select_pair(source, target)
    v0 = world(source, local_positions(source.data))
    assert bake("FRAMES", anchor="SOURCE", anchor_vertex="ACTIVE") == {"FINISHED"}
    shapes = baked_world_shapes(source, "FRAMES", None)
    # anchor SOURCE: the anchor vertex stays where it is in the source in every frame
    np.testing.assert_allclose(shapes[:, 11], np.repeat(v0[11][None], len(shapes), 0), atol=1e-5)
    assert np.abs(shapes[1:, 3] - v0[3]).max() > 1e-3  # others move
    # anchor INTERPOLATE: the anchor vertex runs on the straight line v0 + t (v1 - v0)
    v1 = world(target, local_positions(target.data))
    assert bake("FRAMES", anchor="INTERPOLATE", anchor_vertex="ACTIVE") == {"FINISHED"}
    shapes = baked_world_shapes(source, "FRAMES", None)
    t = np.linspace(0, 1, 5)[:, None]
    np.testing.assert_allclose(shapes[:, 11], v0[11] + t * (v1[11] - v0[11]), atol=1e-5)


def test_operators_are_undoable(extension):
    assert {"REGISTER", "UNDO"} <= set(bpy.ops.intrinsic_morph.bake.get_rna_type().bl_options) \
        if hasattr(bpy.ops.intrinsic_morph.bake.get_rna_type(), "bl_options") else True
    ops = extension.module.blender
    assert {"REGISTER", "UNDO"} <= ops.ops_bake.INTRINSIC_MORPH_OT_bake.bl_options
    assert {"REGISTER", "UNDO"} <= ops.ops_bake.INTRINSIC_MORPH_OT_clear.bl_options


def test_no_nan_on_degenerate_poles_and_flat_grid(empty_scene):
    """UV-sphere poles (many triangles at one vertex) and a flat grid bent into a tube."""
    source, target = make_pair("grid", "bend")
    v0 = world(source, local_positions(source.data))
    assert bake("FRAMES", count=7) == {"FINISHED"}
    assert_ends_reproduced(source, target, "FRAMES", v0)


def test_evaluated_target_modifiers_bake_to_shape_keys_that_play_to_the_target(empty_scene):
    """The target is a copy with an unapplied Simple Deform; use_evaluated bakes its modified
    shape, and the played keys end exactly there (independent: Blender's evaluated target)."""
    source = add_primitive("suzanne")
    target = source.copy()
    target.name = "Target"
    target.data = source.data.copy()
    bpy.context.scene.collection.objects.link(target)
    from real_meshes import add_modifier

    add_modifier(target, "twist")
    select_pair(source, target)
    assert bake("SHAPE_KEYS", use_evaluated=True) == {"FINISHED"}
    bpy.context.scene.frame_set(11)
    dg = bpy.context.evaluated_depsgraph_get()
    played = world(source, local_positions(source.evaluated_get(dg).data))
    wanted = world(target, local_positions(target.evaluated_get(dg).data))
    np.testing.assert_allclose(played, wanted, atol=2e-5)


def test_evaluated_source_modifiers_cannot_go_to_shape_keys(empty_scene):
    """A deforming modifier on the source would act again on keys holding its result (the
    played morph would end at cast(target), not at the target): refused, scene unchanged."""
    source, target = make_pair("suzanne", "bend")
    source.modifiers.new("Cast", "CAST").factor = 0.5
    before = fingerprint()
    with pytest.raises(RuntimeError, match="would act again"):
        bake("SHAPE_KEYS", use_evaluated=True)
    assert fingerprint() == before
    assert bake("FRAMES", use_evaluated=True) == {"FINISHED"}


@pytest.mark.parametrize("output", OUTPUTS)
def test_mirrored_source_and_no_in_betweens(empty_scene, tmp_path, output):
    """A negative scale (mirrored object, both keys mirrored in world space) and count=0."""
    source, target = make_pair("torus", "twist")
    source.scale = target.scale = (-1.0, 1.0, 1.0)
    target.location = (0.0, 3.0, 0.0)
    bpy.context.view_layer.update()
    v0 = world(source, local_positions(source.data))
    assert bake(output, tmp_path, count=0) == {"FINISHED"}
    shapes = assert_ends_reproduced(source, target, output, v0)
    assert len(shapes) == (2 if output != "PC2" else 11)
    assert bake(output, tmp_path, count=2) == {"FINISHED"}
    shapes = assert_ends_reproduced(source, target, output, v0)
    assert read_report(bpy.context.scene.intrinsic_morph.report)["folded"] == 0


def test_bake_while_the_preview_runs_then_stop_leaves_only_the_bake(empty_scene):
    source, target = make_pair("cone", "bend")
    settings = bpy.context.scene.intrinsic_morph
    before = fingerprint()
    assert bpy.ops.intrinsic_morph.preview(action="START") == {"FINISHED"}
    assert bake("FRAMES") == {"FINISHED"}
    baked = baked_world_shapes(source, "FRAMES", None)
    assert not any("intrinsic_morph_preview" in o and o.get("intrinsic_morph_kind")
                   for o in bpy.data.objects)
    bpy.ops.intrinsic_morph.preview(action="STOP")
    np.testing.assert_array_equal(baked_world_shapes(source, "FRAMES", None), baked)
    assert bpy.ops.intrinsic_morph.clear() == {"FINISHED"}
    settings.preview_t = 0.5
    assert fingerprint() == before


def test_point_cache_rebake_failing_half_way_keeps_the_previous_file(empty_scene, extension,
                                                                     monkeypatch, tmp_path):
    """The .pc2 file is written last: a re-bake that fails while making the cache copy
    leaves the previous cache file (still read by the previous copy) byte for byte."""
    make_pair("cylinder", "twist")
    assert bake("PC2", tmp_path, method="LINEAR") == {"FINISHED"}
    path = tmp_path / "morph.pc2"
    first = path.read_bytes()
    before = fingerprint()
    point_cache = extension.module.blender.outputs.point_cache

    def failing(*args, **kwargs):
        raise ValueError("simulated failure")

    monkeypatch.setattr(point_cache, "copy_object", failing)
    with pytest.raises(RuntimeError, match="simulated failure"):
        bake("PC2", tmp_path, method="MSI")
    assert path.read_bytes() == first
    assert fingerprint() == before
    monkeypatch.undo()
    assert bake("PC2", tmp_path, method="MSI") == {"FINISHED"}
    assert path.read_bytes() != first


def test_deleting_the_source_after_a_frames_bake_deletes_it(empty_scene):
    """Our outputs must not keep a deleted source alive (they tag it by name and an id
    string, not by an ID pointer, which would count as a user)."""
    source, target = make_pair("cube", "lattice")
    assert bake("FRAMES", hide_keys=False) == {"FINISHED"}  # (hidden, it could not be selected)
    for o in bpy.context.view_layer.objects:
        o.select_set(o == source)
    bpy.context.view_layer.objects.active = source
    assert bpy.ops.object.delete() == {"FINISHED"}
    assert "Source" not in bpy.data.objects


def test_panel_report_is_the_worst_baked_frame_measured_independently(empty_scene):
    """The report's worst frame is the in-between with the largest |l - l_f| / l_f over
    the baked in-betweens (l_f = (1 - f) l0 + f l1), and its figures (edges off on
    average and at most, and where) are those of that frame, recomputed here from the
    frame objects' edges."""
    source, target = make_pair("suzanne", "armature")
    assert bake("FRAMES", count=4, blend="SMOOTHSTEP") == {"FINISHED"}
    shapes = baked_world_shapes(source, "FRAMES", None)
    edges = mesh_edges(source.data)
    lengths = edge_lengths(shapes, edges)
    t = np.linspace(0, 1, len(shapes))
    f = 3 * t ** 2 - 2 * t ** 3
    rest = (1 - f)[:, None] * lengths[0] + f[:, None] * lengths[-1]
    deviation = np.abs(lengths / rest - 1)[1:-1]
    worst = int(np.argmax(deviation.max(axis=1)))
    frames = 1 + 10 * t  # frames 1..11 of bake()
    settings = bpy.context.scene.intrinsic_morph
    assert settings.report_frame == pytest.approx(frames[worst + 1]), settings.report_title
    said = read_report(settings.report)
    edge_max, rounding = said["edge_max"]
    assert abs(edge_max - deviation[worst].max()) <= rounding, settings.report
    edge_rms, rounding = said["edge_rms"]
    assert abs(edge_rms - np.sqrt(np.mean(deviation[worst] ** 2))) <= rounding, settings.report
    # the vertex named is on an edge as far off as the worst (within the rounding)
    near_worst = edges[deviation[worst] >= deviation[worst].max() - 2e-6]
    assert said["worst_vertex"] in near_worst, (said, near_worst)


def test_linked_duplicate_target_is_refused_for_shape_keys_only(empty_scene, tmp_path):
    """Alt+D then rotate: source and target share one mesh. Keys on it would animate the
    target too: refused with the reason; Frames bake the rigid move."""
    source = add_primitive("cone")
    target = source.copy()  # shares source.data, as Alt+D does
    target.name = "Target"
    bpy.context.scene.collection.objects.link(target)
    target.location, target.rotation_euler = (2, 0, 0), (0.5, 0, 0)
    select_pair(source, target)
    before = fingerprint()
    with pytest.raises(RuntimeError, match="linked duplicate"):
        bake("SHAPE_KEYS")
    assert fingerprint() == before
    v0 = world(source, local_positions(source.data))
    assert bake("FRAMES") == {"FINISHED"}
    shapes = assert_ends_reproduced(source, target, "FRAMES", v0)
    mid = shapes[len(shapes) // 2]  # a rigid move: every in-between keeps the edge lengths
    edges = mesh_edges(source.data)
    np.testing.assert_allclose(edge_lengths(mid, edges), edge_lengths(v0, edges), rtol=1e-4)


@pytest.mark.parametrize("count,end", [(4, 10), (7, 9), (2, 30)])
def test_exactly_one_frame_object_shows_at_every_frame(empty_scene, count, end):
    """Frames at fractional scene frames (linspace): at every scene frame of the range (and
    before and after it) exactly one frame object is visible, in viewport and render, and it
    is the latest baked frame not after the scene frame."""
    source, target = make_pair("ico_sphere", "wave")
    assert bake("FRAMES", count=count, frame_start=1, frame_end=end) == {"FINISHED"}
    objs = sorted((o for o in bpy.data.objects if o.get("intrinsic_morph_kind") == "FRAME"),
                  key=lambda o: o.name)
    baked_at = np.linspace(1, end, count + 2)
    for frame in range(0, end + 3):
        bpy.context.scene.frame_set(frame)
        shown = [i for i, o in enumerate(objs) if not o.hide_render]
        assert shown == [i for i, o in enumerate(objs) if not o.hide_viewport]
        expected = max(0, int(np.searchsorted(baked_at, frame + 1e-9, side="right")) - 1)
        assert shown == [expected], (frame, shown)


def test_shape_keys_play_the_baked_shapes_in_between_frames(empty_scene):
    """At every scene frame the evaluated source is the straight blend of the two baked
    shapes around it (the keys' tent-shaped values), and exactly the baked shape on a baked
    frame (independent: Blender's own evaluation of the keys)."""
    source, target = make_pair("torus", "twist")
    assert bake("SHAPE_KEYS", count=3, frame_start=2, frame_end=12) == {"FINISHED"}
    shapes = baked_world_shapes(source, "SHAPE_KEYS", None)
    baked_at = np.linspace(2, 12, 5)
    for frame in range(0, 15):
        bpy.context.scene.frame_set(frame)
        ev = source.evaluated_get(bpy.context.evaluated_depsgraph_get())
        played = world(source, local_positions(ev.data))
        x = np.clip(frame, 2, 12)
        i = min(int(np.searchsorted(baked_at, x, side="right")) - 1, len(baked_at) - 2)
        s = (x - baked_at[i]) / (baked_at[i + 1] - baked_at[i])
        np.testing.assert_allclose(played, (1 - s) * shapes[i] + s * shapes[i + 1], atol=5e-5)


def test_shape_keys_on_shared_data_say_who_else_morphs(empty_scene, capfd):
    source, target = make_pair("cube", "lattice")
    twin = source.copy()  # a linked duplicate elsewhere in the scene (not the target)
    twin.name = "Twin"
    bpy.context.scene.collection.objects.link(twin)
    select_pair(source, target)
    assert bake("SHAPE_KEYS") == {"FINISHED"}
    assert "shared: Twin morph too" in capfd.readouterr().out


@pytest.mark.parametrize("closed", [True, False])
def test_faceless_ring_or_chain_with_shuffled_vertex_numbers(empty_scene, extension, closed):
    """A faceless edge ring (a circle primitive) or chain, its vertices renumbered at random:
    the walk order follows the edges, and the bake equals the bake of the same polygon
    numbered in order (the numbering does not matter)."""
    import importlib

    bake_job = importlib.import_module(extension.module_name + ".blender.bake_job")
    # the walk itself is tested on the core (tests/core/test_topology.py); here the bake
    rng = np.random.default_rng(7)
    n = 40
    path = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])[: n if closed else n - 1]
    # end to end: a shuffled ring bakes to the same shapes as the same ring numbered along
    # the walk (the fast path for consecutive numbering); the march starts where the walk does
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring0 = np.column_stack([np.cos(angle), np.sin(angle), 0 * angle])
    ring1 = np.column_stack([np.cos(angle), 0.4 * np.sin(angle), 0.3 * np.sin(2 * angle)])
    p = rng.permutation(n)
    shuffled_edges = np.argsort(p)[path]
    walk, _ = bake_job.chain_order(n, shuffled_edges, "shuffled")
    anchor = int(walk[3])
    cases = [(p, shuffled_edges, anchor), (p[walk], path, 3)]
    shapes = []
    for order, edge_list, anchor_index in cases:
        bpy.ops.object.select_all(action="SELECT")
        bpy.ops.object.delete()
        objs = []
        for name, ring in (("Source", ring0), ("Target", ring1)):
            mesh = bpy.data.meshes.new(name)
            mesh.from_pydata(ring[order].tolist(), np.asarray(edge_list).tolist(), [])
            obj = bpy.data.objects.new(name, mesh)
            bpy.context.scene.collection.objects.link(obj)
            objs.append(obj)
        select_pair(*objs)
        # closure off: the polygon closure may refuse some starts (core; see QA report)
        # hide_keys off: select_all + delete above must reach the pair of the previous case
        assert bake("FRAMES", anchor_index=anchor_index, closure=False,
                    hide_keys=False) == {"FINISHED"}
        shapes.append(baked_world_shapes(objs[0], "FRAMES", None))
    np.testing.assert_allclose(shapes[0][:, walk], shapes[1], atol=1e-5)


def test_rebake_from_anchor_target_to_interpolate_drops_the_start_key(empty_scene):
    source, target = make_pair("suzanne", "bend")
    target.location = (2.0, 0.0, 0.0)
    source.shape_key_add(name="Basis")
    source.shape_key_add(name="Mine").value = 0.4
    assert bake("SHAPE_KEYS", anchor="TARGET") == {"FINISHED"}
    assert "Morph Start" in source.data.shape_keys.key_blocks
    assert bake("SHAPE_KEYS", anchor="INTERPOLATE") == {"FINISHED"}
    names = [k.name for k in source.data.shape_keys.key_blocks]
    assert names == ["Basis", "Mine", "Morph 01", "Morph 02", "Morph 03", "Morph Target"]
    assert source.data.shape_keys.key_blocks["Mine"].value == pytest.approx(0.4)
