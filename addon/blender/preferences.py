"""Add-on preferences: the defaults a new scene's Morph settings start from.

The preferences class is looked up by the add-on's module name, which for an extension is
``bl_ext.<repo>.intrinsic_morph``: the package two levels above this file's module
(``...intrinsic_morph.blender.preferences``).
"""

from pathlib import Path

import bpy

from . import options

ADDON_ID = __package__.rpartition(".")[0] or __package__
# The user guide ships inside the extension (there is no website to link to): the
# package's guide.html, opened in the system's browser.
GUIDE = Path(__file__).resolve().parent.parent / "guide.html"


def guide_url():
    """The file:// URL of the shipped user guide."""
    return GUIDE.as_uri()


def addon_preferences(context=None):
    """The add-on's preferences, or None when the add-on is not enabled under ADDON_ID."""
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    return addon.preferences if addon is not None else None


def load_defaults(settings, context=None):
    """Copy the preference defaults into a scene's Morph settings (once per scene)."""
    prefs = addon_preferences(context)
    if prefs is not None:
        for name in options.PREFERENCE_OPTIONS:
            setattr(settings, name, getattr(prefs, name))
    settings.defaults_loaded = True


def _option_subset():
    props = options.bake_option_props()
    return {name: props[name] for name in options.PREFERENCE_OPTIONS}


# The essentials, in Preferences itself; the shipped guide says more.
_HELP = (
    "3D Viewport > Sidebar (N) > Morph tab.",
    "Source and Target: pick them, or select the source, then shift-click the target.",
    "Bake Morph writes Shape keys, Frames or a Point cache; Clear removes them.",
    "Live Preview shows the in-between at Preview t; Esc cancels a running bake.",
    "Hover over any option for what it does.",
)


class INTRINSIC_MORPH_OT_open_guide(bpy.types.Operator):
    """Open the Intrinsic Morph user guide (shipped with the add-on) in your web browser"""

    bl_idname = "intrinsic_morph.open_guide"
    bl_label = "Open User Guide"
    bl_options = {"INTERNAL"}

    def execute(self, context):
        if not GUIDE.is_file():
            self.report({"ERROR"}, f"The user guide is missing from the add-on: {GUIDE}")
            return {"CANCELLED"}
        bpy.ops.wm.url_open(url=guide_url())
        return {"FINISHED"}


class MorphPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    __annotations__ = _option_subset()

    def draw(self, context):
        layout = self.layout
        box = layout.box()
        box.label(text="How to use", icon="HELP")
        for line in _HELP:
            box.label(text=line)
        box.operator(INTRINSIC_MORPH_OT_open_guide.bl_idname, icon="URL")
        layout.use_property_split = True
        layout.label(text="Defaults for the Morph panel of new scenes")
        for name in options.PREFERENCE_OPTIONS:
            layout.prop(self, name)


@bpy.app.handlers.persistent
def _load_defaults_into_scenes(*_args):
    """After a file loads, give scenes that never had them the preference defaults."""
    if addon_preferences() is None:
        return
    for scene in bpy.data.scenes:
        settings = getattr(scene, "intrinsic_morph", None)
        if settings is not None and not settings.defaults_loaded:
            load_defaults(settings)


classes = (INTRINSIC_MORPH_OT_open_guide, MorphPreferences)


def register():
    bpy.app.handlers.load_post.append(_load_defaults_into_scenes)


def unregister():
    if _load_defaults_into_scenes in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_load_defaults_into_scenes)
