"""Live preview: a copy of the source that shows the in-between at the panel's t.

The blender (``MeshBlender`` or the straight line) is prepared once when the preview starts
and cached; moving the slider only evaluates ``.at(t)`` and writes positions with one
``foreach_set`` on the ``position`` attribute, fast enough for ~10^4 vertices while dragging.
Turning the preview off removes the copy, its mesh and nothing else.

While it runs the source is hidden (the copy would sit exactly on it) and the pair is kept
in the panel's Source and Target fields (a hidden object cannot stay selected). The prepared
engine lives in this module, not in the file: after an undo or redo that brings back a
preview copy or a "preview on" state the engine no longer matches, so the copy goes.
"""

import bpy
import numpy as np
from bpy.props import EnumProperty

from . import bake_job, io_mesh, pair, properties
from .options import options_of
from .outputs import copies

PREVIEW_TAG = "intrinsic_morph_preview"
# On the source while the preview hides it (the preview shows it again when it stops).
HIDDEN_TAG = "intrinsic_morph_preview_hid"

# scene name -> {"object": name, "blender": ..., "inverse": (4, 4)}
_cache = {}


def preview_object(scene):
    """The scene's preview copy, or None when the preview is off."""
    entry = _cache.get(scene.name)
    if entry is None:
        return None
    return bpy.data.objects.get(entry["object"])


def start_preview(context, options):
    """Prepare the blender once and create the preview copy. Raises MorphError."""
    entry = _cache.get(context.scene.name)
    stop_preview(context)
    preview_options = dict(options, output="FRAMES")  # reading only; no output is written
    if entry is not None and not (options.get("source") or options.get("target")):
        preview_options.update(source=entry["source"], target=entry["target"])
    job = bake_job.prepare_job(context, preview_options)
    source = job.source
    settings = context.scene.intrinsic_morph
    if not (settings.source or settings.target):  # the source is hidden below: keep the pair
        settings.source, settings.target = job.source, job.target
    pair.make_explicit(context.scene)
    data = copies.copy_without_keys(source.data)
    data.name = f"{source.name} morph preview"
    obj = bpy.data.objects.new(f"{source.name} Morph Preview", data)
    obj[PREVIEW_TAG] = source.name
    placement = copies.copy_placement(source)  # no shear: see copy_placement
    obj.matrix_world = placement
    context.scene.collection.objects.link(obj)
    if source.name in context.view_layer.objects and not source.hide_get():
        source[HIDDEN_TAG] = {"selected": source.select_get()}
        source.hide_set(True)
    _cache[context.scene.name] = {
        "object": obj.name, "source": source.name, "target": job.target.name,
        "blender": job.blender if job.kind == "MESH" else None,
        "job": job,
        "inverse": np.linalg.inv(np.array(placement, dtype=np.float64)),
    }
    context.scene.intrinsic_morph.preview_active = True
    update_preview(context)
    return obj


def restart_preview(context):
    """Prepare the preview again after a shape option changed (no-op when it is off).

    A selection or option the preview cannot show stops it; the reason goes to the report.
    """
    settings = context.scene.intrinsic_morph
    if not settings.preview_active:
        return
    if settings.key_source != "PAIR":
        stop_preview(context)
        settings.report = "Preview stopped: the live preview shows a pair (Keys: Pair)"
        return
    try:
        start_preview(context, options_of(settings))
    except bake_job.BAKE_ERRORS as err:
        stop_preview(context)
        settings.report = f"Preview stopped: {bake_job.error_message(err)}"


def update_preview(context):
    """Show the in-between at the scene's preview t on the preview copy (if any)."""
    scene = context.scene
    entry = _cache.get(scene.name)
    obj = preview_object(scene)
    if entry is None or obj is None:
        return
    t = float(scene.intrinsic_morph.preview_t)
    if entry["blender"] is None:  # curves: a new curve datablock per update (few points)
        _update_curve_preview(obj, entry["job"], t)
        return
    world = entry["blender"].at(t)
    inverse = entry["inverse"]
    io_mesh.set_positions(obj.data, world @ inverse[:3, :3].T + inverse[:3, 3])


def _update_curve_preview(obj, job, t):
    """Curves: swap in a new curve datablock for time t (curves have few points)."""
    splines, _ = job.blend_at(t)
    same = [(s.kind, s.count) for s in splines] == [(s.kind, s.count) for s in job.splines0]
    old = obj.data
    obj.data = copies.new_curve_frame(old.name, splines, job.source,
                                       same or job.source.type == "SURFACE")
    if old.users == 0:
        bpy.data.curves.remove(old)


