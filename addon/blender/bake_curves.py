"""A bake job for curve and NURBS-surface objects: lists of ``core.curves.Spline``.

Same phases as ``bake_job`` (read and check, compute frame by frame, then write): the
splines are read by ``io_curve`` in world space (the source from its Basis key if it has
shape keys) and blended by ``core.blend_splines`` with the continuity (G1/G2) and
resampling options.
"""

from ..core import blend_splines
from ..core.errors import MorphError
from . import io_curve
from .bake_keys import even_frames, prepare_curve_keys
from .options import bake_times, blend_spec, resample_options


class CurveBakeJob:
    """A bake of two curve (or NURBS surface) objects: lists of ``core.curves.Spline``."""

    kind = "CURVE"

    def __init__(self, source, target, options, splines0, splines1, times, frames):
        self.source, self.target, self.options = source, target, options
        self.splines0, self.splines1 = splines0, splines1
        self.times, self.frame_numbers = times, frames
        self.positions = None  # list (per frame) of lists of Spline, world space
        self.report = None
        self.resampled = False

    def blend_at(self, t):
        o = self.options
        frames, report = blend_splines(
            self.splines0, self.splines1, float(t), method=o["method"].lower(),
            closure=o["closure"], blend=blend_spec(o),
            continuity=None if o["continuity"] == "NONE" else o["continuity"],
            resample=resample_options(o))
        return frames, report

    def steps(self):
        out = []
        for i, t in enumerate(self.times):
            splines, report = self.blend_at(t)
            out.append(splines)
            yield i
        self.positions = out
        self.report = dict(report, curve=True)
        self.resampled = any(r.get("resampled") for r in report["splines"])

    def compute(self, progress=None):
        for i in self.steps():
            if progress is not None:
                progress(i, len(self.times))
        return self.positions


def prepare_curve_job(context, source, target, options):
    """Read and check two curve/surface objects; no writes."""
    reference = None
    keys = source.data.shape_keys
    if keys is not None:
        reference = keys.reference_key
    if options["use_evaluated"]:
        raise MorphError("Use evaluated meshes applies to meshes; curves are baked from "
                         "their own points (turn the option off)")
    if options["output"] == "PC2":
        raise MorphError("Point cache output is for meshes; bake curves to shape keys or frames")
    splines0 = io_curve.read_splines(source, world=True, key_block=reference)
    splines1 = io_curve.read_splines(target, world=True)
    try:
        io_curve.check_compatible(splines0, splines1, resample_options(options))
    except MorphError as err:
        raise MorphError(f"'{source.name}' and '{target.name}': {err}") from None
    if options.get("cyclic"):  # source -> target -> source: the K-key engine's case
        frames = even_frames(2, options["frame_start"], options["frame_end"], True)
        return prepare_curve_keys(source, [source.name, target.name], [splines0, splines1],
                                   frames, [source, target], options)
    times, frames = bake_times(options)
    job = CurveBakeJob(source, target, options, splines0, splines1, times, frames)
    if options["output"] == "SHAPE_KEYS":
        first, _ = job.blend_at(times[1] if len(times) > 2 else times[0])
        structure = [(s.kind, s.count) for s in splines0]
        if [(s.kind, s.count) for s in first] != structure:
            raise MorphError("Resampled in-betweens have a different point count than the "
                             f"source '{source.name}': shape keys cannot hold them; choose "
                             "output Frames")
    return job
