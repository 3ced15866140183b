"""The bake and clear operators (``intrinsic_morph.bake``, ``intrinsic_morph.clear``).

``execute()`` (scripts, ``blender -b``, F3 with Redo) runs the plain ``bake_job.bake()``:
prepare, compute, write, with a printed line per frame in the background. ``invoke()`` in
the GUI runs the same job's steps from a timer as a modal operator, with the window
manager's progress and Esc to cancel; nothing is written until every frame is computed.
"""

import time

import bpy
from bpy.props import BoolProperty

from . import outputs, properties
from .bake_job import (BAKE_ERRORS, bake, error_message, options_of, prepare_job,
                       print_progress, selection_problem, write_job)


# --------------------------------------------------------------------------- operators

def _bake_properties():
    props = properties.bake_option_props()
    props["use_modal"] = BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})
    return props


class INTRINSIC_MORPH_OT_bake(bpy.types.Operator):
    """Bake in-betweens of the two selected objects (the active one is the target)"""

    bl_idname = "intrinsic_morph.bake"
    bl_label = "Bake Morph"
    bl_options = {"REGISTER", "UNDO"}

    __annotations__ = _bake_properties()

    _timer = None
    _job = None
    _steps = None

    @classmethod
    def poll(cls, context):
        problem = selection_problem(context)
        if problem:
            cls.poll_message_set(problem)
            return False
        return True

    def draw(self, context):
        from . import panel

        panel.draw_options(self.layout, self, context)

    def execute(self, context):
        wm = context.window_manager
        gui = not bpy.app.background and wm is not None
        if gui:  # a blocking run in the GUI (a script, Redo): the progress still shows
            wm.progress_begin(0, 1)

            def progress(i, total):
                wm.progress_update((i + 1) / total)
        else:
            progress = print_progress
        try:
            summary, warning = bake(context, options_of(self), progress)
        except BAKE_ERRORS as err:
            self.report({"ERROR"}, error_message(err))
            return {"CANCELLED"}
        finally:
            if gui:
                wm.progress_end()
        self._report_done(summary, warning)
        return {"FINISHED"}

    def _report_done(self, summary, warning):
        self.report({"INFO"}, summary)
        if warning:
            self.report({"WARNING"}, warning)

    def invoke(self, context, event):
        settings = context.scene.intrinsic_morph
        for name in properties.BAKE_OPTION_NAMES:
            if not self.properties.is_property_set(name):
                setattr(self, name, tuple(getattr(settings, name)) if name == "bezier"
                        else getattr(settings, name))
        if not self.use_modal or context.window_manager is None or context.window is None:
            return self.execute(context)
        try:
            self._job = prepare_job(context, options_of(self))
        except BAKE_ERRORS as err:
            self.report({"ERROR"}, error_message(err))
            return {"CANCELLED"}
        self._steps = self._job.steps()
        wm = context.window_manager
        wm.progress_begin(0, len(self._job.times))
        self._timer = wm.event_timer_add(0.001, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"}:
            self._finish(context)
            self.report({"WARNING"}, "Morph bake cancelled: nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        deadline = time.perf_counter() + 0.05  # stay responsive: ~20 updates a second
        try:
            while time.perf_counter() < deadline:
                i = next(self._steps)
                context.window_manager.progress_update(i + 1)
            if context.workspace is not None:
                context.workspace.status_text_set(
                    f"Morph: frame {i + 1} of {len(self._job.times)} computed (Esc to cancel)")
        except StopIteration:
            self._finish(context)
            try:
                summary, warning = write_job(context, self._job)
            except BAKE_ERRORS as err:
                self.report({"ERROR"}, error_message(err))
                return {"CANCELLED"}
            self._report_done(summary, warning)
            return {"FINISHED"}
        except BAKE_ERRORS as err:
            self._finish(context)
            self.report({"ERROR"}, error_message(err))
            return {"CANCELLED"}
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()


class INTRINSIC_MORPH_OT_clear(bpy.types.Operator):
    """Remove what Morph bakes made for the active object (our shape keys, frames, caches)"""

    bl_idname = "intrinsic_morph.clear"
    bl_label = "Clear Morph"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if context.mode != "OBJECT":
            cls.poll_message_set("Leave edit mode to clear (Tab)")
            return False
        if obj is None:
            cls.poll_message_set("Select the source object of a bake")
            return False
        return True

    def execute(self, context):
        names = {outputs.source_name_of(o)
                 for o in (context.active_object, *context.selected_objects)}
        removed = sum(outputs.clear(name) for name in sorted(names))
        if not removed:
            self.report({"INFO"}, "Nothing to clear: no Morph output on the selection")
        else:
            self.report({"INFO"}, f"Removed {removed} Morph output(s)")
        return {"FINISHED"}


classes = (INTRINSIC_MORPH_OT_bake, INTRINSIC_MORPH_OT_clear)
