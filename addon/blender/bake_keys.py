"""Bakes through K >= 2 keys: the shape keys of one object, or a list of objects.

This module reads the keys (their world-space positions, in order) and their frames, and
checks them; the in-betweens are the core's (``core.MeshKeysBlender``). The job it builds
is a ``bake_mesh.BakeJob``, so the modal bake, the outputs and the report work as for a pair.

Frames: key i is shown exactly at its frame. An open sequence runs from the first key's
frame to the last key's; a cyclic one from the first key's frame to Frame End, where the
first key comes back. Between two keys ``count`` in-betweens are spread evenly (a point
cache: one shape per scene frame).
"""

import bpy
import numpy as np

from ..core.errors import MorphError
from ..core.mesh_keys import MeshKeysBlender
from ..core.polyline_keys import PolylineKeysBlender
from ..core.quality import QualityMeter
from ..core.spline_keys import SplineKeysBlender
from ..core.topology import chain_order
from . import io_curve, io_mesh
from .bake_mesh import BakeJob, anchor_vertex_index, check_topology, worst_of
from .options import ANCHOR_SPECS, INTERPOLATION_SPECS, blend_spec, resample_options
from .outputs.shape_keys import fcurves_of, our_key_names, our_keys_muted
from .outputs.tagging import hidden_shown


def _settings(context):
    return getattr(context.scene, "intrinsic_morph", None) if context.scene else None


def even_frames(count, start, end, cyclic):
    """Frames of ``count`` keys spread over start..end (cyclic: the first comes back at end)."""
    return start + (end - start) * np.arange(count) / (count if cyclic else count - 1)


# --------------------------------------------------------------------------- shape keys

MORPHABLE = ("MESH", "CURVE", "SURFACE")


def _has_keys(obj):
    return obj is not None and obj.type in MORPHABLE and obj.data.shape_keys is not None


def shape_key_object(context, options):
    """The object whose shape keys are the keys: the operator's ``source`` name, else the
    panel's Source field, else the active object, else (the active one has no shape keys)
    the one selected mesh with shape keys, as in a scene where a pair is selected too."""
    name = options.get("source", "")
    if name:
        obj = bpy.data.objects.get(name)
        if obj is None:
            raise MorphError(f"Source: there is no object named '{name}'")
        return obj
    settings = _settings(context)
    obj = (settings.source if settings is not None and settings.source else None) \
        or context.active_object
    if not _has_keys(obj):
        keyed = [o for o in context.selected_objects if _has_keys(o)]
        if len(keyed) == 1:
            obj = keyed[0]
    if obj is None:
        raise MorphError("Keys 'Shape keys': make the object with the shape keys active")
    return obj


def check_shape_key_output(source, options):
    """MorphError unless output Shape keys can go on ``source`` (a pair's or a keys bake's):
    its keys must be relative (the baked keys are), and with Use evaluated meshes its
    modifiers must be off, or they would act again on keys holding their result."""
    if options["output"] != "SHAPE_KEYS":
        return
    keys = source.data.shape_keys
    if keys is not None and not keys.use_relative:
        raise MorphError(f"Source '{source.name}' uses absolute shape keys; Morph writes "
                         "relative keys: switch its keys to Relative or choose another output")
    if options["use_evaluated"] and source.type == "MESH":
        active = [m.name for m in source.modifiers if m.show_viewport or m.show_render]
        if active:
            raise MorphError(
                f"Use evaluated meshes with output Shape keys: the modifiers of source "
                f"'{source.name}' ({', '.join(active)}) would act again on the baked keys; "
                "choose output Frames or Point cache, or apply or disable them")


def user_key_blocks(obj):
    """The Basis and the user's relative keys of ``obj`` in order (our Morph keys left out),
    checked: MorphError naming the object or key otherwise."""
    if obj.type not in MORPHABLE:
        raise MorphError(f"Keys 'Shape keys': '{obj.name}' is a {obj.type.lower()}; the "
                         "shape keys of meshes, curves and surfaces are morphed")
    keys = obj.data.shape_keys
    if keys is None:
        raise MorphError(f"'{obj.name}' has no shape keys: add a Basis and at least one key "
                         "(Object Data > Shape Keys)")
    if not keys.use_relative:
        raise MorphError(f"'{obj.name}' uses absolute shape keys: Morph reads relative keys "
                         "(switch its keys to Relative)")
    ours = set(our_key_names(obj))
    reference = keys.reference_key
    blocks = [reference] + [b for b in keys.key_blocks if b != reference and b.name not in ours]
    for block in blocks[1:]:
        if block.relative_key != reference:
            raise MorphError(f"Shape key '{block.name}' of '{obj.name}' is relative to "
                             f"'{block.relative_key.name}', not to '{reference.name}': the "
                             "keys must all be relative to the Basis")
    if len(blocks) < 2:
        raise MorphError(f"'{obj.name}' has only its Basis: at least 2 keys are needed "
                         "(add a shape key)")
    return blocks


