"""The bake options: their specs, defaults and names, and their translation to the core.

``bake_option_props()`` is the single definition of every option: the operator
``intrinsic_morph.bake`` gets them as its properties (scripts rely on the names
``frame_start``, ``frame_end``, ``count``, ``method``, ``closure``, ``blend``, ``output``,
``continuity``), ``Scene.intrinsic_morph`` (``properties.MorphSettings``) and the add-on
preferences hold the same ones. The rest of the module reads an options dict
(``options_of``) into what the core takes: f(t) specs, anchors, resampling, times.
"""

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatVectorProperty, IntProperty, StringProperty

from ..core.blend_functions import blend_function
from ..core.errors import MorphError

METHODS = (
    ("MSI", "Intrinsic (MSI)", "Moves each vertex by its edge lengths and angles, so limbs "
     "bend instead of shrinking through each other"),
    ("LINEAR", "Straight line", "Every vertex on a straight line (what Blender's shape keys "
     "do), for comparison"),
)
BLENDS = (
    ("LINEAR", "Linear", "f(t) = t"),
    ("SMOOTHSTEP", "Smoothstep", "f(t) = 3t^2 - 2t^3"),
    ("EASE_IN", "Ease in", "Slow start"),
    ("EASE_OUT", "Ease out", "Slow end"),
    ("EASE_IN_OUT", "Ease in-out", "Slow start and end"),
    ("CUBIC_BEZIER", "Cubic Bezier", "CSS cubic-bezier(x1, y1, x2, y2) timing curve"),
)
ANCHORS = (
    ("INTERPOLATE", "Interpolate", "The anchor vertex and its frame move from source to target"),
    ("SOURCE", "Source", "The anchor vertex and its frame stay where they are in the source"),
    ("TARGET", "Target", "The anchor vertex and its frame stay where they are in the target"),
    ("FIT", "Best fit", "Place each in-between by a least-squares rigid fit onto the "
     "straight-line blend (independent of the anchor vertex)"),
)
ANCHOR_VERTEX = (
    ("INDEX", "Index", "The vertex whose index is given below (Pick: click it in the "
     "viewport); the morph is built outward from it and it moves the least"),
    ("ACTIVE", "Active vertex", "The vertex last clicked on the source in Edit Mode (the "
     "morph is built outward from it)"),
)
OUTPUTS = (
    ("SHAPE_KEYS", "Shape keys", "Keyframed shape keys on the source object (editable, "
     "light; one key per in-between)"),
    ("FRAMES", "Frames", "One object per in-between in a new collection, each shown on its "
     "own frames (works for any topology the modifiers make)"),
    ("PC2", "Point cache", "A .pc2 file with one shape per scene frame, played by a Mesh "
     "Cache modifier on a copy of the source"),
)
KEY_SOURCES = (
    ("PAIR", "Pair", "Two objects: Source and Target (or the selection, the active one is "
     "the target), at Frame Start and End"),
    ("SHAPE_KEYS", "Shape keys", "The shape keys of one object (Basis and its relative keys, "
     "in order), each at the frame of its keyframes or spread over Frame Start..End"),
    ("OBJECTS", "Object list", "Several objects of one mesh, in the order and at the frames "
     "of the panel's list"),
)
INTERPOLATIONS = (
    ("LINEAR", "Linear", "Piecewise: each segment between two keys blended on its own "
     "(corners at the keys)"),
    ("SMOOTH", "Smooth", "A C1 curve through every key (Catmull-Rom of the intrinsic "
     "variables): no stop at the keys"),
    ("BSPLINE", "B-spline", "A C2 curve near the keys (approximating: interior keys are "
     "smoothed, not met)"),
)
CONTINUITY = (
    ("NONE", "None", "Blend Bezier points as they are"),
    ("G1", "G1", "Balance the joints so tangent directions stay continuous"),
    ("G2", "G2", "Balance the joints so tangents and curvature stay continuous"),
)


