"""Paths and names shared by the tier 3 tests (imported by basename: keep it unique)."""

import json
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


def scenario_result(run, out):
    """The result of a GUI scenario that wrote ``out/result.json`` and ``out/blender.log``:
    (data, steps by name). Fails with the script's output, the result and the log's tail
    when the run failed or the scenario did not finish."""
    path, log = out / "result.json", out / "blender.log"
    detail = (f"{run.stdout}{run.stderr}\n--- result.json ---\n"
              f"{path.read_text() if path.exists() else '(none)'}\n--- blender.log ---\n"
              f"{log.read_text()[-3000:] if log.exists() else '(none)'}")
    assert run.returncode == 0, detail
    data = json.loads(path.read_text())
    assert "error" not in data and data.get("finished"), detail
    return data, {step["name"]: step for step in data["steps"]}
