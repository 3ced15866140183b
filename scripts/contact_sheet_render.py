"""A contact sheet of a bake: each baked frame rendered small, tiled in one PNG.

Used by ``batch_bake.py --contact-sheet`` after the baked .blend is written (the camera,
render settings and visibility it changes are never saved). Works headless under
``blender -b`` and the bpy module; images are composed with numpy and written with Blender's
image API. The engine is Workbench when Blender can get an OpenGL context (a display, or
EGL for headless GPU drawing), otherwise Cycles on the CPU (a background Blender without
libEGL aborts in Workbench, it does not raise).
"""

import math
import os
import tempfile

import numpy as np


def choose_engine(requested="AUTO"):
    """'BLENDER_WORKBENCH' or 'CYCLES' for this process (see the module docstring)."""
    if requested != "AUTO":
        return {"WORKBENCH": "BLENDER_WORKBENCH", "CYCLES": "CYCLES"}[requested]
    import ctypes

    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return "BLENDER_WORKBENCH"
    try:
        ctypes.CDLL("libEGL.so.1")
    except OSError:
        return "CYCLES"
    return "BLENDER_WORKBENCH"


def _setup_cycles(scene, camera_direction):
    """Small, quick, lit: CPU, few samples, a sun along the view and a grey world."""
    import bpy
    import mathutils

    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 16
    if hasattr(scene.cycles, "use_denoising"):
        scene.cycles.use_denoising = False
    world = bpy.data.worlds.new("Contact sheet world")
    world.color = (0.25, 0.25, 0.25)
    scene.world = world
    scene.view_settings.view_transform = "Standard"
    sun_data = bpy.data.lights.new("Contact sheet sun", "SUN")
    sun_data.energy = 4.0
    sun = bpy.data.objects.new("Contact sheet sun", sun_data)
    scene.collection.objects.link(sun)
    direction = mathutils.Vector(camera_direction + np.array([0.3, 0.0, 0.6])).normalized()
    sun.rotation_euler = direction.to_track_quat("Z", "Y").to_euler()
    return [sun, sun_data, world]


def baked_frames(options, source=None):
    """Frame numbers of the shapes the bake wrote: source, in-betweens, target.

    Read from the output where it says (the keyframes of our shape keys or of our frame
    objects' visibility: through several keys the frames are not evenly spread), else
    spread over the options' range."""
    import bpy

    keyed = set()
    if source is not None and options["output"] == "SHAPE_KEYS":
        keys = getattr(source.data, "shape_keys", None)
        action = keys.animation_data.action if keys and keys.animation_data else None
        names = list(keys.get("intrinsic_morph_keys", [])) if keys else []
        for fcurve in _fcurves(keys, action):
            if any(fcurve.data_path == f'key_blocks["{n}"].value' for n in names):
                keyed.update(round(p.co[0], 4) for p in fcurve.keyframe_points)
    elif source is not None and options["output"] == "FRAMES":
        for obj in bpy.data.objects:
            if obj.get("intrinsic_morph_kind") == "FRAME" and \
                    obj.get("intrinsic_morph_source") == source.name:
                action = obj.animation_data.action if obj.animation_data else None
                for fcurve in _fcurves(obj, action):
                    if fcurve.data_path == "hide_viewport":
                        keyed.update(round(p.co[0], 4) for p in fcurve.keyframe_points
                                     if p.co[1] == 0.0)
    if keyed:
        return np.array(sorted(keyed))
    return np.linspace(options["frame_start"], options["frame_end"], options["count"] + 2)


def _fcurves(id_data, action):
    """The F-curves of an ID's action (Blender 4.2 actions and 4.4+ layered ones)."""
    if action is None:
        return []
    anim = id_data.animation_data
    if hasattr(action, "layers") and getattr(anim, "action_slot", None) is not None:
        from bpy_extras import anim_utils

        bag = anim_utils.action_get_channelbag_for_slot(action, anim.action_slot)
        return list(bag.fcurves) if bag is not None else []
    return list(getattr(action, "fcurves", []))


def _render_objects(scene, options, source, target):
    """Objects to show: the keyed source, or the frame/cache objects of the bake."""
    if options["output"] == "SHAPE_KEYS":
        keep = {source}
    else:
        keep = {o for o in scene.objects if o.get("intrinsic_morph_source") == source.name}
    return keep


def _make_renderable(objects, size):
    """Give faceless meshes a thin skin and curves a bevel, so Workbench draws them."""
    for obj in objects:
        if obj.type == "MESH" and len(obj.data.polygons) == 0 and len(obj.data.edges):
            modifier = obj.modifiers.new("Contact sheet skin", "SKIN")
            modifier.use_smooth_shade = True
            radii = np.full(len(obj.data.vertices) * 2, 0.015 * size, dtype=np.float32)
            obj.data.skin_vertices[0].data.foreach_set("radius", radii)
        elif obj.type == "CURVE" and obj.data.bevel_depth == 0.0:
            obj.data.bevel_depth = 0.01 * size


