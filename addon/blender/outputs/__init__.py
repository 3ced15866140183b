"""Writing and clearing bake outputs: shape keys, frame objects, point caches.

A writer by kind (``shape_keys``, ``frames``, ``point_cache``), and what they share: the tags
that mark an output as ours (``tagging``) and the copies of the source (``copies``). This
module writes a job with the writer of its kind and replaces or clears the other kinds.
"""

import bpy

from .. import pair
from .frames import clear_frames, write_frames
from .point_cache import clear_cache, write_cache
from .shape_keys import clear_shape_keys, our_key_names, write_shape_keys
from .tagging import (
    ID_TAG,
    KIND_LABELS,
    hide_pair,
    new_ids_removed_on_error,
    show_hidden,
    tagged_collections,
    tagged_objects,
)


def output_kinds(source):
    """The kinds of Morph output (``KIND_LABELS`` keys) that exist for ``source``."""
    kinds = []
    if source.type in {"MESH", "CURVE", "SURFACE"} and our_key_names(source):
        kinds.append("SHAPE_KEYS")
    if tagged_collections(source.name) or tagged_objects(source.name, "FRAME"):
        kinds.append("FRAMES")
    if tagged_objects(source.name, "CACHE"):
        kinds.append("PC2")
    return kinds


_CLEARERS = {"SHAPE_KEYS": lambda source: clear_shape_keys(source),
             "FRAMES": lambda source: clear_frames(source.name),
             "PC2": lambda source: clear_cache(source.name)}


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