def keyed_frame(keys, block):
    """The frame where ``block``'s keyframed value peaks (the first such), or None."""
    fcurves = fcurves_of(keys)
    if fcurves is None:
        return None
    path = f'key_blocks["{block.name}"].value'
    for fcurve in fcurves:
        if fcurve.data_path == path and len(fcurve.keyframe_points):
            points = np.empty(len(fcurve.keyframe_points) * 2, dtype=np.float64)
            fcurve.keyframe_points.foreach_get("co", points)
            points = points.reshape(-1, 2)
            return float(points[int(np.argmax(points[:, 1])), 0])
    return None


def read_shape_keys(context, options):
    """(object, names, world positions (K, n, 3), frames (K,), (faces, edges) or None for
    curves, objects) of a shape-key source."""
    obj = shape_key_object(context, options)
    if options["use_evaluated"]:
        raise MorphError(f"Use evaluated meshes: the shape keys of '{obj.name}' are read as "
                         "they are (the modifiers would act on every key); turn it off")
    blocks = user_key_blocks(obj)
    frames = shape_key_frames(obj, blocks, options)
    names = [b.name for b in blocks]
    if obj.type != "MESH":
        splines = [io_curve.read_splines(obj, world=True, key_block=b) for b in blocks]
        return obj, names, splines, frames, None, [obj] * len(blocks)
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    positions = [io_mesh.to_world(matrix, io_mesh.shape_key_positions(b)) for b in blocks]
    faces = io_mesh.face_arrays(obj.data)
    return obj, names, positions, frames, (faces, io_mesh.edge_array(obj.data)), \
        [obj] * len(blocks)


def shape_key_frames(obj, blocks, options):
    """Each key's frame: where its keyframed value peaks, else spread over the range (the
    Basis at Frame Start)."""
    frames = even_frames(len(blocks), options["frame_start"], options["frame_end"],
                         options["cyclic"])
    frames[0] = options["frame_start"]
    for i, block in enumerate(blocks[1:], start=1):
        keyed = keyed_frame(obj.data.shape_keys, block)
        if keyed is not None:
            frames[i] = keyed
    return frames


# --------------------------------------------------------------------------- object list

def read_object_list(context, options):
    """(first object, names, world positions, frames, (faces, edges) or None for curves,
    objects) of the Object list."""
    settings = _settings(context)
    items = list(settings.keys) if settings is not None else []
    if len(items) < 2:
        raise MorphError(f"Keys 'Object list': at least 2 keys are needed, the list has "
                         f"{len(items)} (select objects and press Add)")
    objects = []
    for i, item in enumerate(items):
        obj = item.object
        if obj is None:
            raise MorphError(f"Keys 'Object list': key {i + 1} has no object (pick one or "
                             "remove the row)")
        if obj.type not in MORPHABLE:
            raise MorphError(f"Keys 'Object list': '{obj.name}' is a {obj.type.lower()}; "
                             "the list morphs meshes, curves and surfaces")
        if objects and obj.type != objects[0].type:
            raise MorphError(f"Keys 'Object list': '{obj.name}' is a {obj.type.lower()} and "
                             f"'{objects[0].name}' a {objects[0].type.lower()}: the keys must "
                             "all be of one kind")
        if obj in objects:
            raise MorphError(f"Keys 'Object list': '{obj.name}' is in the list twice "
                             f"(keys {objects.index(obj) + 1} and {i + 1})")
        objects.append(obj)
    first = objects[0]
    frames = np.array([float(item.frame) for item in items])
    if first.type != "MESH":
        splines = []
        for obj in objects:
            keys = obj.data.shape_keys
            splines.append(io_curve.read_splines(
                obj, world=True, key_block=keys.reference_key if keys is not None else None))
        return first, [o.name for o in objects], splines, frames, None, objects
    counts = [len(o.data.vertices) for o in objects]
    if not options["use_evaluated"]:
        for obj, n in zip(objects, counts):
            if n != counts[0]:
                raise MorphError(f"Different vertex counts: '{obj.name}' has {n}, "
                                 f"'{first.name}' has {counts[0]} (the keys must be copies "
                                 "of one mesh)")
    with our_keys_muted(first), hidden_shown(first.name):
        depsgraph = context.evaluated_depsgraph_get() if options["use_evaluated"] else None
        read = [io_mesh.read_mesh_object(o, depsgraph=depsgraph) for o in objects]
    positions, faces = [], read[0][1]
    for obj, (v, f, e) in zip(objects, read):
        if not options["use_evaluated"] and obj.data.shape_keys is not None:
            v = io_mesh.to_world(np.array(obj.matrix_world),
                                 io_mesh.shape_key_positions(obj.data.shape_keys.reference_key))
        check_topology(first.name, obj.name, read[0][0], v, faces, f)
        if len(faces[1]) == 0 and not io_mesh.same_edges(read[0][2], e):
            raise MorphError(f"Same vertex count but different edges: the faceless meshes "
                             f"'{first.name}' and '{obj.name}' must share their edges")
        positions.append(v)
    return first, [o.name for o in objects], positions, frames, (faces, read[0][2]), objects


