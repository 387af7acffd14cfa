"""Teleop from the page at phone and desktop size: holding ``w`` on the Drive tab moves the
simulated robot with command source "keyboard"; releasing it stops it (dead-man)."""

from __future__ import annotations

import math
import time

from playwright.sync_api import expect

MOVED_M = 0.2           # measured pose must move clearly more than GNSS noise (~1 cm)
RELEASE_WALL_S = 1.0    # release -> zero command / another source within this (brief: 1 s)
SPEED_LIMIT_MPS = 0.5   # the Drive tab's default speed slider (#teleop-speed value)
HOLD_SAMPLES = 40       # status reads while the key is held (~1 s wall)
KEYBOARD_SHARE_MIN = 0.9


def test_w_held_drives_forward_and_release_stops(page, server, api, helpers):
    api.reset()
    helpers.login(page, server.base_url)
    page.locator("#tab-teleop").click()
    expect(page.locator("#panel-teleop")).to_be_visible()
    expect(page.locator("#reason-teleop")).to_be_hidden()   # operator, live link: the pad is enabled
    expect(page.locator("#teleop-readout")).to_contain_text("Released: stopped")
    s0 = api.status()
    assert s0["command"]["source"] != "keyboard"
    x0, y0 = s0["pose"]["x"], s0["pose"]["y"]

    page.keyboard.down("w")
    try:
        expect(page.locator("#teleop-readout")).to_contain_text(f"DRIVING · v = {SPEED_LIMIT_MPS:.2f} m/s")
        s = api.wait_for(lambda st: st["command"]["source"] == "keyboard" and st["command"]["v"] > 0,
                         timeout_s=5, what="command source keyboard, v > 0", period_s=0.01)
        s = api.wait_for(lambda st: math.hypot(st["pose"]["x"] - x0, st["pose"]["y"] - y0) > MOVED_M,
                         timeout_s=10, what=f"robot moved {MOVED_M} m")
        # held means held: the keyboard source stays fresh (its 0.5 s timeout is on the sim clock,
        # 50 ms wall at --sim-rate 10) and the robot reaches the speed limit of the Drive tab
        sources = []
        for _ in range(HOLD_SAMPLES):
            st = api.status()
            sources.append(st["command"]["source"])
            time.sleep(0.02)
        share = sources.count("keyboard") / len(sources)
        assert share >= KEYBOARD_SHARE_MIN, f"keyboard source only {share:.0%} of the hold: {sources}"
        api.wait_for(lambda st: st["sim"]["truth"]["v"] > 0.9 * SPEED_LIMIT_MPS, timeout_s=5,
                     what=f"true speed near the {SPEED_LIMIT_MPS} m/s limit")
        expect(page.locator("#teleop-winner")).to_contain_text("keyboard")
    finally:
        page.keyboard.up("w")
    released_at = time.monotonic()
    s = api.wait_for(lambda st: st["command"]["v"] == 0.0 or st["command"]["source"] != "keyboard",
                     timeout_s=5, what="zero command after the release", period_s=0.01)
    assert time.monotonic() - released_at < RELEASE_WALL_S, "the release did not stop the robot within 1 s"
    expect(page.locator("#teleop-readout")).to_contain_text("Released: stopped")
    # and it stays stopped: no source but the default/none drives, the true speed decays to rest
    s = api.wait_for(lambda st: abs(st["sim"]["truth"]["v"]) < 1e-3, timeout_s=5, what="robot at rest")
    assert s["command"]["source"] != "keyboard" and s["command"]["v"] == 0.0
