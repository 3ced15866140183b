#!/usr/bin/env python3
"""Bake a morph without the GUI, from a real Blender or from the bpy module.

    blender -b scene.blend --python scripts/batch_bake.py -- [OPTIONS]
    python scripts/batch_bake.py scene.blend [OPTIONS]        (a Python with the bpy module)

The add-on is enabled from this source tree the way Blender enables extensions (the package
is staged into a temporary extension repository; ``--use-installed`` uses an already
installed ``bl_ext.*.intrinsic_morph`` instead). Source and target are chosen by object
name, every option of ``intrinsic_morph.bake`` has a flag, ``--output`` writes the baked
scene to a .blend and ``--contact-sheet`` renders the baked frames (Workbench, small) into
one PNG. Exit status 0 on success; otherwise non-zero with a one-line reason on stderr.
"""

import argparse
import importlib.util
import os
import shutil
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
PACKAGE_ID = "intrinsic_morph"
REPO_MODULE = "intrinsic_morph_batch"

# Choices mirror addon/blender/properties.py (kept literal: parsing --help needs no bpy).
METHODS = ("MSI", "LINEAR")
BLENDS = ("LINEAR", "SMOOTHSTEP", "EASE_IN", "EASE_OUT", "EASE_IN_OUT", "CUBIC_BEZIER")
ANCHORS = ("INTERPOLATE", "SOURCE", "TARGET", "FIT")
OUTPUTS = ("SHAPE_KEYS", "FRAMES", "PC2")
CONTINUITY = ("NONE", "G1", "G2")
KEY_SOURCES = ("PAIR", "SHAPE_KEYS", "OBJECTS")
INTERPOLATIONS = ("LINEAR", "SMOOTH", "BSPLINE")


class BatchError(Exception):
    """A reason to stop, printed as one line."""


def in_blender_executable():
    """True under ``blender -b --python`` (argv[0] is Blender), False under ``python``."""
    return not sys.argv[0].endswith(".py")


def script_arguments():
    if "--" in sys.argv:
        return sys.argv[sys.argv.index("--") + 1:]
    return [] if in_blender_executable() else sys.argv[1:]


