"""Bakes through K keys: the shape keys of one object and the panel's Object list.

Every bake is compared with ``core.MeshKeysBlender`` run here on the same world-space keys
(read from the scene by this test, not by the add-on), at the frames' times computed here.
"""

import importlib
import math

import bpy
import numpy as np
import pytest
from morph_helpers import build_scene, fingerprint, key_positions, world_positions
from real_meshes import baked_world_shapes

from addon.core import MeshKeysBlender

KEY_FRAMES = (1, 9, 17, 25)


def _world(obj, local):
    m = np.array(obj.matrix_world)
    return local @ m[:3, :3].T + m[:3, 3]


def _bake(**options):
    """The operator as a script calls it: the Keys source is the panel's unless given."""
    return bpy.ops.intrinsic_morph.bake(**options)


def _fcurves(id_data):
    anim = id_data.animation_data
    action = anim.action
    if hasattr(action, "layers") and getattr(anim, "action_slot", None) is not None:
        from bpy_extras import anim_utils

        return anim_utils.action_get_channelbag_for_slot(action, anim.action_slot).fcurves
    return action.fcurves


def _faces(obj):
    return [list(p.vertices) for p in obj.data.polygons]


def _shape_key_scene(scene):
    source, _ = build_scene("bending_arm_keys")
    scene.intrinsic_morph.key_source = "SHAPE_KEYS"
    blocks = source.data.shape_keys.key_blocks
    keys = [_world(source, key_positions(b)) for b in blocks]
    return source, keys


def _frames(key_frames, count, end=None):
    """Baked frames: every key's and ``count`` in-betweens between consecutive keys."""
    ends = list(key_frames) + ([end] if end is not None else [])
    out = [f for a, b in zip(ends[:-1], ends[1:]) for f in np.linspace(a, b, count + 2)[:-1]]
    return np.array(out + [ends[-1]], dtype=float)


def _core(keys, faces, key_frames, frames, end=None, **options):
    start, stop = key_frames[0], (end if end is not None else key_frames[-1])
    times = (np.asarray(key_frames, float) - start) / (stop - start)
    blender = MeshKeysBlender(keys, faces, times=times, **options)
    return blender.at((np.asarray(frames) - start) / (stop - start))


def _bent_objects(scene, angles, frames, spacing=3.0):
    """Copies of the arm bent by ``angles`` (degrees), each moved along y, in the list."""
    source, _ = build_scene("bending_bar")
    flat = np.empty(len(source.data.vertices) * 3, dtype=np.float32)
    source.data.vertices.foreach_get("co", flat)
    straight = flat.reshape(-1, 3).astype(float)
    from intrinsic_morph_make_scenes import bend  # registered by build_scene

    objects = []
    for i, degrees in enumerate(angles):
        obj = source.copy()
        obj.data = source.data.copy()
        obj.name = f"Key {i}"
        co = straight if degrees == 0 else bend(straight, math.radians(degrees))
        obj.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
        obj.data.update()
        obj.location = (0.0, spacing * i, 0.0)
        scene.collection.objects.link(obj)
        objects.append(obj)
    for name in ("Source", "Target"):
        bpy.data.objects.remove(bpy.data.objects[name])
    bpy.context.view_layer.update()
    settings = scene.intrinsic_morph
    settings.key_source = "OBJECTS"
    settings.keys.clear()
    for obj, frame in zip(objects, frames):
        item = settings.keys.add()
        item.object, item.frame = obj, frame
    return objects


# --------------------------------------------------------------------------- shape keys

def test_shape_key_source_bakes_what_the_core_makes_keys_exact_at_their_frames(empty_scene):
    source, keys = _shape_key_scene(empty_scene)
    assert _bake(count=1, output="FRAMES", hide_keys=False) == \
        {"FINISHED"}
    baked = baked_world_shapes(source, "FRAMES", empty_scene)
    frames = _frames(KEY_FRAMES, 1)
    expected = _core(keys, _faces(source), KEY_FRAMES, frames, interpolation="smooth")
    assert baked.shape == expected.shape
    np.testing.assert_allclose(baked, expected, atol=2e-5)
    for i, frame in enumerate(KEY_FRAMES):  # key i exactly at its frame
        k = int(np.flatnonzero(frames == frame)[0])
        np.testing.assert_allclose(baked[k], keys[i], atol=2e-5)
    # the intrinsic bake keeps the arm's length where the per-vertex straight line does not
    line = _core(keys, _faces(source), KEY_FRAMES, frames, interpolation="smooth",
                 method="linear")
    assert np.abs(line - baked).max() > 0.1


