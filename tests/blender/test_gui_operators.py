"""The operators in a real Blender window under Xvfb (not -b): undo and redo of Bake and
Clear, the modal bake (progress, Esc cancels and writes nothing, a full run writes the keys),
the live preview against core.blend_mesh, and a screenshot of the panel with the last report.

Each test runs one scenario of gui_scenarios.py through gui_scenario.sh; Blender records
what it saw in result.json and the assertions are made here.
"""

import json

import numpy as np
import pytest
from test_gui_panel import read_ppm
from tier3 import REPO_ROOT, keep_screenshot, scenario_result

HERE = REPO_ROOT / "tests" / "blender"
SCENE = REPO_ROOT / "sample_scenes" / "bending_bar.blend"


def run_scenario(blender, installed_user, out, scenario, scene=None, env=None):
    args = [HERE / "gui_scenario.sh", out, scenario] + ([scene] if scene else [])
    result = blender.run_under_x("sh", *args, timeout=240, check=False,
                                 env=dict(env or {}, BLENDER_USER_RESOURCES=str(installed_user)))
    return scenario_result(result, out)


def ours(state, name="Source"):
    keys = state["objects"][name]["keys"]
    return [] if keys is None else [k[0] for k in keys]


@pytest.mark.gui
def test_undo_and_redo_of_bake_and_clear(blender, installed_user, tmp_path):
    _, steps = run_scenario(blender, installed_user, tmp_path, "undo", SCENE)
    before = steps["before"]["state"]
    baked = steps["bake"]["state"]
    cleared = steps["clear"]["state"]
    assert steps["bake"]["returned"] == ["FINISHED"]
    assert before["objects"]["Source"]["keys"] is None
    assert ours(baked) == ["Basis", "Morph 01", "Morph 02", "Morph 03", "Morph Target"], baked
    assert baked["objects"]["Source"]["key_fcurves"], "the baked keys are not animated"
    # The user's own data survive the bake...
    for field in ("modifiers", "materials", "positions", "data"):
        assert baked["objects"]["Source"][field] == before["objects"]["Source"][field], field
    assert baked["objects"]["Target"] == before["objects"]["Target"]
    # ...undo gives back exactly the scene before the bake, redo exactly the bake.
    assert steps["bake undone"]["state"] == before
    assert steps["bake redone"]["state"] == baked
    assert steps["clear"]["returned"] == ["FINISHED"]
    assert cleared["objects"]["Source"]["keys"] is None
    assert cleared["objects"]["Source"]["modifiers"] == ["User bevel"]
    assert steps["clear undone"]["state"] == baked
    assert steps["clear redone"]["state"] == cleared


@pytest.mark.gui
def test_modal_bake_shows_progress_esc_cancels_and_a_full_run_writes(
        blender, installed_user, tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "modal")
    before = steps["before"]["state"]
    assert steps["before"]["vertices"] == 61 * 61
    assert steps["invoke"]["returned"] == ["RUNNING_MODAL"]
    # a pair this small is read in invoke itself (no redraw saying "Reading meshes" first:
    # test_the_panel_says_what_a_click_does... has the bigger pair that gets one)
    assert steps["before"]["vertices"] <= steps["invoke"]["read_in_invoke_vertices"]
    assert steps["invoke"]["phase_after_invoke"] == "Preparing the morph", steps["invoke"]
    running, after_esc = steps["running"], steps["after esc"]
    assert running["modal"] is not None, "this Blender has no Window.modal_operators"
    assert "INTRINSIC_MORPH_OT_bake" in running["modal"], running["modal"]
    assert "INTRINSIC_MORPH_OT_bake" not in after_esc["modal"], after_esc["modal"]
    # The panel's progress: the phase, and once computing, frame n of N.
    progress = running["progress"]
    assert progress.get("phase") in {"Reading meshes", "Preparing the morph", "Computing"}, \
        progress
    frames = 60 + 2
    assert progress["total"] in (0, frames), progress
    if progress["phase"] == "Computing":
        assert 0 < progress["done"] <= frames and progress["left"] is not None, progress
    # Nothing written while it ran, nothing after Esc: the scene is as it was.
    assert running["state"] == before
    assert after_esc["state"] == before
    # The status bar shows the progress text while it runs (it differs from before/after).
    status = slice(-26, None)
    shot_before = read_ppm(tmp_path / "before.ppm")[status]
    shot_running = read_ppm(tmp_path / "running.ppm")[status]
    assert np.abs(shot_running - shot_before).mean() > 1.0, "the status bar did not change"
    # The same bake left alone runs to the end, takes longer than the Esc came after
    # (so Esc did interrupt a running bake), and writes the keys with their report.
    completed = steps["completed"]
    assert completed["finished_after"] > after_esc["esc_after"], (completed, after_esc)
    keys = ours(completed["state"])
    assert len(keys) == 60 + 2 and keys[0] == "Basis" and keys[-1] == "Morph Target", keys
    assert completed["state"]["objects"]["Source"]["key_fcurves"]
    assert completed["report"], "no quality report on the panel after the bake"
    assert "INTRINSIC_MORPH_OT_bake" not in completed["modal"]


