"""The Object list of keys: its UIList and the operators that edit it (add the selection,
remove, move up and down, spread the frames evenly)."""

import bpy

from .bake_keys import even_frames
from .options import action_description, action_property


class INTRINSIC_MORPH_UL_keys(bpy.types.UIList):
    """One row per key: its object and its frame."""

    bl_idname = "INTRINSIC_MORPH_UL_keys"

    def draw_item(self, context, layout, data, item, icon, active_data, active_property,
                  index=0, flt_flag=0):
        row = layout.row(align=True)
        row.label(text=f"{index + 1}")
        row.prop(item, "object", text="")
        row.prop(item, "frame", text="")


def _spread(settings):
    frames = even_frames(len(settings.keys), settings.frame_start, settings.frame_end,
                         settings.cyclic) if len(settings.keys) > 1 else [settings.frame_start]
    for item, frame in zip(settings.keys, frames):
        item.frame = int(round(float(frame)))


class INTRINSIC_MORPH_OT_keys(bpy.types.Operator):
    """Edit the Object list of keys"""

    bl_idname = "intrinsic_morph.keys"
    bl_label = "Morph Keys"
    bl_options = {"REGISTER", "UNDO"}

    action: action_property(
        (("ADD", "Add Selected", "Append the selected objects that are not in the list "
          "(by name, the active one last), after the last key's frame"),
         ("REMOVE", "Remove", "Remove the highlighted key"),
         ("UP", "Move Up", "Move the highlighted key one place earlier"),
         ("DOWN", "Move Down", "Move the highlighted key one place later"),
         ("SPREAD", "Spread Frames", "Spread the keys' frames evenly over Frame "
          "Start..End (cyclic: the first key comes back at End)"),
         ("CLEAR", "Clear", "Empty the list")),
        default="ADD")

    description = classmethod(action_description)

    def execute(self, context):
        settings = context.scene.intrinsic_morph
        keys, index = settings.keys, settings.keys_index
        if self.action == "ADD":
            present = {item.object for item in keys}
            active = context.active_object
            # selected_objects has no click order: by name, the active object last
            picked = sorted((o for o in context.selected_objects if o != active),
                            key=lambda o: o.name)
            picked += [active] if active in context.selected_objects else []
            new = [o for o in picked
                   if o.type in {"MESH", "CURVE", "SURFACE"} and o not in present]
            if not new:
                self.report({"WARNING"}, "Select meshes or curves that are not in the list yet")
                return {"CANCELLED"}
            was_empty = len(keys) == 0
            step = max(1, (settings.frame_end - settings.frame_start)
                       // max(1, len(keys) + len(new) - 1))
            last = keys[-1].frame if len(keys) else settings.frame_start - step
            for obj in new:
                item = keys.add()
                item.object = obj
                last += step
                item.frame = last
            if was_empty:
                _spread(settings)
            settings.keys_index = len(keys) - 1
        elif self.action == "CLEAR":
            keys.clear()
            settings.keys_index = 0
        elif not len(keys):
            return {"CANCELLED"}
        elif self.action == "REMOVE":
            keys.remove(index)
            settings.keys_index = max(0, min(index, len(keys) - 1))
        elif self.action in {"UP", "DOWN"}:
            other = index - 1 if self.action == "UP" else index + 1
            if not 0 <= other < len(keys):
                return {"CANCELLED"}
            # the frames stay in place: the objects trade their positions in time
            frames = (keys[index].frame, keys[other].frame)
            keys.move(index, other)
            keys[index].frame, keys[other].frame = frames
            settings.keys_index = other
        elif self.action == "SPREAD":
            _spread(settings)
        return {"FINISHED"}


classes = (INTRINSIC_MORPH_UL_keys, INTRINSIC_MORPH_OT_keys)
