"""The pair a bake morphs: which object is the source and which the target.

The Source and Target fields, once set, win over the selection. While they are empty the
selection gives the pair; entering Edit Mode with a valid pair selected fills them with that
pair until the selection changes in Object Mode afterwards, so that a click in Edit Mode
(which makes the clicked object active) does not turn the morph around (a depsgraph
handler, registered by ``ops_pair``).
"""

import bpy

# scene name -> (source name, target name) of the last valid pair selected in Object Mode
_last_pair = {}
# scene name -> {"seen": selection names or None}: the fields were filled on entering Edit
# Mode (not by a user) with what the selection was when Object Mode came back
_auto = {}
_writing = False


def _settings(context):
    return getattr(context.scene, "intrinsic_morph", None) if context.scene else None


def pair_of(context, names=None):
    """(source, target, problem): the pair a bake would use, or the reason there is none.

    In order: the operator's object names (``names``, scripts and the redo panel), the
    panel's Source and Target fields, the selection (the active object is the target).
    """
    if names and any(names):
        found = [bpy.data.objects.get(n) for n in names]
        for role, name, obj in zip(("Source", "Target"), names, found):
            if not name:
                return None, None, f"{role}: give the name of an object (the other is given)"
            if obj is None:
                return None, None, f"{role}: there is no object named '{name}'"
        return found[0], found[1], None
    settings = _settings(context)
    if settings is not None and (settings.source or settings.target):
        if not (settings.source and settings.target):
            missing = "Target" if settings.source else "Source"
            return None, None, (f"Set the {missing} field too (or clear both to bake the "
                                "selection)")
        return settings.source, settings.target, None
    objects = list(context.selected_objects)
    active = context.active_object
    if len(objects) != 2:
        return None, None, (f"Select exactly two objects, the source and then the target "
                            f"(active); {len(objects)} selected")
    if active is None or active not in objects:
        return None, None, ("Make one of the two selected objects active: the active one is "
                            "the target")
    source = objects[0] if objects[1] == active else objects[1]
    return source, active, None


def selection_pair(context):
    """(source, target) of the selection alone (two objects, the active one is the target),
    or None."""
    objects = list(context.selected_objects)
    active = context.active_object
    if len(objects) != 2 or active not in objects:
        return None
    return (objects[0] if objects[1] == active else objects[1]), active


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
    pair = selection_pair(context)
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


def register():
    bpy.app.handlers.depsgraph_update_post.append(_keep_pair_in_edit_mode)


def unregister():
    _last_pair.clear()
    _auto.clear()
    if _keep_pair_in_edit_mode in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(_keep_pair_in_edit_mode)
