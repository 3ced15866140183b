"""A bake job: read and check the selection, compute the in-betweens, hand them to outputs.

A bake runs in three phases so that a failed or cancelled bake leaves the scene as it was:

1. ``prepare_job``  reads and checks the selection (no writes),
2. ``BakeJob.steps`` computes every in-between (no writes; one step per frame, so the GUI
   can show progress and cancel between frames),
3. ``write_job``    replaces our previous output and writes the new one (``outputs``).

``prepare_job`` chooses the job by what the keys are: a mesh pair (``bake_mesh``), a curve
or surface pair (``bake_curves``), several keys or a cyclic pair (``bake_keys``). The
geometry is the core's; everything is computed in world space.
"""

import re

import numpy as np

from ..core.errors import MorphError
from ..core.straight_line import LinearBlender
from ..core.topology import chain_order
from . import outputs
from .bake_curves import prepare_curve_job
from .bake_keys import check_shape_key_output, keys_problem, pair_keys_job, prepare_keys_job
from .bake_mesh import BakeJob, ChainBlender, anchor_vertex_index, mesh_blender, read_pair
from .options import METHODS, bake_times, blend_callable
from .pair import pair_of

# What a bake can raise that is the input's fault, not a bug (ReferenceError: an object was
# deleted while a modal bake ran). A broken build (ImportError) is a bug and fails loudly.
BAKE_ERRORS = (MorphError, ValueError, OSError, ReferenceError)


def error_message(err):
    """The one-line message the operators report for one of BAKE_ERRORS."""
    if isinstance(err, ReferenceError):
        return "The source or target was deleted while the bake ran; nothing was written"
    return str(err)


# --------------------------------------------------------------------------- selection

def _settings(context):
    return getattr(context.scene, "intrinsic_morph", None) if context.scene else None


def poll_problem(context):
    """Why no bake can start, for the bake operator's poll (which cannot see the
    operator's properties), or None. The panel's settings decide the sentence; a call may
    still name another Keys source, or ask for the evaluated meshes where modifiers could
    make the vertex counts agree, so only what none of those could bake is refused here.
    The operator checks the options it runs with."""
    problem = selection_problem(context)
    if problem is None or context.mode != "OBJECT":
        return problem
    settings = _settings(context)
    pair = (settings.source, settings.target) if settings is not None else ()
    modified = any(o is not None and len(o.modifiers)
                   for o in (*context.selected_objects, *pair))
    if any(selection_problem(context, None, True if modified else None, source) is None
           for source in ("PAIR", "SHAPE_KEYS", "OBJECTS")):
        return None
    return problem


def selection_problem(context, names=None, use_evaluated=None, key_source=None):
    """Why the pair cannot be baked (a sentence), or None when it can.

    Cheap enough for a poll: only object types and vertex counts are looked at (with
    ``use_evaluated`` the modifiers may change the counts, so they are not compared here).
    ``key_source`` (default: the panel's): with "SHAPE_KEYS" or "OBJECTS" the keys are
    looked at instead of a pair (``bake_keys.keys_problem``).
    """
    if context.mode not in {"OBJECT"}:
        return "Leave edit mode to bake (Tab)"
    settings = _settings(context)
    if key_source is None:
        key_source = settings.key_source if settings is not None else "PAIR"
    if key_source != "PAIR":
        if settings is None:
            return None
        return keys_problem(context, settings, key_source)
    source, active, problem = pair_of(context, names)
    if problem:
        return problem
    if source == active:
        return f"Source and target are the same object '{source.name}': pick two objects"
    kinds = {source.type, active.type}
    if not kinds <= {"MESH", "CURVE", "SURFACE"}:
        return (f"Only meshes, curves and NURBS surfaces can be morphed: '{source.name}' is a "
                f"{source.type}, '{active.name}' is a {active.type}")
    if len(kinds) != 1:
        return (f"Source '{source.name}' is a {source.type.lower()} and target "
                f"'{active.name}' is a {active.type.lower()}: both must be meshes or both curves")
    if use_evaluated is None:
        settings = _settings(context)
        use_evaluated = bool(settings and settings.use_evaluated)
    if kinds == {"MESH"} and not use_evaluated:
        n0, n1 = len(source.data.vertices), len(active.data.vertices)
        if n0 != n1:
            return (f"Different vertex counts: source '{source.name}' has {n0}, target "
                    f"'{active.name}' has {n1} (the two must be copies of one mesh)")
    return None


def source_and_target(context, names=None):
    """(source, target) of a pair that ``selection_problem`` accepted."""
    source, target, _ = pair_of(context, names)
    return source, target


def _live_modifiers(obj):
    return [m for m in obj.modifiers if m.show_viewport]


