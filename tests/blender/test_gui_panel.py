"""GUI check under Xvfb: the sidebar opens on the Morph tab, the panel draws, and the
X screenshot shows it (saved to out/gui/panel.png; docs/screenshots/panel.png when
INTRINSIC_MORPH_SAVE_SCREENSHOT=1)."""

import json

import numpy as np
import pytest
from tier3 import REPO_ROOT, keep_screenshot

SESSION = REPO_ROOT / "tests" / "blender" / "gui_session.sh"
SCENE = REPO_ROOT / "sample_scenes" / "bending_bar.blend"


def read_ppm(path):
    """A binary (P6) PPM, 8 or 16 bits, as an (h, w, 3) float array in 0..255."""
    data = path.read_bytes()
    fields, pos = [], 0
    while len(fields) < 4:  # magic, width, height, maxval; '#' comments allowed
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        fields.append(data[pos:end])
        pos = end
    assert fields[0] == b"P6" and fields[3] in (b"255", b"65535"), fields
    width, height, maxval = int(fields[1]), int(fields[2]), int(fields[3])
    dtype = np.uint8 if maxval == 255 else np.dtype(">u2")
    pixels = np.frombuffer(data, dtype=dtype, count=width * height * 3, offset=pos + 1)
    return pixels.reshape(height, width, 3) * (255.0 / maxval)


@pytest.mark.gui
def test_sidebar_shows_the_morph_panel(blender, installed_user, tmp_path):
    result = blender.run_under_x("sh", SESSION, tmp_path, SCENE,
                                 env={"BLENDER_USER_RESOURCES": str(installed_user)},
                                 timeout=240, check=False)
    log = tmp_path / "blender.log"
    detail = (f"{result.stdout}{result.stderr}\n--- blender.log ---\n"
              f"{log.read_text()[-3000:] if log.exists() else '(none)'}")
    assert result.returncode == 0, detail

    ready = json.loads((tmp_path / "ready.json").read_text())
    assert ready["categories"] == ["Morph"], ready
    version = ".".join(str(v) for v in blender.version)
    lines = (tmp_path / "draw.log").read_text().splitlines()
    assert lines and all(line.startswith("drawn VIEW3D_PT_intrinsic_morph ") for line in lines)
    assert lines[0].split()[2].startswith(version), (lines[0], version)

    image = read_ppm(tmp_path / "screen.ppm")
    assert image.shape == (800, 1280, 3)
    assert image.std() > 10, "the screenshot is blank"
    x, y, w, h = ready["sidebar_xywh"]
    sidebar = image[max(y, 0):y + h, max(x, 0):x + w]
    assert sidebar.size and sidebar.std() > 5, "the sidebar region of the screenshot is uniform"

    keep_screenshot(tmp_path / "screen.png", "panel.png")
