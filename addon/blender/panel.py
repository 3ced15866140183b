"""View3D > Sidebar > Morph: the panel an animator bakes from.

When the environment variable ``INTRINSIC_MORPH_DRAW_LOG`` names a file, every draw appends
``drawn <panel idname> <blender version>`` to it (the GUI check of the test suite reads it).
"""

import os

import bpy

from . import bake_job, preferences, properties


def _log_draw(panel):
    path = os.environ.get("INTRINSIC_MORPH_DRAW_LOG")
    if path:
        try:
            with open(path, "a", encoding="utf-8") as stream:
                stream.write(f"drawn {panel.bl_idname} {bpy.app.version_string}\n")
        except OSError:
            pass  # the log is a test aid; never break drawing


def _is_bezier(obj):
    return (obj is not None and obj.type == "CURVE"
            and any(s.type == "BEZIER" for s in obj.data.splines))


def draw_options(layout, holder, context):
    """The bake options of ``holder`` (scene settings or the operator's redo panel)."""
    layout.use_property_split = True
    layout.use_property_decorate = False
    col = layout.column()
    col.prop(holder, "method")
    row = col.row()
    row.active = holder.method == "MSI"
    row.prop(holder, "closure")
    col.prop(holder, "blend")
    if holder.blend == "CUBIC_BEZIER":
        col.prop(holder, "bezier")
    obj = context.active_object
    if obj is not None and obj.type in {"CURVE", "SURFACE"}:
        if _is_bezier(obj):
            col.prop(holder, "continuity")
        if obj.type == "CURVE":
            col.prop(holder, "resample")
            sub = col.column()
            sub.active = holder.resample > 0
            for name in ("resample_spacing", "resample_align", "resample_reverse",
                         "resample_output"):
                sub.prop(holder, name)
    else:  # the anchor places mesh in-betweens; curves are placed by their engine
        sub = col.column()
        sub.active = holder.method == "MSI"
        sub.prop(holder, "anchor")
        sub.prop(holder, "anchor_vertex")
        if holder.anchor_vertex == "INDEX":
            sub.prop(holder, "anchor_index")
        col.prop(holder, "use_evaluated")
    col.separator()
    frames = col.column(align=True)
    frames.prop(holder, "frame_start", text="Frame Start")
    frames.prop(holder, "frame_end", text="End")
    col.prop(holder, "count")
    col.prop(holder, "output")
    if holder.output == "PC2":
        col.prop(holder, "cache_path")


class VIEW3D_PT_intrinsic_morph(bpy.types.Panel):
    bl_idname = "VIEW3D_PT_intrinsic_morph"
    bl_label = "Intrinsic Morph"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Morph"

    def draw(self, context):
        _log_draw(self)
        layout = self.layout
        settings = context.scene.intrinsic_morph

        problem = bake_job.selection_problem(context)
        box = layout.box()
        if problem:
            box.label(text=problem, icon="INFO")
        else:
            source, target = bake_job.source_and_target(context)
            box.label(text=f"Source: {source.name}", icon="OBJECT_DATA")
            box.label(text=f"Target: {target.name} (active)", icon="PIVOT_ACTIVE")

        draw_options(layout, settings, context)

        row = layout.row(align=True)
        row.scale_y = 1.4
        op = row.operator("intrinsic_morph.bake", icon="RENDER_ANIMATION")
        properties.copy_options(settings, op)
        row.operator("intrinsic_morph.clear", icon="TRASH", text="Clear")

        col = layout.column(align=True)
        label = "Stop Preview" if settings.preview_active else "Live Preview"
        col.operator("intrinsic_morph.preview", text=label, icon="HIDE_OFF",
                     depress=settings.preview_active)
        sub = col.row()
        sub.active = settings.preview_active
        sub.prop(settings, "preview_t", slider=True)

        if settings.report:
            box = layout.box()
            box.label(text="Last bake (worst frame):", icon="INFO")
            grid = box.grid_flow(columns=2, even_columns=True, align=True)
            for part in settings.report.split(", "):
                grid.label(text=part)


class INTRINSIC_MORPH_OT_load_defaults(bpy.types.Operator):
    """Load the add-on preferences' defaults into this scene's Morph settings"""

    bl_idname = "intrinsic_morph.load_defaults"
    bl_label = "Load Morph Defaults"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        preferences.load_defaults(context.scene.intrinsic_morph, context)
        return {"FINISHED"}


class VIEW3D_MT_intrinsic_morph(bpy.types.Menu):
    """Object > Intrinsic Morph: the operators, also found by F3 menu search"""

    bl_idname = "VIEW3D_MT_intrinsic_morph"
    bl_label = "Intrinsic Morph"

    def draw(self, context):
        layout = self.layout
        layout.operator_context = "INVOKE_DEFAULT"
        layout.operator("intrinsic_morph.bake", icon="RENDER_ANIMATION")
        layout.operator("intrinsic_morph.clear", icon="TRASH")
        layout.operator("intrinsic_morph.preview", icon="HIDE_OFF")
        layout.separator()
        layout.operator("intrinsic_morph.load_defaults", icon="PREFERENCES")


def _object_menu(self, context):
    self.layout.separator()
    self.layout.menu(VIEW3D_MT_intrinsic_morph.bl_idname)


classes = (INTRINSIC_MORPH_OT_load_defaults, VIEW3D_PT_intrinsic_morph, VIEW3D_MT_intrinsic_morph)


def register():
    bpy.types.VIEW3D_MT_object.append(_object_menu)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(_object_menu)
