"""Shape keys output: keyframed relative keys on the source (ours listed on the Key datablock,
see ``tagging``), and the F-curves that drive them."""

import contextlib

import bpy
import numpy as np
from bpy_extras import anim_utils

from .. import io_curve, io_mesh
from .copies import local_positions
from .tagging import KEYS_TAG


def fcurves_of(id_data):
    """The F-curves animating an ID (Blender 4.2 actions and 4.4+ layered actions)."""
    anim = id_data.animation_data
    if anim is None or anim.action is None:
        return None
    action = anim.action
    if hasattr(action, "layers") and getattr(anim, "action_slot", None) is not None:
        channelbag = anim_utils.action_get_channelbag_for_slot(action, anim.action_slot)
        return channelbag.fcurves if channelbag is not None else None
    return getattr(action, "fcurves", None)


def set_linear(id_data, data_paths):
    """Linear interpolation on every keyframe of the F-curves with these data paths."""
    fcurves = fcurves_of(id_data)
    if fcurves is None:
        return
    for fcurve in fcurves:
        if fcurve.data_path in data_paths:
            for point in fcurve.keyframe_points:
                point.interpolation = "LINEAR"


def remove_fcurves(id_data, data_paths):
    """Remove the F-curves with these data paths; drop the action when it becomes empty."""
    fcurves = fcurves_of(id_data)
    if fcurves is None:
        return
    for fcurve in [fc for fc in fcurves if fc.data_path in data_paths]:
        fcurves.remove(fcurve)
    if len(fcurves) == 0:
        action = id_data.animation_data.action
        id_data.animation_data.action = None
        if action.users == 0:
            bpy.data.actions.remove(action)


def _key_path(name):
    return f'key_blocks["{name}"].value'


def our_key_names(obj):
    """Names of our shape keys on a mesh object (those that still exist)."""
    keys = getattr(obj.data, "shape_keys", None)
    if keys is None or KEYS_TAG not in keys:
        return []
    return [name for name in keys[KEYS_TAG] if name in keys.key_blocks]


@contextlib.contextmanager
def our_keys_muted(obj):
    """Mute our own keys while reading an evaluated mesh, so a re-bake ignores them."""
    names = our_key_names(obj) if obj.type in {"MESH", "CURVE", "SURFACE"} else []
    blocks = [obj.data.shape_keys.key_blocks[n] for n in names]
    before = [b.mute for b in blocks]
    for b in blocks:
        b.mute = True
    try:
        yield
    finally:
        for b, mute in zip(blocks, before):
            b.mute = mute


def clear_shape_keys(obj):
    """Remove our shape keys and their F-curves; the Basis goes only if nothing else is left."""
    names = our_key_names(obj)
    keys = getattr(obj.data, "shape_keys", None)
    if keys is None or KEYS_TAG not in keys:
        return 0
    remove_fcurves(keys, {_key_path(n) for n in names})
    for name in names:
        obj.shape_key_remove(keys.key_blocks[name])
    unmute_user_keys(obj)
    basis_ours = bool(keys.get("intrinsic_morph_basis", False))
    del keys[KEYS_TAG]
    if HANDLES_TAG in keys:
        if len(keys[HANDLES_TAG]) == len(_handle_types(obj.data)):
            _restore_handle_types(obj.data, keys[HANDLES_TAG])
        del keys[HANDLES_TAG]
    if basis_ours and len(keys.key_blocks) == 1:
        obj.shape_key_clear()  # we created the Basis and nothing of the user's remains
    elif "intrinsic_morph_basis" in keys:
        del keys["intrinsic_morph_basis"]
    return 1 if names else 0


def _key_names(count):
    return ["Morph Target" if i == count else f"Morph {i:02d}" for i in range(1, count + 1)]


def _start_differs(job):
    """True when the baked t = 0 shape is not the Basis (anchor Target places the source
    shape at the target's anchor): then a start key holds it, so frame_start shows it."""
    if job.kind != "MESH" or job.source.data.shape_keys is None:
        return False
    basis = io_mesh.shape_key_positions(job.source.data.shape_keys.reference_key)
    start = local_positions(job.source, job.positions[:1])[0]
    scale = max(float(np.ptp(basis, axis=0).max()), 1e-12)
    return float(np.abs(start - basis).max()) > 1e-6 * scale


def _add_mesh_keys(job, names, first=1):
    local = local_positions(job.source, job.positions)
    made = []
    for i, name in enumerate(names, start=first):
        block = job.source.shape_key_add(name=name, from_mix=False)
        io_mesh.set_shape_key_positions(block, local[i])
        made.append(block.name)
    return made, ""


HANDLES_TAG = "intrinsic_morph_handle_types"


def _handle_types(curve):
    """Left and right handle types of every Bezier point, flat (per spline, in order)."""
    values = []
    for spline in curve.splines:  # a loop over splines; points go through foreach_get
        if spline.type == "BEZIER":
            k = len(spline.bezier_points)
            for attr in ("handle_left_type", "handle_right_type"):
                types = np.empty(k, dtype=np.int32)
                spline.bezier_points.foreach_get(attr, types)
                values.extend(types.tolist())
    return values


