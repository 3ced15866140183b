"""A bake job for mesh objects: positions of two meshes with one topology.

Read and check (``read_pair``), then compute frame by frame (``BakeJob.steps``); ``bake_job``
prepares it and hands it to ``outputs``. Meshes with faces go to ``core.MeshBlender``,
faceless rings and chains of edges to ``core.polygon.PolylineBlender`` (``ChainBlender``).
Everything is computed in world space.
"""

import bmesh
import numpy as np

from ..core.errors import MorphError
from ..core.mesh import MeshBlender
from ..core.polygon import PolylineBlender
from ..core.quality import QualityMeter
from ..core.straight_line import LinearBlender
from . import io_mesh
from .options import ANCHOR_SPECS, blend_callable, blend_spec
from .outputs.shape_keys import our_keys_muted
from .outputs.tagging import hidden_shown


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
        self.report = self._quality(out)

    def _quality(self, positions):
        """The worst in-between's report (``worst_quality``); a job through several keys
        measures each in-between against its own segment instead."""
        return worst_quality(positions, self.v0, self.v1, self.faces, self.blend, self.times,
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
    with our_keys_muted(source), hidden_shown(source.name):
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
    if len(faces0[1]) == 0 and not io_mesh.same_edges(edges0, edges1):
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


def worst_quality(positions, v0, v1, faces, blend, times, frame_numbers=None, edges=None):
    """The quality report of the worst in-between (largest edge deviation), or None.

    Every in-between is also measured against the straight line at the same t: where one is
    worse (its worst edge, its edges on average, folds the straight line does not have),
    ``warning`` says so, with the frame and a vertex to look at for each.
    A mesh without faces (a ring or chain morphed as a polygon) is measured on ``edges``.
    """
    if len(faces[1]) == 0 and edges is None:
        return None
    # the keys' side measured once for every frame
    meter = QualityMeter(v0, v1, faces, edges=edges if len(faces[1]) == 0 else None)
    reports = ((i, meter.against_line(positions[i], float(blend(times[i]))))
               for i in range(1, len(times) - 1))
    return worst_of(reports, times, frame_numbers)


def worst_of(reports, times, frame_numbers=None):
    """The report of the worst in-between among ``reports`` ((frame index, report against
    the straight line) pairs), with its time and frame, and a warning naming the
    in-betweens worse than the straight line; None without reports."""
    worst, worse = None, []
    for i, report in reports:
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


#: What ``against_line`` calls worse than the straight line, in the order the warning names
#: it: how to pick the in-between to show (the one where it is worst) and how to say it.
LINE_PROBLEMS = (
    ("worst edge", lambda report: report["edge_max"],
     lambda r: (f"an edge {r['edge_max']:.0%} longer or shorter than it should be at vertex "
                f"{r['worst_vertex']} (the straight line's worst {r['line_edge_max']:.0%})")),
    ("edge rms", lambda report: report["edge_rms"],
     lambda r: (f"edges {r['edge_rms']:.1%} off their length on average (the straight "
                f"line's {r['line_edge_rms']:.1%}), most at vertex {r['worst_vertex']}")),
    ("folds", lambda report: report["new_folds"],
     lambda r: (f"{r['new_folds']} {'triangle' if r['new_folds'] == 1 else 'triangles'} "
                f"folded over where the straight line has none, near vertex "
                f"{r['flipped_vertex']}")),
)


def line_warning(worse, frame_numbers=None):
    """One sentence on the in-betweens that are worse than the straight line (``worse``:
    (index, report) pairs): for each thing that is worse (an edge's length, the edges'
    lengths on average, folds), the frame where it is worst and a vertex to look at there,
    and how many in-betweens are worse in all."""
    said = {}  # in-between index -> what is worse there, in the order of LINE_PROBLEMS
    for name, size, say in LINE_PROBLEMS:
        having = [(i, report) for i, report in worse if name in report["worse_than_line"]]
        if having:
            i, report = max(having, key=lambda entry: size(entry[1]))
            said.setdefault(i, []).append(say(report))
    parts = []
    for i in sorted(said):
        frame = (f"frame {frame_numbers[i]:g}" if frame_numbers is not None
                 else f"in-between {i}")
        parts.append(f"at {frame}: {' and '.join(said[i])}")
    more = f" ({len(worse)} in-betweens in all)" if len(worse) > 1 else ""
    return f"worse than the straight line {'; '.join(parts)}{more}"