@pytest.mark.gui
def test_live_preview_matches_blend_mesh_and_leaves_nothing(blender, installed_user, tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "preview", SCENE)
    options = steps["before"]["options"]
    assert options["method"] == "MSI" and options["closure"] and options["blend"] == "LINEAR"
    assert options["anchor"] == "INTERPOLATE" and not options["use_evaluated"], options
    on = steps["toggle on"]
    assert on["returned"] == ["FINISHED"] and on["active"] and len(on["preview"]) == 1, on
    for check in data["checks"]:
        # What the engine gives for the slider's sequence of t, written exactly (placement).
        assert check["replay_error"] < 1e-6 * check["scale"], check
        # The in-between at t; the closure is solved to a relative tolerance of 1e-3 from a
        # warm start (the previous t), so a fresh solve differs by about that much.
        assert check["max_error"] < 5e-3 * check["scale"], check
    moved = {c["t"]: c["moved_from_source"] for c in data["checks"]}
    assert moved[0.0] < 1e-5 and moved[0.75] > 0.1, moved  # the copy did follow t
    off = steps["toggle off"]
    assert off["returned"] == ["FINISHED"] and not off["active"] and off["preview"] == []
    assert off["state"] == steps["before"]["state"], "the preview left something behind"


@pytest.mark.gui
def test_panel_screenshot_shows_the_last_report(blender, installed_user, tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "report", SCENE)
    assert steps["bake"]["returned"] == ["FINISHED"]
    assert steps["bake"]["report"], "the bake left no report for the panel"
    assert data["ready"], "the Morph tab never opened"
    ready = json.loads((tmp_path / "ready.json").read_text())
    image = read_ppm(tmp_path / "screen.ppm")
    x, y, w, h = ready["sidebar_xywh"]
    sidebar = image[max(y, 0):y + h, max(x, 0):x + w]
    assert sidebar.size and sidebar.std() > 5, "the sidebar region of the screenshot is uniform"
    # Against the same panel before the bake: rows in the lower part changed (the report
    # box sits below the options; the top may gain the note that a re-bake replaces it).
    before = read_ppm(tmp_path / "before.ppm")[max(y, 0):y + h, max(x, 0):x + w]
    changed = np.flatnonzero(np.abs(sidebar - before).mean(axis=(1, 2)) > 2.0)
    assert changed.size > 40, "the panel did not change after the bake (no report drawn?)"
    assert changed.max() > 0.5 * len(sidebar), ("no change in the lower panel", changed.max())
    keep_screenshot(tmp_path / "screen.png", "panel_report.png")


def crop(image, xywh):
    x, y, w, h = xywh
    return image[max(y, 0):y + h, max(x, 0):x + w]


def changed_pixels(a, b):
    """The fraction of the pixels of two same-sized screenshot crops that differ visibly
    (by more than 24 of 255 in a channel)."""
    return float((np.abs(a - b).max(axis=2) > 24).mean())


@pytest.mark.gui
def test_undo_after_stop_preview_does_not_bring_the_preview_back(blender, installed_user,
                                                                  tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "undo_preview", SCENE)
    assert steps["preview on"]["preview"] and steps["preview on"]["active"]
    assert steps["preview off"]["preview"] == [] and not steps["preview off"]["active"]
    assert steps["bake"]["returned"] == ["FINISHED"]
    undone = steps["bake undone"]
    assert undone["preview"] == [] and not undone["active"], undone
    assert not any(undone["hidden"].values()), undone["hidden"]  # the source shows again
    assert ours(undone["state"]) == [], "the undo did not undo the bake"
    # On screen: the viewport after the undo looks as it did before the preview (the
    # source where it was, no preview copy), not as it did while the preview showed t=0.3.
    assert data["ready"], "the Morph tab never opened"
    viewport = steps["before"]["viewport_xywh"]
    before = crop(read_ppm(tmp_path / "before_preview.ppm"), viewport)
    previewing = changed_pixels(crop(read_ppm(tmp_path / "preview_on.ppm"), viewport), before)
    after = changed_pixels(crop(read_ppm(tmp_path / "undo_after_stop_preview.ppm"), viewport),
                           before)
    assert previewing > 0.002, ("the preview did not show in the viewport", previewing)
    assert after < 0.1 * previewing, ("the viewport after the undo is not as before the "
                                      "preview", after, previewing)
    keep_screenshot(tmp_path / "undo_after_stop_preview.png", "undo_after_stop_preview.png")


