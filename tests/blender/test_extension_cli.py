"""Blender's own extension tooling on this project: validate, build, install-file."""

import importlib.util
import json
import tomllib
import zipfile

from tier3 import PACKAGE_MODULE, REPO_ROOT, SCRIPTS


def stage(dest):
    spec = importlib.util.spec_from_file_location("build_extension", SCRIPTS / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.stage_package(dest)


def validate(blender, path):
    result = blender.run(["--factory-startup", "--command", "extension", "validate", path],
                         check=False)
    return result.returncode, result.stdout + result.stderr


def test_validator_accepts_the_manifest(blender, tmp_path):
    code, output = validate(blender, stage(tmp_path / "intrinsic_morph"))
    assert code == 0 and "Success parsing TOML" in output, output


def test_validator_rejects_a_tag_outside_blenders_list(blender, tmp_path):
    # Shows the validator checks what we rely on it for (tags against Blender's list).
    package = stage(tmp_path / "intrinsic_morph")
    manifest = package / "blender_manifest.toml"
    manifest.write_text(manifest.read_text().replace('"Animation"', '"NotABlenderTag"'))
    code, output = validate(blender, package)
    assert code != 0 or "Success parsing TOML" not in output, output
    assert "NotABlenderTag" in output, output


def test_zip_has_manifest_and_package_at_root(built_zip):
    with zipfile.ZipFile(built_zip) as archive:
        names = set(archive.namelist())
        zipped_manifest = tomllib.loads(archive.read("blender_manifest.toml").decode())
    for required in ("blender_manifest.toml", "__init__.py", "core/__init__.py",
                     "blender/__init__.py"):
        assert required in names, f"{required} missing from {built_zip.name}: {sorted(names)}"
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
    source_files = {p.relative_to(REPO_ROOT / "addon").as_posix()
                    for p in (REPO_ROOT / "addon").rglob("*.py") if "__pycache__" not in p.parts}
    assert source_files <= names, f"not zipped: {sorted(source_files - names)}"
    with open(REPO_ROOT / "blender_manifest.toml", "rb") as stream:
        manifest = tomllib.load(stream)
    assert zipped_manifest == manifest
    assert built_zip.name == f"{manifest['id']}-{manifest['version']}.zip"


def test_install_file_installs_and_enables(blender, installed_user, tmp_path):
    package = installed_user / "extensions" / "user_default" / "intrinsic_morph"
    assert (package / "blender_manifest.toml").is_file()
    report = tmp_path / "enabled.json"
    probe = (
        "import bpy, json, sys, addon_utils\n"
        f"name = {PACKAGE_MODULE!r}\n"
        "mod = sys.modules.get(name)\n"
        "json.dump({'enabled': name in bpy.context.preferences.addons,\n"
        "           'loaded': addon_utils.check(name)[1],\n"
        "           'file': getattr(mod, '__file__', None),\n"
        "           'operators': sorted(dir(bpy.ops.intrinsic_morph))},\n"
        f"          open({str(report)!r}, 'w'))\n"
    )
    blender.run(["-b", "--python-exit-code", "1", "--python-expr", probe],
                env={"BLENDER_USER_RESOURCES": str(installed_user)})
    state = json.loads(report.read_text())
    assert state["enabled"] and state["loaded"], state
    assert state["file"] == str(package / "__init__.py")
    assert "bake" in state["operators"], state
