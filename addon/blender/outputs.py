"""Writing and clearing bake outputs: shape keys, frame objects, point caches.

What a bake makes is tagged so a re-bake replaces only ours and Clear removes only ours:

- shape keys: the Key datablock's custom property ``intrinsic_morph_keys`` lists our key
  names (and our F-curves are the ones whose data path names those keys);
- frames: the collection and each frame object carry ``intrinsic_morph_source`` (the source
  object's name at bake time) and ``intrinsic_morph_source_id``, a random id the source
  keeps in its own ``intrinsic_morph_id`` while it has frames or a cache, so that renaming
  the source does not orphan them (an ID pointer would count as a user and keep a deleted
  source alive). Duplicates of a source share its id: the outputs then belong to the one
  holding the recorded name, and a duplicate takes a fresh id when it is baked;
- point cache: the copy carrying the Mesh Cache modifier carries the same tags.
"""

import contextlib
import os
import uuid

import bpy
import numpy as np
from bpy_extras import anim_utils
from mathutils import Matrix

from . import io_curve, io_mesh, io_pc2, pair

KEYS_TAG = "intrinsic_morph_keys"
SOURCE_TAG = "intrinsic_morph_source"
SOURCE_ID_TAG = "intrinsic_morph_source_id"
ID_TAG = "intrinsic_morph_id"
KIND_TAG = "intrinsic_morph_kind"
# On a source or target the bake hid (Frames, Point cache): the source's name, so Clear or
# a Shape keys bake shows it again, and only what a bake hid.
HIDDEN_TAG = "intrinsic_morph_hidden_by"
KIND_LABELS = {"SHAPE_KEYS": "shape keys", "FRAMES": "frames", "PC2": "point cache"}


# --------------------------------------------------------------------------- transactions

_ID_COLLECTIONS = ("objects", "meshes", "curves", "collections", "actions", "shape_keys")


@contextlib.contextmanager
def new_ids_removed_on_error():
    """If the block raises, remove every datablock it created, then re-raise.

    The writers create the new output first and remove our previous one last, so a write
    that fails half way leaves the scene as it was (the previous output included).
    """
    before = {name: set(getattr(bpy.data, name)) for name in _ID_COLLECTIONS}
    try:
        yield
    except Exception:
        new = [id_ for name in _ID_COLLECTIONS for id_ in getattr(bpy.data, name)
               if id_ not in before[name]]
        if new:
            bpy.data.batch_remove(new)
        raise


# --------------------------------------------------------------------------- animation

def fcurves_of(id_data):
    """The F-curves animating an ID (Blender 4.2 actions and 4.4+ layered actions)."""
    anim = id_data.animation_data
    if anim is None or anim.action is None:
        return None
    action = anim.action
    if hasattr(action, "layers") and getattr(anim, "action_slot", None) is not None:
        channelbag = anim_utils.action_get_channelbag_for_slot(action, anim.action_slot)
        return channelbag.fcurves if channelbag is not None else None
    return getattr(action, "fcurves", None)


def set_linear(id_data, data_paths):
    """Linear interpolation on every keyframe of the F-curves with these data paths."""
    fcurves = fcurves_of(id_data)
    if fcurves is None:
        return
    for fcurve in fcurves:
        if fcurve.data_path in data_paths:
            for point in fcurve.keyframe_points:
                point.interpolation = "LINEAR"


def remove_fcurves(id_data, data_paths):
    """Remove the F-curves with these data paths; drop the action when it becomes empty."""
    fcurves = fcurves_of(id_data)
    if fcurves is None:
        return
    for fcurve in [fc for fc in fcurves if fc.data_path in data_paths]:
        fcurves.remove(fcurve)
    if len(fcurves) == 0:
        action = id_data.animation_data.action
        id_data.animation_data.action = None
        if action.users == 0:
            bpy.data.actions.remove(action)


def _key_path(name):
    return f'key_blocks["{name}"].value'


# --------------------------------------------------------------------------- shape keys

def our_key_names(obj):
    """Names of our shape keys on a mesh object (those that still exist)."""
    keys = getattr(obj.data, "shape_keys", None)
    if keys is None or KEYS_TAG not in keys:
        return []
    return [name for name in keys[KEYS_TAG] if name in keys.key_blocks]


