"""The Bake button and Live Preview stay responsive on a 10^5-vertex mesh, in a real Blender
window under Xvfb: Esc while the worker prepares the engine ends the bake at once and leaves
the scene as it was; the preview starts without the engine, answers every slider step and
shows the exact in-between once the slider rests.

Each test runs one scenario of gui_responsive.py through gui_responsive.sh; the timings it
records (start, slider step, time to the exact shape, the longest wait of a 20 ms timer) are
printed for the report, not asserted (speed belongs to tests/bench/).
"""


import pytest
from tier3 import REPO_ROOT, scenario_result

HERE = REPO_ROOT / "tests" / "blender"
CELLS = 316  # a (CELLS + 1)^2 grid: 100 489 vertices


def run_scenario(blender, installed_user, out, scenario):
    result = blender.run_under_x("sh", HERE / "gui_responsive.sh", out, scenario, CELLS,
                                 timeout=400, check=False,
                                 env={"BLENDER_USER_RESOURCES": str(installed_user)})
    return scenario_result(result, out)


@pytest.mark.gui
def test_esc_while_the_engine_is_prepared_cancels_at_once_and_writes_nothing(
        blender, installed_user, tmp_path):
    _, steps = run_scenario(blender, installed_user, tmp_path, "esc_prepare")
    before = steps["before"]["state"]
    assert steps["before"]["vertices"] == (CELLS + 1) ** 2
    invoke = steps["invoke"]
    # The click only says what comes; the meshes are read at the modal bake's first tick
    # (after a redraw), then the worker prepares the engine.
    assert invoke["returned"] == ["RUNNING_MODAL"] and invoke["workers"] == 0, invoke
    assert invoke["progress"]["phase"] == "Reading meshes", invoke["progress"]
    preparing = steps["preparing"]
    assert preparing["workers"] == 1, preparing
    assert preparing["progress"]["phase"] == "Preparing the morph", preparing["progress"]
    esc = steps["after esc"]
    print(f"invoke {invoke['invoke_s']:.2f} s, then to the worker {preparing['read_s']:.2f} s; "
          f"Esc to the end of the modal bake {esc['esc_to_end_s']:.2f} s, to the scenario "
          f"seeing it {esc['esc_to_seen_s']:.2f} s "
          f"({esc['draws_after_esc']} viewport redraws in between; one window redraw "
          f"{steps['before']['window_redraw_s']:.2f} s); longest wait of the window "
          f"{steps['worker ended']['longest_wait_s']:.2f} s")
    assert esc["esc_to_end_s"] is not None, "the modal bake did not end through _finish"
    # Esc came while the engine was being prepared, and the bake had ended before the
    # preparation did: Esc does not wait for it.
    assert esc["preparing_at_esc"] and esc["still_preparing_after"], esc
    assert "INTRINSIC_MORPH_OT_bake" not in esc["modal"] and esc["progress"] == {}, esc
    assert esc["state"] == before
    # The worker's result is dropped: nothing is written when it ends.
    ended = steps["worker ended"]
    assert not ended["alive"], "the worker thread did not end"
    assert ended["state"] == before


@pytest.mark.gui
def test_live_preview_answers_each_slider_step_and_then_shows_the_exact_in_between(
        blender, installed_user, tmp_path):
    data, steps = run_scenario(blender, installed_user, tmp_path, "preview")
    before = steps["before"]["state"]
    assert steps["before"]["method"] == "MSI"
    started = steps["started"]
    assert started["returned"] == ["FINISHED"]
    # Started without waiting for the engine (seconds at this size).
    assert started["status"] in {"preparing", "approximate"}, started
    drag = data["drag"]
    rested = steps["rested"]
    print(f"start {started['start_s']:.2f} s; slider step max "
          f"{max(s['step_s'] for s in drag):.3f} s, median "
          f"{sorted(s['step_s'] for s in drag)[len(drag) // 2]:.3f} s; exact "
          f"{rested['exact_after_s']:.2f} s after the slider rested; longest wait of the "
          f"window during the drag {rested['longest_wait_s']:.2f} s")
    # Where the wait after the rest went (seconds from the rest): the worker's solves and
    # stores (its CPU), the main thread's writes, the viewport's redraws, CPU per thread.
    print(f"rest to the exact shape stored by the worker {data['exact_stored_after_s']} s, "
          f"written by the main thread {data['exact_written_after_s']} s")
    print("trace after the drag began:", data["trace"])
    print("viewport redraws during the drag:", data["view_draws_in_drag"])
    print("viewport redraws after the rest:", data["view_draws_after_rest"])
    print("CPU s per thread from the rest to the exact shape:", data["rest_cpu_s"])
    for step in drag:  # every step moved the copy off both keys
        assert step["status"] is not None, step
        assert step["from_source"] > 1e-3 and step["from_target"] > 1e-3, step
    # After the slider rests: the exact in-between, as an independent engine solves it.
    assert rested["status"] == "exact", rested
    assert rested["max_error"] < 1e-4 * rested["scale"], rested
    stopped = steps["stopped"]
    assert stopped["returned"] == ["FINISHED"]
    assert stopped["state"] == before, "the preview left something behind"
