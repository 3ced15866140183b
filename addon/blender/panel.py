"""View3D > Sidebar > Morph: the panel an animator bakes from.

Everything the bake would refuse or do silently is said in the panel before the click
(wrapped to the sidebar's width), and the report says what it measured.
"""

import textwrap

import blf
import bpy

from . import bake_job, bake_keys, ops_bake, ops_preview, options, preferences
from .options_ui import draw_options
from .pair import selection_pair

# The part of the sidebar's width a label in a box does not get, in pixels at UI scale 1:
# on the left the panel's and the box's margins and the icon (the text starts 47 px from
# the region's edge), on the right the tab strip, the scroll bar and the box's padding
# (Blender cuts a label with "..." 46 px before the region's edge). Measured in Blender 4.3;
# tests/blender/test_gui_operators.py checks the wrapped lines against a screenshot's.
_MARGIN_PX = 96
# Width of an average character of the UI font at UI scale 1, in pixels (a little wide),
# where the font cannot be measured.
_CHAR_PX = 6.5
_MIN_CHARS = 16  # a line gets at least this many characters, however narrow the sidebar


def _text_px(text, ui_scale):
    """Pixels of ``text`` in the UI's widget font at ``ui_scale`` (blf: the font Blender
    draws labels with; setting font 0's size is safe, Blender sets it before each draw)."""
    blf.size(0, bpy.context.preferences.ui_styles[0].widget.points * ui_scale)
    return blf.dimensions(0, text)[0]


def wrap(text, width_px, ui_scale=1.0):
    """``text`` cut at spaces into lines that fit ``width_px`` pixels of the sidebar, each
    line measured in the UI font (at least 16 characters a line; a longer word is cut)."""
    ui_scale = ui_scale or 1.0  # 0 without a window (background)
    room = width_px - _MARGIN_PX * ui_scale
    words = text.split()
    try:
        fits = [_text_px(w, ui_scale) <= room for w in words]
    except (AttributeError, IndexError, RuntimeError):  # no UI font or style to measure
        chars = max(int(room / (_CHAR_PX * ui_scale)), _MIN_CHARS)
        return textwrap.wrap(text, chars, break_on_hyphens=False) or [""]
    if not all(fits):  # a word wider than the sidebar: cut into pieces that fit
        chars = max(int(room / (_CHAR_PX * ui_scale)), _MIN_CHARS)
        words = [piece for w, ok in zip(words, fits)
                 for piece in ([w] if ok else textwrap.wrap(w, chars))]
    lines = []
    for word in words:
        joined = f"{lines[-1]} {word}" if lines else word
        if lines and (len(joined) <= _MIN_CHARS or _text_px(joined, ui_scale) <= room):
            lines[-1] = joined
        else:
            lines.append(word)
    return lines or [""]


def draw_wrapped(layout, context, text, icon="NONE"):
    """Labels for ``text``, wrapped to the width of the region being drawn."""
    region = getattr(context, "region", None)
    width = region.width if region is not None and region.width > 1 else 300
    col = layout.column(align=True)
    for i, line in enumerate(wrap(text, width, context.preferences.system.ui_scale)):
        col.label(text=line, icon=icon if i == 0 else ("BLANK1" if icon != "NONE" else "NONE"))
    return col


def _draw_pair(layout, context, settings):
    box = layout.box()
    col = box.column(align=True)
    col.use_property_split = True
    col.use_property_decorate = False
    col.prop(settings, "source")
    col.prop(settings, "target")
    row = box.row(align=True)
    row.operator("intrinsic_morph.pair", text="Swap", icon="ARROW_LEFTRIGHT").action = "SWAP"
    row.operator("intrinsic_morph.pair", text="Use Selection",
                 icon="RESTRICT_SELECT_OFF").action = "SELECTION"
    if settings.source or settings.target:
        row.operator("intrinsic_morph.pair", text="", icon="X").action = "CLEAR"
    problem = bake_job.selection_problem(context, key_source="PAIR")
    if problem:
        draw_wrapped(box, context, problem, icon="INFO")
        return None
    source, target = bake_job.source_and_target(context)
    if not (settings.source or settings.target):
        draw_wrapped(box, context, f"From the selection: '{source.name}' to "
                                   f"'{target.name}' (active)", icon="RESTRICT_SELECT_OFF")
    elif context.mode == "OBJECT":
        selected = selection_pair(context)
        if selected is not None and set(selected) != {source, target}:
            draw_wrapped(box, context, f"Selected: '{selected[0].name}' to "
                                       f"'{selected[1].name}'; Use Selection to morph them",
                         icon="INFO")
    return source, target