@pytest.mark.gui
def test_edit_mode_on_the_source_keeps_the_direction_of_the_morph(blender, installed_user,
                                                                  tmp_path):
    _, steps = run_scenario(blender, installed_user, tmp_path, "edit_pair", SCENE)
    back = steps["back in object mode"]
    assert back["mode"] == "OBJECT" and back["active"] == "Source", back
    assert steps["bake"]["returned"] == ["FINISHED"]
    assert steps["bake"]["baked_on"] == ["Source"], steps["bake"]


@pytest.mark.gui
def test_anchor_picker_takes_the_clicked_vertex_and_keeps_the_selection(blender,
                                                                        installed_user,
                                                                        tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "pick", SCENE)
    picked = steps["picked"]
    assert picked["returned"] == ["RUNNING_MODAL"], picked
    assert picked["gap"] > 4, "no vertex stands apart on screen"
    assert (picked["anchor_vertex"], picked["anchor_index"]) == ("INDEX", picked["vertex"])
    assert picked["active"] == "Target" and picked["mode"] == "OBJECT"
    assert picked["selected"] == ["Source", "Target"]
    # On screen: while the picker waits, the status bar says what to click; after the
    # click the viewport is as before (same selection outlines, still Object Mode) and in
    # the sidebar only the Anchor index field changed (one row of widgets).
    assert data["ready"], "the Morph tab never opened"
    before = read_ppm(tmp_path / "before_pick.ppm")
    picking = read_ppm(tmp_path / "picking.ppm")
    after = read_ppm(tmp_path / "anchor_picker.ppm")
    status = (slice(-26, None), slice(None))
    assert changed_pixels(picking[status], before[status]) > 0.01, "no prompt in the status bar"
    viewport = picked["viewport_xywh"]
    assert changed_pixels(crop(after, viewport), crop(before, viewport)) < 1e-3
    sidebar_xywh = json.loads((tmp_path / "ready.json").read_text())["sidebar_xywh"]
    sidebar_before, sidebar_after = crop(before, sidebar_xywh), crop(after, sidebar_xywh)
    rows = np.flatnonzero((np.abs(sidebar_after - sidebar_before).max(axis=2) > 24).any(axis=1))
    assert rows.size and rows.max() - rows.min() < 24 * picked["ui_scale"], ("not one row changed", rows)
    keep_screenshot(tmp_path / "anchor_picker.png", "anchor_picker.png")


@pytest.mark.gui
def test_keys_panel_draws_and_a_keys_bake_undoes(blender, installed_user, tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "keys",
                               REPO_ROOT / "sample_scenes" / "bending_arm_keys.blend")
    assert data["ready"], "the Morph tab did not open"
    assert not data["draw_errors"], data["draw_errors"][0]
    assert data["draws"].get("OBJECTS") and data["draws"].get("SHAPE_KEYS"), data["draws"]
    # Add Selected: the selected Source, then the active Target, spread over 1..25
    assert data["list"] == [["Source", 1], ["Target", 25]], data["list"]
    before, baked = steps["before"]["state"], steps["bake"]["state"]
    assert steps["bake"]["returned"] == ["FINISHED"]
    assert "Edges off by" in steps["bake"]["report"]
    assert ours(baked) == ["Basis", "Bend 120", "Bend 240", "Bend 360", "Morph 01",
                           "Morph 02", "Morph 03", "Morph 04", "Morph 05", "Morph Target"]
    assert steps["bake undone"]["state"] == before
    assert steps["bake redone"]["state"] == baked



def text_rows(image, x0):
    """Rows of text in an (h, w, 3) screenshot crop, right of column x0: (top, bottom,
    width in pixels from the first to the last bright column) per band of rows with
    label-coloured pixels (the default theme draws text light on dark grey)."""
    bright = image[:, x0:].sum(axis=2) > 450
    rows, top = [], None
    for y, any_bright in enumerate(np.append(bright.any(axis=1), False)):
        if any_bright and top is None:
            top = y
        elif not any_bright and top is not None:
            columns = np.flatnonzero(bright[top:y].any(axis=0))
            rows.append((top, y, int(columns.max() - columns.min() + 1)))
            top = None
    return rows