def modifier_warnings(source, target, options):
    """Sentences on modifiers the bake ignores (Use evaluated meshes off): the target's
    (the morph ends on its base mesh, not on what the viewport shows) and those of the
    source that the target does not have too (they act again on every baked shape, the
    last one included, so the end does not look like the target)."""
    if source.type != "MESH" or options["use_evaluated"]:
        return []
    out = []
    on_target = _live_modifiers(target)
    if on_target:
        out.append(f"Target '{target.name}' has modifiers "
                   f"({', '.join(m.name for m in on_target)}) that the bake ignores: turn on "
                   "Use evaluated meshes to morph to what you see")
    target_types = {m.type for m in on_target}
    extra = [m.name for m in _live_modifiers(source) if m.type not in target_types]
    if extra:
        way = ("Use evaluated meshes with output Frames or Point cache"
               if options["output"] == "SHAPE_KEYS" else "Use evaluated meshes")
        out.append(f"Source '{source.name}' has modifiers ({', '.join(extra)}) that the "
                   f"target has not: they act on every baked shape, the last one too, so the "
                   f"morph does not end on the target as you see it; {way} morphs what you "
                   "see")
    return out


def pair_warnings(context, source, target, options, frames=None):
    """Sentences the panel shows before a bake and the bake reports after it: what the
    bake would silently do differently from what the viewport shows. ``frames``: the frame
    numbers a bake through several keys writes (their spacing is the keys', not the
    range's)."""
    out = modifier_warnings(source, target, options)
    kinds = outputs.output_kinds(source)
    if kinds:
        listed = ", ".join(outputs.KIND_LABELS[k] for k in kinds)
        if options.get("keep_outputs"):
            out.append(f"'{source.name}' already has Morph output ({listed}); it is kept and "
                       "will play together with the new one")
        else:
            out.append(f"'{source.name}' already has Morph output ({listed}); the bake "
                       "replaces it")
    if frames is None:
        fractional = fractional_frames_warning(options)
    else:
        between = [f for f in np.asarray(frames, dtype=float) if f != round(f)]
        fractional = (f"{len(between)} in-betweens fall between whole frames (the first at "
                      f"{between[0]:.4g}); with In-betweens + 1 dividing every span between "
                      "keys they fall on frames") if between and \
            options["output"] != "PC2" else None
    if fractional:
        out.append(fractional)
    return out


def fractional_frames_warning(options):
    """A sentence when the in-betweens fall between whole frames, with counts that do not."""
    if options["output"] == "PC2":
        return None
    span = options["frame_end"] - options["frame_start"]
    steps = options["count"] + 1
    if span <= 0 or span % steps == 0:
        return None
    fits = [d - 1 for d in range(1, span + 1) if span % d == 0 and d > 1]
    near = min(fits, key=lambda c: abs(c - options["count"])) if fits else 0
    return (f"{options['count']} in-betweens over {span} frames put keys between whole frames; "
            f"In-betweens {near} puts each on a frame")


# --------------------------------------------------------------------------- the job

def prepare_job(context, options, defer_engine=False):
    """Read and check the selection; no writes. Raises MorphError with the reason.

    ``defer_engine``: leave the engine's preparation (seconds on a big mesh, no Blender
    data) to the job's first step, so the modal bake can run it on a worker thread."""
    key_source = options.get("key_source", "PAIR")
    if key_source != "PAIR":
        return prepare_keys_job(context, options, defer_engine)
    names = (options.get("source", ""), options.get("target", ""))
    problem = selection_problem(context, names, options["use_evaluated"], "PAIR")
    if problem:
        raise MorphError(problem)
    source, target = source_and_target(context, names)
    context.view_layer.update()  # world matrices of transforms a script just set
    if options["output"] == "SHAPE_KEYS" and source.data == target.data:
        raise MorphError(f"Source '{source.name}' and target '{target.name}' share the "
                         f"{source.type.lower()} data '{source.data.name}' (a linked duplicate): "
                         "shape keys on it would move the target too; make it single-user "
                         "(Object > Relations > Make Single User) or bake Frames")
    check_shape_key_output(source, options)
    if source.type in {"CURVE", "SURFACE"}:
        return prepare_curve_job(context, source, target, options)
    v0, v1, faces, edges = read_pair(context, source, target, options["use_evaluated"])
    if options["output"] == "SHAPE_KEYS" and len(v0) != len(source.data.vertices):
        raise MorphError(f"The evaluated source '{source.name}' has {len(v0)} vertices but its "
                         f"mesh has {len(source.data.vertices)}: shape keys cannot hold it; "
                         "choose output Frames or Point cache")
    anchor = anchor_vertex_index(source, options)
    if not 0 <= anchor < len(v0):
        raise MorphError(f"Anchor vertex {anchor} does not exist: '{source.name}' has "
                         f"{len(v0)} vertices")
    times, frames = bake_times(options)
    if options.get("cyclic"):  # source -> target -> source: the K-key engine's case
        return pair_keys_job(context, options, source, target, v0, v1, faces, anchor,
                             defer_engine, edges)
    if len(faces[1]) == 0:  # a ring or chain of edges: the polygon engine
        order, closed = chain_order(len(v0), edges, source.name)

        def engine():
            blend = blend_callable(options)
            if options["method"] == "LINEAR":
                return LinearBlender(v0, v1, blend), blend
            return ChainBlender(v0, v1, order, closed, options, anchor), blend
    else:
        def engine():
            return mesh_blender(options, v0, v1, faces, anchor)
    job = BakeJob(source, target, options, v0, v1, faces, times, frames, None, None, engine,
                  edges if len(faces[1]) == 0 else None)
    if not defer_engine:
        job.build_engine()
    return job


