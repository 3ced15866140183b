"""What marks a bake output as ours, so a re-bake replaces only ours and Clear removes only ours.

- shape keys: the Key datablock's custom property ``intrinsic_morph_keys`` lists our key
  names (and our F-curves are the ones whose data path names those keys);
- frames: the collection and each frame object carry ``intrinsic_morph_source`` (the source
  object's name at bake time) and ``intrinsic_morph_source_id``, a random id the source
  keeps in its own ``intrinsic_morph_id`` while it has frames or a cache, so that renaming
  the source does not orphan them (an ID pointer would count as a user and keep a deleted
  source alive). Duplicates of a source share its id: the outputs then belong to the one
  holding the recorded name, and a duplicate takes a fresh id when it is baked;
- point cache: the copy carrying the Mesh Cache modifier carries the same tags.

Also here: what every writer shares, the transaction that removes a failed write's new
datablocks, and the hiding of the source and target (with the tag that says who hid them).
"""

import contextlib
import uuid

import bpy

KEYS_TAG = "intrinsic_morph_keys"


SOURCE_TAG = "intrinsic_morph_source"


SOURCE_ID_TAG = "intrinsic_morph_source_id"


ID_TAG = "intrinsic_morph_id"


KIND_TAG = "intrinsic_morph_kind"


# On a source or target the bake hid (Frames, Point cache): the source's name, so Clear or
# a Shape keys bake shows it again, and only what a bake hid.
HIDDEN_TAG = "intrinsic_morph_hidden_by"


KIND_LABELS = {"SHAPE_KEYS": "shape keys", "FRAMES": "frames", "PC2": "point cache"}


_ID_COLLECTIONS = ("objects", "meshes", "curves", "collections", "actions", "shape_keys")


@contextlib.contextmanager
def new_ids_removed_on_error():
    """If the block raises, remove every datablock it created, then re-raise.

    The writers create the new output first and remove our previous one last, so a write
    that fails half way leaves the scene as it was (the previous output included).
    """
    before = {name: set(getattr(bpy.data, name)) for name in _ID_COLLECTIONS}
    try:
        yield
    except Exception:
        new = [id_ for name in _ID_COLLECTIONS for id_ in getattr(bpy.data, name)
               if id_ not in before[name]]
        if new:
            bpy.data.batch_remove(new)
        raise


def _id_holders():
    """{id: [objects carrying it]} of the sources' ``ID_TAG``."""
    holders = {}
    for obj in bpy.data.objects:
        sid = obj.get(ID_TAG)
        if sid:
            holders.setdefault(sid, []).append(obj)
    return holders


def _source_of(id_data, holders=None):
    """The name of the object an output was made from: the one carrying the output's source
    id (the one with the recorded name if duplicates share it), else the recorded name
    (older bakes, a deleted source); None for anything that is not ours."""
    name = id_data.get(SOURCE_TAG)
    found = (_id_holders() if holders is None else holders).get(id_data.get(SOURCE_ID_TAG), [])
    if len(found) == 1:
        return found[0].name
    return name


def claim_id(source):
    """(id, fresh) for tagging new outputs of ``source``: its own id, unless another object
    shares it and the outputs of that id were not recorded under this source's name (a
    duplicate: it takes a fresh id, the original keeps its outputs). The caller stores a
    fresh id on the source once the outputs are complete (a failed bake leaves the source
    as it was)."""
    sid = source.get(ID_TAG)
    shared = [o for o in _id_holders().get(sid, []) if o != source] if sid else []
    if shared:
        recorded = {d.get(SOURCE_TAG) for d in (*bpy.data.objects, *bpy.data.collections)
                    if d.get(SOURCE_ID_TAG) == sid}
        if source.name not in recorded or any(o.name in recorded for o in shared):
            sid = None
    return (sid, False) if sid else (uuid.uuid4().hex, True)


def tag(id_data, source, sid, kind):
    """Mark an output of ours: made from ``source`` (name and id, see the module docstring),
    of ``kind``."""
    id_data[SOURCE_TAG] = source.name
    id_data[SOURCE_ID_TAG] = sid
    id_data[KIND_TAG] = kind


def tagged_collections(source_name):
    holders = _id_holders()
    return [c for c in bpy.data.collections
            if c.get(KIND_TAG) == "FRAMES" and _source_of(c, holders) == source_name]


def tagged_objects(source_name, kind):
    holders = _id_holders()
    return [o for o in bpy.data.objects
            if o.get(KIND_TAG) == kind and _source_of(o, holders) == source_name]


def remove_object(obj):
    """Remove an object of ours with its data and action when nothing else uses them."""
    data = obj.data
    action = obj.animation_data.action if obj.animation_data else None
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        if isinstance(data, bpy.types.Mesh):
            bpy.data.meshes.remove(data)
        elif isinstance(data, bpy.types.Curve):
            bpy.data.curves.remove(data)
    if action is not None and action.users == 0:
        bpy.data.actions.remove(action)


def hide_pair(source, target):
    """Hide source and target (viewport and render) where they show; tag what was hidden."""
    for obj in (source, target):
        if hasattr(obj.get(HIDDEN_TAG), "get"):  # hidden by an earlier bake (of a renamed source)
            obj[HIDDEN_TAG]["source"] = source.name
        elif obj.name in bpy.context.view_layer.objects and not obj.hide_get():
            obj[HIDDEN_TAG] = {"source": source.name, "selected": obj.select_get(),
                               "render": obj.hide_render}
            obj.hide_set(True)
            obj.hide_render = True


def show_hidden(source_name):
    """Show again what a bake of ``source_name`` hid; returns how many objects."""
    shown = 0
    for obj in _hidden_by(source_name):
        state = dict(obj[HIDDEN_TAG])
        del obj[HIDDEN_TAG]
        if obj.name in bpy.context.view_layer.objects:
            obj.hide_set(False)
            obj.select_set(bool(state.get("selected", False)))
        obj.hide_render = bool(state.get("render", False))
        shown += 1
    return shown


def _hidden_by(source_name):
    return [o for o in bpy.data.objects
            if hasattr(o.get(HIDDEN_TAG), "get") and o[HIDDEN_TAG].get("source") == source_name]


@contextlib.contextmanager
def hidden_shown(source_name):
    """Show what our bake hid while the block reads it (hidden objects are not evaluated
    with their modifiers), then hide it again."""
    hidden = [o for o in _hidden_by(source_name) if o.name in bpy.context.view_layer.objects]
    for obj in hidden:
        obj.hide_set(False)
    if hidden:
        bpy.context.view_layer.update()
    try:
        yield
    finally:
        for obj in hidden:
            obj.hide_set(True)


def source_name_of(obj):
    """The source object's name for an object: itself, or the source of a Morph output."""
    return _source_of(obj) or obj.name