# --------------------------------------------------------------------------- the job

def key_times(frames, options, names):
    """(key times (K,) in [0, 1], first frame, span) of the keys' frames; MorphError naming
    the key whose frame is out of order."""
    steps = np.diff(frames)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise MorphError(f"Key '{names[i]}' at frame {frames[i]:g} is not after key "
                         f"'{names[i - 1]}' at frame {frames[i - 1]:g}: the keys' frames must "
                         "increase")
    start = frames[0]
    end = float(options["frame_end"]) if options["cyclic"] else frames[-1]
    if options["cyclic"] and end <= frames[-1]:
        raise MorphError(f"Cyclic: Frame End {end:g} must come after the last key "
                         f"'{names[-1]}' at frame {frames[-1]:g} (the first key comes back "
                         "at Frame End)")
    return (frames - start) / (end - start), start, end - start


def bake_frames(frames, start, span, options):
    """Frame numbers the bake writes: every key's frame and ``count`` in-betweens between
    consecutive keys (a point cache: every scene frame of the range)."""
    if options["output"] == "PC2":
        return np.arange(np.ceil(start), np.floor(start + span) + 1, dtype=np.float64)
    ends = np.append(frames, start + span) if options["cyclic"] else frames
    parts = [np.linspace(a, b, options["count"] + 2)[:-1] for a, b in zip(ends[:-1], ends[1:])]
    return np.concatenate(parts + [ends[-1:]])


def keys_engine(keys, faces, chain, times, options, anchor):
    """The core engine through the keys: ``MeshKeysBlender`` for a mesh with faces (or the
    Straight line method), ``ChainKeysBlender`` for a faceless chain or ring ((order,
    closed) of ``topology.chain_order``, else None)."""
    interpolation = INTERPOLATION_SPECS[options["interpolation"]]
    common = dict(times=times, interpolation=interpolation, cyclic=bool(options["cyclic"]),
                  blend=blend_spec(options), anchor=ANCHOR_SPECS[options["anchor"]])
    if chain is not None and options["method"] != "LINEAR":
        order, closed = chain
        return ChainKeysBlender(keys, order, closed, anchor, closure=options["closure"],
                                **common)
    method = "linear" if options["method"] == "LINEAR" else "msi"
    return MeshKeysBlender(keys, faces, method=method, closure=options["closure"],
                           anchor_index=anchor, **common)


class ChainKeysBlender:
    """A faceless chain or ring of edges through K keys by ``core.PolylineKeysBlender``:
    the keys' vertices taken in chain ``order``, the in-betweens handed back in vertex order
    (``bake_mesh.ChainBlender`` for K keys)."""

    def __init__(self, keys, order, closed, anchor_index, **options):
        # the anchor is a vertex index; the polyline engine counts along the chain
        chain_anchor = int(np.flatnonzero(order == anchor_index)[0])
        self.inverse = np.argsort(order)
        self.engine = PolylineKeysBlender([np.asarray(k)[order] for k in keys], closed=closed,
                                          anchor_index=chain_anchor, **options)
        self.timeline = self.engine.timeline

    def at(self, t):
        return np.asarray(self.engine.at(float(t)), dtype=np.float64)[self.inverse]