def _percent(value):
    """A relative figure as an artist reads it: "1.2%" (two decimals below 1%)."""
    return f"{abs(value):.2%}" if abs(value) < 0.01 else f"{abs(value):.1%}"


def _count(n, one, many):
    return f"{n} {one if n == 1 else many}"


def _change(value):
    """A change against the keys' blend, signed: "+0.03%", "-1.2%"."""
    return ("-" if value < 0 else "+") + _percent(value)


def format_report(report):
    """The worst frame's quality in sentences an artist reads (each ends with "."; the
    panel draws one sentence a paragraph, see ``report_sentences``)."""
    if report is not None and report.get("curve"):
        splines = report["splines"]
        resampled = sum(bool(r.get("resampled")) for r in splines)
        sentences = [f"{_count(len(splines), 'spline', 'splines')}, "
                     f"{resampled or 'none'} resampled"]
        if any(r.get("kind") == "BEZIER" for r in splines):
            sentences.append(f"Joints: {report['G2']} with smooth curvature (G2), "
                             f"{report['G1']} with smooth tangents (G1), "
                             f"{report['none']} not balanced")
        return " ".join(s + "." for s in sentences)
    if report is None:
        return "No in-between to measure."
    sentences = [f"Edges off by {_percent(report['edge_rms'])} on average, "
                 f"{_percent(report['edge_max'])} at most (vertex {report['worst_vertex']})"]
    if report.get("n_triangles") != 0:  # a polygon has edges only
        volume = report.get("volume_change")
        area = f"Area {_change(report['area_change'])}"
        sentences.append(f"{area} (an open mesh has no volume)" if volume is None
                         else f"{area}, volume {_change(volume)}")
        folded = int(report["flipped"])
        sentences.append(f"{_count(folded, 'triangle', 'triangles')} folded over (near vertex "
                         f"{report['flipped_vertex']})" if folded
                         else "No triangle folded over")
    if report.get("warning"):
        sentences.append(report["warning"][0].upper() + report["warning"][1:])
    return " ".join(s + "." for s in sentences)


def report_sentences(text):
    """The sentences of a stored report (``format_report``), one a paragraph in the panel
    (a sentence starts with a capital or a figure: "e.g. one" goes on)."""
    return [s for s in re.split(r"(?<=\.) +(?=[A-Z0-9])", text) if s]


def bake(context, options, progress=None):
    """Prepare, compute and write a bake. Returns (summary line, warning or None); raises
    MorphError."""
    job = prepare_job(context, options)
    job.compute(progress)
    return write_job(context, job)


def report_title(job):
    """What a report is about, in one line: source, method, frame range, worst frame."""
    o = job.options
    method = dict((k, n) for k, n, _ in METHODS)[o["method"]]
    worst = (job.report or {}).get("frame_number")
    where = f", worst at frame {worst:g}" if worst is not None else ""
    keys = getattr(job, "key_names", None)
    through = f", {len(keys)} keys" if keys else ""
    first, last = float(job.frame_numbers[0]), float(job.frame_numbers[-1])
    return f"'{job.source.name}', {method}{through}, frames {first:g}-{last:g}{where}"


def write_job(context, job):
    """Write a computed job (replacing our earlier output) and store the report. Returns
    (summary line, warning or None): the warning says where an in-between is worse than the
    straight line and what the bake did that the viewport does not show (``pair_warnings``,
    measured before the write)."""
    frames = job.frame_numbers if getattr(job, "key_names", None) else None
    notes = [w for w in pair_warnings(context, job.source, job.target, job.options, frames)
             if "already has Morph output" not in w or job.options.get("keep_outputs")]
    summary = outputs.write(context, job)
    settings = getattr(context.scene, "intrinsic_morph", None)
    if settings is not None:
        settings.report = format_report(job.report)
        settings.report_title = report_title(job)
        settings.report_frame = float((job.report or {}).get("frame_number",
                                                            job.frame_numbers[0]))
    warning = (job.report or {}).get("warning")
    notes = ([warning] if warning else []) + notes
    return summary, ("Morph: " + "; ".join(notes) if notes else None)


def print_progress(i, total):
    """Background progress: one line per computed frame."""
    print(f"intrinsic_morph: frame {i + 1}/{total}", flush=True)
