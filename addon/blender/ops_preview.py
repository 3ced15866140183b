"""Live preview: a copy of the source that shows the in-between at the panel's t.

A mesh preview never waits for the engine: starting it only reads the keys and makes the
copy; the engine (``MeshBlender``, or the K-key engine for a Shape keys or Object list
source) is prepared and solved on a worker thread (``preview_worker.PreviewWorker``). A
slider step writes at once, with one ``foreach_set`` on the ``position`` attribute, the exact
in-between if it is known, else the interpolation between the nearest exact ones (at first
the keys), and asks the worker for the exact one; a timer writes that when it is ready. The
straight line (method Straight line) and curves (few points) are evaluated at once.
Turning the preview off removes the copy, its mesh and nothing else.

While it runs the source is hidden (the copy would sit exactly on it) and the pair is kept
in the panel's Source and Target fields (a hidden object cannot stay selected). The prepared
engine lives in this module, not in the file: after an undo or redo that brings back a
preview copy or a "preview on" state the engine no longer matches, so the copy goes.
"""

import bpy
import numpy as np
from bpy.props import EnumProperty

from . import bake_job, io_mesh, ops_bake, pair, properties
from .options import options_of
from .outputs import copies
from .preview_worker import PreviewWorker

PREVIEW_TAG = "intrinsic_morph_preview"
# On the source while the preview hides it (the preview shows it again when it stops).
HIDDEN_TAG = "intrinsic_morph_preview_hid"

# Seconds between the timer's looks for a finished exact in-between (a look that finds
# nothing new costs a dictionary lookup; nothing is redrawn).
POLL_INTERVAL = 0.1

# In background mode (``blender -b``, the bpy module) no timer runs to write the exact
# in-between later, so a script setting Preview t gets it at once (the slider's waits are
# the GUI's); the preview benchmark turns this off to measure what the GUI does.
WAIT_IN_BACKGROUND = True

# scene name -> {"object": name, "blender": ... or None, "worker": PreviewWorker or None,
# "shown": (t, exact) last written, "inverse": (4, 4)}
_cache = {}


def preview_object(scene):
    """The scene's preview copy, or None when the preview is off."""
    entry = _cache.get(scene.name)
    if entry is None:
        return None
    return bpy.data.objects.get(entry["object"])


def _known_shapes(job):
    """{t: world positions} a job knows without solving: its keys at their times."""
    keys = getattr(job, "keys", None)
    if keys is None:  # a pair
        return {0.0: job.v0, 1.0: job.v1}
    frames = np.asarray(job.frame_numbers, dtype=np.float64)
    start, span = frames[0], frames[-1] - frames[0]
    known = {float((f - start) / span): np.asarray(k) for f, k in zip(job.key_frames, keys)}
    if job.options.get("cyclic"):
        known[1.0] = np.asarray(keys[0])  # the first key comes back at the end
    return known


def start_preview(context, options):
    """Create the preview copy; a mesh's engine is prepared on a worker thread (a straight
    line's at once). Raises MorphError."""
    entry = _cache.get(context.scene.name)
    stop_preview(context)
    preview_options = dict(options, output="FRAMES")  # reading only; no output is written
    is_pair = options.get("key_source", "PAIR") == "PAIR"
    if is_pair and entry is not None and not (options.get("source") or options.get("target")):
        preview_options.update(source=entry["source"], target=entry["target"])
    job = bake_job.prepare_job(context, preview_options, defer_engine=True)
    source = job.source
    settings = context.scene.intrinsic_morph
    if is_pair:
        if not (settings.source or settings.target):  # the source is hidden below
            settings.source, settings.target = job.source, job.target
        pair.make_explicit(context.scene)
    worker = None
    if job.kind == "MESH":
        if options["method"] == "LINEAR":
            job.build_engine()
        else:
            def build():
                job.build_engine()
                return job.blender
            worker = PreviewWorker(build, _known_shapes(job))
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
        "blender": job.blender if job.kind == "MESH" and worker is None else None,
        "worker": worker, "shown": None,
        "job": job,
        "inverse": np.linalg.inv(np.array(placement, dtype=np.float64)),
    }
    context.scene.intrinsic_morph.preview_active = True
    update_preview(context)
    if worker is not None and not bpy.app.timers.is_registered(_poll_workers):
        bpy.app.timers.register(_poll_workers, first_interval=POLL_INTERVAL)
    return obj


def preview_status(scene):
    """What the preview shows: None (off), "exact", "approximate" (the exact in-between is
    being solved) or "preparing" (the engine is being built; the keys' interpolation shows)."""
    entry = _cache.get(scene.name)
    if entry is None:
        return None
    worker = entry.get("worker")
    if worker is None or (entry["shown"] and entry["shown"][1]):
        return "exact"
    return "approximate" if worker.ready else "preparing"