def parser():
    p = argparse.ArgumentParser(
        prog="batch_bake.py",
        description="Bake Intrinsic Morph in-betweens of two objects of a .blend file.",
        epilog="Under Blender: blender -b scene.blend --python scripts/batch_bake.py -- OPTIONS")
    p.add_argument("scene", nargs="?", help="the .blend to open (optional under blender -b)")
    p.add_argument("--source", default="Source", help="source object name (default Source)")
    p.add_argument("--target", default="Target", help="target object name (default Target)")
    p.add_argument("--output", metavar="BLEND", help="write the baked scene to this .blend")
    p.add_argument("--contact-sheet", metavar="PNG", help="render the baked frames into a PNG")
    p.add_argument("--sheet-engine", choices=("AUTO", "WORKBENCH", "CYCLES"), default="AUTO",
                   help="render engine of the contact sheet (AUTO: Workbench when an OpenGL "
                        "context is possible, else Cycles on the CPU)")
    p.add_argument("--sheet-size", type=int, nargs=2, default=(160, 120), metavar=("W", "H"),
                   help="size of one tile of the contact sheet (default 160 120)")
    g = p.add_argument_group("bake options (intrinsic_morph.bake)")
    g.add_argument("--key-source", choices=KEY_SOURCES, default="PAIR",
                   help="where the keys come from: PAIR (--source, --target), SHAPE_KEYS "
                        "(the shape keys of --source) or OBJECTS (--keys)")
    g.add_argument("--keys", nargs="+", metavar="OBJECT",
                   help="--key-source OBJECTS: the key objects in order")
    g.add_argument("--key-frames", type=int, nargs="+", metavar="FRAME",
                   help="--key-source OBJECTS: the frame of each key (default: spread over "
                        "--frame-start..--frame-end)")
    g.add_argument("--interpolation", choices=INTERPOLATIONS, default="SMOOTH",
                   help="through more than two keys: piecewise LINEAR, SMOOTH (C1, through "
                        "the keys) or BSPLINE (C2, near the keys)")
    g.add_argument("--cyclic", action=argparse.BooleanOptionalAction, default=False,
                   help="the last key runs back into the first (which returns at "
                        "--frame-end)")
    g.add_argument("--method", choices=METHODS, default="MSI")
    g.add_argument("--closure", action=argparse.BooleanOptionalAction, default=True)
    g.add_argument("--blend", choices=BLENDS, default="LINEAR", help="blend function f(t)")
    g.add_argument("--bezier", type=float, nargs=4, metavar=("X1", "Y1", "X2", "Y2"),
                   help="cubic-Bezier f(t) parameters (implies --blend CUBIC_BEZIER)")
    g.add_argument("--anchor", choices=ANCHORS, default="INTERPOLATE")
    g.add_argument("--anchor-vertex", choices=("INDEX", "ACTIVE"), default="INDEX")
    g.add_argument("--anchor-index", type=int, default=0)
    g.add_argument("--frame-start", type=int, default=1)
    g.add_argument("--frame-end", type=int, default=25)
    g.add_argument("--count", type=int, default=5, help="number of in-betweens")
    g.add_argument("--bake-output", choices=OUTPUTS, default="SHAPE_KEYS",
                   help="what the bake writes (the operator's 'output')")
    g.add_argument("--cache-path", help="the .pc2 file (--bake-output PC2)")
    g.add_argument("--continuity", choices=CONTINUITY, default="G1",
                   help="G1/G2 balancing of Bezier curves")
    g.add_argument("--resample", type=int, default=0,
                   help="curves: resample splines whose point counts differ to this many points")
    g.add_argument("--resample-output", choices=("POLY", "BEZIER"), default="POLY",
                   help="curves: spline type of resampled splines")
    g.add_argument("--resample-spacing", choices=("ARC_LENGTH", "PARAMETER"),
                   default="ARC_LENGTH", help="curves: spread resampled points evenly by arc "
                                              "length or by spline parameter")
    g.add_argument("--resample-align", action=argparse.BooleanOptionalAction, default=True,
                   help="curves: rotate the start of resampled cyclic splines to match")
    g.add_argument("--resample-reverse", action=argparse.BooleanOptionalAction, default=True,
                   help="curves: allow the reversed direction when aligning")
    g.add_argument("--use-evaluated", action="store_true", help="bake with modifiers applied")
    g.add_argument("--keep-outputs", action="store_true",
                   help="keep earlier Morph outputs of the source (default: replace them)")
    g.add_argument("--hide-keys", action=argparse.BooleanOptionalAction, default=True,
                   help="Frames / Point cache: hide source and target (default on)")
    p.add_argument("--use-installed", action="store_true",
                   help="use the installed extension instead of this source tree")
    return p


def operator_options(args):
    options = {
        "key_source": args.key_source, "interpolation": args.interpolation,
        "cyclic": args.cyclic, "method": args.method, "closure": args.closure, "blend": args.blend,
        "anchor": args.anchor, "anchor_vertex": args.anchor_vertex,
        "anchor_index": args.anchor_index, "frame_start": args.frame_start,
        "frame_end": args.frame_end, "count": args.count, "output": args.bake_output,
        "continuity": args.continuity, "resample": args.resample,
        "resample_output": args.resample_output, "resample_spacing": args.resample_spacing,
        "resample_align": args.resample_align, "resample_reverse": args.resample_reverse,
        "use_evaluated": args.use_evaluated, "keep_outputs": args.keep_outputs,
        "hide_keys": args.hide_keys,
    }
    if args.bezier:
        options["blend"], options["bezier"] = "CUBIC_BEZIER", tuple(args.bezier)
    if args.cache_path:
        options["cache_path"] = os.path.abspath(args.cache_path)
    return options


# --------------------------------------------------------------------------- extension

