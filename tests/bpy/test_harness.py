"""The tier 2 harness itself: the add-on is an enabled extension and resets keep it alive."""

import os
import tempfile
from pathlib import Path

import addon_utils
import bpy

REPO_MODULE = "intrinsic_morph_tests"


def test_user_resources_are_a_temp_dir(extension):
    assert os.environ["BLENDER_USER_RESOURCES"] == str(extension.user_resources)
    assert Path(tempfile.gettempdir()) in extension.user_resources.parents
    config = Path(bpy.utils.user_resource("CONFIG"))
    assert extension.user_resources in config.parents
    assert not str(config).startswith(str(Path.home()))


def test_enabled_as_extension_from_temp_repo(extension):
    assert extension.module_name == f"bl_ext.{REPO_MODULE}.intrinsic_morph"
    assert extension.module.__name__ == extension.module_name
    assert Path(extension.module.__file__).parent == extension.package_dir
    assert (extension.package_dir / "blender_manifest.toml").is_file()
    assert extension.module_name in bpy.context.preferences.addons
    assert addon_utils.check(extension.module_name) == (True, True)
    repo = next(r for r in bpy.context.preferences.extensions.repos if r.module == REPO_MODULE)
    assert Path(repo.directory) == extension.repo_dir


def test_addon_registers_operators(addon_operators):
    assert "bake" in addon_operators


def test_empty_scene_is_empty_and_keeps_operators(empty_scene, addon_operators):
    assert len(bpy.data.objects) == 0
    assert empty_scene == bpy.context.scene
    bpy.ops.mesh.primitive_cube_add()
    assert len(bpy.data.objects) == 1


def test_second_empty_scene_drops_previous_objects(empty_scene, extension, addon_operators):
    # Runs after the test above added a cube: the reset must have removed it.
    assert len(bpy.data.objects) == 0
    assert extension.operators() >= addon_operators