def test_a_call_naming_another_source_than_the_panels_passes_the_poll_and_bakes_it(empty_scene):
    """The poll cannot see the operator's properties: a script that names the Keys source
    bakes that source, whatever the panel shows, and one that does not bakes the panel's."""
    source, keys = _shape_key_scene(empty_scene)
    settings = empty_scene.intrinsic_morph
    for obj in bpy.context.scene.objects:  # no pair: only the keyed object is selected
        obj.select_set(obj == source)
    bpy.context.view_layer.objects.active = source
    settings.key_source = "PAIR"
    assert bpy.ops.intrinsic_morph.bake.poll()
    before = fingerprint()
    with pytest.raises(RuntimeError, match="two objects"):  # the panel's source, refused
        bpy.ops.intrinsic_morph.bake(count=1, output="FRAMES")
    assert fingerprint() == before
    assert bpy.ops.intrinsic_morph.bake(key_source="SHAPE_KEYS", count=1, output="FRAMES",
                                        hide_keys=False) == {"FINISHED"}
    frames = _frames(KEY_FRAMES, 1)
    expected = _core(keys, _faces(source), KEY_FRAMES, frames)
    np.testing.assert_allclose(baked_world_shapes(source, "FRAMES", empty_scene), expected,
                               atol=2e-5)
    assert settings.key_source == "SHAPE_KEYS"  # the panel shows what was baked
    # no key source given: the panel's (not the operator's default, PAIR)
    bpy.ops.intrinsic_morph.clear()
    assert bpy.ops.intrinsic_morph.bake(count=1, output="FRAMES", hide_keys=False) == \
        {"FINISHED"}
    np.testing.assert_allclose(baked_world_shapes(source, "FRAMES", empty_scene), expected,
                               atol=2e-5)


def test_the_poll_refuses_what_no_source_can_bake_with_the_panels_reason(empty_scene):
    source, _ = _shape_key_scene(empty_scene)
    source.shape_key_clear()
    empty_scene.intrinsic_morph.source = None
    for obj in bpy.context.scene.objects:
        obj.select_set(obj == source)
    assert not bpy.ops.intrinsic_morph.bake.poll()
    with pytest.raises(RuntimeError, match="no shape keys"):
        bpy.ops.intrinsic_morph.bake()


def test_shape_keys_output_plays_the_morph_with_the_users_keys_muted(empty_scene):
    source, keys = _shape_key_scene(empty_scene)
    assert _bake(count=1, output="SHAPE_KEYS") == {"FINISHED"}
    blocks = source.data.shape_keys.key_blocks
    assert all(blocks[n].mute for n in ("Bend 120", "Bend 240", "Bend 360"))
    frames = _frames(KEY_FRAMES, 1)
    expected = _core(keys, _faces(source), KEY_FRAMES, frames)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for k in (1, 2, 3, 6):  # frames 5, 9, 13, 25
        empty_scene.frame_set(int(frames[k]))
        mesh = source.evaluated_get(depsgraph).to_mesh()
        flat = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", flat)
        source.evaluated_get(depsgraph).to_mesh_clear()
        np.testing.assert_allclose(_world(source, flat.reshape(-1, 3)), expected[k], atol=2e-5)
    # a re-bake reads the user's keys again (not ours), and Clear unmutes them
    assert _bake(count=1, output="SHAPE_KEYS") == {"FINISHED"}
    assert len(source.data.shape_keys["intrinsic_morph_keys"]) == 6
    bpy.context.view_layer.objects.active = source
    assert bpy.ops.intrinsic_morph.clear() == {"FINISHED"}
    assert [b.name for b in source.data.shape_keys.key_blocks] == \
        ["Basis", "Bend 120", "Bend 240", "Bend 360"]
    assert not any(b.mute for b in source.data.shape_keys.key_blocks)


