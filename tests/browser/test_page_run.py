"""A run driven from the page at phone and desktop size: start (hybrid), the segment index in
``#status-segment`` advances, pause stops the robot, resume advances again, abort ends it.

The page is driven by clicks; what the robot does is read from the API (the simulator's status),
so the test checks the page against the robot, not against itself.
"""

from __future__ import annotations

import math

from playwright.sync_api import expect

POSE_STILL_M = 0.05     # measured pose over 1 s sim at rest: GNSS noise only (sigma 5 mm + 4 mm GM)
TRUTH_STILL_M = 0.005   # the simulator's true pose at rest


def _shown_segment(page, helpers) -> int | None:
    return helpers.segment_number(page.locator("#status-segment").inner_text())


def _wait_shown_segment_at_least(page, k: int, timeout_ms: float = 30_000) -> None:
    page.wait_for_function(
        """k => { const m = /(\\d+) of \\d+/.exec(document.querySelector('#status-segment').textContent);
                  return m && Number(m[1]) >= k; }""", arg=k, timeout=timeout_ms)


def _xy(s: dict, key: str = "pose") -> tuple[float, float]:
    p = s["pose"] if key == "pose" else s["sim"]["truth"]
    return p["x"], p["y"]


def test_start_advance_pause_resume_abort(page, server, api, helpers):
    api.reset()
    mission_id = api.ensure_mission()
    helpers.login(page, server.base_url)
    page.locator("#mission-select").select_option(str(mission_id))
    page.locator("#controller-select").select_option("hybrid")
    start = page.locator("#btn-start")
    expect(start).to_be_enabled()
    start.click()
    # commissioning is not done on a fresh database: the page asks, the operator starts anyway
    expect(page.locator("#confirm-dialog")).to_be_visible()
    expect(page.locator("#confirm-title")).to_have_text("Commissioning not complete")
    page.locator("#confirm-ok").click()
    expect(page.locator("#toast")).to_contain_text("controller hybrid")

    run_id = api.status()["run_id"]
    assert run_id is not None and api.get(f"/api/runs/{run_id}")["controller"] == "hybrid"
    expect(page.locator("#status-segment")).to_contain_text("of 16")
    # the approach (0) and the first 40 m row (1) complete: the page shows segment 2 or later
    _wait_shown_segment_at_least(page, 2)
    expect(page.locator("#status-ey")).to_contain_text("cm")
    assert api.status()["segment_index"] >= 2

    # pause: the page says PAUSED and the robot stands still
    page.locator("#btn-pause").click()
    expect(page.locator("#status-state")).to_have_text("PAUSED")
    s = api.wait_for(lambda st: st["state"] == "paused" and abs(st["sim"]["truth"]["v"]) < 1e-3
                     and st["command"]["v"] == 0.0, what="paused and at rest")
    paused_segment = s["segment_index"]
    s1 = api.wait_sim_s(1.0)
    assert s1["state"] == "paused"
    assert math.dist(_xy(s), _xy(s1)) < POSE_STILL_M
    assert math.dist(_xy(s, "truth"), _xy(s1, "truth")) < TRUTH_STILL_M
    shown = _shown_segment(page, helpers)
    assert shown == paused_segment, f"page shows segment {shown}, robot paused on {paused_segment}"

    # resume: the primary button names the segment; the run advances again
    resume = page.locator("#btn-resume")
    expect(resume).to_be_visible()
    expect(resume).to_have_text(f"Resume segment {s['segments_done'] + 1} of 16")
    resume.click()
    expect(page.locator("#status-state")).not_to_have_text("PAUSED")
    _wait_shown_segment_at_least(page, paused_segment + 1)
    assert api.status()["segment_index"] > paused_segment

    # abort: no confirmation (it stops the robot)
    page.locator("#btn-abort").click()
    expect(page.locator("#status-state")).to_have_text("ABORTED")
    s = api.wait_for(lambda st: st["state"] == "aborted", what="aborted")
    assert api.get(f"/api/runs/{run_id}")["state"] == "aborted"
    expect(page.locator("#btn-start")).to_have_text("Start mission")
