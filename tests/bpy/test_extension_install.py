"""The built zip installs like Install from Disk in the bpy module and its operator runs.

Runs in the tier 2 Python (bpy 5.0.1, and 4.2.23 in the compatibility run): builds the zip
with the bpy module's own builder (scripts/build_extension.py), then installs it in a child
process with a fresh BLENDER_USER_RESOURCES, apart from the source-tree extension that the
other tier 2 tests enable (two copies of one add-on cannot be registered at once).
"""

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
CHILD = Path(__file__).with_name("install_zip_child.py")


@pytest.fixture(scope="module")
def built_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    stage = tmp_path_factory.mktemp("stage") / "intrinsic_morph"
    result = subprocess.run(
        [sys.executable, str(REPO_ROOT / "scripts" / "build_extension.py"),
         "--output-dir", str(out), "--stage-dir", str(stage)],
        text=True, capture_output=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    zips = list(out.glob("intrinsic_morph-*.zip"))
    assert len(zips) == 1, zips
    return zips[0]


def test_zip_root_holds_manifest_and_package(built_zip):
    names = zipfile.ZipFile(built_zip).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names, names
    assert not any(n.startswith("addon/") for n in names), "package not at the zip root"


def test_install_from_disk_enables_and_bakes(built_zip, tmp_path):
    user = tmp_path / "user"
    user.mkdir()
    report_path = tmp_path / "report.json"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    result = subprocess.run([sys.executable, str(CHILD), str(built_zip), str(report_path)],
                            env=env, text=True, capture_output=True, timeout=300)
    assert result.returncode == 0 and report_path.is_file(), result.stdout + result.stderr
    report = json.loads(report_path.read_text())
    assert report["install"] == ["FINISHED"], report
    assert report["enabled"], report
    assert report["file"] == str(Path(report["repo_dir"]) / "intrinsic_morph" / "__init__.py")
    assert "bake" in report["operators"]
    assert report["bake"] == ["FINISHED"], report
    ts = [f["t"] for f in report["fits"]]
    assert len([t for t in ts if 0 < t < 1 - 1e-6]) == 3, report["fits"]
    assert ts == sorted(ts)
    assert max(f["residual"] for f in report["fits"]) < 1e-5, report["fits"]
    assert "Traceback" not in result.stderr, result.stderr
