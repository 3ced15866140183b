"""The pair and the report's helpers: Source/Target fields, Swap, the anchor-vertex picker,
"jump to the worst frame" and "set the scene range to the morph".

The Source and Target fields, once set, win over the selection. While they are empty the
selection gives the pair; entering Edit Mode with a valid pair selected fills them with that
pair until the selection changes in Object Mode afterwards, so that a click in Edit Mode
(which makes the clicked object active) does not turn the morph around.
"""

import bpy
import numpy as np
from bpy.props import EnumProperty

from . import bake_job

# scene name -> (source name, target name) of the last valid pair selected in Object Mode
_last_pair = {}
# scene name -> {"seen": selection names or None}: the fields were filled on entering Edit
# Mode (not by a user) with what the selection was when Object Mode came back
_auto = {}
_writing = False


def nearest_vertex(world, perspective, size, mouse, radius):
    """Index of the point drawn nearest to ``mouse`` within ``radius`` pixels, or None.

    ``world`` (n, 3) points, ``perspective`` the (4, 4) view-projection matrix of the
    region (``RegionView3D.perspective_matrix``), ``size`` (width, height) of the region in
    pixels, ``mouse`` (x, y) in region pixels. Points behind the viewer are skipped.
    """
    clip = np.c_[world, np.ones(len(world))] @ np.asarray(perspective, dtype=np.float64).T
    front = clip[:, 3] > 1e-9
    if not front.any():
        return None
    ndc = clip[front, :2] / clip[front, 3:4]
    pixels = (ndc * 0.5 + 0.5) * np.asarray(size, dtype=np.float64)
    distance = np.linalg.norm(pixels - np.asarray(mouse, dtype=np.float64), axis=1)
    best = int(np.argmin(distance))
    if distance[best] > radius:
        return None
    return int(np.flatnonzero(front)[best])


class INTRINSIC_MORPH_OT_pair(bpy.types.Operator):
    """Set the panel's Source and Target fields"""

    bl_idname = "intrinsic_morph.pair"
    bl_label = "Morph Pair"
    bl_options = {"REGISTER", "UNDO"}

    action: EnumProperty(
        name="Action",
        items=(("SELECTION", "Use Selection", "Source: the selected object that is not "
                "active; Target: the active object"),
               ("SWAP", "Swap", "Exchange Source and Target"),
               ("CLEAR", "Clear", "Empty both fields: the selection gives the pair")),
        default="SWAP")

    @classmethod
    def description(cls, context, properties):
        return {"SELECTION": "Fill Source and Target from the selection (the active object "
                             "is the target)",
                "SWAP": "Exchange Source and Target: the morph runs the other way",
                "CLEAR": "Empty the Source and Target fields: the selection gives the pair"
                }[properties.action]

    def execute(self, context):
        settings = context.scene.intrinsic_morph
        if self.action == "CLEAR":
            settings.source = settings.target = None
            return {"FINISHED"}
        if self.action == "SWAP" and settings.source and settings.target:
            settings.source, settings.target = settings.target, settings.source
            return {"FINISHED"}
        settings_pair = settings.source, settings.target
        settings.source = settings.target = None  # read the selection's pair
        source, target, problem = bake_job.pair_of(context)
        if problem:
            settings.source, settings.target = settings_pair
            self.report({"ERROR"}, problem)
            return {"CANCELLED"}
        if self.action == "SWAP":
            source, target = target, source
        settings.source, settings.target = source, target
        return {"FINISHED"}


class INTRINSIC_MORPH_OT_pick_anchor(bpy.types.Operator):
    """Click a vertex of the source in the viewport to make it the anchor vertex (the
    active object and the mode stay as they are)"""

    bl_idname = "intrinsic_morph.pick_anchor"
    bl_label = "Pick Anchor Vertex"
    bl_options = {"REGISTER", "UNDO"}

    RADIUS = 30  # pixels (times the UI scale)

    @classmethod
    def poll(cls, context):
        if context.area is None or context.area.type != "VIEW_3D":
            cls.poll_message_set("Use the picker from the 3D viewport's sidebar")
            return False
        source, _, problem = bake_job.pair_of(context)
        if problem or source.type != "MESH":
            cls.poll_message_set(problem or "The anchor vertex is for meshes")
            return False
        return True

    def invoke(self, context, event):
        source, _, _ = bake_job.pair_of(context)
        self._source = source.name
        context.window.cursor_modal_set("EYEDROPPER")
        context.workspace.status_text_set(
            f"Click a vertex of '{source.name}' to anchor the morph there (Esc cancels)")
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _end(self, context):
        context.window.cursor_modal_restore()
        context.workspace.status_text_set(None)

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            self._end(context)
            return {"CANCELLED"}
        if event.type != "LEFTMOUSE" or event.value != "PRESS":
            return {"RUNNING_MODAL"} if event.type != "MOUSEMOVE" else {"PASS_THROUGH"}
        region, rv3d = self._view_under(context, event)
        source = bpy.data.objects.get(self._source)
        if region is None or source is None:
            return {"RUNNING_MODAL"}  # a click outside the viewports: keep waiting
        from . import io_mesh

        world = io_mesh.to_world(np.array(source.matrix_world), io_mesh.vertex_positions(
            source.data))
        mouse = (event.mouse_x - region.x, event.mouse_y - region.y)
        index = nearest_vertex(world, rv3d.perspective_matrix, (region.width, region.height),
                               mouse, self.RADIUS * context.preferences.system.ui_scale)
        if index is None:
            self.report({"INFO"}, f"No vertex of '{source.name}' there; click nearer one")
            return {"RUNNING_MODAL"}
        return self._picked(context, index)

    def _picked(self, context, index):
        settings = context.scene.intrinsic_morph
        settings.anchor_vertex = "INDEX"
        settings.anchor_index = index
        self._end(context)
        self.report({"INFO"}, f"Anchor vertex {index} of '{self._source}'")
        return {"FINISHED"}

    @staticmethod
    def _view_under(context, event):
        for area in context.window.screen.areas:
            if area.type != "VIEW_3D":
                continue
            for region in area.regions:
                if (region.type == "WINDOW" and region.x <= event.mouse_x < region.x
                        + region.width and region.y <= event.mouse_y < region.y + region.height):
                    return region, area.spaces.active.region_3d
        return None, None