def _restore_handle_types(curve, values):
    values = np.asarray(values, dtype=np.int32)
    at = 0
    for spline in curve.splines:
        if spline.type == "BEZIER":
            k = len(spline.bezier_points)
            for attr in ("handle_left_type", "handle_right_type"):
                spline.bezier_points.foreach_set(attr, values[at:at + k])
                at += k


def _add_curve_keys(job, names):
    keys = job.source.data.shape_keys
    if HANDLES_TAG not in keys:  # the user's handle types, from before our first bake
        keys[HANDLES_TAG] = _handle_types(job.source.data)
    result = io_curve.write_curve_shape_keys(job.source, job.positions[1:], names, world=True)
    notes = []
    if result["free_handles"]:
        notes.append(f"{result['free_handles']} handles set to Free")
    if result["weights_not_keyed"]:
        notes.append(f"{result['weights_not_keyed']} NURBS weights not keyable (bake Frames)")
    return result["keys"], (" (" + ", ".join(notes) + ")") if notes else ""


def write_shape_keys(job):
    """One key per in-between plus the target on the source, keyed to play over the range.

    The new keys are added before our previous ones are removed: if adding fails, the new
    keys (and a Basis we added) go again and the previous bake stays as it was.
    """
    source = job.source
    created_basis = source.data.shape_keys is None
    handles = _handle_types(source.data) if job.kind == "CURVE" else None
    count = len(job.times) - 1
    wanted = _key_names(count)
    add = _add_curve_keys if job.kind == "CURVE" else _add_mesh_keys
    before = set() if created_basis else {b.name for b in source.data.shape_keys.key_blocks}
    first = 1
    try:
        if created_basis:
            source.shape_key_add(name="Basis", from_mix=False)
        if _start_differs(job):
            first, wanted = 0, ["Morph Start"] + wanted
            names, note = _add_mesh_keys(job, wanted, first=0)
        else:
            names, note = add(job, wanted)
    except Exception:
        keys = source.data.shape_keys
        if created_basis:
            source.shape_key_clear()
        elif keys is not None:
            for block in [b for b in keys.key_blocks if b.name not in before]:
                source.shape_key_remove(block)
        if handles is not None:
            _restore_handle_types(source.data, handles)
        raise
    keys = source.data.shape_keys
    _drop_previous_keys(source, keep=set(names))
    final_names = []
    for name, final in zip(names, wanted):  # the previous keys are gone: take their names
        block = keys.key_blocks[name]
        block.name = final
        final_names.append(block.name)  # unique: a key of the user's may hold the name
    names = final_names
    for name in names:
        block = keys.key_blocks[name]
        block.slider_min, block.slider_max = 0.0, 1.0
    keys[KEYS_TAG] = names
    keys["intrinsic_morph_basis"] = created_basis or bool(keys.get("intrinsic_morph_basis"))
    frames = job.frame_numbers
    for i, name in enumerate(names, start=first):  # a tent: 0 at the neighbours, 1 at its frame
        block = keys.key_blocks[name]
        for j, value in ((i - 1, 0.0), (i, 1.0), (i + 1, 0.0)):
            if 0 <= j <= count:
                block.value = value
                block.keyframe_insert("value", frame=float(frames[j]))
        block.value = 0.0
    set_linear(keys, {_key_path(n) for n in names})
    if getattr(job, "key_objects", None) and all(o == source for o in job.key_objects):
        mute_user_keys(source, job.key_names[1:])  # the morph plays instead of them
    others = [o.name for o in bpy.data.objects if o.data == source.data and o != source]
    if others:  # shape keys live on the data: every object showing it morphs
        note += (f" (its {source.type.lower()} data is shared: {', '.join(sorted(others))} "
                 "morph too)")
    return f"{len(names)} shape keys on '{source.name}'{note}"


MUTED_TAG = "intrinsic_morph_muted"


def mute_user_keys(obj, names):
    """Mute the user's keys a Shape keys bake of them replaced (their own values would add
    to ours); the Key records which, so Clear unmutes exactly those."""
    keys = obj.data.shape_keys
    muted = list(keys.get(MUTED_TAG, []))
    for name in names:
        block = keys.key_blocks.get(name)
        if block is not None and not block.mute:
            block.mute = True
            muted.append(name)
    if muted:
        keys[MUTED_TAG] = muted


def unmute_user_keys(obj):
    keys = obj.data.shape_keys
    if keys is None or MUTED_TAG not in keys:
        return
    for name in keys[MUTED_TAG]:
        block = keys.key_blocks.get(name)
        if block is not None:
            block.mute = False
    del keys[MUTED_TAG]


def _drop_previous_keys(obj, keep):
    """Remove the keys of our previous bake (and their F-curves), but not those in keep."""
    keys = obj.data.shape_keys
    names = [n for n in our_key_names(obj) if n not in keep]
    if names:
        remove_fcurves(keys, {_key_path(n) for n in names})
        for name in names:
            obj.shape_key_remove(keys.key_blocks[name])