def test_unkeyed_shape_keys_spread_over_the_range_and_cyclic_returns_at_frame_end(
        empty_scene):
    source, keys = _shape_key_scene(empty_scene)
    source.data.shape_keys.animation_data_clear()
    assert _bake(count=2, output="FRAMES", hide_keys=False, cyclic=True,
                                        frame_start=1, frame_end=41) == {"FINISHED"}
    key_frames = (1, 11, 21, 31)  # four keys evenly over 1..41, the first again at 41
    frames = _frames(key_frames, 2, end=41)
    baked = baked_world_shapes(source, "FRAMES", empty_scene)
    expected = _core(keys, _faces(source), key_frames, frames, end=41, cyclic=True)
    np.testing.assert_allclose(baked, expected, atol=2e-5)
    np.testing.assert_allclose(baked[-1], keys[0], atol=2e-5)
    open_ = _core(keys, _faces(source), key_frames, frames[frames <= 31])
    assert np.abs(open_[1] - baked[1]).max() > 1e-3  # cyclic reached the engine


@pytest.mark.parametrize("interpolation", ["LINEAR", "BSPLINE"])
def test_interpolation_reaches_the_engine(empty_scene, interpolation):
    source, keys = _shape_key_scene(empty_scene)
    # uneven steps (0, 120, 150, 360 degrees): evenly bent keys make every interpolation
    # of the bend angle the same line
    from intrinsic_morph_make_scenes import bend

    block = source.data.shape_keys.key_blocks["Bend 240"]
    straight = key_positions(source.data.shape_keys.reference_key)
    block.points.foreach_set("co", bend(straight, math.radians(150)).astype(np.float32).ravel())
    keys[2] = _world(source, key_positions(block))
    assert _bake(count=1, output="FRAMES", hide_keys=False,
                                        interpolation=interpolation) == {"FINISHED"}
    frames = _frames(KEY_FRAMES, 1)
    baked = baked_world_shapes(source, "FRAMES", empty_scene)
    expected = _core(keys, _faces(source), KEY_FRAMES, frames,
                     interpolation=interpolation.lower())
    np.testing.assert_allclose(baked, expected, atol=2e-5)
    smooth = _core(keys, _faces(source), KEY_FRAMES, frames, interpolation="smooth")
    assert np.abs(smooth[1] - baked[1]).max() > 1e-3


# --------------------------------------------------------------------------- object list

def test_object_list_bakes_what_the_core_makes_at_uneven_frames(empty_scene):
    frames_of_keys = (1, 5, 15, 25)
    objects = _bent_objects(empty_scene, (0, 90, 200, 300), frames_of_keys)
    keys = [world_positions(o) for o in objects]
    assert _bake(count=2, output="FRAMES", hide_keys=True) == \
        {"FINISHED"}
    baked = baked_world_shapes(objects[0], "FRAMES", empty_scene)
    frames = _frames(frames_of_keys, 2)
    expected = _core(keys, _faces(objects[0]), frames_of_keys, frames)
    np.testing.assert_allclose(baked, expected, atol=2e-5)
    for i, frame in enumerate(frames_of_keys):
        np.testing.assert_allclose(baked[int(np.flatnonzero(frames == frame)[0])], keys[i],
                                   atol=2e-5)
    assert all(o.hide_get() for o in objects)  # every key hidden, only the morph plays


def test_straight_line_method_is_per_vertex_piecewise_linear(empty_scene):
    objects = _bent_objects(empty_scene, (0, 90, 180), (1, 5, 13))
    keys = [world_positions(o) for o in objects]
    assert _bake(count=1, output="FRAMES", method="LINEAR",
                                        interpolation="LINEAR", hide_keys=False) == {"FINISHED"}
    baked = baked_world_shapes(objects[0], "FRAMES", empty_scene)
    # frames 1, 3, 5, 9, 13: the middles of the segments are the keys' averages
    np.testing.assert_allclose(baked[1], (keys[0] + keys[1]) / 2, atol=2e-5)
    np.testing.assert_allclose(baked[3], (keys[1] + keys[2]) / 2, atol=2e-5)


def test_two_objects_in_the_list_bake_as_the_pair(empty_scene):
    objects = _bent_objects(empty_scene, (0, 180), (1, 25))
    assert _bake(count=3, output="FRAMES", hide_keys=False) == \
        {"FINISHED"}
    listed = baked_world_shapes(objects[0], "FRAMES", empty_scene)
    bpy.context.view_layer.objects.active = objects[0]
    bpy.ops.intrinsic_morph.clear()
    settings = empty_scene.intrinsic_morph
    settings.key_source = "PAIR"
    settings.source, settings.target = objects
    assert _bake(count=3, output="FRAMES", hide_keys=False,
                                        key_source="PAIR") == {"FINISHED"}
    pair = baked_world_shapes(objects[0], "FRAMES", empty_scene)
    np.testing.assert_allclose(listed, pair, atol=1e-5)


