"""A bake job: read and check the selection, compute the in-betweens, hand them to outputs.

A bake runs in three phases so that a failed or cancelled bake leaves the scene as it was:

1. ``prepare_job``  reads and checks the selection (no writes),
2. ``BakeJob.steps`` computes every in-between (no writes; one step per frame, so the GUI
   can show progress and cancel between frames),
3. ``write_job``    replaces our previous output and writes the new one (``outputs``).

The geometry is the core's: meshes with faces go to ``core.MeshBlender``, faceless rings and
chains of edges to ``core.blend_polyline``, curves to ``core.blend_splines`` (through
``io_curve``). Everything is computed in world space.
"""

import numpy as np

from . import io_mesh, outputs
from .pair import pair_of
from ..core.errors import MorphError
from ..core.mesh import MeshBlender
from ..core.polygon import PolylineBlender
from ..core.quality import QualityMeter
from ..core.straight_line import LinearBlender
from ..core.topology import chain_order
from .options import ANCHOR_SPECS, METHODS, bake_times, blend_callable, blend_spec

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
        from .bake_keys import keys_problem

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
    return [m.name for m in obj.modifiers if m.show_viewport]


def pair_warnings(context, source, target, options, frames=None):
    """Sentences the panel shows before a bake and the bake reports after it: what the
    bake would silently do differently from what the viewport shows. ``frames``: the frame
    numbers a bake through several keys writes (their spacing is the keys', not the
    range's)."""
    from . import outputs

    out = []
    if source.type == "MESH" and not options["use_evaluated"]:
        mods = _live_modifiers(target)
        if mods:
            out.append(f"Target '{target.name}' has modifiers ({', '.join(mods)}) that the "
                       "bake ignores: turn on Use evaluated meshes to morph to what you see")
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

class BakeJob:
    """Everything a bake needs, read from the scene and checked; computes without writing."""

    kind = "MESH"

    def __init__(self, source, target, options, v0, v1, faces, times, frames, blender,
                 blend, engine=None, edges=None):
        self.source, self.target, self.options = source, target, options
        self.v0, self.v1, self.faces = v0, v1, faces
        self.edges = edges  # a faceless ring or chain: the edges its report measures
        self.times, self.frame_numbers = times, frames
        self.blender, self.blend = blender, blend
        self._engine = engine  # () -> (blender, blend) when the engine is built later
        self.positions = None  # (m, n, 3) world space once computed
        self.report = None

    def build_engine(self):
        """Prepare the engine if ``prepare_job(..., defer_engine=True)`` left it for later.
        Touches no Blender data, so it may run on a worker thread."""
        if self.blender is None:
            self.blender, self.blend = self._engine()

    def steps(self):
        """Compute the in-betweens one frame at a time; yields the frame index after each.
        Touches no Blender data (see ``build_engine``)."""
        self.build_engine()
        out = np.empty((len(self.times), len(self.v0), 3))
        for i, t in enumerate(self.times):
            out[i] = self.blender.at(float(t))
            yield i
        self.positions = out
        self.report = worst_quality(out, self.v0, self.v1, self.faces, self.blend, self.times,
                                    self.frame_numbers, self.edges)

    def compute(self, progress=None):
        for i in self.steps():
            if progress is not None:
                progress(i, len(self.times))
        return self.positions


def mesh_blender(options, v0, v1, faces, anchor_index):
    """The object that computes in-betweens of a mesh with faces: ``.at(t) -> (n, 3)``."""
    blend = blend_callable(options)
    if options["method"] == "LINEAR":
        return LinearBlender(v0, v1, blend), blend
    blender = MeshBlender(v0, v1, faces, method="msi", closure=options["closure"],
                          blend=blend_spec(options), anchor=ANCHOR_SPECS[options["anchor"]],
                          anchor_index=anchor_index)
    return blender, blend


class ChainBlender:
    """In-betweens of a faceless chain or ring of edges by the polygon engine (19.2, 19.3).

    The keys are encoded once (``core.polygon.PolylineBlender``); each frame only decodes.
    """

    def __init__(self, v0, v1, order, closed, options, anchor_index):
        # The anchor is a vertex index; the polygon engine counts along the chain.
        chain_anchor = int(np.flatnonzero(order == anchor_index)[0])
        self.inverse = np.argsort(order)
        self.engine = PolylineBlender(
            v0[order], v1[order], closed=closed, closure=options["closure"],
            blend=blend_spec(options), anchor=ANCHOR_SPECS[options["anchor"]],
            anchor_index=chain_anchor)

    def at(self, t):
        points = self.engine.at(float(t))
        return np.asarray(points, dtype=np.float64).reshape(-1, 3)[self.inverse]