@contextlib.contextmanager
def our_keys_muted(obj):
    """Mute our own keys while reading an evaluated mesh, so a re-bake ignores them."""
    names = our_key_names(obj) if obj.type in {"MESH", "CURVE", "SURFACE"} else []
    blocks = [obj.data.shape_keys.key_blocks[n] for n in names]
    before = [b.mute for b in blocks]
    for b in blocks:
        b.mute = True
    try:
        yield
    finally:
        for b, mute in zip(blocks, before):
            b.mute = mute


def clear_shape_keys(obj):
    """Remove our shape keys and their F-curves; the Basis goes only if nothing else is left."""
    names = our_key_names(obj)
    keys = getattr(obj.data, "shape_keys", None)
    if keys is None or KEYS_TAG not in keys:
        return 0
    remove_fcurves(keys, {_key_path(n) for n in names})
    for name in names:
        obj.shape_key_remove(keys.key_blocks[name])
    unmute_user_keys(obj)
    basis_ours = bool(keys.get("intrinsic_morph_basis", False))
    del keys[KEYS_TAG]
    if HANDLES_TAG in keys:
        if len(keys[HANDLES_TAG]) == len(_handle_types(obj.data)):
            _restore_handle_types(obj.data, keys[HANDLES_TAG])
        del keys[HANDLES_TAG]
    if basis_ours and len(keys.key_blocks) == 1:
        obj.shape_key_clear()  # we created the Basis and nothing of the user's remains
    elif "intrinsic_morph_basis" in keys:
        del keys["intrinsic_morph_basis"]
    return 1 if names else 0


def _key_names(count):
    return ["Morph Target" if i == count else f"Morph {i:02d}" for i in range(1, count + 1)]


def _start_differs(job):
    """True when the baked t = 0 shape is not the Basis (anchor Target places the source
    shape at the target's anchor): then a start key holds it, so frame_start shows it."""
    if job.kind != "MESH" or job.source.data.shape_keys is None:
        return False
    basis = io_mesh.shape_key_positions(job.source.data.shape_keys.reference_key)
    start = _local(job.source, job.positions[:1])[0]
    scale = max(float(np.ptp(basis, axis=0).max()), 1e-12)
    return float(np.abs(start - basis).max()) > 1e-6 * scale


def _add_mesh_keys(job, names, first=1):
    local = _local(job.source, job.positions)
    made = []
    for i, name in enumerate(names, start=first):
        block = job.source.shape_key_add(name=name, from_mix=False)
        io_mesh.set_shape_key_positions(block, local[i])
        made.append(block.name)
    return made, ""


HANDLES_TAG = "intrinsic_morph_handle_types"


def _handle_types(curve):
    """Left and right handle types of every Bezier point, flat (per spline, in order)."""
    values = []
    for spline in curve.splines:  # a loop over splines; points go through foreach_get
        if spline.type == "BEZIER":
            k = len(spline.bezier_points)
            for attr in ("handle_left_type", "handle_right_type"):
                types = np.empty(k, dtype=np.int32)
                spline.bezier_points.foreach_get(attr, types)
                values.extend(types.tolist())
    return values


def _restore_handle_types(curve, values):
    values = np.asarray(values, dtype=np.int32)
    at = 0
    for spline in curve.splines:
        if spline.type == "BEZIER":
            k = len(spline.bezier_points)
            for attr in ("handle_left_type", "handle_right_type"):
                spline.bezier_points.foreach_set(attr, values[at:at + k])
                at += k


def _add_curve_keys(job, names):
    keys = job.source.data.shape_keys
    if HANDLES_TAG not in keys:  # the user's handle types, from before our first bake
        keys[HANDLES_TAG] = _handle_types(job.source.data)
    result = io_curve.write_curve_shape_keys(job.source, job.positions[1:], names, world=True)
    notes = []
    if result["free_handles"]:
        notes.append(f"{result['free_handles']} handles set to Free")
    if result["weights_not_keyed"]:
        notes.append(f"{result['weights_not_keyed']} NURBS weights not keyable (bake Frames)")
    return result["keys"], (" (" + ", ".join(notes) + ")") if notes else ""