def _faceless_keys(scene, shapes, closed, seed=7):
    """Objects holding the chain or ring ``shapes`` (each (n, 3), in order along it), their
    vertices numbered at random; returns the objects and the walk order of their edges."""
    from addon.core.topology import chain_order

    n = len(shapes[0])
    p = np.random.default_rng(seed).permutation(n)
    path = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])[: n if closed else n - 1]
    edges = np.argsort(p)[path]
    objects = []
    for i, shape in enumerate(shapes):
        mesh = bpy.data.meshes.new(f"Ring {i}")
        mesh.from_pydata(shape[p].tolist(), edges.tolist(), [])
        obj = bpy.data.objects.new(f"Ring {i}", mesh)
        obj.location = (0.0, 3.0 * i, 0.0)
        scene.collection.objects.link(obj)
        objects.append(obj)
    bpy.context.view_layer.update()
    order, found_closed = chain_order(n, edges, "ring")
    assert found_closed == closed
    return objects, order


def _chain_core(keys, order, key_frames, frames, end, closed, **options):
    """``core.PolylineKeysBlender`` on the keys taken along the chain, back in vertex order."""
    from addon.core import PolylineKeysBlender

    start = key_frames[0]
    times = (np.asarray(key_frames, float) - start) / (end - start)
    blender = PolylineKeysBlender([k[order] for k in keys], times=times, closed=closed,
                                  anchor_index=int(np.flatnonzero(order == 0)[0]), **options)
    return blender.at((np.asarray(frames) - start) / (end - start))[:, np.argsort(order)]


@pytest.mark.parametrize("closed", [True, False])
def test_faceless_rings_and_chains_bake_through_the_keys_as_polylines(empty_scene, closed):
    """A faceless mesh through K keys is its chain or ring of edges through them (the
    vertex numbering does not matter): what ``core.PolylineKeysBlender`` makes of the keys
    taken along the edges, keys exact at their frames, a cycle back to the first key."""
    angle = np.linspace(0, 2 * np.pi, 24, endpoint=False) * (1.0 if closed else 0.8)
    shapes = [np.column_stack([np.cos(angle), a * np.sin(angle), b * np.sin(2 * angle)])
              for a, b in ((1.0, 0.0), (0.5, 0.3), (0.8, -0.2))]
    objects, order = _faceless_keys(empty_scene, shapes, closed)
    settings = empty_scene.intrinsic_morph
    settings.key_source = "OBJECTS"
    for obj, frame in zip(objects, (1, 9, 17)):
        item = settings.keys.add()
        item.object, item.frame = obj, frame
    settings.frame_end = 25
    assert _bake(count=1, output="FRAMES", cyclic=True, hide_keys=False) == {"FINISHED"}
    keys = [world_positions(o) for o in objects]
    frames = _frames((1, 9, 17), 1, end=25)
    expected = _chain_core(keys, order, (1, 9, 17), frames, 25, closed, cyclic=True)
    baked = baked_world_shapes(objects[0], "FRAMES", empty_scene)
    np.testing.assert_allclose(baked, expected, atol=2e-5)
    for i, frame in enumerate((1, 9, 17, 25)):
        k = int(np.flatnonzero(frames == frame)[0])
        np.testing.assert_allclose(baked[k], keys[i % 3], atol=2e-5)


def test_a_cyclic_faceless_pair_runs_back_through_the_keys_engine(empty_scene):
    angle = np.linspace(0, 2 * np.pi, 20, endpoint=False)
    shapes = [np.column_stack([np.cos(angle), np.sin(angle), 0 * angle]),
              np.column_stack([np.cos(angle), 0.4 * np.sin(angle), 0.3 * np.sin(2 * angle)])]
    objects, order = _faceless_keys(empty_scene, shapes, True)
    for obj in bpy.context.scene.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[1]
    assert _bake(count=1, output="FRAMES", cyclic=True, hide_keys=False) == {"FINISHED"}
    keys = [world_positions(o) for o in objects]
    frames = _frames((1, 13), 1, end=25)
    expected = _chain_core(keys, order, (1, 13), frames, 25, True, cyclic=True)
    np.testing.assert_allclose(baked_world_shapes(objects[0], "FRAMES", empty_scene),
                               expected, atol=2e-5)