def _stage_package(dest):
    path = os.path.join(HERE, "build_extension.py")
    spec = importlib.util.spec_from_file_location("intrinsic_morph_build_extension", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.stage_package(dest)


def enable_extension(use_installed):
    """Enable the add-on; returns a cleanup callable that undoes what this did."""
    import addon_utils
    import bpy

    if use_installed:
        for name in bpy.context.preferences.addons.keys():
            if name.startswith("bl_ext.") and name.endswith("." + PACKAGE_ID):
                return lambda: None
        for module in addon_utils.modules(refresh=True):
            if module.__name__.endswith("." + PACKAGE_ID):
                addon_utils.enable(module.__name__, default_set=True)
                return lambda: None
        raise BatchError("--use-installed: no installed intrinsic_morph extension found")
    for name in list(bpy.context.preferences.addons.keys()):
        if name.startswith("bl_ext.") and name.endswith("." + PACKAGE_ID):
            # An installed copy registers the same operators and scene settings: switch it
            # off for this run (default_set=False: the user's preferences keep it enabled).
            addon_utils.disable(name, default_set=False)
            print(f"batch_bake: using the source tree, not the installed {name}", flush=True)
    repo_dir = tempfile.mkdtemp(prefix="intrinsic_morph_batch_")
    _stage_package(os.path.join(repo_dir, PACKAGE_ID))
    repos = bpy.context.preferences.extensions.repos
    repos.new(name=REPO_MODULE, module=REPO_MODULE, custom_directory=repo_dir,
                     source="USER")
    module_name = f"bl_ext.{REPO_MODULE}.{PACKAGE_ID}"
    errors = []
    addon_utils.enable(module_name, default_set=True, handle_error=errors.append)
    if errors or module_name not in bpy.context.preferences.addons:
        reason = "; ".join(str(e) for e in errors) or "not listed after enabling"
        raise BatchError(f"cannot enable the add-on from {REPO}: {reason}")

    def cleanup():
        # The temporary repo stays registered in memory: removing it crashes the 4.2 bpy
        # module at exit; background Blender does not save preferences, so nothing persists.
        addon_utils.disable(module_name, default_set=True)
        shutil.rmtree(repo_dir, ignore_errors=True)

    return cleanup


# --------------------------------------------------------------------------- steps

def open_scene(path):
    import bpy

    if path is None:
        if not bpy.data.filepath:
            raise BatchError("no scene: give a .blend path (or run blender -b scene.blend)")
        return
    if not os.path.isfile(path):
        raise BatchError(f"scene file not found: {path}")
    if os.path.abspath(path) != os.path.abspath(bpy.data.filepath or ""):
        try:
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path))
        except RuntimeError as err:
            raise BatchError(f"cannot open {path}: {_one_line(err)}") from None