def wait_preview(scene, timeout=None):
    """Block until the preview shows the exact in-between at the scene's t (scripts and
    background mode, where no timer runs). Returns whether it does."""
    entry = _cache.get(scene.name)
    if entry is None:
        return False
    worker = entry.get("worker")
    if worker is not None:
        worker.wait_exact(scene.intrinsic_morph.preview_t, timeout)
        _show_ready(scene, entry)
    return preview_status(scene) == "exact"


def restart_preview(context):
    """Prepare the preview again after a shape option changed (no-op when it is off).

    A selection or option the preview cannot show stops it; the reason goes to the report.
    """
    settings = context.scene.intrinsic_morph
    if not settings.preview_active:
        return
    try:
        start_preview(context, options_of(settings))
    except bake_job.BAKE_ERRORS as err:
        stop_preview(context)
        settings.report = f"Preview stopped: {bake_job.error_message(err)}"


def update_preview(context):
    """Show the in-between at the scene's preview t on the preview copy (if any): at once,
    exact or interpolated (see the module's docstring)."""
    scene = context.scene
    entry = _cache.get(scene.name)
    obj = preview_object(scene)
    if entry is None or obj is None:
        return
    t = float(scene.intrinsic_morph.preview_t)
    if entry["job"].kind != "MESH":  # curves: a new curve datablock per update (few points)
        _update_curve_preview(obj, entry["job"], t)
        return
    worker = entry["worker"]
    if worker is None:
        world, exact = entry["blender"].at(t), True
    else:
        world, exact = worker.shape(t)
        if not exact:
            worker.request(t)
    _write(obj, entry, world)
    entry["shown"] = (t, exact)
    if worker is not None:
        worker.shown(exact)
    if not exact and bpy.app.background and WAIT_IN_BACKGROUND:
        wait_preview(scene)


def _write(obj, entry, world):
    inverse = entry["inverse"]
    io_mesh.set_positions(obj.data, world @ inverse[:3, :3].T + inverse[:3, 3])


def _show_ready(scene, entry):
    """Write the exact in-between at the scene's t if the worker has it and it is not shown
    yet; stop the preview with the reason if the worker failed."""
    worker = entry["worker"]
    if worker.error is not None:
        err = worker.error
        _stop_scene_preview(scene)
        message = (bake_job.error_message(err) if isinstance(err, bake_job.BAKE_ERRORS)
                   else f"{type(err).__name__}: {err}")
        scene.intrinsic_morph.report = f"Preview stopped: {message}"
        _redraw_sidebars()
        return
    t = float(scene.intrinsic_morph.preview_t)
    if entry["shown"] == (t, True) or not worker.exact_ready(t):
        return
    obj = bpy.data.objects.get(entry["object"])
    if obj is None:
        return
    world, exact = worker.shape(t)
    _write(obj, entry, world)
    entry["shown"] = (t, exact)
    worker.shown(exact)  # the fills may go on
    _redraw_sidebars()  # the panel's "approximate" note goes


def _redraw_sidebars():
    wm = bpy.context.window_manager
    for window in (wm.windows if wm is not None else ()):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                for region in area.regions:
                    if region.type == "UI":
                        region.tag_redraw()


def _poll_workers():
    """Timer: write the exact in-betweens the workers finished; ends with the previews."""
    running = False
    for name, entry in list(_cache.items()):
        scene = bpy.data.scenes.get(name)
        if scene is None or entry.get("worker") is None:
            continue
        running = True
        _show_ready(scene, entry)
    return POLL_INTERVAL if running else None


def _update_curve_preview(obj, job, t):
    """Curves: swap in a new curve datablock for time t (curves have few points)."""
    # a pair's job blends two keys; a K-key job's engine runs through all of them
    splines = job.blend_at(t)[0] if hasattr(job, "blend_at") else job.blender.at(t)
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
    _stop_scene_preview(context.scene)


def _stop_scene_preview(scene):
    entry = _cache.pop(scene.name, None)
    if entry is not None and entry.get("worker") is not None:
        entry["worker"].stop()  # its running solve finishes on the thread and is dropped
    _remove_preview_objects()
    settings = getattr(scene, "intrinsic_morph", None)
    if settings is not None and settings.preview_active:
        settings.preview_active = False


# A preview being started from the GUI (the operator's modal part), by scene name: the
# phase the panel shows, "Reading meshes" until the copy exists, then "Preparing the morph"
# while the worker prepares the engine (ops_bake's phase names), and "cancel" when the
# button was pressed again meanwhile.
starting = {}
START_POLL_INTERVAL = 0.05


def _panel_state(settings):
    """What starting a preview may change in the panel's settings (a cancel puts it back)."""
    return {name: getattr(settings, name)
            for name in ("source", "target", "report", "report_title", "report_frame")}


