"""The bpy layer: properties, operators, panel, and Blender data I/O.

Each module listed in ``_MODULES`` may define ``classes`` (registered in order) and optional
``register()`` / ``unregister()`` hooks for what is not a class (properties on scenes,
handlers). Geometry lives in ``..core``; these modules only read, write and present.
"""

from importlib import import_module

import bpy

# Order matters: property groups before the operators and panels that use them.
_MODULES = (
    "preferences",
    "properties",
    "ops_bake",
    "ops_preview",
    "ops_surfaces",
    "ops_pair",
    "ops_keys",
    "panel",
)


def _modules():
    for name in _MODULES:
        yield import_module(f".{name}", __name__)


def register():
    for module in _modules():
        for cls in getattr(module, "classes", ()):
            bpy.utils.register_class(cls)
        if hasattr(module, "register"):
            module.register()


def unregister():
    for module in reversed(list(_modules())):
        if hasattr(module, "unregister"):
            module.unregister()
        for cls in reversed(getattr(module, "classes", ())):
            bpy.utils.unregister_class(cls)
