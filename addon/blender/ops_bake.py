"""The bake and clear operators, and the plain bake function they (and scripts) call.

A bake runs in three phases so that a failed or cancelled bake leaves the scene as it was:

1. ``prepare_job``   reads and checks the selection (no writes),
2. ``BakeJob.frames`` computes every in-between (no writes; one step per frame, so the GUI
   can show progress and cancel between frames),
3. ``write_job``     replaces our previous output and writes the new one.

``execute()`` (scripts, ``blender -b``, F3 with Redo) runs all three at once through
``bake()``; ``invoke()`` in the GUI runs phase 2 from a timer as a modal operator.
"""

import time

import bpy
import numpy as np
from bpy.props import BoolProperty

from . import io_mesh, outputs, properties
from ..core.errors import MorphError

# Core names of the panel's enum items.
BLEND_SPECS = {"LINEAR": "linear", "SMOOTHSTEP": "smoothstep", "EASE_IN": "ease_in",
               "EASE_OUT": "ease_out", "EASE_IN_OUT": "ease_in_out"}
ANCHOR_SPECS = {"INTERPOLATE": "interpolate", "SOURCE": "source", "TARGET": "target"}


# --------------------------------------------------------------------------- selection

def selection_problem(context):
    """Why the selection cannot be baked (a sentence), or None when it can."""
    objects = list(context.selected_objects)
    active = context.active_object
    if context.mode not in {"OBJECT"}:
        return "Leave edit mode to bake (Tab)"
    if len(objects) != 2:
        return (f"Select exactly two objects, the source and then the target (active); "
                f"{len(objects)} selected")
    if active is None or active not in objects:
        return "Make one of the two selected objects active: the active one is the target"
    source = objects[0] if objects[1] == active else objects[1]
    kinds = {source.type, active.type}
    if not kinds <= {"MESH", "CURVE"}:
        return (f"Only meshes and curves can be morphed: '{source.name}' is a {source.type}, "
                f"'{active.name}' is a {active.type}")
    if len(kinds) != 1:
        return (f"Source '{source.name}' is a {source.type.lower()} and target "
                f"'{active.name}' is a {active.type.lower()}: both must be meshes or both curves")
    return None


def source_and_target(context):
    """(source, target) of the selection: the active object is the target."""
    active = context.active_object
    others = [o for o in context.selected_objects if o != active]
    return others[0], active


# --------------------------------------------------------------------------- the job

class BakeJob:
    """Everything a bake needs, read from the scene and checked; computes without writing."""

    def __init__(self, source, target, options, v0, v1, faces, times, frames, blender,
                 blend):
        self.source, self.target, self.options = source, target, options
        self.v0, self.v1, self.faces = v0, v1, faces
        self.times, self.frame_numbers = times, frames
        self.blender, self.blend = blender, blend
        self.positions = None  # (m, n, 3) world space once computed
        self.report = None

    def steps(self):
        """Compute the in-betweens one frame at a time; yields the frame index after each."""
        out = np.empty((len(self.times), len(self.v0), 3))
        for i, t in enumerate(self.times):
            out[i] = self.blender.at(float(t))
            yield i
        self.positions = out
        self.report = worst_quality(out, self.v0, self.v1, self.faces, self.blend, self.times)

    def compute(self, progress=None):
        for i in self.steps():
            if progress is not None:
                progress(i, len(self.times))
        return self.positions


class LinearBlender:
    """Straight-line in-betweens v0 + f(t) (v1 - v0): Blender's shape keys, for comparison."""

    def __init__(self, v0, v1, blend):
        self.v0, self.delta, self.blend = v0, v1 - v0, blend

    def at(self, t):
        return self.v0 + float(self.blend(t)) * self.delta


def blend_callable(options):
    """The f(t) of the options, from the core (straight f(t) = t works without it)."""
    if options["blend"] == "CUBIC_BEZIER":
        spec = tuple(float(x) for x in options["bezier"])
    else:
        spec = BLEND_SPECS[options["blend"]]
    try:
        from ..core import blend_function
    except (ImportError, AttributeError):
        if spec == "linear":
            return lambda t: t
        raise MorphError(f"Blend function {spec!r} needs the core's blend_functions module, "
                         "which this build does not have") from None
    return blend_function(spec)


def blend_spec(options):
    if options["blend"] == "CUBIC_BEZIER":
        return tuple(float(x) for x in options["bezier"])
    return BLEND_SPECS[options["blend"]]


def mesh_blender(options, v0, v1, faces, anchor_index):
    """The object that computes in-betweens: ``.at(t) -> (n, 3)``."""
    blend = blend_callable(options)
    if options["method"] == "LINEAR":
        return LinearBlender(v0, v1, blend), blend
    try:
        from ..core import MeshBlender
    except (ImportError, AttributeError):
        raise MorphError("The intrinsic (MSI) mesh engine is not available in this build; "
                         "use method 'Straight line'") from None
    blender = MeshBlender(v0, v1, faces, method="msi", closure=options["closure"],
                          blend=blend_spec(options), anchor=ANCHOR_SPECS[options["anchor"]],
                          anchor_index=anchor_index)
    return blender, blend