def test_list_operators_add_move_remove(empty_scene):
    objects = _bent_objects(empty_scene, (0, 60, 120), (1, 13, 25))
    settings = empty_scene.intrinsic_morph
    settings.keys.clear()
    for obj in objects:
        obj.select_set(False)
    objects[1].select_set(True)
    objects[0].select_set(True)
    bpy.context.view_layer.objects.active = objects[0]
    assert bpy.ops.intrinsic_morph.keys(action="ADD") == {"FINISHED"}
    assert [k.object for k in settings.keys] == [objects[1], objects[0]]  # active last
    assert [k.frame for k in settings.keys] == [1, 25]  # a new list spreads over the range
    objects[2].select_set(True)
    bpy.context.view_layer.objects.active = objects[2]
    assert bpy.ops.intrinsic_morph.keys(action="ADD") == {"FINISHED"}
    assert [k.object for k in settings.keys] == [objects[1], objects[0], objects[2]]
    settings.keys_index = 0
    assert bpy.ops.intrinsic_morph.keys(action="DOWN") == {"FINISHED"}
    assert [k.object for k in settings.keys] == [objects[0], objects[1], objects[2]]
    assert settings.keys[0].frame == 1 and settings.keys_index == 1  # frames stay in place
    assert bpy.ops.intrinsic_morph.keys(action="UP") == {"FINISHED"}
    assert [k.object for k in settings.keys] == [objects[1], objects[0], objects[2]]
    assert bpy.ops.intrinsic_morph.keys(action="SPREAD") == {"FINISHED"}
    assert [k.frame for k in settings.keys] == [1, 13, 25]
    settings.keys_index = 1
    assert bpy.ops.intrinsic_morph.keys(action="REMOVE") == {"FINISHED"}
    assert [k.object for k in settings.keys] == [objects[1], objects[2]]


# --------------------------------------------------------------------------- bad input

def _refused(match, **options):
    before = fingerprint()
    with pytest.raises(RuntimeError, match=match):
        _bake(**options)
    assert fingerprint() == before


def test_different_vertex_counts_in_the_list_are_refused_by_name(empty_scene):
    objects = _bent_objects(empty_scene, (0, 90, 180), (1, 13, 25))
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    empty_scene.intrinsic_morph.keys[1].object = cube
    _refused(f"'{cube.name}' has 8", output="FRAMES")
    empty_scene.intrinsic_morph.keys[1].object = objects[0]
    _refused("in the list twice", output="FRAMES")


def test_frames_out_of_order_and_short_lists_are_refused(empty_scene):
    objects = _bent_objects(empty_scene, (0, 90, 180), (1, 13, 10))
    _refused("Key 'Key 2' at frame 10 is not after key 'Key 1'", output="FRAMES")
    empty_scene.intrinsic_morph.keys.remove(2)
    empty_scene.intrinsic_morph.keys.remove(1)
    _refused("at least 2 keys", output="FRAMES")
    assert objects


def test_shape_key_problems_are_refused_by_name(empty_scene):
    source, _ = _shape_key_scene(empty_scene)
    blocks = source.data.shape_keys.key_blocks
    blocks["Bend 240"].relative_key = blocks["Bend 120"]
    _refused("'Bend 240' of 'Source' is relative to 'Bend 120'", output="FRAMES")
    blocks["Bend 240"].relative_key = blocks["Basis"]
    for name in ("Bend 120", "Bend 240", "Bend 360"):
        source.shape_key_remove(blocks[name])
    _refused("'Source' has only its Basis", output="FRAMES")
    bpy.ops.mesh.primitive_cube_add()
    _refused("has no shape keys", output="FRAMES")


def test_keyed_frames_out_of_order_are_refused_by_key_name(empty_scene):
    source, _ = _shape_key_scene(empty_scene)
    fcurve = next(fc for fc in _fcurves(source.data.shape_keys)
                  if fc.data_path == 'key_blocks["Bend 360"].value')
    for point in fcurve.keyframe_points:  # move its peak from frame 25 to 12
        if point.co[1] == 1.0:
            point.co[0] = 12.0
    _refused("Key 'Bend 360' at frame 12 is not after key 'Bend 240' at frame 17",
             output="FRAMES")


