"""Child process of test_extension_install.py: install a zip as a user would, then bake.

    python install_zip_child.py ZIP REPORT.json     (a Python with the bpy module)

With BLENDER_USER_RESOURCES in a fresh temp dir (set by the parent), it adds a local user
repository, installs ZIP with ``extensions.package_install_files`` (what Preferences >
Get Extensions > Install from Disk runs) with enable-on-install, checks the add-on is
enabled from the repository folder, and bakes a straight-line morph of a cube into a
moved copy with ``intrinsic_morph.bake``. Writes what it saw to REPORT.json.
"""

import json
import os
import sys
import tempfile

zip_path, report_path = sys.argv[1], sys.argv[2]
import bpy  # noqa: E402  (after the parent set BLENDER_USER_RESOURCES)
import numpy as np  # noqa: E402

REPO = "install_test"
report = {"version": bpy.app.version_string}
repo_dir = tempfile.mkdtemp(prefix="intrinsic_morph_repo_", dir=os.environ["BLENDER_USER_RESOURCES"])
bpy.context.preferences.extensions.repos.new(
    name=REPO, module=REPO, custom_directory=repo_dir, source="USER")
report["install"] = sorted(bpy.ops.extensions.package_install_files(
    filepath=zip_path, repo=REPO, enable_on_install=True))
module_name = f"bl_ext.{REPO}.intrinsic_morph"
module = sys.modules.get(module_name)
report["enabled"] = module_name in bpy.context.preferences.addons
report["file"] = getattr(module, "__file__", None)
report["repo_dir"] = repo_dir
report["operators"] = sorted(dir(bpy.ops.intrinsic_morph))

bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
bpy.ops.mesh.primitive_cube_add()
source = bpy.context.object
source.name = "Source"
target = source.copy()
target.data = source.data.copy()
target.name = "Target"
bpy.context.collection.objects.link(target)
co = np.empty(len(target.data.vertices) * 3)
target.data.vertices.foreach_get("co", co)
co = co.reshape(-1, 3)
moved = co * [2.0, 1.0, 0.5] + [0.0, 0.0, 1.0]  # a stretched, lifted box: same topology
target.data.vertices.foreach_set("co", moved.ravel())
source.select_set(True)
target.select_set(True)
bpy.context.view_layer.objects.active = target
report["bake"] = sorted(bpy.ops.intrinsic_morph.bake(method="LINEAR", count=3))
keys = source.data.shape_keys
blocks = [] if keys is None else [b for b in keys.key_blocks if b != keys.reference_key]
report["keys"] = [b.name for b in blocks]
# Each straight-line key must be (1 - t) co + t moved for some t in (0, 1].
fits = []
for block in blocks:
    k = np.empty(len(block.data) * 3)
    block.data.foreach_get("co", k)
    k = k.reshape(-1, 3)
    t = float(np.sum((k - co) * (moved - co)) / np.sum((moved - co) ** 2))
    fits.append({"t": t, "residual": float(np.abs(k - (co + t * (moved - co))).max())})
report["fits"] = fits
with open(report_path, "w") as stream:
    json.dump(report, stream, indent=1)
