"""Missions at phone and desktop size: a good file previews its 16 segments before anything is
stored and saves; a file with a bad latitude on line 4 is refused naming line 4, stores nothing."""

from __future__ import annotations

import re

from playwright.sync_api import expect


def _open_missions(page, server, helpers):
    helpers.login(page, server.base_url)
    page.locator("#tab-missions").click()
    expect(page.locator("#panel-missions")).to_be_visible()


def test_good_file_previews_16_segments_then_saves(page, server, api, helpers, viewport):
    _open_missions(page, server, helpers)
    name = f"vineyard-{viewport['width']}"
    before = len(api.get("/api/missions"))
    page.locator("#mission-file").set_input_files(str(helpers.GOOD_ROUTE))
    page.locator("#mission-name").fill(name)
    summary = page.locator("#preview-summary")
    # vineyard-199m.csv: 17 waypoints -> 16 target segments (CONTRACT.md Sec. 3), 199.6 m
    expect(summary).to_contain_text("Valid: 17 waypoints, 16 segments, 199.6 m")
    expect(page.locator("#preview-segments tr")).to_have_count(16)
    expect(page.locator("#preview-errors li")).to_have_count(0)
    assert len(api.get("/api/missions")) == before, "validation alone must store nothing"
    save = page.locator("#save-mission")
    expect(save).to_be_enabled()
    save.click()
    expect(page.locator("#toast")).to_contain_text(f'Mission "{name}" saved (16 segments)')
    expect(page.locator("#mission-list")).to_contain_text(name)
    stored = [m for m in api.get("/api/missions") if m["name"] == name]
    assert len(stored) == 1 and len(stored[0]["segments"]) == 16


def test_bad_latitude_on_line_4_is_refused_naming_the_line(page, server, api, helpers, tmp_path):
    bad = tmp_path / "bad-latitude.csv"
    # line 1 header, lines 2-3 good, line 4 a latitude outside [-90, 90]
    bad.write_text("latitude,longitude\n42.877020,-77.031150\n42.877380,-77.031150\n"
                   "142.877398,-77.031150\n42.877398,-77.031081\n")
    _open_missions(page, server, helpers)
    before = len(api.get("/api/missions"))
    page.locator("#mission-file").set_input_files(str(bad))
    expect(page.locator("#preview-summary")).to_contain_text("Not valid")
    errors = page.locator("#preview-errors")
    expect(errors).to_contain_text(re.compile(r"line 4\b", re.IGNORECASE))
    expect(errors).to_contain_text("latitude")
    expect(page.locator("#save-mission")).to_be_disabled()
    expect(page.locator("#reason-save")).to_be_visible()
    assert len(api.get("/api/missions")) == before, "a rejected file must store nothing"


def test_a_segment_whose_file_names_its_controller_previews_as_that_law(page, server, api, helpers, tmp_path):
    # w1 -> w2: 40 m north (class PID), but the file gives PP for it (w2's cell); w2 -> w3: 5.6 m (PP)
    route = tmp_path / "override.csv"
    route.write_text("lat,lon,speed,controller\n42.87702,-77.03115,,\n42.87738,-77.03115,0.6,pp\n"
                     "42.87738,-77.03108,,\n")
    _open_missions(page, server, helpers)
    before = len(api.get("/api/missions"))
    page.locator("#mission-file").set_input_files(str(route))
    expect(page.locator("#preview-summary")).to_contain_text("Valid: 3 waypoints, 2 segments")
    cells = page.locator("#preview-segments td[data-class]")
    expect(cells).to_have_count(2)
    expect(cells.nth(0)).to_have_attribute("data-class", "pp")
    expect(cells.nth(0)).to_have_attribute("data-from-file", "1")
    expect(cells.nth(0)).to_contain_text("PP · set in file")
    expect(cells.nth(1)).to_have_attribute("data-class", "pp")
    assert cells.nth(1).get_attribute("data-from-file") is None
    legend = page.locator("#preview-legend")
    expect(legend).to_contain_text("PP segment (set in the mission file)")
    expect(legend).to_contain_text("PP segment (medium)")
    expect(legend).not_to_contain_text("PID")
    assert len(api.get("/api/missions")) == before
