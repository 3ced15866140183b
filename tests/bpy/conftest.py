"""Tier 2 harness: the bpy module with the add-on enabled the way Blender enables extensions.

Run with a bpy venv (``scripts/setup.sh`` creates them)::

    ~/.cache/intrinsic-morph/venvs/bpy-5.0.1/bin/python -m pytest tests/bpy -q

Before ``bpy`` is imported this file points ``BLENDER_USER_RESOURCES`` at a fresh temp dir,
so no test sees or changes the user's real preferences. Fixtures:

``extension`` (session)
    Stages ``blender_manifest.toml`` + the contents of ``addon/`` (the same files the zip
    gets, ``scripts/build_extension.py: stage_package``) into a folder ``intrinsic_morph``
    inside a temporary extension repository (registered with ``custom_directory``), then
    ``addon_utils.enable("bl_ext.<repo>.intrinsic_morph")``. Returns an ``Extension`` with
    ``module_name`` (``bl_ext.intrinsic_morph_tests.intrinsic_morph``), ``module`` (the
    imported package), ``package_dir`` and ``repo_dir``. Enabling errors fail the session
    with the add-on's traceback.

``empty_scene`` (function)
    Uses ``extension``; loads the factory startup file with no objects
    (``wm.read_homefile(use_empty=True, use_factory_startup=True)``: unlike
    ``wm.read_factory_settings`` it keeps the preferences, so the extension repo and the
    add-on stay enabled; if an earlier test did reset the preferences, the add-on is
    enabled again), checks the add-on's operators are still registered, and returns
    ``bpy.context.scene``. Use it in every test that touches scene data.

``addon_operators`` (session)
    The ``bpy.ops.intrinsic_morph`` operator names registered by the add-on, e.g. ``{"bake"}``.

Test modules should not ``import conftest`` (module names clash across tiers): use the
fixtures, and ``bpy.app.version`` for version checks.
"""

from __future__ import annotations

import atexit
import importlib.util
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
REPO_MODULE = "intrinsic_morph_tests"  # the temp repo: add-on is bl_ext.<REPO_MODULE>.intrinsic_morph
PACKAGE_ID = "intrinsic_morph"
OPERATOR_NAMESPACE = "intrinsic_morph"

if "bpy" in sys.modules:
    raise RuntimeError(
        "bpy was imported before tests/bpy/conftest.py could set BLENDER_USER_RESOURCES; "
        "do not import bpy in tests/conftest.py or in plugins"
    )

_TEMP_ROOT = Path(tempfile.mkdtemp(prefix="intrinsic_morph_bpy_"))
USER_RESOURCES = _TEMP_ROOT / "user"
os.environ["BLENDER_USER_RESOURCES"] = str(USER_RESOURCES)
atexit.register(shutil.rmtree, _TEMP_ROOT, ignore_errors=True)

try:
    import bpy  # noqa: E402  (must follow BLENDER_USER_RESOURCES)

    if not hasattr(bpy, "app"):  # tests/bpy itself, imported as a namespace package
        raise ImportError("no module named 'bpy' (found only the tests/bpy folder)")
    import addon_utils  # noqa: E402
except ImportError as err:  # a tier that cannot run fails, it never skips
    raise ImportError(
        f"tier 2 (tests/bpy) needs the bpy module, but {sys.executable} cannot import it "
        f"({err}). Run it with a bpy venv: "
        "~/.cache/intrinsic-morph/venvs/bpy-5.0.1/bin/python -m pytest tests/bpy "
        "(bash scripts/setup.sh --tiers bpy creates it)"
    ) from err

BPY_VERSION = tuple(bpy.app.version)


def _load_build_script():
    path = REPO_ROOT / "scripts" / "build_extension.py"
    spec = importlib.util.spec_from_file_location("intrinsic_morph_build_extension", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@dataclass
class Extension:
    """The add-on as enabled for the test session."""

    module_name: str
    module: object
    package_dir: Path
    repo_dir: Path
    user_resources: Path = USER_RESOURCES

    @staticmethod
    def operators() -> set[str]:
        """Operator names currently registered under ``bpy.ops.intrinsic_morph``."""
        return registered_operators()


def registered_operators() -> set[str]:
    """Names of the operators currently in ``bpy.ops.intrinsic_morph``."""
    return set(dir(getattr(bpy.ops, OPERATOR_NAMESPACE)))


def enable_from_source_tree(repo_dir: Path, repo_module: str = REPO_MODULE) -> Extension:
    """Stage the source tree into ``repo_dir/intrinsic_morph`` and enable it as an extension."""
    build = _load_build_script()
    package_dir = build.stage_package(repo_dir / PACKAGE_ID)
    repos = bpy.context.preferences.extensions.repos
    if not any(repo.module == repo_module for repo in repos):
        repos.new(
            name=repo_module,
            module=repo_module,
            custom_directory=str(repo_dir),
            source="USER",
        )
    module_name = f"bl_ext.{repo_module}.{PACKAGE_ID}"
    errors = []
    module = addon_utils.enable(module_name, default_set=True, handle_error=errors.append)
    if errors or module is None:
        detail = "".join(f"\n  {type(e).__name__}: {e}" for e in errors) or " (no error reported)"
        raise RuntimeError(f"enabling {module_name} from {package_dir} failed:{detail}")
    if module_name not in bpy.context.preferences.addons:
        raise RuntimeError(f"{module_name} imported but is not listed in Preferences > Add-ons")
    return Extension(module_name, module, package_dir, repo_dir)


@pytest.fixture(scope="session")
def extension():
    """The add-on enabled from the source tree as ``bl_ext.intrinsic_morph_tests.intrinsic_morph``."""
    ext = enable_from_source_tree(_TEMP_ROOT / "repo")
    yield ext
    addon_utils.disable(ext.module_name, default_set=True)


@pytest.fixture(scope="session")
def addon_operators(extension):
    """The operator names the add-on registered (``bpy.ops.intrinsic_morph.*``)."""
    return registered_operators()


@pytest.fixture
def empty_scene(extension, addon_operators):
    """A factory startup scene with no objects; the add-on stays enabled."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    if extension.module_name not in bpy.context.preferences.addons:
        # An earlier test reset the preferences (wm.read_factory_settings drops the temp
        # repo and disables the add-on): register and enable it again, the same way.
        extension.module = enable_from_source_tree(extension.repo_dir).module
    missing = addon_operators - registered_operators()
    if missing or extension.module_name not in bpy.context.preferences.addons:
        pytest.fail(f"resetting the scene unregistered the add-on (missing operators: {missing})")
    assert len(bpy.data.objects) == 0, "the empty factory scene still has objects"
    return bpy.context.scene