def _draw_keys(layout, context, settings):
    """The keys of a Shape keys or Object list source, in order, with their frames."""
    box = layout.box()
    if settings.key_source == "OBJECTS":
        row = box.row()
        row.template_list("INTRINSIC_MORPH_UL_keys", "", settings, "keys", settings,
                          "keys_index", rows=4)
        col = row.column(align=True)
        col.operator("intrinsic_morph.keys", text="", icon="ADD").action = "ADD"
        col.operator("intrinsic_morph.keys", text="", icon="REMOVE").action = "REMOVE"
        col.separator()
        col.operator("intrinsic_morph.keys", text="", icon="TRIA_UP").action = "UP"
        col.operator("intrinsic_morph.keys", text="", icon="TRIA_DOWN").action = "DOWN"
        col.separator()
        col.operator("intrinsic_morph.keys", text="", icon="PREVIEW_RANGE").action = "SPREAD"
    else:
        col = box.column(align=True)
        col.use_property_split = True
        col.use_property_decorate = False
        col.prop(settings, "source", text="Object")
        found = bake_keys.key_rows(context, settings)
        if isinstance(found, str):
            draw_wrapped(box, context, found, icon="INFO")
        elif found is not None:
            obj, rows = found
            col = box.column(align=True)
            col.label(text=f"Shape keys of '{obj.name}', in order:", icon="SHAPEKEY_DATA")
            for i, (name, frame, keyed) in enumerate(rows):
                row = col.row()
                row.label(text=f"{i + 1}  {name}")
                row.label(text=f"frame {frame:g}" + (" (keyed)" if keyed else ""))
    problem = bake_job.selection_problem(context, key_source=settings.key_source)
    if problem:
        draw_wrapped(box, context, problem, icon="INFO")


def _draw_progress(layout, running):
    """The modal bake's progress row: its phase, then frame n of N with the time left."""
    box = layout.box()
    total, done = running.get("total") or 0, running.get("done", 0)
    if not total or running.get("phase") != ops_bake.PHASE_COMPUTING:
        # reading the meshes, then preparing the engine: no frame computed yet
        text = f"{running.get('phase', ops_bake.PHASE_PREPARING)}... (Esc cancels)"
        factor = 0.0
    else:
        left = running.get("left")
        text = f"Frame {done} of {total}" + (f", about {left:.0f} s left"
                                             if left is not None else "")
        factor = done / total
    if hasattr(box, "progress"):
        box.progress(factor=factor, type="BAR", text=text)
    else:
        box.label(text=text, icon="TIME")


# What the preview shows while its worker solves (ops_preview.preview_status; "starting":
# preparing, with the Live Preview button's start still waiting for it, so Esc cancels).
_PREVIEW_NOTES = {
    "preparing": "Preparing the morph; meanwhile the preview shows the straight line",
    "starting": "Preparing the morph (Esc cancels); meanwhile the preview shows the "
                "straight line",
    "approximate": "Shown: a blend of nearby in-betweens; the exact one follows",
}


class VIEW3D_PT_intrinsic_morph(bpy.types.Panel):
    bl_idname = "VIEW3D_PT_intrinsic_morph"
    bl_label = "Intrinsic Morph"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Morph"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.intrinsic_morph

        row = layout.row()
        row.prop(settings, "key_source", expand=True)
        row.operator("intrinsic_morph.open_guide", text="", icon="HELP")
        pair = None
        if settings.key_source == "PAIR":
            pair = _draw_pair(layout, context, settings)
        else:
            _draw_keys(layout, context, settings)
        if pair is not None:
            chosen = options.options_of(settings)
            warnings = bake_job.pair_warnings(context, *pair, chosen)
            if warnings:
                box = layout.box()
                for text in warnings:
                    draw_wrapped(box, context, text, icon="ERROR")
                if bake_job.modifier_warnings(*pair, chosen):  # the remedy, one click away
                    box.prop(settings, "use_evaluated")

        draw_options(layout, settings, context, in_panel=True)

        running = ops_bake.progress_state
        if running:
            _draw_progress(layout, running)
        row = layout.row(align=True)
        row.scale_y = 1.4
        op = row.operator("intrinsic_morph.bake", icon="RENDER_ANIMATION")
        options.copy_options(settings, op)
        row.operator("intrinsic_morph.clear", icon="TRASH", text="Clear")

        col = layout.column(align=True)
        starting = ops_preview.starting.get(context.scene.name)
        on = settings.preview_active or starting is not None
        col.operator("intrinsic_morph.preview", text="Stop Preview" if on else "Live Preview",
                     icon="HIDE_OFF", depress=on)
        sub = col.row()
        sub.active = settings.preview_active
        sub.prop(settings, "preview_t", slider=True)
        status = ops_preview.preview_status(context.scene) if settings.preview_active else None
        if starting is not None and starting["phase"] == ops_bake.PHASE_READING:
            draw_wrapped(col, context, f"{ops_bake.PHASE_READING}... (Esc cancels)",
                         icon="TIME")
        elif status in _PREVIEW_NOTES:
            if starting is not None and status == "preparing":
                status = "starting"
            draw_wrapped(col, context, _PREVIEW_NOTES[status], icon="TIME")

        if settings.report:
            box = layout.box()
            if settings.report_title:
                draw_wrapped(box, context, f"Last bake: {settings.report_title}", icon="INFO")
            else:
                box.label(text="Last bake (worst frame):", icon="INFO")
            col = box.column(align=True)
            for sentence in bake_job.report_sentences(settings.report):
                draw_wrapped(col, context, sentence)
            if settings.report_title:
                box.operator("intrinsic_morph.jump_to_worst", icon="FRAME_NEXT")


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
