#!/usr/bin/env python3
"""Build the extension zip: dist/intrinsic_morph-<version>.zip, manifest at the zip root.

The manifest lives at the repository root and the package in ``addon/``, so the build first
stages both into one folder (``build/intrinsic_morph/``: ``blender_manifest.toml`` plus the
contents of ``addon/``), then runs Blender's own builder on it:

- with ``--blender EXE``: ``EXE --command extension build`` (a real Blender), or
- by default: the ``blender_ext.py`` builder shipped inside the ``bpy`` module, run with the
  current Python (``python -m pip install bpy``; the bpy venvs of ``scripts/setup.sh`` have it).

``stage_package(dest)`` is also what the test harness (``tests/bpy/conftest.py``) uses to
enable the add-on from the source tree, so tests and the zip contain the same files.

Usage: python scripts/build_extension.py [--validate-only] [--output-dir DIR] [--blender EXE]
                                         [--stage-dir DIR]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
ADDON_DIR = REPO_ROOT / "addon"
MANIFEST = REPO_ROOT / "blender_manifest.toml"
PACKAGE_ID = "intrinsic_morph"
# Never staged: byte code and editor/test leftovers.
IGNORED = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo", ".pytest_cache", "*.blend1")


def manifest() -> dict:
    """The parsed blender_manifest.toml of the repository."""
    with open(MANIFEST, "rb") as handle:
        return tomllib.load(handle)


def zip_name() -> str:
    """File name Blender's builder gives the package: ``<id>-<version>.zip``."""
    data = manifest()
    return f"{data['id']}-{data['version']}.zip"


def stage_package(dest: Path) -> Path:
    """Copy the manifest and the contents of ``addon/`` into ``dest`` (replaced if present).

    ``dest`` becomes an extension package folder: ``dest/blender_manifest.toml`` and
    ``dest/__init__.py``. Returns ``dest``.
    """
    dest = Path(dest)
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(ADDON_DIR, dest, ignore=IGNORED)
    shutil.copy2(MANIFEST, dest / "blender_manifest.toml")
    if not (dest / "__init__.py").is_file():
        raise RuntimeError(f"staged package {dest} has no __init__.py (is addon/ complete?)")
    return dest


def bpy_builder() -> tuple[Path, Path]:
    """Paths of (blender_ext.py, tags.py) inside the installed bpy module."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError(
            "the bpy module is not installed in this Python "
            f"({sys.executable}); use a bpy venv or pass --blender EXE"
        )
    bpy_dir = Path(list(spec.submodule_search_locations)[0])
    for scripts in sorted(bpy_dir.glob("*/scripts")):
        cli = scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
        tags = scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"
        if cli.is_file():
            return cli, tags
    raise RuntimeError(f"Blender's extension builder (blender_ext.py) not found under {bpy_dir}")


def builder_command(blender: str | None, action: str) -> list[str]:
    """Command that runs the builder's ``action`` (``build`` or ``validate``)."""
    if blender:
        return [blender, "--factory-startup", "--command", "extension", action]
    cli, tags = bpy_builder()
    # Blender's own CLI checks tags against tags.py; do the same with the standalone builder.
    return [sys.executable, str(cli), action, "--valid-tags", str(tags)]


def run(blender: str | None, action: str, *args: str) -> None:
    """Run the builder's ``action`` with ``args``; raise RuntimeError on failure."""
    command = builder_command(blender, action) + list(args)
    print("+", " ".join(command), flush=True)
    result = subprocess.run(command, text=True, capture_output=True)
    sys.stdout.write(result.stdout)
    sys.stderr.write(result.stderr)
    # Blender's builder prints errors but may exit 0 from inside Blender: check both.
    if result.returncode != 0 or "Error" in result.stdout or "Error" in result.stderr:
        raise RuntimeError(f"extension {action} failed (exit {result.returncode})")


def build(output_dir: Path, blender: str | None = None, validate_only: bool = False,
          stage_dir: Path | None = None) -> Path:
    """Stage, validate and (unless validate_only) build. Returns the zip path (or stage dir)."""
    stage = stage_package(stage_dir or REPO_ROOT / "build" / PACKAGE_ID)
    run(blender, "validate", str(stage))
    if validate_only:
        return stage
    output_dir.mkdir(parents=True, exist_ok=True)
    target = output_dir / zip_name()
    target.unlink(missing_ok=True)
    run(blender, "build", "--source-dir", str(stage), "--output-dir", str(output_dir))
    if not target.is_file():
        raise RuntimeError(f"the builder did not write {target}")
    run(blender, "validate", str(target))
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output-dir", type=Path, default=REPO_ROOT / "dist")
    parser.add_argument("--blender", help="a Blender executable (default: the bpy module's builder)")
    parser.add_argument("--stage-dir", type=Path, help="staging folder (default build/intrinsic_morph)")
    parser.add_argument("--validate-only", action="store_true")
    args = parser.parse_args(argv)
    try:
        stage = args.stage_dir.resolve() if args.stage_dir else None
        result = build(args.output_dir.resolve(), args.blender, args.validate_only, stage)
    except (RuntimeError, OSError) as err:
        print(f"build_extension: ERROR: {err}", file=sys.stderr)
        return 1
    print(f"build_extension: {'validated' if args.validate_only else 'built'} {result}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