def check_output_writable(path, what):
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise BatchError(f"cannot write {what} {path}: folder {directory} does not exist")
    if not os.access(directory, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise BatchError(f"cannot write {what} {path}: permission denied")


def select_pair(source_name, target_name):
    import bpy

    missing = [n for n in (source_name, target_name) if n not in bpy.data.objects]
    if missing:
        raise BatchError(f"object(s) not found in {bpy.data.filepath or 'the scene'}: "
                         + ", ".join(repr(n) for n in missing))
    view_layer = bpy.context.view_layer
    source, target = bpy.data.objects[source_name], bpy.data.objects[target_name]
    if source == target:
        raise BatchError("source and target are the same object")
    for name, obj in (("source", source), ("target", target)):
        if obj.name not in view_layer.objects:
            raise BatchError(f"{name} {obj.name!r} is not in the view layer of the scene")
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    for obj in view_layer.objects:
        obj.select_set(False)
    source.select_set(True)
    target.select_set(True)
    view_layer.objects.active = target
    # the panel's Source and Target fields, when the .blend has them set, win over the
    # selection: they name the pair too
    settings = bpy.context.scene.intrinsic_morph
    settings.source, settings.target = source, target
    return source, target


def set_key_list(names, frames, args):
    """Fill the scene's Object list of keys (what the panel's list holds)."""
    import bpy

    if not names or len(names) < 2:
        raise BatchError("--key-source OBJECTS: give at least two objects with --keys")
    missing = [n for n in names if n not in bpy.data.objects]
    if missing:
        raise BatchError(f"--keys: object(s) not found: {', '.join(repr(n) for n in missing)}")
    if frames is not None and len(frames) != len(names):
        raise BatchError(f"--key-frames: give one frame per key ({len(names)}), got "
                         f"{len(frames)}")
    if frames is None:
        count = len(names)
        span = args.frame_end - args.frame_start
        frames = [round(args.frame_start + span * i / (count if args.cyclic else count - 1))
                  for i in range(count)]
    settings = bpy.context.scene.intrinsic_morph
    settings.keys.clear()
    for name, frame in zip(names, frames):
        item = settings.keys.add()
        item.object = bpy.data.objects[name]
        item.frame = frame


def select_keys_object(name):
    """Make the object with the shape keys active and the only one selected."""
    import bpy

    if name not in bpy.data.objects:
        raise BatchError(f"object not found in {bpy.data.filepath or 'the scene'}: {name!r}")
    obj = bpy.data.objects[name]
    view_layer = bpy.context.view_layer
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    for other in view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    view_layer.objects.active = obj
    if obj.type in {"MESH", "CURVE", "SURFACE"}:  # the panel's Object field wins otherwise
        bpy.context.scene.intrinsic_morph.source = obj
    return obj


def run_bake(options):
    import bpy

    try:
        result = bpy.ops.intrinsic_morph.bake(**options)
    except RuntimeError as err:  # the operator's report({'ERROR'}) or a failed poll()
        raise BatchError(_one_line(err)) from None
    if result != {"FINISHED"}:
        raise BatchError(f"bake did not finish ({', '.join(sorted(result))})")


def _one_line(err):
    text = " ".join(str(err).split())
    return text[len("Error: "):] if text.startswith("Error: ") else text


def main():
    args = parser().parse_args(script_arguments())
    for path, what in ((args.output, "the .blend"), (args.contact_sheet, "the contact sheet"),
                       (args.cache_path, "the point cache")):
        if path:
            check_output_writable(path, what)
    import bpy

    open_scene(args.scene)
    cleanup = enable_extension(args.use_installed)
    try:
        options = operator_options(args)
        bpy.context.scene.intrinsic_morph.key_source = args.key_source
        if args.key_source == "PAIR":
            select_pair(args.source, args.target)
        elif args.key_source == "SHAPE_KEYS":
            select_keys_object(args.source)
            args.target = args.source
        else:
            set_key_list(args.keys, args.key_frames, args)
            args.source, args.target = args.keys[0], args.keys[-1]
        if options["output"] == "PC2" and "cache_path" not in options:
            base = args.output or bpy.data.filepath
            options["cache_path"] = os.path.splitext(os.path.abspath(base))[0] + ".pc2"
        run_bake(options)
        what = (f"the shape keys of {args.source}" if args.key_source == "SHAPE_KEYS" else
                f"{args.source} -> {args.target}" if args.key_source == "PAIR" else
                " -> ".join(args.keys))
        print(f"batch_bake: baked {what}: "
              f"{bpy.context.scene.intrinsic_morph.report or 'done'}", flush=True)
        if args.output:
            try:
                bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.output), copy=True,
                                            compress=True)
            except RuntimeError as err:
                raise BatchError(f"cannot write {args.output}: {_one_line(err)}") from None
            print(f"batch_bake: wrote {args.output}", flush=True)
        if args.contact_sheet:
            import contact_sheet_render  # noqa: F401  (scripts/ is on sys.path, see below)

            contact_sheet_render.render_contact_sheet(
                args.contact_sheet, options, args.source, args.target, tuple(args.sheet_size),
                engine=args.sheet_engine)
            print(f"batch_bake: wrote {args.contact_sheet}", flush=True)
    finally:
        cleanup()
    return 0


def entry():
    sys.path.insert(0, HERE)
    try:
        code = main()
    except BatchError as err:
        print(f"batch_bake: error: {err}", file=sys.stderr, flush=True)
        code = 1
    except SystemExit as exit_:  # argparse: --help (0) or a usage error (2)
        code = exit_.code if isinstance(exit_.code, int) else 2
    sys.stdout.flush()
    sys.exit(code)  # under blender -b too: Blender exits with this status


if __name__ == "__main__":
    entry()