def write_shape_keys(job):
    """One key per in-between plus the target on the source, keyed to play over the range.

    The new keys are added before our previous ones are removed: if adding fails, the new
    keys (and a Basis we added) go again and the previous bake stays as it was.
    """
    source = job.source
    created_basis = source.data.shape_keys is None
    handles = _handle_types(source.data) if job.kind == "CURVE" else None
    count = len(job.times) - 1
    wanted = _key_names(count)
    add = _add_curve_keys if job.kind == "CURVE" else _add_mesh_keys
    before = set() if created_basis else {b.name for b in source.data.shape_keys.key_blocks}
    first = 1
    try:
        if created_basis:
            source.shape_key_add(name="Basis", from_mix=False)
        if _start_differs(job):
            first, wanted = 0, ["Morph Start"] + wanted
            names, note = _add_mesh_keys(job, wanted, first=0)
        else:
            names, note = add(job, wanted)
    except Exception:
        keys = source.data.shape_keys
        if created_basis:
            source.shape_key_clear()
        elif keys is not None:
            for block in [b for b in keys.key_blocks if b.name not in before]:
                source.shape_key_remove(block)
        if handles is not None:
            _restore_handle_types(source.data, handles)
        raise
    keys = source.data.shape_keys
    _drop_previous_keys(source, keep=set(names))
    final_names = []
    for name, final in zip(names, wanted):  # the previous keys are gone: take their names
        block = keys.key_blocks[name]
        block.name = final
        final_names.append(block.name)  # unique: a key of the user's may hold the name
    names = final_names
    for name in names:
        block = keys.key_blocks[name]
        block.slider_min, block.slider_max = 0.0, 1.0
    keys[KEYS_TAG] = names
    keys["intrinsic_morph_basis"] = created_basis or bool(keys.get("intrinsic_morph_basis"))
    frames = job.frame_numbers
    for i, name in enumerate(names, start=first):  # a tent: 0 at the neighbours, 1 at its frame
        block = keys.key_blocks[name]
        for j, value in ((i - 1, 0.0), (i, 1.0), (i + 1, 0.0)):
            if 0 <= j <= count:
                block.value = value
                block.keyframe_insert("value", frame=float(frames[j]))
        block.value = 0.0
    set_linear(keys, {_key_path(n) for n in names})
    if getattr(job, "key_objects", None) and all(o == source for o in job.key_objects):
        mute_user_keys(source, job.key_names[1:])  # the morph plays instead of them
    others = [o.name for o in bpy.data.objects if o.data == source.data and o != source]
    if others:  # shape keys live on the data: every object showing it morphs
        note += (f" (its {source.type.lower()} data is shared: {', '.join(sorted(others))} "
                 "morph too)")
    return f"{len(names)} shape keys on '{source.name}'{note}"


MUTED_TAG = "intrinsic_morph_muted"


def mute_user_keys(obj, names):
    """Mute the user's keys a Shape keys bake of them replaced (their own values would add
    to ours); the Key records which, so Clear unmutes exactly those."""
    keys = obj.data.shape_keys
    muted = list(keys.get(MUTED_TAG, []))
    for name in names:
        block = keys.key_blocks.get(name)
        if block is not None and not block.mute:
            block.mute = True
            muted.append(name)
    if muted:
        keys[MUTED_TAG] = muted


def unmute_user_keys(obj):
    keys = obj.data.shape_keys
    if keys is None or MUTED_TAG not in keys:
        return
    for name in keys[MUTED_TAG]:
        block = keys.key_blocks.get(name)
        if block is not None:
            block.mute = False
    del keys[MUTED_TAG]


def _drop_previous_keys(obj, keep):
    """Remove the keys of our previous bake (and their F-curves), but not those in keep."""
    keys = obj.data.shape_keys
    names = [n for n in our_key_names(obj) if n not in keep]
    if names:
        remove_fcurves(keys, {_key_path(n) for n in names})
        for name in names:
            obj.shape_key_remove(keys.key_blocks[name])


