"""Login at phone and desktop size: a wrong token is refused with a message, the right one shows
the app with the live status; no tab of the app scrolls sideways on a 360 px phone."""

from __future__ import annotations

import re

from playwright.sync_api import expect


def test_wrong_token_is_refused_with_a_message(page, server, helpers):
    page.goto(server.base_url + "/")
    expect(page.locator("#screen-login")).to_be_visible()
    page.locator("#login-token").fill("not-the-operator-token-at-all")
    page.locator("#login-submit").click()
    expect(page.locator("#login-error")).to_be_visible()
    expect(page.locator("#login-error")).to_have_text(re.compile("not accepted"))
    expect(page.locator("#app")).to_be_hidden()


def test_right_token_shows_the_app_with_live_status(page, server, helpers):
    helpers.login(page, server.base_url)
    expect(page.locator("#screen-login")).to_be_hidden()
    expect(page.locator("#whoami")).to_have_text("operator")
    expect(page.locator("#mode-badge")).to_have_text("SIMULATION")
    # live values from WS /api/ws/status: the simulated receiver is RTK fixed, the heading valid
    expect(page.locator("#status-fix")).to_contain_text("RTK fixed")
    expect(page.locator("#status-heading")).to_contain_text("valid")
    expect(page.locator("#conn-banner")).to_be_hidden()


def test_no_horizontal_scroll_on_a_phone(phone_page, server, helpers):
    page = phone_page
    helpers.login(page, server.base_url)
    for tab in ("run", "missions", "teleop", "runs", "commissioning", "sim"):
        page.locator(f"#tab-{tab}").click()
        expect(page.locator(f"#panel-{tab}")).to_be_visible()
        page.wait_for_timeout(100)  # canvases redraw on the resize event the tab switch sends
        scroll_w, inner_w = helpers.no_horizontal_scroll(page)
        assert scroll_w <= inner_w == helpers.PHONE["width"], f"tab {tab}: page is {scroll_w} px wide on a {inner_w} px screen"