def bake_times(options):
    """(t values, frame numbers) of the shapes a bake writes: source, in-betweens, target."""
    start, end, count = options["frame_start"], options["frame_end"], options["count"]
    if end <= start:
        raise MorphError(f"Frame range is empty: end {end} must be after start {start}")
    if options["output"] == "PC2":  # a point cache has one sample per scene frame
        frames = np.arange(start, end + 1, dtype=np.float64)
    else:
        frames = np.linspace(start, end, count + 2)
    return (frames - start) / (end - start), frames


def anchor_vertex_index(obj, options):
    """The anchor vertex: the given index, or the source's active vertex (edit mode history)."""
    if options["anchor_vertex"] != "ACTIVE" or obj.type != "MESH":
        return int(options["anchor_index"])
    import bmesh

    bm = bmesh.new()
    try:
        bm.from_mesh(obj.data)  # restores the select history saved when edit mode was left
        active = bm.select_history.active
        return active.index if isinstance(active, bmesh.types.BMVert) else 0
    finally:
        bm.free()


def read_pair(context, source, target, use_evaluated):
    """World-space positions and topology of source and target, checked to match."""
    depsgraph = context.evaluated_depsgraph_get() if use_evaluated else None
    with outputs.our_keys_muted(source):
        v0, faces0, edges0 = io_mesh.read_mesh_object(source, depsgraph=depsgraph)
        v1, faces1, edges1 = io_mesh.read_mesh_object(target, depsgraph=depsgraph)
    if not use_evaluated and source.data.shape_keys is not None:
        reference = source.data.shape_keys.reference_key
        v0 = io_mesh.to_world(np.array(source.matrix_world), io_mesh.shape_key_positions(reference))
    check_topology(source.name, target.name, v0, v1, faces0, faces1)
    return v0, v1, faces0


def check_topology(name0, name1, v0, v1, faces0, faces1):
    """Raise MorphError unless the two meshes have the same vertices and faces."""
    if len(v0) != len(v1):
        raise MorphError(f"Different vertex counts: source '{name0}' has {len(v0)}, "
                         f"target '{name1}' has {len(v1)}")
    (flat0, sizes0), (flat1, sizes1) = faces0, faces1
    if len(sizes0) != len(sizes1):
        raise MorphError(f"Different face counts: source '{name0}' has {len(sizes0)}, "
                         f"target '{name1}' has {len(sizes1)}")
    if not np.array_equal(sizes0, sizes1) or not np.array_equal(flat0, flat1):
        face_of_loop = np.repeat(np.arange(len(sizes0)), sizes0)
        if np.array_equal(sizes0, sizes1):
            bad = int(face_of_loop[np.flatnonzero(flat0 != flat1)[0]])
        else:
            bad = int(np.flatnonzero(sizes0 != sizes1)[0])
        raise MorphError(f"Same counts but different faces: face {bad} of source '{name0}' and "
                         f"of target '{name1}' use different vertices (the meshes must share "
                         "their topology, e.g. one is an edited copy of the other)")


def prepare_job(context, options):
    """Read and check the selection; no writes. Raises MorphError with the reason."""
    problem = selection_problem(context)
    if problem:
        raise MorphError(problem)
    source, target = source_and_target(context)
    context.view_layer.update()  # world matrices of transforms a script just set
    if source.type == "CURVE":
        raise MorphError("Curve morphs need the curve engine (io_curve), not in this build yet")
    if options["output"] == "SHAPE_KEYS":
        keys = source.data.shape_keys
        if keys is not None and not keys.use_relative:
            raise MorphError(f"Source '{source.name}' uses absolute shape keys; Morph writes "
                             "relative keys: switch its keys to Relative or choose another output")
    v0, v1, faces = read_pair(context, source, target, options["use_evaluated"])
    if options["output"] == "SHAPE_KEYS" and len(v0) != len(source.data.vertices):
        raise MorphError(f"The evaluated source '{source.name}' has {len(v0)} vertices but its "
                         f"mesh has {len(source.data.vertices)}: shape keys cannot hold it; "
                         "choose output Frames or Point cache")
    anchor = anchor_vertex_index(source, options)
    if not 0 <= anchor < len(v0):
        raise MorphError(f"Anchor vertex {anchor} does not exist: '{source.name}' has "
                         f"{len(v0)} vertices")
    times, frames = bake_times(options)
    blender, blend = mesh_blender(options, v0, v1, faces, anchor)
    return BakeJob(source, target, options, v0, v1, faces, times, frames, blender, blend)


