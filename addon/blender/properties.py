"""The scene settings the panel edits: ``Scene.intrinsic_morph`` (:class:`MorphSettings`).

It holds every bake option (``options.bake_option_props``) plus the panel's state (preview,
last report, the Source and Target fields, the Object list's keys).
"""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from . import pair
from .options import bake_option_props

# The preview follows the settings: ops_preview puts its update and restart here at its
# register() (it stands above this module, which the operators import).
preview_hooks = {}


def _preview_update(self, context):
    update = preview_hooks.get("update")
    if update is not None:
        update(context)


def clear_report(settings):
    """Forget the last bake's report (it no longer describes what a bake would make)."""
    settings.report = ""
    settings.report_title = ""
    settings.report_frame = 0.0


def _shape_option_update(self, context):
    if self.report:
        clear_report(self)
    restart = preview_hooks.get("restart")
    if restart is not None:
        restart(context)


def _pair_update(self, context):
    pair.fields_set_by_user(context.scene)
    _shape_option_update(self, context)


def _morphable(self, obj):
    return obj.type in {"MESH", "CURVE", "SURFACE"}


# Options that change the in-between's shape: a running preview restarts when they change.
SHAPE_OPTIONS = ("key_source", "interpolation", "cyclic", "method", "closure", "blend", "bezier",
                 "anchor", "anchor_vertex", "anchor_index", "continuity", "resample",
                 "resample_output", "resample_spacing", "resample_align", "resample_reverse",
                 "use_evaluated")


def _with_update(props, names, update):
    """Copies of the deferred bpy.props definitions ``names`` with an update callback."""
    out = dict(props)
    for name in names:
        deferred = props[name]
        out[name] = deferred.function(**dict(deferred.keywords, update=update))
    return out


class MorphKey(bpy.types.PropertyGroup):
    """One key of the Object list source: an object and its frame."""

    __annotations__ = {
        "object": PointerProperty(type=bpy.types.Object, name="Object", poll=_morphable,
                                  description="The object holding this key's shape"),
        "frame": IntProperty(name="Frame", default=1,
                             description="The frame at which the morph shows this key"),
    }


class MorphSettings(bpy.types.PropertyGroup):
    """The panel's state: the bake options plus preview and report (Scene.intrinsic_morph)."""

    __annotations__ = {
        **_with_update(bake_option_props(), SHAPE_OPTIONS, _shape_option_update),
        "preview_t": FloatProperty(
            name="Preview t", min=0.0, max=1.0, default=0.5, subtype="FACTOR",
            update=_preview_update, description="Time of the in-between shown by the preview"),
        "preview_active": BoolProperty(name="Preview", default=False, options={"SKIP_SAVE"}),
        "defaults_loaded": BoolProperty(default=False, options={"HIDDEN"}),
        "report": StringProperty(name="Last report", default="",
                                 description="Quality of the worst frame of the last bake"),
        "report_title": StringProperty(
            name="Report of", default="",
            description="What the last report measured: source, method and frame range"),
        "report_frame": FloatProperty(name="Worst frame", default=0.0,
                                      description="Frame of the worst in-between"),
        "keys": CollectionProperty(type=MorphKey, name="Keys",
                                   description="The Object list source: keys in order"),
        "keys_index": IntProperty(name="Active key", default=0, min=0),
        "source": PointerProperty(
            type=bpy.types.Object, name="Source", poll=_morphable, update=_pair_update,
            description="The shape the morph starts from (empty: the selected object that "
                        "is not active)"),
        "target": PointerProperty(
            type=bpy.types.Object, name="Target", poll=_morphable, update=_pair_update,
            description="The shape the morph ends at (empty: the active object)"),
    }


classes = (MorphKey, MorphSettings)


def register():
    bpy.types.Scene.intrinsic_morph = PointerProperty(type=MorphSettings)


def unregister():
    del bpy.types.Scene.intrinsic_morph