# --------------------------------------------------------------------------- frames

def _id_holders():
    """{id: [objects carrying it]} of the sources' ``ID_TAG``."""
    holders = {}
    for obj in bpy.data.objects:
        sid = obj.get(ID_TAG)
        if sid:
            holders.setdefault(sid, []).append(obj)
    return holders


def _source_of(id_data, holders=None):
    """The name of the object an output was made from: the one carrying the output's source
    id (the one with the recorded name if duplicates share it), else the recorded name
    (older bakes, a deleted source); None for anything that is not ours."""
    name = id_data.get(SOURCE_TAG)
    found = (_id_holders() if holders is None else holders).get(id_data.get(SOURCE_ID_TAG), [])
    if len(found) == 1:
        return found[0].name
    return name


def _claim_id(source):
    """(id, fresh) for tagging new outputs of ``source``: its own id, unless another object
    shares it and the outputs of that id were not recorded under this source's name (a
    duplicate: it takes a fresh id, the original keeps its outputs). The caller stores a
    fresh id on the source once the outputs are complete (a failed bake leaves the source
    as it was)."""
    sid = source.get(ID_TAG)
    shared = [o for o in _id_holders().get(sid, []) if o != source] if sid else []
    if shared:
        recorded = {d.get(SOURCE_TAG) for d in (*bpy.data.objects, *bpy.data.collections)
                    if d.get(SOURCE_ID_TAG) == sid}
        if source.name not in recorded or any(o.name in recorded for o in shared):
            sid = None
    return (sid, False) if sid else (uuid.uuid4().hex, True)


def _tag(id_data, source, sid, kind):
    """Mark an output of ours: made from ``source`` (name and id, see the module docstring),
    of ``kind``."""
    id_data[SOURCE_TAG] = source.name
    id_data[SOURCE_ID_TAG] = sid
    id_data[KIND_TAG] = kind


def _tagged_collections(source_name):
    holders = _id_holders()
    return [c for c in bpy.data.collections
            if c.get(KIND_TAG) == "FRAMES" and _source_of(c, holders) == source_name]


def _tagged_objects(source_name, kind):
    holders = _id_holders()
    return [o for o in bpy.data.objects
            if o.get(KIND_TAG) == kind and _source_of(o, holders) == source_name]


def _remove_object(obj):
    """Remove an object of ours with its data and action when nothing else uses them."""
    data = obj.data
    action = obj.animation_data.action if obj.animation_data else None
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        if isinstance(data, bpy.types.Mesh):
            bpy.data.meshes.remove(data)
        elif isinstance(data, bpy.types.Curve):
            bpy.data.curves.remove(data)
    if action is not None and action.users == 0:
        bpy.data.actions.remove(action)


def clear_frames(source_name):
    """Remove our frame objects (data, actions) and collections of a source; returns a count."""
    removed = 0
    for obj in _tagged_objects(source_name, "FRAME"):
        _remove_object(obj)
    for collection in _tagged_collections(source_name):
        bpy.data.collections.remove(collection)
        removed += 1
    return removed


def copy_without_keys(data):
    """A copy of a mesh or curve datablock without its shape keys (no orphan Key is left:
    a copied Key would keep our keys' action alive after Clear)."""
    copy = data.copy()
    if getattr(copy, "shape_keys", None) is not None:
        bpy.data.batch_remove([copy.shape_keys])
    return copy


def new_curve_frame(name, splines, source, use_template):
    """A curve datablock for one frame, built by ``io_curve.new_curve_data``.

    The template is a key-free copy of the source's curve: a copied Key would keep driving
    the frame's points (and our action alive), so the frame must not inherit one.
    """
    template = copy_without_keys(source.data) if use_template else None
    try:
        return io_curve.new_curve_data(name, splines, template=template,
                                       world_matrix=copy_placement(source))
    finally:
        if template is not None:
            bpy.data.curves.remove(template)


def _copy_data(source, depsgraph=None):
    """A copy of the source's data without shape keys (the evaluated mesh if asked)."""
    if depsgraph is not None:
        return bpy.data.meshes.new_from_object(source.evaluated_get(depsgraph))
    return copy_without_keys(source.data)


