"""Paths and names shared by the tier 3 tests (imported by basename: keep it unique)."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = REPO_ROOT / "scripts"
CHROOT_WRAPPER = SCRIPTS / "blender_in_chroot.sh"
# install-file -r user_default puts the add-on here:
PACKAGE_MODULE = "bl_ext.user_default.intrinsic_morph"


def keep_screenshot(png, name):
    """Copy a GUI check's screenshot to ``out/gui/<name>``, and to ``docs/screenshots/<name>``
    (the README's pictures) when ``INTRINSIC_MORPH_SAVE_SCREENSHOT=1``."""
    import os
    import shutil

    targets = [REPO_ROOT / "out" / "gui"]
    if os.environ.get("INTRINSIC_MORPH_SAVE_SCREENSHOT") == "1":
        targets.append(REPO_ROOT / "docs" / "screenshots")
    for folder in targets:
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy(png, folder / name)