class INTRINSIC_MORPH_OT_preview(bpy.types.Operator):
    """Show (or hide) a live preview copy of the in-between at the panel's t"""

    bl_idname = "intrinsic_morph.preview"
    bl_label = "Morph Preview"
    bl_options = {"REGISTER"}

    action: EnumProperty(
        name="Action",
        items=(("TOGGLE", "Toggle", ""), ("START", "Start", ""), ("STOP", "Stop", "")),
        default="TOGGLE")

    _timer = None

    @classmethod
    def poll(cls, context):
        settings = context.scene.intrinsic_morph
        if settings.preview_active or context.scene.name in starting:
            return True
        problem = bake_job.selection_problem(context)
        if problem:
            cls.poll_message_set(problem)
            return False
        return True

    def _starts(self, context):
        settings = context.scene.intrinsic_morph
        active = settings.preview_active or context.scene.name in starting
        return self.action == "START" or (self.action == "TOGGLE" and not active)

    def execute(self, context):
        settings = context.scene.intrinsic_morph
        if not self._starts(context):
            if context.scene.name in starting:  # the button again while it starts
                starting[context.scene.name]["cancel"] = True
            stop_preview(context)
            return {"FINISHED"}
        try:
            start_preview(context, options_of(settings))
        except bake_job.BAKE_ERRORS as err:
            self.report({"ERROR"}, bake_job.error_message(err))
            return {"CANCELLED"}
        return {"FINISHED"}

    def invoke(self, context, event):
        """The GUI's start: modal until the engine is ready, so that the redraw after the
        click already says "Reading meshes" (the copy is made at the first timer tick) and
        Esc cancels the start, reading and preparation included. Every other event passes
        through: the slider works meanwhile."""
        wm = context.window_manager
        if (not self._starts(context) or context.window is None or wm is None
                or context.scene.name in starting):
            return self.execute(context)
        settings = context.scene.intrinsic_morph
        self._before = _panel_state(settings)
        self._scene = context.scene.name
        starting[self._scene] = {"phase": ops_bake.PHASE_READING, "cancel": False}
        self._status(context, "Morph preview: reading the meshes... (Esc to cancel)")
        self._timer = wm.event_timer_add(START_POLL_INTERVAL, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _status(self, context, text):
        if context.workspace is not None:
            context.workspace.status_text_set(text)
        _redraw_sidebars()

    def modal(self, context, event):
        state = starting.get(self._scene)
        if state is None:  # a file was loaded meanwhile: nothing of ours is left to undo
            self._finish(context)
            return {"CANCELLED"}
        if event.type == "ESC" or state["cancel"]:
            self._cancel(context)
            if event.type == "ESC":
                self.report({"WARNING"}, "Morph preview cancelled: nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if state["phase"] == ops_bake.PHASE_READING:
            try:  # the options as they are now (the slider and fields work meanwhile)
                start_preview(context, options_of(context.scene.intrinsic_morph))
            except bake_job.BAKE_ERRORS as err:
                self._finish(context)
                self.report({"ERROR"}, bake_job.error_message(err))
                return {"CANCELLED"}
            state["phase"] = ops_bake.PHASE_PREPARING
            self._status(context, "Morph preview: preparing the morph... (Esc to cancel)")
            return {"PASS_THROUGH"}
        if preview_status(context.scene) == "preparing":
            return {"PASS_THROUGH"}
        self._finish(context)  # the engine is ready, or the preview was stopped
        return {"FINISHED"}

    def _cancel(self, context):
        """Esc (or the button again) while starting: the preview goes, and the panel's
        Source, Target and report are as before the click."""
        stop_preview(context)
        settings = context.scene.intrinsic_morph
        for name, value in self._before.items():
            if getattr(settings, name) != value:
                setattr(settings, name, value)
        self._finish(context)

    def cancel(self, context):
        """Blender ends the modal part (a file is loaded, the window closes): the start is
        forgotten (the preview itself, if any, goes with the file)."""
        self._finish(context)

    def _finish(self, context):
        starting.pop(self._scene, None)
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        self._status(context, None)


classes = (INTRINSIC_MORPH_OT_preview,)


@bpy.app.handlers.persistent
def _drop_saved_previews(*_args):
    """A file saved while a preview ran holds the preview copy; the preview itself (its
    prepared engine) does not survive loading, so the stray copy goes."""
    _stop_workers()
    _cache.clear()
    starting.clear()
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
        entry = _cache.pop(scene.name, None)
        if entry is not None and entry.get("worker") is not None:
            entry["worker"].stop()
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


def _stop_workers():
    for entry in _cache.values():
        if entry.get("worker") is not None:
            entry["worker"].stop()


def unregister():
    properties.preview_hooks.clear()
    _stop_workers()
    _cache.clear()
    if bpy.app.timers.is_registered(_poll_workers):
        bpy.app.timers.unregister(_poll_workers)
    if _drop_saved_previews in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_drop_saved_previews)
    for name in _UNDO_HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if _sync_after_undo in handlers:
            handlers.remove(_sync_after_undo)