@pytest.mark.parametrize("source_kind", ["SHAPE_KEYS", "OBJECTS"])
def test_undo_takes_a_keys_bake_back(empty_scene, source_kind):
    """Undo in the bpy module: ed.undo_push / undo / redo with the background window in the
    context, around a bake (run outside the override: an operator call with a window there
    crashes the bpy module, and the step the GUI pushes after it is pushed here)."""
    if source_kind == "SHAPE_KEYS":
        _shape_key_scene(empty_scene)
        output = "SHAPE_KEYS"
    else:
        _bent_objects(empty_scene, (0, 90, 180), (1, 13, 25))
        output = "FRAMES"
    window = bpy.context.window_manager.windows[0]

    def in_window(op, **kwargs):
        with bpy.context.temp_override(window=window, screen=window.screen):
            return op(**kwargs)

    in_window(bpy.ops.ed.undo_push, message="before the bake")
    before = fingerprint()
    assert _bake(count=1, output=output) == {"FINISHED"}
    after = fingerprint()
    assert after != before
    in_window(bpy.ops.ed.undo_push, message="Bake Morph")
    assert in_window(bpy.ops.ed.undo) == {"FINISHED"}
    assert fingerprint() == before
    if source_kind == "OBJECTS":  # the list (scene data) came back with the scene
        assert [k.object.name for k in bpy.context.scene.intrinsic_morph.keys] == \
            ["Key 0", "Key 1", "Key 2"]
    assert in_window(bpy.ops.ed.redo) == {"FINISHED"}
    assert fingerprint() == after


def test_list_edits_are_undo_steps(extension):
    blender = extension.module.blender
    assert {"REGISTER", "UNDO"} <= blender.ops_keys.INTRINSIC_MORPH_OT_keys.bl_options


# --------------------------------------------------------------------------- the sample scene

def test_sample_scene_bakes_its_shape_keys_with_the_pair_selected(empty_scene):
    """The committed file as saved: Source and Target selected, Target (no shape keys)
    active: the Shape keys source is the one selected mesh with shape keys."""
    from morph_helpers import REPO_ROOT

    bpy.ops.wm.open_mainfile(filepath=str(REPO_ROOT / "sample_scenes" / "bending_arm_keys.blend"))
    source = bpy.data.objects["Source"]
    assert bpy.context.view_layer.objects.active.name == "Target"
    bpy.context.scene.intrinsic_morph.key_source = "SHAPE_KEYS"
    keys = [_world(source, key_positions(b)) for b in source.data.shape_keys.key_blocks]
    assert len(keys) == 4
    assert bpy.ops.intrinsic_morph.bake(key_source="SHAPE_KEYS", count=2) == {"FINISHED"}
    baked = baked_world_shapes(source, "SHAPE_KEYS", bpy.context.scene)
    frames = _frames(KEY_FRAMES, 2)
    np.testing.assert_allclose(baked, _core(keys, _faces(source), KEY_FRAMES, frames),
                               atol=2e-5)
    # the arm keeps its length (its centre line: the rings' centres), per-vertex Catmull-Rom
    # does not
    line = _core(keys, _faces(source), KEY_FRAMES, frames, method="linear")

    def length(points):
        centres = points.reshape(-1, 4, 3).mean(axis=1)
        return np.linalg.norm(np.diff(centres, axis=0), axis=1).sum()

    full = length(keys[0])
    assert max(abs(length(s) / full - 1) for s in baked) < 0.01
    assert min(length(s) / full for s in line) < 0.99
    assert "Edges off by" in bpy.context.scene.intrinsic_morph.report


# --------------------------------------------------------------------------- panel

class _Layout:
    """Records the props, operators and lists the panel draws (no window in the bpy tier)."""

    def __init__(self, record):
        self.record = record
        self.use_property_split = self.use_property_decorate = False
        self.active = self.enabled = True
        self.scale_y = 1.0
        self.operator_context = "EXEC_DEFAULT"

    def _child(self, *args, **kwargs):
        return _Layout(self.record)

    row = column = box = split = grid_flow = _child

    def prop(self, holder, name, **kwargs):
        assert name in holder.bl_rna.properties, name
        self.record.setdefault("props", []).append(name)

    def operator(self, idname, **kwargs):
        namespace, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, namespace), name), idname
        self.record.setdefault("operators", []).append(idname)
        return type("Props", (), {})()

    def label(self, text="", **kwargs):
        self.record.setdefault("labels", []).append(text)

    def template_list(self, list_id, *args, **kwargs):
        assert hasattr(bpy.types, list_id), list_id
        self.record.setdefault("lists", []).append((list_id, args[2], args[4]))

    def separator(self, **kwargs):
        pass