@pytest.mark.gui
def test_panel_wraps_its_warnings_to_the_sidebar_and_shows_the_bake_progress(
        blender, installed_user, tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "panel_states", SCENE)
    assert data["ready"], "the Morph tab never opened"
    warnings = steps["warnings"]
    scale, width = warnings["ui_scale"], warnings["sidebar_width"]
    assert len(warnings["warnings"]) == 3, warnings["warnings"]  # modifier, output, frames
    x, y, w, h = json.loads((tmp_path / "ready.json").read_text())["sidebar_xywh"]
    shot = read_ppm(tmp_path / "panel_warnings.ppm")[max(y, 0):y + h, max(x, 0):x + w]
    assert shot.size and shot.std() > 5, "the sidebar region of the screenshot is uniform"
    drawn = {call["text"]: call for call in warnings["wrapped"]}
    lines = []
    for text in warnings["warnings"]:
        call = drawn[text]  # each warning drawn wrapped, whole, at the sidebar's width
        assert " ".join(call["lines"]) == text and call["region_width"] == width, call
        assert len(call["lines"]) > 1, call  # none of them fits one line of the sidebar
        lines += zip(call["lines"], call["widths"])
    # On screen, the warnings' lines follow each other, each as long as the UI font makes
    # it (blf): a line Blender had to cut ("...") is drawn shorter. Text starts 47 px into
    # the region at scale 1, right of the boxes' icons; bits under 10 px are no text.
    rows = [row for row in text_rows(shot, int(44 * scale)) if row[2] >= 10]

    def drawn_from(i):
        return all(abs(rows[i + k][2] - px) <= 4 for k, (_, px) in enumerate(lines))

    assert any(drawn_from(i) for i in range(len(rows) - len(lines) + 1)), (lines, rows)
    keep_screenshot(tmp_path / "panel_warnings.png", "panel_warnings.png")

    progress = steps["progress"]
    assert progress["returned"] == ["RUNNING_MODAL"], progress
    computing = [d for d in progress["progress_draws"] if d.get("phase") == "Computing"]
    assert computing, progress["progress_draws"]  # the panel drew frame n of N
    assert all(0 < d["done"] <= d["total"] == 121 and d["left"] is not None
               for d in computing), computing
    assert "INTRINSIC_MORPH_OT_bake" not in progress["modal"], "Esc did not end the bake"
    # Esc came while frames were being computed: nothing of the bake was written.
    assert progress["state"] == steps["before bake"]["state"]
    before = read_ppm(tmp_path / "before_bake.ppm")[max(y, 0):y + h, max(x, 0):x + w]
    running = read_ppm(tmp_path / "bake_progress.ppm")[max(y, 0):y + h, max(x, 0):x + w]
    changed = np.flatnonzero(np.abs(running - before).mean(axis=(1, 2)) > 2.0)
    assert changed.size > 10, "the sidebar looks the same while the bake runs"
    keep_screenshot(tmp_path / "bake_progress.png", "bake_progress.png")


@pytest.mark.gui
def test_redo_panel_in_betweens_reach_the_sidebar_and_the_next_bake(blender, installed_user,
                                                                   tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "redo", SCENE)
    assert data["ready"], "the Morph tab never opened"
    baked = steps["baked"]
    assert baked["returned"] == ["RUNNING_MODAL"] and baked["count"] == 3, baked
    assert len(baked["keys"]) == 3 + 2, baked  # Basis, 3 in-betweens, Target
    assert steps["f9"]["popup"], "F9 opened no redo panel over the viewport"
    found = steps["field found"]
    assert found["row"] is not None, ("no field of the redo panel holds In-betweens 3", found)
    # The redo panel re-baked with 11 in-betweens (what it shows is the operator's run)...
    redone = steps["redone"]
    assert redone["last_operator"] == ["INTRINSIC_MORPH_OT_bake"], redone
    assert len(redone["keys"]) == 11 + 2, redone["keys"]
    # ...the sidebar's In-betweens follows it, and the next Bake uses it.
    assert redone["count"] == 11, redone
    after = steps["next bake"]
    assert after["returned"] == ["RUNNING_MODAL"] and after["count"] == 11, after
    assert len(after["keys"]) == 11 + 2, after["keys"]
    keep_screenshot(tmp_path / "redo_panel.png", "redo_panel.png")