class KeysJob(BakeJob):
    """A bake through K keys; ``keys`` world-space (K, n, 3), ``key_frames`` (K,)."""

    def __init__(self, source, objects, names, keys, key_frames, options, faces, times, frames,
                 engine, edges=None):
        super().__init__(source, objects[-1], options, keys[0], keys[-1], faces, times, frames,
                         None, None, engine, edges)
        self.key_objects, self.key_names = objects, names
        self.keys, self.key_frames = keys, key_frames

    def _quality(self, positions):
        """The worst in-between's quality against its segment's two keys (the core's
        ``QualityMeter``, at the segment's f), as ``bake_mesh.worst_quality`` reports it."""
        _, _, seg, u, f = self.blender.timeline.weights(np.asarray(self.times, dtype=float))
        meters = {}
        count = len(self.keys)

        def reports():
            for i in range(len(self.times)):
                if u[i] <= 0.0 or u[i] >= 1.0:
                    continue  # a key
                a, b = int(seg[i]), int(seg[i] + 1) % count
                if (a, b) not in meters:
                    # the segments share the faces (or edges), and neighbours a key: like=
                    # the latest meter measures neither again
                    latest = next(reversed(meters.values()), None)
                    meters[(a, b)] = QualityMeter(self.keys[a], self.keys[b], self.faces,
                                                  edges=self.edges, like=latest)
                yield i, meters[(a, b)].against_line(positions[i], float(f[i]))

        return worst_of(reports(), self.times, self.frame_numbers)


def prepare_keys_job(context, options, defer_engine=False):
    """Read and check the keys of a Shape keys or Object list source; no writes."""
    if context.mode != "OBJECT":
        raise MorphError("Leave edit mode to bake (Tab)")
    context.view_layer.update()  # world matrices of transforms a script just set
    reader = read_shape_keys if options["key_source"] == "SHAPE_KEYS" else read_object_list
    source, names, keys, frames, topology, objects = reader(context, options)
    check_shape_key_output(source, options)
    if topology is None:
        return prepare_curve_keys(source, names, keys, frames, objects, options)
    faces, edges = topology
    # a faceless mesh: one chain or ring of edges, morphed as a polyline
    chain = chain_order(len(keys[0]), edges, source.name) if len(faces[1]) == 0 else None
    for name, positions in zip(names, keys):
        bad = np.flatnonzero(~np.isfinite(positions).all(axis=1))
        if bad.size:
            raise MorphError(f"Key '{name}': vertex {int(bad[0])} has a non-finite coordinate "
                             "(NaN or inf); fix it before baking")
    times_of_keys, start, span = key_times(frames, options, names)
    frame_numbers = bake_frames(frames, start, span, options)
    times = (frame_numbers - start) / span
    anchor = anchor_vertex_index(source, options)
    if not 0 <= anchor < len(keys[0]):
        raise MorphError(f"Anchor vertex {anchor} does not exist: '{source.name}' has "
                         f"{len(keys[0])} vertices")

    def engine():
        return keys_engine(keys, faces, chain, times_of_keys, options, anchor), None

    job = KeysJob(source, objects, names, keys, frames, options, faces, times, frame_numbers,
                  engine, edges if chain is not None else None)
    if not defer_engine:
        # built now so that bad options (closure off with K keys) fail before any write
        job.build_engine()
    return job


class CurveKeysJob:
    """A bake of curve or surface keys (lists of ``core.curves.Spline``) through K keys:
    ``bake_curves.CurveBakeJob``'s fields, so the outputs write it as a curve bake."""

    kind = "CURVE"

    def __init__(self, source, objects, names, keys, key_frames, options, times, frames):
        self.source, self.target, self.options = source, objects[-1], options
        self.key_objects, self.key_names = objects, names
        self.keys, self.key_frames = keys, key_frames
        self.splines0 = keys[0]
        self.times, self.frame_numbers = times, frames
        self.blender = None
        self.positions = None
        self.report = None
        self.resampled = False

    def build_engine(self):
        if self.blender is None:
            o = self.options
            self.blender = SplineKeysBlender(
                self.keys, times=self.key_times,
                interpolation=INTERPOLATION_SPECS[o["interpolation"]], cyclic=bool(o["cyclic"]),
                method="linear" if o["method"] == "LINEAR" else "msi", closure=o["closure"],
                blend=blend_spec(o), continuity=None if o["continuity"] == "NONE"
                else o["continuity"], resample=resample_options(o))

    def steps(self):
        self.build_engine()
        out = []
        for i, t in enumerate(self.times):
            out.append(self.blender.at(float(t)))
            yield i
        self.positions = out
        self.report = dict(self.blender.report, curve=True)
        self.resampled = any(r.get("resampled") for r in self.report["splines"])

    def compute(self, progress=None):
        for i in self.steps():
            if progress is not None:
                progress(i, len(self.times))
        return self.positions