def _draw(extension):
    record = {}
    panel = extension.module.blender.panel.VIEW3D_PT_intrinsic_morph
    fake = type("FakePanel", (), {"layout": _Layout(record), "bl_idname": panel.bl_idname})()
    panel.draw(fake, bpy.context)
    return record


def test_panel_lists_the_shape_keys_in_order_with_their_frames(empty_scene, extension):
    _shape_key_scene(empty_scene)
    record = _draw(extension)
    labels = record["labels"]
    assert "Shape keys of 'Source', in order:" in labels
    for i, (name, frame) in enumerate(zip(("Basis", "Bend 120", "Bend 240", "Bend 360"),
                                          KEY_FRAMES)):
        at = labels.index(f"{i + 1}  {name}")
        assert labels[at + 1].startswith(f"frame {frame}")
    assert {"key_source", "interpolation", "cyclic"} <= set(record["props"])
    assert "source" in record["props"]  # the object field, not the pair box
    assert "target" not in record["props"]


def test_panel_shows_the_object_list_and_its_buttons(empty_scene, extension):
    _bent_objects(empty_scene, (0, 90), (1, 25))
    record = _draw(extension)
    assert ("INTRINSIC_MORPH_UL_keys", "keys", "keys_index") in record["lists"]
    assert record["operators"].count("intrinsic_morph.keys") == 5
    empty_scene.intrinsic_morph.keys.remove(1)
    record = _draw(extension)
    assert any("at least 2 keys" in text for text in record["labels"])


def test_point_cache_has_every_frame_and_the_keys_on_theirs(empty_scene, tmp_path):
    source, keys = _shape_key_scene(empty_scene)
    path = tmp_path / "arm.pc2"
    assert _bake(output="PC2", cache_path=str(path)) == {"FINISHED"}
    baked = baked_world_shapes(source, "PC2", empty_scene)
    frames = np.arange(1, 26, dtype=float)
    assert baked.shape[0] == 25
    expected = _core(keys, _faces(source), KEY_FRAMES, frames)
    np.testing.assert_allclose(baked, expected, atol=2e-5)
    for i, frame in enumerate(KEY_FRAMES):
        np.testing.assert_allclose(baked[frame - 1], keys[i], atol=2e-5)
    title = empty_scene.intrinsic_morph.report_title
    assert title.startswith("'Source', Intrinsic (MSI), 4 keys, frames 1-25"), title


def test_in_betweens_between_whole_frames_are_reported_for_the_keys_spans(empty_scene,
                                                                          extension):
    _shape_key_scene(empty_scene)
    bake_job = extension.module.blender.bake_job
    options_of = extension.module.blender.options.options_of
    settings = empty_scene.intrinsic_morph
    options = dict(options_of(settings), output="FRAMES", hide_keys=False)
    _, warning = bake_job.bake(bpy.context, dict(options, count=1))  # spans of 8: steps of 4
    assert warning is None or "whole frames" not in warning
    _, warning = bake_job.bake(bpy.context, dict(options, count=2))  # steps of 8/3
    assert "6 in-betweens fall between whole frames (the first at 3.667)" in warning


def test_list_and_pair_buttons_tell_what_their_action_does(extension):
    """Each button of the Object list and the pair fields has its action's own tooltip."""
    from types import SimpleNamespace

    module = importlib.import_module(extension.module_name + ".blender")
    for name, actions in (("ops_keys", ("ADD", "REMOVE", "UP", "DOWN", "SPREAD", "CLEAR")),
                          ("ops_pair", ("SELECTION", "SWAP", "CLEAR"))):
        ops = importlib.import_module(f"{module.__name__}.{name}")
        op = next(c for c in ops.classes if issubclass(c, bpy.types.Operator))
        tips = [op.description(bpy.context, SimpleNamespace(action=a)) for a in actions]
        assert len(set(tips)) == len(actions) and all(len(t) > 10 for t in tips), tips