def _frame_data(job, i, local, depsgraph):
    """The data of frame object ``i``: a mesh copy with moved vertices, or a new curve."""
    name = f"{job.source.name} morph {i:03d}"
    if job.kind == "CURVE":
        splines = job.positions[i]
        same = [(s.kind, s.count) for s in splines] == [(s.kind, s.count) for s in job.splines0]
        template = same or job.source.type == "SURFACE"
        data = new_curve_frame(name, splines, job.source, template)
        if not template:  # a resampled curve keeps the look of the source
            for attr in ("bevel_depth", "bevel_resolution", "extrude", "dimensions"):
                setattr(data, attr, getattr(job.source.data, attr))
            for material in job.source.data.materials:
                data.materials.append(material)
        return data
    data = _copy_data(job.source, depsgraph)
    data.name = name
    io_mesh.set_positions(data, local[i])
    return data


def copy_object(source, data, name, modifiers_applied):
    """A copy of the source object (materials, display, modifiers) showing ``data``.

    No animation, custom properties or parent of the source come along; the copy sits at
    the source's world transform. ``modifiers_applied``: ``data`` already holds the
    modifiers' result (evaluated meshes), so the copy gets none.
    """
    obj = source.copy()
    obj.name = name
    obj.data = data
    obj.animation_data_clear()
    for key in list(obj.keys()):
        del obj[key]
    if modifiers_applied:
        obj.modifiers.clear()
    hidden = source.get(HIDDEN_TAG)
    if hasattr(hidden, "get"):  # a source an earlier bake hid: the copy renders as it did
        obj.hide_render = bool(hidden.get("render", False))
    obj.parent = None
    obj.matrix_world = copy_placement(source)
    return obj


def write_frames(context, job):
    """One object per frame in a new collection, each visible from its frame to the next."""
    source = job.source
    sid, fresh_id = _claim_id(source)
    previous_objects = _tagged_objects(source.name, "FRAME")
    previous_collections = _tagged_collections(source.name)
    collection = bpy.data.collections.new(f"Morph {source.name}")
    _tag(collection, source, sid, "FRAMES")
    context.scene.collection.children.link(collection)
    local = _local(source, job.positions, copy_placement(source)) if job.kind == "MESH" else None
    depsgraph = context.evaluated_depsgraph_get() if job.options["use_evaluated"] else None
    frames = job.frame_numbers
    last = len(frames) - 1
    current = context.scene.frame_current
    for i in range(len(frames)):
        data = _frame_data(job, i, local, depsgraph)
        obj = copy_object(source, data, data.name, job.options["use_evaluated"])
        _tag(obj, source, sid, "FRAME")
        collection.objects.link(obj)
        obj.select_set(False)  # the copy came with the source's selection state
        keys = [(frames[i], False)]
        if i > 0:
            keys.append((frames[i - 1], True))
        if i < last:
            keys.append((frames[i + 1], True))
        for frame, hidden in keys:
            obj.hide_viewport = obj.hide_render = hidden
            obj.keyframe_insert("hide_viewport", frame=float(frame))
            obj.keyframe_insert("hide_render", frame=float(frame))
        visible = (frames[i] <= current < frames[i + 1]) if i < last else current >= frames[i]
        if i == 0 and current < frames[0]:
            visible = True
        obj.hide_viewport = obj.hide_render = not visible
    new_objects = list(collection.objects)
    for obj in previous_objects:  # the new frames are complete: the previous ones go
        _remove_object(obj)
    for old in previous_collections:
        bpy.data.collections.remove(old)
    collection.name = f"Morph {source.name}"
    for obj in new_objects:  # take the names the previous frames had (actions too)
        obj.name = obj.data.name = obj.name.rsplit(".", 1)[0] if _suffixed(obj.name) else obj.name
        action = obj.animation_data.action if obj.animation_data else None
        if action is not None:
            action.name = f"{obj.name}Action"
    if fresh_id:
        source[ID_TAG] = sid
    return f"{len(frames)} frame objects in collection '{collection.name}'"