def _remove_preview_objects():
    for obj in [o for o in bpy.data.objects if PREVIEW_TAG in o]:
        data = obj.data
        bpy.data.objects.remove(obj)
        if data is not None and data.users == 0:
            (bpy.data.meshes if isinstance(data, bpy.types.Mesh) else bpy.data.curves).remove(data)
    for obj in [o for o in bpy.data.objects if HIDDEN_TAG in o]:
        selected = bool(obj[HIDDEN_TAG].get("selected", False))
        del obj[HIDDEN_TAG]
        for layer in (v for scene in bpy.data.scenes for v in scene.view_layers):
            if obj.name in layer.objects:
                obj.hide_set(False, view_layer=layer)
                obj.select_set(selected, view_layer=layer)


def stop_preview(context):
    """Remove the preview copy and its mesh; forget the cached blender."""
    scene = context.scene
    _cache.pop(scene.name, None)
    _remove_preview_objects()
    settings = getattr(scene, "intrinsic_morph", None)
    if settings is not None and settings.preview_active:
        settings.preview_active = False


class INTRINSIC_MORPH_OT_preview(bpy.types.Operator):
    """Show (or hide) a live preview copy of the in-between at the panel's t"""

    bl_idname = "intrinsic_morph.preview"
    bl_label = "Morph Preview"
    bl_options = {"REGISTER"}

    action: EnumProperty(
        name="Action",
        items=(("TOGGLE", "Toggle", ""), ("START", "Start", ""), ("STOP", "Stop", "")),
        default="TOGGLE")

    @classmethod
    def poll(cls, context):
        settings = context.scene.intrinsic_morph
        if settings.preview_active:
            return True
        if settings.key_source != "PAIR":  # the preview shows one pair's in-between
            cls.poll_message_set("The live preview shows a pair: set Keys to Pair")
            return False
        problem = bake_job.selection_problem(context, key_source="PAIR")
        if problem:
            cls.poll_message_set(problem)
            return False
        return True

    def execute(self, context):
        settings = context.scene.intrinsic_morph
        start = self.action == "START" or (self.action == "TOGGLE" and not settings.preview_active)
        if not start:
            stop_preview(context)
            return {"FINISHED"}
        try:
            start_preview(context, options_of(settings))
        except bake_job.BAKE_ERRORS as err:
            self.report({"ERROR"}, bake_job.error_message(err))
            return {"CANCELLED"}
        return {"FINISHED"}


classes = (INTRINSIC_MORPH_OT_preview,)


@bpy.app.handlers.persistent
def _drop_saved_previews(*_args):
    """A file saved while a preview ran holds the preview copy; the preview itself (its
    prepared engine) does not survive loading, so the stray copy goes."""
    _cache.clear()
    _remove_preview_objects()
    for scene in bpy.data.scenes:  # (SKIP_SAVE does not keep a scene property out of files)
        settings = getattr(scene, "intrinsic_morph", None)
        if settings is not None and settings.preview_active:
            settings.preview_active = False


@bpy.app.handlers.persistent
def _sync_after_undo(*_args):
    """Undo and redo restore the file's state, preview copy and "preview on" included, but
    not this module's prepared engine: keep a preview only if it still runs and its copy
    exists (the slider then shows t again); otherwise remove what came back."""
    for scene in bpy.data.scenes:
        settings = getattr(scene, "intrinsic_morph", None)
        entry = _cache.get(scene.name)
        if entry is not None and bpy.data.objects.get(entry["object"]) is not None:
            if settings is not None and not settings.preview_active:
                settings.preview_active = True
            continue
        _cache.pop(scene.name, None)
        if settings is not None and settings.preview_active:
            settings.preview_active = False
    if not _cache:
        _remove_preview_objects()
    else:
        live = {e["object"] for e in _cache.values()}
        for obj in [o for o in bpy.data.objects if PREVIEW_TAG in o and o.name not in live]:
            bpy.data.objects.remove(obj)


_UNDO_HANDLERS = ("undo_post", "redo_post")


def register():
    properties.preview_hooks.update(update=update_preview, restart=restart_preview)
    bpy.app.handlers.load_post.append(_drop_saved_previews)
    for name in _UNDO_HANDLERS:
        getattr(bpy.app.handlers, name).append(_sync_after_undo)


def unregister():
    properties.preview_hooks.clear()
    _cache.clear()
    if _drop_saved_previews in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_drop_saved_previews)
    for name in _UNDO_HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if _sync_after_undo in handlers:
            handlers.remove(_sync_after_undo)