# Defaults of the options the add-on preferences can change (PREFERENCE_OPTIONS).
DEFAULTS = {"method": "MSI", "closure": True, "blend": "LINEAR", "anchor": "INTERPOLATE",
            "frame_start": 1, "frame_end": 25, "count": 5, "output": "SHAPE_KEYS",
            "continuity": "G1", "resample_spacing": "ARC_LENGTH", "use_evaluated": False}
PREFERENCE_OPTIONS = tuple(DEFAULTS)


# Blender 5 warns on "//" paths unless a path property declares it supports them; 4.2 and
# 4.3 refuse that option at registration (checked on both), so it is used from 5.0 on.
_RELATIVE_PATH_OPTIONS = {"PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (5, 0, 0) else set()


def bake_option_props():
    """Fresh bpy.props definitions of every bake option."""
    d = DEFAULTS
    return {
        "method": EnumProperty(name="Method", items=METHODS, default=d["method"],
                               description="How the in-betweens are computed"),
        "key_source": EnumProperty(
            name="Keys", items=KEY_SOURCES, default="PAIR",
            description="Where the keys of the morph come from"),
        "interpolation": EnumProperty(
            name="Interpolation", items=INTERPOLATIONS, default="SMOOTH",
            description="How the morph runs through more than two keys (two keys: a "
                        "straight blend either way)"),
        "cyclic": BoolProperty(
            name="Cyclic", default=False,
            description="The last key runs back into the first, which comes back at Frame "
                        "End (a walk cycle)"),
        "closure": BoolProperty(
            name="Closure", default=d["closure"],
            description="Make the in-betweens hold together: without it small errors add "
                        "up along the mesh and it can open at seams (off: faster, rougher)"),
        "blend": EnumProperty(name="f(t)", items=BLENDS, default=d["blend"],
                              description="Blend function: how fast the morph runs"),
        "bezier": FloatVectorProperty(
            name="Bezier", size=4, default=(0.42, 0.0, 0.58, 1.0), soft_min=-1.0, soft_max=2.0,
            description="x1, y1, x2, y2 of the cubic-Bezier f(t) (x in [0, 1])"),
        "anchor": EnumProperty(name="Anchor", items=ANCHORS, default=d["anchor"],
                               description="Where the anchor vertex and its frame go at time t"),
        "anchor_vertex": EnumProperty(
            name="Anchor vertex", items=ANCHOR_VERTEX, default="INDEX",
            description="Which vertex the morph is built outward from"),
        "anchor_index": IntProperty(
            name="Anchor index", min=0, default=0,
            description="Index of the anchor vertex: the morph is built outward from it "
                        "(Pick: click the vertex in the viewport)"),
        "frame_start": IntProperty(name="Start", default=d["frame_start"],
                                   description="Frame of the source shape"),
        "frame_end": IntProperty(name="End", default=d["frame_end"],
                                 description="Frame of the target shape"),
        "count": IntProperty(name="In-betweens", min=0, max=1000, default=d["count"],
                             description="Number of in-between shapes between source and target (Point "
                        "cache: one shape per frame instead)"),
        "output": EnumProperty(name="Output", items=OUTPUTS, default=d["output"],
                               description="What the bake makes for the animation"),
        "cache_path": StringProperty(
            name="Cache file", subtype="FILE_PATH", default="",
            options=_RELATIVE_PATH_OPTIONS,
            description="Where the point cache goes (output Point cache); empty: next to "
                        "the .blend, named after the source (//<source>_morph.pc2)"),
        "continuity": EnumProperty(name="Continuity", items=CONTINUITY, default=d["continuity"],
                                   description="G1/G2 balancing of Bezier curve joints"),
        "resample": IntProperty(
            name="Resample", min=0, default=0,
            description="Curves: resample each spline to this many points (0 keeps the points)"),
        "resample_output": EnumProperty(
            name="Resampled as", default="POLY",
            items=(("POLY", "Poly", "Resampled splines become poly splines"),
                   ("BEZIER", "Bezier", "Resampled splines become Bezier splines fitted "
                                        "through the blended points")),
            description="Curves: the spline type of resampled splines"),
        "resample_spacing": EnumProperty(
            name="Spacing", default=d["resample_spacing"],
            items=(("ARC_LENGTH", "Arc length", "Resampled points evenly spaced along the curve"),
                   ("PARAMETER", "Parameter", "Resampled points evenly spaced in the spline's "
                                              "parameter")),
            description="Curves: how resampled points are spread along each spline"),
        "resample_align": BoolProperty(
            name="Align start", default=True,
            description="Curves: rotate the start of a resampled cyclic spline to the point "
                        "nearest the source's start"),
        "resample_reverse": BoolProperty(
            name="Allow reversal", default=True,
            description="Curves: align a resampled cyclic spline in the reversed direction "
                        "too when that matches better"),
        "use_evaluated": BoolProperty(
            name="Use evaluated meshes", default=d["use_evaluated"],
            description="Bake the meshes with their modifiers applied (off: the base meshes)"),
        "keep_outputs": BoolProperty(
            name="Keep earlier outputs", default=False,
            description="Keep the earlier Morph outputs of this source (off: a new bake "
                        "replaces them, of any kind, so they do not play at once)"),
        "hide_keys": BoolProperty(
            name="Hide source and target", default=True,
            description="Frames and Point cache: hide the source and target objects so "
                        "only the morph plays (Clear shows them again)"),
    }


BAKE_OPTION_NAMES = tuple(bake_option_props())


def action_property(items, default):
    """The ``action`` property of an operator that does one of several things (a list's
    Add / Remove / ..., the pair fields' Swap / ...): ``items`` (identifier, name, tooltip).
    The operator's ``description`` is ``action_description``: the chosen item's tooltip."""
    return EnumProperty(name="Action", items=items, default=default)


def action_description(operator, context, properties):
    """The tooltip of the action ``properties.action`` of ``operator`` (a class whose
    ``action`` is an ``action_property``); for ``Operator.description``."""
    items = operator.__annotations__["action"].keywords["items"]
    return {key: tooltip for key, _, tooltip in items}[properties.action]


def copy_options(source, target):
    """Copy every bake option from one property holder (settings, operator) to another."""
    for name in BAKE_OPTION_NAMES:
        value = getattr(source, name)
        setattr(target, name, tuple(value) if name == "bezier" else value)


def options_of(holder):
    """The bake options of an operator or settings as a plain dict; ``source`` and
    ``target`` are the operator's object names ("" for the settings, whose fields
    ``selection_problem`` reads itself)."""
    out = {name: (tuple(getattr(holder, name)) if name == "bezier" else getattr(holder, name))
           for name in BAKE_OPTION_NAMES}
    for role in ("source", "target"):
        value = getattr(holder, role, "")
        out[role] = value if isinstance(value, str) else ""
    return out


# Core names of the panel's enum items.
BLEND_SPECS = {"LINEAR": "linear", "SMOOTHSTEP": "smoothstep", "EASE_IN": "ease_in",
               "EASE_OUT": "ease_out", "EASE_IN_OUT": "ease_in_out"}
ANCHOR_SPECS = {"INTERPOLATE": "interpolate", "SOURCE": "source", "TARGET": "target",
                "FIT": "fit"}
INTERPOLATION_SPECS = {"LINEAR": "linear", "SMOOTH": "smooth", "BSPLINE": "bspline"}


def blend_callable(options):
    """The f(t) of the options (``core.blend_function``)."""
    return blend_function(blend_spec(options))


def blend_spec(options):
    """The core's f(t) spec of the options: a name or the cubic-Bezier 4-tuple."""
    if options["blend"] == "CUBIC_BEZIER":
        return tuple(float(x) for x in options["bezier"])
    return BLEND_SPECS[options["blend"]]


def resample_options(options):
    """``core.curves.Resample`` options as a dict, or None (resampling off)."""
    if options["resample"] <= 0:
        return None
    return {"count": int(options["resample"]), "output": options["resample_output"],
            "spacing": options.get("resample_spacing", "ARC_LENGTH").lower(),
            "align": bool(options.get("resample_align", True)),
            "allow_reverse": bool(options.get("resample_reverse", True))}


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