def _suffixed(name):
    """True for Blender's de-duplicated names, e.g. 'Source morph 003.001'."""
    head, _, tail = name.rpartition(".")
    return bool(head) and tail.isdigit() and len(tail) == 3


# --------------------------------------------------------------------------- point cache

def clear_cache(source_name):
    """Remove our Mesh Cache copies of a source (the .pc2 file stays); returns a count."""
    objects = _tagged_objects(source_name, "CACHE")
    for obj in objects:
        _remove_object(obj)
    return len(objects)


def write_cache(context, job):
    """A .pc2 file (one sample per frame) and a copy of the source reading it."""
    source = job.source
    cache_path = job.options["cache_path"] or f"//{bpy.path.clean_name(source.name)}_morph.pc2"
    if cache_path.startswith("//") and not bpy.data.filepath:
        raise ValueError("Save the .blend first or give an absolute cache file path "
                         f"(cache file {cache_path!r} is relative to the .blend)")
    path = bpy.path.abspath(cache_path)
    local = _local(source, job.positions, copy_placement(source))
    frames = job.frame_numbers
    sid, fresh_id = _claim_id(source)
    previous = _tagged_objects(source.name, "CACHE")
    depsgraph = context.evaluated_depsgraph_get() if job.options["use_evaluated"] else None
    data = _copy_data(source, depsgraph)
    data.name = f"{source.name} morph cache"
    # A copy of the object keeps its materials, display settings and modifiers; the cache
    # goes first in the stack so the user's modifiers act on the morph as on the source
    # (with evaluated meshes the cache already holds their result, so they are dropped).
    obj = copy_object(source, data, f"{source.name} Morph Cache", job.options["use_evaluated"])
    _tag(obj, source, sid, "CACHE")
    for collection in source.users_collection:
        collection.objects.link(obj)
    obj.select_set(False)  # the copy came with the source's selection state
    modifier = obj.modifiers.new("Morph Cache", "MESH_CACHE")
    modifier.cache_format = "PC2"
    modifier.filepath = cache_path
    modifier.frame_start = float(frames[0])
    obj.modifiers.move(len(obj.modifiers) - 1, 0)
    # The file last (atomic: temp file + rename): a failure before this leaves the previous
    # bake's cache file as it was; a failure here removes the new copy (write()).
    io_pc2.write_pc2(path, local, start=float(frames[0]), sampling=1.0)
    for old in previous:  # the new copy is complete: the previous one goes
        _remove_object(old)
    obj.name = f"{source.name} Morph Cache"
    data.name = f"{source.name} morph cache"
    if fresh_id:
        source[ID_TAG] = sid
    return f"point cache {os.path.basename(path)} ({len(frames)} frames) on '{obj.name}'"


# --------------------------------------------------------------------------- front door

def copy_placement(source):
    """The world matrix a parentless copy of ``source`` really gets: location, rotation and
    scale of the source's world matrix. A source rotated under a non-uniformly scaled parent
    has shear, which an object's own transform cannot hold; copies (frames, cache, preview)
    get this matrix and their points are written in its coordinates."""
    location, rotation, scale = source.matrix_world.decompose()
    return Matrix.LocRotScale(location, rotation, scale)


def _local(source, world_positions, matrix=None):
    """World-space (m, n, 3) positions in the source object's own coordinates (or in those
    of ``matrix``, the placement of a copy)."""
    matrix = np.array(source.matrix_world if matrix is None else matrix, dtype=np.float64)
    m, n, _ = world_positions.shape
    return io_mesh.to_local(matrix, world_positions.reshape(-1, 3)).reshape(m, n, 3)


def output_kinds(source):
    """The kinds of Morph output (``KIND_LABELS`` keys) that exist for ``source``."""
    kinds = []
    if source.type in {"MESH", "CURVE", "SURFACE"} and our_key_names(source):
        kinds.append("SHAPE_KEYS")
    if _tagged_collections(source.name) or _tagged_objects(source.name, "FRAME"):
        kinds.append("FRAMES")
    if _tagged_objects(source.name, "CACHE"):
        kinds.append("PC2")
    return kinds