def worst_quality(positions, v0, v1, faces, blend, times):
    """The quality report of the worst in-between (largest edge deviation), or None."""
    try:
        from ..core import quality_report
    except (ImportError, AttributeError):
        return None
    worst = None
    for i in range(1, len(times) - 1):
        report = quality_report(positions[i], v0, v1, faces, float(blend(times[i])))
        if worst is None or report["edge_max"] > worst[1]["edge_max"]:
            worst = (i, report)
    if worst is None:
        return None
    i, report = worst
    return dict(report, frame=float(times[i]))


def format_report(report, frame_number=None):
    """One line for the panel: the worst frame's quality."""
    if report is None:
        return "no quality report (core quality module not available)"
    text = (f"worst t={report['frame']:.3f}: edge rms {report['edge_rms']:.2%}, "
            f"max {report['edge_max']:.2%}, area {report['area_change']:+.2%}, "
            f"volume {report['volume_change']:+.2%}, flipped {int(report['flipped'])}")
    return text


def options_of(holder):
    """The bake options of an operator or settings as a plain dict."""
    return {name: (tuple(getattr(holder, name)) if name == "bezier" else getattr(holder, name))
            for name in properties.BAKE_OPTION_NAMES}


def bake(context, options, progress=None):
    """Prepare, compute and write a bake. Returns a summary line; raises MorphError."""
    job = prepare_job(context, options)
    job.compute(progress)
    return write_job(context, job)


def write_job(context, job):
    """Write a computed job (replacing our earlier output) and store the report."""
    summary = outputs.write(context, job)
    settings = getattr(context.scene, "intrinsic_morph", None)
    if settings is not None:
        settings.report = format_report(job.report)
    return summary


def print_progress(i, total):
    print(f"intrinsic_morph: frame {i + 1}/{total}", flush=True)


# --------------------------------------------------------------------------- operators

def _bake_properties():
    props = properties.bake_option_props()
    props["use_modal"] = BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})
    return props


class INTRINSIC_MORPH_OT_bake(bpy.types.Operator):
    """Bake in-betweens of the two selected objects (the active one is the target)"""

    bl_idname = "intrinsic_morph.bake"
    bl_label = "Bake Morph"
    bl_options = {"REGISTER", "UNDO"}

    __annotations__ = _bake_properties()

    _timer = None
    _job = None
    _steps = None

    @classmethod
    def poll(cls, context):
        problem = selection_problem(context)
        if problem:
            cls.poll_message_set(problem)
            return False
        return True

    def draw(self, context):
        from . import panel

        panel.draw_options(self.layout, self, context)

    def execute(self, context):
        progress = None if not bpy.app.background else print_progress
        try:
            summary = bake(context, options_of(self), progress)
        except (MorphError, ValueError, OSError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, summary)
        return {"FINISHED"}

    def invoke(self, context, event):
        settings = context.scene.intrinsic_morph
        for name in properties.BAKE_OPTION_NAMES:
            if not self.properties.is_property_set(name):
                setattr(self, name, tuple(getattr(settings, name)) if name == "bezier"
                        else getattr(settings, name))
        if not self.use_modal or context.window_manager is None or context.window is None:
            return self.execute(context)
        try:
            self._job = prepare_job(context, options_of(self))
        except (MorphError, ValueError, OSError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self._steps = self._job.steps()
        wm = context.window_manager
        wm.progress_begin(0, len(self._job.times))
        self._timer = wm.event_timer_add(0.001, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"}:
            self._finish(context)
            self.report({"WARNING"}, "Morph bake cancelled: nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        deadline = time.perf_counter() + 0.05  # stay responsive: ~20 updates a second
        try:
            while time.perf_counter() < deadline:
                i = next(self._steps)
                context.window_manager.progress_update(i + 1)
        except StopIteration:
            self._finish(context)
            try:
                summary = write_job(context, self._job)
            except (MorphError, ValueError, OSError) as err:
                self.report({"ERROR"}, str(err))
                return {"CANCELLED"}
            self.report({"INFO"}, summary)
            return {"FINISHED"}
        except (MorphError, ValueError, OSError) as err:
            self._finish(context)
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()


class INTRINSIC_MORPH_OT_clear(bpy.types.Operator):
    """Remove what Morph bakes made for the active object (our shape keys, frames, caches)"""

    bl_idname = "intrinsic_morph.clear"
    bl_label = "Clear Morph"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if context.mode != "OBJECT":
            cls.poll_message_set("Leave edit mode to clear (Tab)")
            return False
        if obj is None:
            cls.poll_message_set("Select the source object of a bake")
            return False
        return True

    def execute(self, context):
        names = {outputs.source_name_of(o)
                 for o in (context.active_object, *context.selected_objects)}
        removed = sum(outputs.clear(name) for name in sorted(names))
        if not removed:
            self.report({"INFO"}, "Nothing to clear: no Morph output on the selection")
        else:
            self.report({"INFO"}, f"Removed {removed} Morph output(s)")
        return {"FINISHED"}


classes = (INTRINSIC_MORPH_OT_bake, INTRINSIC_MORPH_OT_clear)
