"""The phone layout of the page (issue 5, screenshot polish) against the real ``rownav serve --sim``:

- during a run the big Pause / Resume / Abort buttons are on the first screen of a 360x740 phone,
  right under the status bar (also with its "Localization invalid" line shown), with the set-up (mission, controller, Start, commissioning) folded
  below them; Resume replaces Pause as the primary button while paused, Start is a secondary
  "Start over" inside the folded set-up;
- the SIMULATION badge covers no status-bar label, the tab labels do not touch, every tab is a
  48 px touch target and nothing scrolls sideways;
- the segment classes are drawn in the 3-D view's colours (app/viewer_scene.CLASS_COLORS) in the
  preview map, its legend and its table, each with its own line pattern.
"""

from __future__ import annotations

import re

from playwright.sync_api import expect

from app.viewer_scene import CLASS_COLORS

TAP_PX = 48
TAB_TEXT_GAP_MIN_PX = 8     # between the ends of two neighbouring tab labels
PIXELS_PER_CLASS_MIN = 20   # exact-colour canvas pixels of each class in the preview map

BOX = """sel => { const el = document.querySelector(sel); if (!el) return null;
  const b = el.getBoundingClientRect(); return {x: b.x, y: b.y, w: b.width, h: b.height, r: b.right, b: b.bottom}; }"""


def _box(page, sel):
    return page.evaluate(BOX, sel)


def _on_first_screen(page, sel):
    """``sel`` lies between the tab bar and the bottom of the screen, both measured in one layout.

    The status bar above the tabs changes height with its values (a "Localization invalid: ..."
    line appears while the state is stale on a loaded machine), so the tab bar's bottom and the
    button are read in one ``evaluate``: two reads could straddle a reflow.
    """
    tabs, b, scroll_y = page.evaluate(f"sel => [({BOX})('#tabs'), ({BOX})(sel), scrollY]", sel)
    assert b and b["w"] > 0, f"{sel} is not shown"
    assert scroll_y == 0, "the page is scrolled"
    assert tabs["b"] <= b["y"] and b["b"] <= page.viewport_size["height"], \
        f"{sel} at {b}, not on the first screen (tab bar ends at {tabs['b']})"
    assert b["h"] >= TAP_PX and b["w"] >= TAP_PX, f"{sel} is smaller than a {TAP_PX} px touch target: {b}"
    return b


def _no_sideways_scroll(page, helpers):
    scroll_w, inner_w = helpers.no_horizontal_scroll(page)
    assert scroll_w <= inner_w, f"page is {scroll_w} px wide on a {inner_w} px screen"


def test_run_controls_are_on_the_first_screen_during_a_run(phone_page, server, api, helpers):
    page = phone_page
    api.reset()
    mission_id = api.ensure_mission()
    helpers.login(page, server.base_url)
    # no run: the set-up is the open top card, there is nothing to pause
    expect(page.locator("#run-controls")).to_be_hidden()
    expect(page.locator("#btn-start")).to_be_visible()
    expect(page.locator("#commissioning-summary")).to_be_visible()

    api.post(f"/api/missions/{mission_id}/start", {"controller": "hybrid"})
    page.wait_for_function("['aligning', 'tracking'].includes(document.querySelector('#status-state').dataset.state)",
                           timeout=30_000)
    pause = _on_first_screen(page, "#btn-pause")
    abort = _on_first_screen(page, "#btn-abort")
    assert pause["w"] > abort["w"], "Pause is the primary (wider) button"
    # the set-up is folded under the controls: one line, its form and notice not rendered
    assert _box(page, "#run-setup")["y"] > pause["b"]
    for sel in ("#mission-select", "#controller-select", "#btn-start", "#commissioning-summary"):
        expect(page.locator(sel)).to_be_hidden()
    expect(page.locator("#run-setup-checks")).to_have_text(re.compile(r"^checks [0-4]/4$"))
    _no_sideways_scroll(page, helpers)

    page.locator("#btn-pause").click()
    expect(page.locator("#status-state")).to_have_text("PAUSED")
    resume = page.locator("#btn-resume")
    expect(resume).to_have_text("Resume segment " + str(api.status()["segments_done"] + 1) + " of 16")
    expect(page.locator("#btn-pause")).to_be_hidden()
    _on_first_screen(page, "#btn-resume")
    _on_first_screen(page, "#btn-abort")
    assert "primary" in (resume.get_attribute("class") or "")
    # the longest status bar: GNSS lost adds the "Localization invalid: ..." line; the buttons stay
    api.post("/api/sim/faults", {"gnss": "drop"})
    try:
        expect(page.locator("#status-reasons")).to_contain_text("Localization invalid", timeout=10_000)
        _on_first_screen(page, "#btn-resume")
        _on_first_screen(page, "#btn-abort")
    finally:
        api.post("/api/sim/faults", {"gnss": "ok"})
    api.wait_localized()
    expect(page.locator("#status-reasons")).to_be_hidden(timeout=10_000)
    # Start is not a second primary button: folded away, and a secondary "start over" when opened
    expect(page.locator("#btn-start")).to_be_hidden()
    page.locator("#run-setup-summary").click()
    start = page.locator("#btn-start")
    expect(start).to_be_visible()
    expect(start).to_have_text("Start over from the beginning…")
    assert "primary" not in (start.get_attribute("class") or "").split()
    _no_sideways_scroll(page, helpers)

    page.locator("#btn-abort").click()
    expect(page.locator("#status-state")).to_have_text("ABORTED")
    expect(page.locator("#run-controls")).to_be_hidden()
    expect(page.locator("#btn-start")).to_have_text("Start mission")
    expect(page.locator("#mission-select")).to_be_visible()


