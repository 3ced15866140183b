"""Intrinsic Morph: keyframe morph animation by intrinsic shape blending.

Package layout (the architecture in one glance):

- ``core/``    the numeric engine: numpy arrays in, numpy arrays out, never imports bpy.
- ``blender/`` the bpy layer: reads Blender data, calls ``core``, writes shape keys,
               frames or caches, and draws the sidebar panel. It holds no geometry logic.

At run time Blender imports this package as ``bl_ext.<repo>.intrinsic_morph``, so every
import inside it is relative. ``import addon.core`` works in a plain Python with numpy,
which is why this file does not import bpy at module level.
"""


def register():
    from . import blender

    blender.register()


def unregister():
    from . import blender

    blender.unregister()