def prepare_curve_keys(source, names, keys, frames, objects, options):
    if options["use_evaluated"]:
        raise MorphError("Use evaluated meshes applies to meshes; curves are baked from their "
                         "own points (turn the option off)")
    if options["output"] == "PC2":
        raise MorphError("Point cache output is for meshes; bake curves to shape keys or "
                         "frames")
    for name, splines in zip(names[1:], keys[1:]):
        try:
            io_curve.check_compatible(keys[0], splines, resample_options(options))
        except MorphError as err:
            raise MorphError(f"Keys '{names[0]}' and '{name}': {err}") from None
    times_of_keys, start, span = key_times(frames, options, names)
    frame_numbers = bake_frames(frames, start, span, options)
    job = CurveKeysJob(source, objects, names, keys, frames, options,
                       (frame_numbers - start) / span, frame_numbers)
    job.key_times = times_of_keys
    job.build_engine()  # bad options fail before any write
    if options["output"] == "SHAPE_KEYS":
        first = job.blender.at(float(job.times[0]))
        if [(s.kind, s.count) for s in first] != [(s.kind, s.count) for s in keys[0]]:
            raise MorphError("Resampled in-betweens have a different point count than the "
                             f"source '{source.name}': shape keys cannot hold them; choose "
                             "output Frames")
    return job


def pair_keys_job(context, options, source, target, v0, v1, faces, anchor, defer_engine,
                  edges=None):
    """A cyclic pair: source and target as two keys running back to the source (a faceless
    pair: its ``edges``, one chain or ring)."""
    names = [source.name, target.name]
    frames = even_frames(2, options["frame_start"], options["frame_end"], True)
    times_of_keys, start, span = key_times(frames, options, names)
    frame_numbers = bake_frames(frames, start, span, options)
    chain = chain_order(len(v0), edges, source.name) if len(faces[1]) == 0 else None

    def engine():
        return keys_engine([v0, v1], faces, chain, times_of_keys, options, anchor), None

    job = KeysJob(source, [source, target], names, [v0, v1], frames, options, faces,
                  (frame_numbers - start) / span, frame_numbers, engine,
                  edges if chain is not None else None)
    if not defer_engine:
        job.build_engine()
    return job


def keys_problem(context, settings, key_source):
    """Why a Shape keys or Object list bake cannot start (cheap, for the poll), or None."""
    if context.mode != "OBJECT":
        return "Leave edit mode to bake (Tab)"
    if key_source == "OBJECTS":
        if len(settings.keys) < 2:
            return (f"Object list: at least 2 keys are needed, the list has "
                    f"{len(settings.keys)} (select objects and press Add)")
        return None
    try:
        obj = shape_key_object(context, {})
    except MorphError as err:
        return str(err)
    if not _has_keys(obj):
        return f"Shape keys: '{obj.name}' has no shape keys"
    return None


def key_rows(context, settings):
    """(name, frame) of each key a bake would use, for the panel; or a problem sentence."""
    options = {"source": "", "use_evaluated": False, "frame_start": settings.frame_start,
               "frame_end": settings.frame_end, "cyclic": settings.cyclic}
    try:
        if settings.key_source != "SHAPE_KEYS":
            return None
        obj = shape_key_object(context, options)
        blocks = user_key_blocks(obj)
    except MorphError as err:
        return str(err)
    frames = even_frames(len(blocks), settings.frame_start, settings.frame_end, settings.cyclic)
    frames[0] = settings.frame_start
    rows = []
    for i, block in enumerate(blocks):
        keyed = keyed_frame(obj.data.shape_keys, block) if i else None
        rows.append((block.name, frames[i] if keyed is None else keyed, keyed is not None))
    return obj, rows
