"""The pair and the report's helpers: Source/Target fields, Swap, the anchor-vertex picker,
"jump to the worst frame" and "set the scene range to the morph".

Which objects are the pair, and how the fields follow the selection, is ``pair``'s; its
depsgraph handler is registered here, with the operators that set the fields.
"""

import bpy
import numpy as np

from . import io_mesh, pair
from .options import action_description, action_property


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

    action: action_property(
        (("SELECTION", "Use Selection", "Fill Source and Target from the selection (the "
          "active object is the target)"),
         ("SWAP", "Swap", "Exchange Source and Target: the morph runs the other way"),
         ("CLEAR", "Clear", "Empty the Source and Target fields: the selection gives the "
          "pair")),
        default="SWAP")

    description = classmethod(action_description)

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
        source, target, problem = pair.pair_of(context)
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
        source, _, problem = pair.pair_of(context)
        if problem or source.type != "MESH":
            cls.poll_message_set(problem or "The anchor vertex is for meshes")
            return False
        return True

    def invoke(self, context, event):
        source, _, _ = pair.pair_of(context)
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


classes = (INTRINSIC_MORPH_OT_pair, INTRINSIC_MORPH_OT_pick_anchor,
           INTRINSIC_MORPH_OT_jump_to_worst, INTRINSIC_MORPH_OT_set_scene_range)


def register():
    pair.register()


def unregister():
    pair.unregister()