class INTRINSIC_MORPH_OT_jump_to_worst(bpy.types.Operator):
    """Go to the frame of the worst in-between of the last bake"""

    bl_idname = "intrinsic_morph.jump_to_worst"
    bl_label = "Go to Worst Frame"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        if not context.scene.intrinsic_morph.report_title:
            cls.poll_message_set("No report: bake first")
            return False
        return True

    def execute(self, context):
        frame = context.scene.intrinsic_morph.report_frame
        whole = int(np.floor(frame))
        context.scene.frame_set(whole, subframe=float(frame - whole))
        return {"FINISHED"}


class INTRINSIC_MORPH_OT_set_scene_range(bpy.types.Operator):
    """Set the scene's start and end frames to the morph's Start and End"""

    bl_idname = "intrinsic_morph.set_scene_range"
    bl_label = "Set Scene Range"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        settings = context.scene.intrinsic_morph
        if settings.frame_end <= settings.frame_start:
            cls.poll_message_set("End must be after Start")
            return False
        return True

    def execute(self, context):
        scene, settings = context.scene, context.scene.intrinsic_morph
        scene.frame_start, scene.frame_end = settings.frame_start, settings.frame_end
        return {"FINISHED"}


def make_explicit(scene):
    """The fields now hold a pair on purpose (a user, a bake that hid the pair): the Edit
    Mode handler no longer releases them."""
    _auto.pop(scene.name, None)


def _fill(settings, names):
    global _writing
    _writing = True  # (the fields' update callback would take this for a user's choice)
    try:
        settings.source, settings.target = (bpy.data.objects.get(n) if n else None
                                            for n in names)
    finally:
        _writing = False


def fields_set_by_user(scene):
    """Called by the fields' update: a choice made by hand is kept."""
    if not _writing:
        make_explicit(scene)


@bpy.app.handlers.persistent
def _keep_pair_in_edit_mode(scene, *_args):
    """Remember the valid pair selected in Object Mode. When Edit Mode starts with the
    fields empty, put that pair in them (a click in Edit Mode may make the source active),
    and take it out again once the selection changes in Object Mode after Edit Mode: then
    the selection names the pair again."""
    context = bpy.context
    settings = getattr(scene, "intrinsic_morph", None)
    if settings is None or context.scene != scene:
        return
    auto = _auto.get(scene.name)
    if auto is None and (settings.source or settings.target):
        return  # chosen by hand
    pair = bake_job.selection_pair(context)
    names = None if pair is None else (pair[0].name, pair[1].name)
    if context.mode != "OBJECT":
        if auto is not None:
            auto["seen"] = None  # in Edit Mode again: look afresh when it ends
        elif scene.name in _last_pair:
            _auto[scene.name] = {"seen": None}
            _fill(settings, _last_pair[scene.name])
        return
    if auto is None:
        if names is None:
            _last_pair.pop(scene.name, None)
        else:
            _last_pair[scene.name] = names
    elif auto["seen"] is None:
        auto["seen"] = names  # the selection as Edit Mode left it
    elif names != auto["seen"]:
        _auto.pop(scene.name)
        _fill(settings, (None, None))
        if names is not None:
            _last_pair[scene.name] = names


classes = (INTRINSIC_MORPH_OT_pair, INTRINSIC_MORPH_OT_pick_anchor,
           INTRINSIC_MORPH_OT_jump_to_worst, INTRINSIC_MORPH_OT_set_scene_range)


def register():
    bpy.app.handlers.depsgraph_update_post.append(_keep_pair_in_edit_mode)


def unregister():
    _last_pair.clear()
    _auto.clear()
    if _keep_pair_in_edit_mode in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(_keep_pair_in_edit_mode)