@pytest.mark.gui
def test_eyedropper_of_the_target_field_sets_it_and_keeps_the_selection(blender,
                                                                       installed_user,
                                                                       tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "eyedropper", SCENE)
    assert data["ready"], "the Morph tab never opened"
    found = steps["field found"]
    assert found["row"] is not None, ("no field of the sidebar holds 'Target'", found)
    picked = steps["picked"]
    # The field took the clicked object; the selection and the active object did not change.
    assert (picked["source"], picked["target"]) == ("Source", "Other"), picked
    assert picked["selected"] == ["Source", "Target"] and picked["active"] == "Target", picked
    assert picked["mode"] == "OBJECT"
    # On screen: the viewport is as before the pick (same outlines: nothing got selected).
    viewport = found["viewport_xywh"]
    before = crop(read_ppm(tmp_path / "before_eyedropper.ppm"), viewport)
    after = crop(read_ppm(tmp_path / "eyedropper.ppm"), viewport)
    assert changed_pixels(after, before) < 1e-3
    keep_screenshot(tmp_path / "eyedropper.png", "eyedropper.png")


def first_draw_after(step):
    """The panel's first draw after a click's invoke returned: [seconds, bake phase,
    preview start phase]."""
    return next((d for d in step["draws"] if d[0] >= step["invoked"]), None)


@pytest.mark.gui
def test_the_panel_says_what_a_click_does_before_the_meshes_are_read_and_esc_ends_a_preview_start(
        blender, installed_user, tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "first_feedback")
    assert data["ready"], "the Morph tab never opened"
    x, y, w, h = json.loads((tmp_path / "ready.json").read_text())["sidebar_xywh"]
    before = read_ppm(tmp_path / "before.ppm")[max(y, 0):y + h, max(x, 0):x + w]
    # The Bake button: the window redrew the panel saying "Reading meshes" after the click
    # and before the read began (the read waits for that redraw), then the bake ran through.
    bake = steps["bake"]
    assert bake["returned"] == ["RUNNING_MODAL"], bake
    assert len(bake["reads"]) == 1, bake["reads"]
    read = bake["reads"][0]
    first = first_draw_after(bake)
    assert first is not None and first[1] == "Reading meshes", bake["draws"][:3]
    assert first[0] < read["begun"], (first, read)
    assert len(bake["keys"]) == 3 + 2, bake["keys"]
    # On screen at the read: the progress row, which the panel did not have before.
    shot = read_ppm(tmp_path / "bake_first_redraw.ppm")[max(y, 0):y + h, max(x, 0):x + w]
    changed = np.flatnonzero(np.abs(shot - before).mean(axis=(1, 2)) > 2.0)
    assert changed.size > 10, "the sidebar looked as before the click when the read began"
    keep_screenshot(tmp_path / "bake_first_redraw.png", "bake_first_redraw.png")
    # Live Preview: the same, then "Preparing the morph" while its engine is prepared.
    preparing = steps["preview preparing"]
    assert preparing["returned"] == ["RUNNING_MODAL"], preparing
    first = first_draw_after(preparing)
    assert first is not None and first[2] == "Reading meshes", preparing["draws"][:3]
    assert first[0] < preparing["reads"][0]["begun"], (first, preparing["reads"])
    assert any(d[2] == "Preparing the morph" for d in preparing["draws"]), preparing["draws"]
    assert preparing["building"] and preparing["preview"], preparing
    assert "INTRINSIC_MORPH_OT_preview" in preparing["modal"], preparing["modal"]
    assert "Source" in preparing["fields"]["hidden"], preparing["fields"]
    keep_screenshot(tmp_path / "preview_first_redraw.png", "preview_first_redraw.png")
    # Esc while the engine was being prepared: the preview start ends, and the scene and
    # the panel's fields are as before the click (the copy gone, the source shown again).
    before_preview, esc = steps["before preview"], steps["preview esc"]
    assert esc["building"], "the engine was ready before the Esc was handled"
    assert "INTRINSIC_MORPH_OT_preview" not in esc["modal"] and esc["starting"] == [], esc
    assert esc["preview"] == [] and esc["fields"] == before_preview["fields"], esc
    assert esc["state"] == before_preview["state"]
    ended = steps["preview worker ended"]
    assert not ended["alive"], "the preview's worker did not end"
    assert ended["state"] == before_preview["state"] and ended["preview"] == []
    assert ended["fields"] == before_preview["fields"]


