"""The bake options laid out: in the panel and in the bake operator's redo panel."""

from .pair import pair_of


def _full_width(layout, holder, name):
    """A checkbox over the panel's whole width: in the split layout's right half a long
    label ("Use evaluated meshes") is cut at the default sidebar width."""
    row = layout.row()
    row.use_property_split = False
    row.prop(holder, name)
    return row


def _is_bezier(obj):
    return (obj is not None and obj.type == "CURVE"
            and any(s.type == "BEZIER" for s in obj.data.splines))


def _source_of_panel(context):
    source, _, problem = pair_of(context)
    return None if problem else source


def draw_options(layout, holder, context, in_panel=False):
    """The bake options of ``holder`` (scene settings or the operator's redo panel)."""
    layout.use_property_split = True
    layout.use_property_decorate = False
    col = layout.column()
    if not in_panel:  # the panel draws it above the keys
        col.prop(holder, "key_source")
    col.prop(holder, "method")
    row = col.row()
    row.active = holder.method == "MSI"
    row.prop(holder, "closure")
    col.prop(holder, "blend")
    if holder.blend == "CUBIC_BEZIER":
        col.prop(holder, "bezier")
    col.prop(holder, "interpolation")
    col.prop(holder, "cyclic")
    obj = _source_of_panel(context) or context.active_object
    if obj is not None and obj.type in {"CURVE", "SURFACE"}:
        if _is_bezier(obj):
            col.prop(holder, "continuity")
        if obj.type == "CURVE":
            col.prop(holder, "resample")
            if holder.resample > 0:  # the four rows mean nothing without resampling
                for name in ("resample_spacing", "resample_align", "resample_reverse",
                             "resample_output"):
                    col.prop(holder, name)
    else:  # the anchor places mesh in-betweens; curves are placed by their engine
        sub = col.column()
        sub.active = holder.method == "MSI"
        sub.prop(holder, "anchor")
        sub.prop(holder, "anchor_vertex")
        if holder.anchor_vertex == "INDEX":
            row = sub.row(align=True)
            row.prop(holder, "anchor_index")
            if in_panel:
                row.operator("intrinsic_morph.pick_anchor", text="", icon="EYEDROPPER")
        _full_width(col, holder, "use_evaluated")
    col.separator()
    frames = col.column(align=True)
    frames.prop(holder, "frame_start", text="Frame Start")
    frames.prop(holder, "frame_end", text="End")
    if holder.key_source == "OBJECTS":
        frames.active = holder.cyclic  # the list's own frames time the keys

    if in_panel:
        frames.operator("intrinsic_morph.set_scene_range", icon="PREVIEW_RANGE")
    row = col.row()
    row.active = holder.output != "PC2"  # a point cache has one shape per scene frame
    row.prop(holder, "count")
    col.prop(holder, "output")
    if holder.output == "PC2":
        col.prop(holder, "cache_path")
    if holder.output in {"FRAMES", "PC2"}:
        _full_width(col, holder, "hide_keys")
    _full_width(col, holder, "keep_outputs")