def _world_points(objects, depsgraph):
    """World-space vertices of the evaluated objects (curves included, via to_mesh)."""
    points = []
    for obj in objects:
        if obj.hide_render:
            continue
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        flat = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", flat)
        evaluated.to_mesh_clear()
        m = np.array(obj.matrix_world)
        points.append(flat.reshape(-1, 3).astype(float) @ m[:3, :3].T + m[:3, 3])
    return np.vstack(points) if points else np.zeros((1, 3))


def _view_direction(points):
    """Look at flat content face on (along its thin axis), else from the front, above."""
    extent = np.ptp(points, axis=0)
    thin = int(np.argmin(extent))
    if extent[thin] < 0.35 * extent.max():
        direction = {0: np.array([1.0, -0.25, 0.3]), 1: np.array([0.25, -1.0, 0.3]),
                     2: np.array([0.2, -0.45, 1.0])}[thin]
    else:
        direction = np.array([0.35, -1.0, 0.45])
    return direction


def _look_at(direction):
    """Rotation matrix (3, 3) of a camera looking along -direction... towards the origin."""
    back = direction / np.linalg.norm(direction)  # camera +Z points away from the subject
    right = np.cross((0.0, 0.0, 1.0), back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    return np.column_stack([right, up, back])


def render_contact_sheet(path, options, source_name, target_name, tile_size=(160, 120),
                         engine="AUTO"):
    """Render the baked frames of ``source_name`` and tile them into the PNG ``path``."""
    import bpy
    import mathutils

    scene = bpy.context.scene
    source, target = bpy.data.objects[source_name], bpy.data.objects[target_name]
    shown = _render_objects(scene, options, source, target)
    for obj in scene.objects:
        if obj not in shown:
            obj.hide_render = True
    frames = baked_frames(options, source)

    points = []
    for frame in frames:
        scene.frame_set(int(math.floor(frame)), subframe=float(frame - math.floor(frame)))
        points.append(_world_points(shown, bpy.context.evaluated_depsgraph_get()))
    points = np.vstack(points)
    _make_renderable(shown, float(np.linalg.norm(np.ptp(points, axis=0))))
    centre = (points.min(0) + points.max(0)) / 2
    direction = _view_direction(points)
    rotation = _look_at(direction)
    in_view = (points - centre) @ rotation
    width, height = tile_size
    aspect = width / height
    extent = max(np.ptp(in_view[:, 0]), np.ptp(in_view[:, 1]) * aspect, 1e-3)
    camera_data = bpy.data.cameras.new("Contact sheet camera")
    camera_data.type = "ORTHO"
    camera_data.ortho_scale = extent * 1.15
    camera_data.clip_end = 1000.0
    camera = bpy.data.objects.new("Contact sheet camera", camera_data)
    scene.collection.objects.link(camera)
    distance = np.ptp(in_view[:, 2]) + 10.0
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = centre + rotation[:, 2] * distance
    camera.matrix_world = mathutils.Matrix(matrix.tolist())
    scene.camera = camera

    render = scene.render
    extra = []
    if choose_engine(engine) == "CYCLES":
        extra = _setup_cycles(scene, direction)
    else:
        render.engine = "BLENDER_WORKBENCH"
    render.resolution_x, render.resolution_y = width, height
    render.resolution_percentage = 100
    render.film_transparent = False
    render.image_settings.file_format = "PNG"
    render.image_settings.color_mode = "RGBA"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "MATERIAL"
    shading.show_cavity = False

    tiles = []
    with tempfile.TemporaryDirectory(prefix="intrinsic_morph_sheet_") as tmp:
        for k, frame in enumerate(frames):
            scene.frame_set(int(math.floor(frame)), subframe=float(frame - math.floor(frame)))
            render.filepath = os.path.join(tmp, f"frame_{k:03d}.png")
            bpy.ops.render.render(write_still=True)
            image = bpy.data.images.load(render.filepath)
            pixels = np.empty(width * height * 4, dtype=np.float32)
            image.pixels.foreach_get(pixels)
            tiles.append(pixels.reshape(height, width, 4))
            bpy.data.images.remove(image)

    cols = math.ceil(math.sqrt(len(tiles) * height / width)) or 1
    rows = math.ceil(len(tiles) / cols)
    sheet = np.ones((rows * height, cols * width, 4), dtype=np.float32)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, cols)
        y = (rows - 1 - r) * height  # Blender's pixel rows run bottom to top
        sheet[y:y + height, c * width:(c + 1) * width] = tile
    image = bpy.data.images.new("Contact sheet", cols * width, rows * height, alpha=True)
    image.pixels.foreach_set(sheet.ravel())
    image.filepath_raw = os.path.abspath(path)
    image.file_format = "PNG"
    image.save()
    bpy.data.images.remove(image)
    bpy.data.objects.remove(camera)
    bpy.data.cameras.remove(camera_data)
    for block in extra:
        if isinstance(block, bpy.types.Object):
            bpy.data.objects.remove(block)
        elif isinstance(block, bpy.types.Light):
            bpy.data.lights.remove(block)
        elif isinstance(block, bpy.types.World):
            bpy.data.worlds.remove(block)
    return len(tiles)