def test_status_bar_and_tabs_leave_every_label_readable(phone_page, server, helpers):
    page = phone_page
    helpers.login(page, server.base_url)
    expect(page.locator("#mode-badge")).to_have_text("SIMULATION")
    badge = _box(page, "#mode-badge")
    labels = page.evaluate("""() => [...document.querySelectorAll('#statusbar .label')].map(el => {
        const b = el.getBoundingClientRect(); return {x: b.x, y: b.y, r: b.right, b: b.bottom, t: el.textContent}; })""")
    assert len(labels) == 6
    for lb in labels:
        apart = badge["r"] <= lb["x"] or lb["r"] <= badge["x"] or badge["b"] <= lb["y"] or lb["b"] <= badge["y"]
        assert apart, f"the mode badge {badge} covers the label {lb['t']!r} {lb}"
    tabs = page.evaluate("""() => [...document.querySelectorAll('#tabs .tab')].filter(t => !t.hidden).map(t => {
        const r = document.createRange(); r.selectNodeContents(t); const txt = r.getBoundingClientRect();
        const b = t.getBoundingClientRect();
        return {id: t.id, w: b.width, h: b.height, r: b.right, tx: txt.x, tr: txt.right,
                clipped: t.scrollWidth > t.clientWidth}; })""")
    assert [t["id"] for t in tabs] == ["tab-run", "tab-missions", "tab-teleop", "tab-runs", "tab-commissioning", "tab-sim"]
    for t in tabs:
        assert t["w"] >= TAP_PX and t["h"] >= TAP_PX, f"{t['id']} is smaller than {TAP_PX} px: {t}"
        assert not t["clipped"], f"{t['id']}'s label does not fit its tab"
    for a, b in zip(tabs, tabs[1:]):
        assert b["tx"] - a["tr"] >= TAB_TEXT_GAP_MIN_PX, f"the labels of {a['id']} and {b['id']} touch: {a}, {b}"
    assert tabs[-1]["r"] <= helpers.PHONE["width"]
    _no_sideways_scroll(page, helpers)


def test_segment_classes_use_the_3d_view_colours(phone_page, server, helpers):
    page = phone_page
    helpers.login(page, server.base_url)
    page.locator("#tab-missions").click()
    page.locator("#mission-file").set_input_files(str(helpers.GOOD_ROUTE))
    expect(page.locator("#preview-segments tr")).to_have_count(16)
    want = {cls: "#%02x%02x%02x" % rgb for cls, rgb in CLASS_COLORS.items()}
    styles = page.evaluate("""async () => { const m = await import('/js/plot.js');
        return Object.fromEntries(Object.entries(m.CLASS_STYLE).map(([k, v]) => [k, {color: v.color, dash: v.dash}])); }""")
    assert {k: styles[k]["color"] for k in want} == want
    # colour is not the only cue: PID solid, PP dashed, NMPC dotted, all different
    assert styles["pid"]["dash"] == [] and styles["pp"]["dash"] and styles["nmpc"]["dash"]
    assert styles["pp"]["dash"] != styles["nmpc"]["dash"]
    # the legend and the table draw the same samples (vineyard-199m has all three classes)
    legend = page.evaluate("() => [...document.querySelectorAll('#preview-legend .swatch')].map(c => c.dataset.color)")
    assert sorted(legend) == sorted(want.values())
    cells = page.evaluate("""() => [...document.querySelectorAll('#preview-segments td[data-class]')].map(td =>
        [td.dataset.class, td.querySelector('.swatch') && td.querySelector('.swatch').dataset.color, td.textContent.trim()])""")
    assert len(cells) == 16
    for cls, colour, text in cells:
        assert colour == want[cls] and text == cls.upper(), (cls, colour, text)
    # and the preview map really carries those colours
    counts = page.evaluate("""rgbs => { const c = document.querySelector('#preview-map');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; const n = {};
        for (const [k, [r, g, b]] of Object.entries(rgbs)) { n[k] = 0;
          for (let i = 0; i < d.length; i += 4) if (d[i] === r && d[i + 1] === g && d[i + 2] === b) n[k]++; }
        return n; }""", {k: list(v) for k, v in CLASS_COLORS.items()})
    assert all(n >= PIXELS_PER_CLASS_MIN for n in counts.values()), f"class colour pixels in the preview map: {counts}"
