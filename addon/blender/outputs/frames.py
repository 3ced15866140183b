"""Frames output: one object per in-between in a new collection, each shown on its own frames."""

import bpy

from .. import io_mesh
from .copies import copy_data, copy_object, copy_placement, local_positions, new_curve_frame
from .tagging import ID_TAG, claim_id, remove_object, tag, tagged_collections, tagged_objects


def clear_frames(source_name):
    """Remove our frame objects (data, actions) and collections of a source; returns a count."""
    removed = 0
    for obj in tagged_objects(source_name, "FRAME"):
        remove_object(obj)
    for collection in tagged_collections(source_name):
        bpy.data.collections.remove(collection)
        removed += 1
    return removed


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
    data = copy_data(job.source, depsgraph)
    data.name = name
    io_mesh.set_positions(data, local[i])
    return data


def write_frames(context, job):
    """One object per frame in a new collection, each visible from its frame to the next."""
    source = job.source
    sid, fresh_id = claim_id(source)
    previous_objects = tagged_objects(source.name, "FRAME")
    previous_collections = tagged_collections(source.name)
    collection = bpy.data.collections.new(f"Morph {source.name}")
    tag(collection, source, sid, "FRAMES")
    context.scene.collection.children.link(collection)
    local = local_positions(source, job.positions, copy_placement(source)) if job.kind == "MESH" else None
    depsgraph = context.evaluated_depsgraph_get() if job.options["use_evaluated"] else None
    frames = job.frame_numbers
    last = len(frames) - 1
    current = context.scene.frame_current
    for i in range(len(frames)):
        data = _frame_data(job, i, local, depsgraph)
        obj = copy_object(source, data, data.name, job.options["use_evaluated"])
        tag(obj, source, sid, "FRAME")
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
        remove_object(obj)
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