def anchor_vertex_index(obj, options):
    """The anchor vertex: the given index, or the source's active vertex (edit mode history)."""
    if options["anchor_vertex"] != "ACTIVE" or obj.type != "MESH":
        return int(options["anchor_index"])
    import bmesh

    bm = bmesh.new()
    try:
        bm.from_mesh(obj.data)  # restores the select history saved when edit mode was left
        active = bm.select_history.active
        if not isinstance(active, bmesh.types.BMVert):
            raise MorphError(f"Anchor vertex 'Active vertex': '{obj.name}' has no active "
                             "vertex; click one in Edit Mode (vertex select), then Tab back")
        return active.index
    finally:
        bm.free()


def read_pair(context, source, target, use_evaluated):
    """World-space positions and topology of source and target, checked to match."""
    with outputs.our_keys_muted(source), outputs.hidden_shown(source.name):
        # evaluated after muting, so an earlier bake of ours does not feed into this one
        depsgraph = context.evaluated_depsgraph_get() if use_evaluated else None
        v0, faces0, edges0 = io_mesh.read_mesh_object(source, depsgraph=depsgraph)
        v1, faces1, edges1 = io_mesh.read_mesh_object(target, depsgraph=depsgraph)
    if not use_evaluated and source.data.shape_keys is not None:
        reference = source.data.shape_keys.reference_key
        v0 = io_mesh.to_world(np.array(source.matrix_world), io_mesh.shape_key_positions(reference))
    check_topology(source.name, target.name, v0, v1, faces0, faces1)
    for obj, positions in ((source, v0), (target, v1)):
        bad = np.flatnonzero(~np.isfinite(positions).all(axis=1))
        if bad.size:  # named here, before any engine blames "the in-between"
            raise MorphError(f"'{obj.name}': vertex {int(bad[0])} has a non-finite coordinate "
                             f"(NaN or inf); fix or delete it before baking")
    if len(faces0[1]) == 0 and not np.array_equal(np.unique(np.sort(edges0, axis=1), axis=0),
                                                  np.unique(np.sort(edges1, axis=1), axis=0)):
        raise MorphError(f"Same vertex count but different edges: the faceless meshes "
                         f"'{source.name}' and '{target.name}' must share their edges")
    return v0, v1, faces0, edges0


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


def prepare_job(context, options, defer_engine=False):
    """Read and check the selection; no writes. Raises MorphError with the reason.

    ``defer_engine``: leave the engine's preparation (seconds on a big mesh, no Blender
    data) to the job's first step, so the modal bake can run it on a worker thread."""
    key_source = options.get("key_source", "PAIR")
    if key_source != "PAIR":
        from .bake_keys import prepare_keys_job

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
    if options["output"] == "SHAPE_KEYS":
        keys = source.data.shape_keys
        if keys is not None and not keys.use_relative:
            raise MorphError(f"Source '{source.name}' uses absolute shape keys; Morph writes "
                             "relative keys: switch its keys to Relative or choose another output")
    if source.type in {"CURVE", "SURFACE"}:
        from .bake_curves import prepare_curve_job

        return prepare_curve_job(context, source, target, options)
    if options["use_evaluated"] and options["output"] == "SHAPE_KEYS":
        active = [m.name for m in source.modifiers if m.show_viewport or m.show_render]
        if active:  # keys holding the modified shape would be modified a second time
            raise MorphError(
                f"Use evaluated meshes with output Shape keys: the modifiers of source "
                f"'{source.name}' ({', '.join(active)}) would act again on the baked keys; "
                "choose output Frames or Point cache, or apply or disable them")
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
    if len(faces[1]) == 0:  # a ring or chain of edges: the polygon engine
        order, closed = chain_order(len(v0), edges, source.name)
        if options.get("cyclic"):
            raise MorphError(f"Cyclic: '{source.name}' has no faces; a cyclic bake needs a "
                             "mesh with faces or a curve (turn Cyclic off)")

        def engine():
            blend = blend_callable(options)
            if options["method"] == "LINEAR":
                return LinearBlender(v0, v1, blend), blend
            return ChainBlender(v0, v1, order, closed, options, anchor), blend
    elif options.get("cyclic"):  # source -> target -> source: the K-key engine's case
        from .bake_keys import pair_keys_job

        return pair_keys_job(context, options, source, target, v0, v1, faces, anchor,
                             defer_engine)
    else:
        def engine():
            return mesh_blender(options, v0, v1, faces, anchor)
    job = BakeJob(source, target, options, v0, v1, faces, times, frames, None, None, engine,
                  edges if len(faces[1]) == 0 else None)
    if not defer_engine:
        job.build_engine()
    return job


