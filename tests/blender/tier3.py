"""Paths and names shared by the tier 3 tests (imported by basename: keep it unique)."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = REPO_ROOT / "scripts"
CHROOT_WRAPPER = SCRIPTS / "blender_in_chroot.sh"
# install-file -r user_default puts the add-on here:
PACKAGE_MODULE = "bl_ext.user_default.intrinsic_morph"
