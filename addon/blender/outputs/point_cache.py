"""Point cache output: a .pc2 file and a copy of the source that plays it through a Mesh Cache
modifier."""

import os

import bpy

from .. import io_pc2
from .copies import copy_data, copy_object, copy_placement, local_positions
from .tagging import ID_TAG, claim_id, remove_object, tag, tagged_objects


def clear_cache(source_name):
    """Remove our Mesh Cache copies of a source (the .pc2 file stays); returns a count."""
    objects = tagged_objects(source_name, "CACHE")
    for obj in objects:
        remove_object(obj)
    return len(objects)


def write_cache(context, job):
    """A .pc2 file (one sample per frame) and a copy of the source reading it."""
    source = job.source
    cache_path = job.options["cache_path"] or f"//{bpy.path.clean_name(source.name)}_morph.pc2"
    if cache_path.startswith("//") and not bpy.data.filepath:
        raise ValueError("Save the .blend first or give an absolute cache file path "
                         f"(cache file {cache_path!r} is relative to the .blend)")
    path = bpy.path.abspath(cache_path)
    local = local_positions(source, job.positions, copy_placement(source))
    frames = job.frame_numbers
    sid, fresh_id = claim_id(source)
    previous = tagged_objects(source.name, "CACHE")
    depsgraph = context.evaluated_depsgraph_get() if job.options["use_evaluated"] else None
    data = copy_data(source, depsgraph)
    data.name = f"{source.name} morph cache"
    # A copy of the object keeps its materials, display settings and modifiers; the cache
    # goes first in the stack so the user's modifiers act on the morph as on the source
    # (with evaluated meshes the cache already holds their result, so they are dropped).
    obj = copy_object(source, data, f"{source.name} Morph Cache", job.options["use_evaluated"])
    tag(obj, source, sid, "CACHE")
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
        remove_object(old)
    obj.name = f"{source.name} Morph Cache"
    data.name = f"{source.name} morph cache"
    if fresh_id:
        source[ID_TAG] = sid
    return f"point cache {os.path.basename(path)} ({len(frames)} frames) on '{obj.name}'"