def worst_quality(positions, v0, v1, faces, blend, times, frame_numbers=None, edges=None):
    """The quality report of the worst in-between (largest edge deviation), or None.

    Every in-between is also measured against the straight line at the same t: where one is
    worse (worst edge, folds), ``warning`` says so, with the frame and a vertex to look at.
    A mesh without faces (a ring or chain morphed as a polygon) is measured on ``edges``.
    """
    if len(faces[1]) == 0 and edges is None:
        return None
    # the keys' side measured once for every frame
    meter = QualityMeter(v0, v1, faces, edges=edges if len(faces[1]) == 0 else None)
    worst, worse = None, []
    for i in range(1, len(times) - 1):
        report = meter.against_line(positions[i], float(blend(times[i])))
        if worst is None or report["edge_max"] > worst[1]["edge_max"]:
            worst = (i, report)
        if report["worse_than_line"]:
            worse.append((i, report))
    if worst is None:
        return None
    i, report = worst
    out = dict(report, frame=float(times[i]))
    if frame_numbers is not None:
        out["frame_number"] = float(frame_numbers[i])
    if worse:
        out["warning"] = line_warning(worse, frame_numbers)
    return out


def line_warning(worse, frame_numbers=None):
    """One sentence on the in-betweens that are worse than the straight line: how many, and
    the first one's frame, what is worse and a vertex where (``worse``: (index, report))."""
    i, report = worse[0]
    frame = f"frame {frame_numbers[i]:g}" if frame_numbers is not None else f"in-between {i}"
    what = []
    if "worst edge" in report["worse_than_line"]:
        what.append(f"an edge {report['edge_max']:.0%} off its length (straight line "
                    f"{report['line_edge_max']:.0%}) at vertex {report['worst_vertex']}")
    if "folds" in report["worse_than_line"]:
        what.append(f"{report['flipped']} folded triangles (straight line "
                    f"{report['line_flipped']}) near vertex {report['flipped_vertex']}")
    more = f" ({len(worse)} in-betweens in all)" if len(worse) > 1 else ""
    return f"worse than the straight line at {frame}: {' and '.join(what)}{more}"


def format_report(report):
    """One line for the panel (parts separated by ", "): the worst frame's quality."""
    if report is not None and report.get("curve"):
        splines = report["splines"]
        resampled = sum(bool(r.get("resampled")) for r in splines)
        parts = [f"splines {len(splines)}", f"resampled {resampled}"]
        if any(r.get("kind") == "BEZIER" for r in splines):
            parts += [f"joints G2 {report['G2']}", f"joints G1 {report['G1']}",
                      f"joints broken {report['none']}"]
        return ", ".join(parts)
    if report is None:
        return "no quality report (it measures meshes with faces)"
    if report.get("n_triangles") == 0:  # a polygon: edges are all it has
        line = (f"worst t={report['frame']:.3f}, edge rms {report['edge_rms']:.2%}, "
                f"edge max {report['edge_max']:.2%}")
        return line + (f", {report['warning']}" if report.get("warning") else "")
    volume = report.get("volume_change")
    volume = "n/a (open surface)" if volume is None else f"{volume:+.2%}"
    line = (f"worst t={report['frame']:.3f}, edge rms {report['edge_rms']:.2%}, "
            f"edge max {report['edge_max']:.2%}, area {report['area_change']:+.2%}, "
            f"volume {volume}, flipped {int(report['flipped'])}")
    if report.get("warning"):
        line += f", {report['warning']}"
    return line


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