_CLEARERS = {"SHAPE_KEYS": lambda source: clear_shape_keys(source),
             "FRAMES": lambda source: clear_frames(source.name),
             "PC2": lambda source: clear_cache(source.name)}


def hide_pair(source, target):
    """Hide source and target (viewport and render) where they show; tag what was hidden."""
    for obj in (source, target):
        if hasattr(obj.get(HIDDEN_TAG), "get"):  # hidden by an earlier bake (of a renamed source)
            obj[HIDDEN_TAG]["source"] = source.name
        elif obj.name in bpy.context.view_layer.objects and not obj.hide_get():
            obj[HIDDEN_TAG] = {"source": source.name, "selected": obj.select_get(),
                               "render": obj.hide_render}
            obj.hide_set(True)
            obj.hide_render = True


def show_hidden(source_name):
    """Show again what a bake of ``source_name`` hid; returns how many objects."""
    shown = 0
    for obj in _hidden_by(source_name):
        state = dict(obj[HIDDEN_TAG])
        del obj[HIDDEN_TAG]
        if obj.name in bpy.context.view_layer.objects:
            obj.hide_set(False)
            obj.select_set(bool(state.get("selected", False)))
        obj.hide_render = bool(state.get("render", False))
        shown += 1
    return shown


def _hidden_by(source_name):
    return [o for o in bpy.data.objects
            if hasattr(o.get(HIDDEN_TAG), "get") and o[HIDDEN_TAG].get("source") == source_name]


@contextlib.contextmanager
def hidden_shown(source_name):
    """Show what our bake hid while the block reads it (hidden objects are not evaluated
    with their modifiers), then hide it again."""
    hidden = [o for o in _hidden_by(source_name) if o.name in bpy.context.view_layer.objects]
    for obj in hidden:
        obj.hide_set(False)
    if hidden:
        bpy.context.view_layer.update()
    try:
        yield
    finally:
        for obj in hidden:
            obj.hide_set(True)


def write(context, job):
    """Write a computed job's output. Our earlier output of the same kind is replaced; so
    is output of the other kinds unless ``keep_outputs`` (they would play at once). Frames
    and a point cache hide the source and target with ``hide_keys``."""
    kind = job.options["output"]
    writers = {"SHAPE_KEYS": lambda: write_shape_keys(job),
               "FRAMES": lambda: write_frames(context, job),
               "PC2": lambda: write_cache(context, job)}
    if kind not in writers:
        raise ValueError(f"Unknown output {kind!r}")
    source = job.source
    with new_ids_removed_on_error():
        summary = writers[kind]()
        if not job.options.get("keep_outputs", False):
            replaced = [k for k in output_kinds(source) if k != kind]
            for other in replaced:
                _CLEARERS[other](source)
            if replaced:
                summary += " (replaced the earlier " + ", ".join(
                    KIND_LABELS[k] for k in replaced) + ")"
    if kind == "SHAPE_KEYS" or not job.options.get("hide_keys", False):
        show_hidden(source.name)
    elif getattr(job, "key_objects", None):
        for obj in dict.fromkeys(job.key_objects):
            hide_pair(source, obj)
    else:
        hide_pair(source, job.target)
        settings = getattr(context.scene, "intrinsic_morph", None)
        if settings is not None:
            # hidden objects cannot stay selected: the fields keep the pair for a re-bake
            if (settings.source, settings.target) != (source, job.target):
                settings.source, settings.target = source, job.target
            pair.make_explicit(context.scene)
    return f"Baked in world space: {summary}"


def source_name_of(obj):
    """The source object's name for an object: itself, or the source of a Morph output."""
    return _source_of(obj) or obj.name


def clear(name):
    """Remove every Morph output made from the object with this name."""
    removed = 0
    source = bpy.data.objects.get(name)
    if source is not None and source.type in {"MESH", "CURVE", "SURFACE"}:
        removed += clear_shape_keys(source)
    removed += clear_frames(name)
    removed += clear_cache(name)
    show_hidden(name)
    if source is not None and ID_TAG in source:
        del source[ID_TAG]  # its frames and cache are gone: the source is as before the bakes
    return removed