@pytest.mark.gui
def test_a_file_load_or_a_closed_window_ends_a_running_bake_or_preview_start_cleanly(
        blender, installed_user, tmp_path):
    """Blender ends a running modal itself (cancel()) when a file is loaded or its window
    closes: nothing may keep running or stay behind, in the new file or the old one."""
    _, steps = run_scenario(blender, installed_user, tmp_path, "cancel")
    bake, preview = "INTRINSIC_MORPH_OT_bake", "INTRINSIC_MORPH_OT_preview"

    # File > New while the Bake button's bake computes (the file saved meanwhile).
    before, running = steps["bake before"], steps["bake running"]
    assert before["idle_timer_events"] == 0, before  # the spy sees no timer when none runs
    assert running["returned"] == ["RUNNING_MODAL"] and bake in running["modal"], running
    assert running["timer_events"] > 0, running  # ... and sees a running modal's timer
    assert running["bakers"] == 1 and running["done"][0] < running["total"], running
    loaded = steps["bake file loaded"]
    assert loaded["cancels"] == [bake], loaded  # Blender called the bake's cancel()
    assert bake not in loaded["modal"] and loaded["progress"] == {}, loaded  # no stale progress
    assert loaded["timer_events"] == 0, loaded  # its timer went with it
    ended = steps["bake worker ended"]
    # the worker stopped after its frame instead of computing the rest for nothing
    assert ended["ended"] == [True] and ended["final_done"][0] < ended["total"], ended
    assert not any(o.get("keys") for o in ended["state"]["objects"].values()), ended["state"]
    # the file saved while it computed holds nothing of the bake
    assert steps["bake file reopened"]["state"] == before["state"]

    # File > New while Live Preview's engine is being prepared (the file saved meanwhile).
    preparing = steps["preview preparing"]
    assert preparing["returned"] == ["RUNNING_MODAL"] and preview in preparing["modal"]
    assert preparing["building"] and len(preparing["preview"]) == 1, preparing
    assert "Source" in preparing["fields"]["hidden"] and preparing["timer_events"] > 0
    loaded = steps["preview file loaded"]
    assert loaded["cancels"][-1:] == [preview], loaded
    assert preview not in loaded["modal"] and loaded["starting"] == [], loaded
    assert loaded["cached"] == [] and loaded["preview"] == [], loaded
    assert not loaded["fields"]["active"] and loaded["timer_events"] == 0, loaded
    ended = steps["preview worker ended"]
    assert ended["alive"] == [False] and ended["preview"] == [] and not ended["polling"], ended
    # the file saved with the preview copy opens without it, the source shown
    reopened, before = steps["preview file reopened"], steps["preview before"]
    assert reopened["preview"] == [] and reopened["fields"]["hidden"] == [], reopened
    assert not reopened["fields"]["active"] and reopened["state"] == before["state"]

    # The bake in a second window, which is closed while it computes.
    before, running = steps["window bake before"], steps["window bake running"]
    assert running["returned"] == ["RUNNING_MODAL"] and running["windows"] == 2, running
    assert running["bakers"] == 1 and running["done"][0] < running["total"], running
    closed = steps["window bake closed"]
    assert closed["cancels"][-1:] == [bake] and closed["windows"] == 1, closed
    assert closed["progress"] == {}, closed  # the first window's panel shows no bake
    ended = steps["window bake worker ended"]
    assert ended["ended"] == [True] and ended["final_done"][0] < ended["total"], ended
    assert ended["state"] == before["state"], "the cancelled bake wrote something"

    # Live Preview started in a second window, closed while the engine is prepared: the
    # preview goes on in the first window, and its button works as ever.
    before, preparing = steps["window preview before"], steps["window preview preparing"]
    assert preparing["returned"] == ["RUNNING_MODAL"] and preparing["starting"], preparing
    closed = steps["window preview closed"]
    assert closed["cancels"][-1:] == [preview] and closed["starting"] == [], closed
    assert len(closed["preview"]) == 1, closed
    assert steps["window preview ready"]["status"] == "exact", steps["window preview ready"]
    off, on = steps["window preview toggle off"], steps["window preview toggle on"]
    assert off["returned"] == ["FINISHED"] and off["preview"] == [], off
    assert off["state"] == before["state"] and not off["fields"]["active"], off
    assert on["returned"] == ["FINISHED"] and len(on["preview"]) == 1, on
    assert on["fields"]["active"], on
    assert steps["window preview toggle off again"]["preview"] == []
