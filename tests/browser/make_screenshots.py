"""Take the README's screenshots from the real appliance in simulation (not collected as a test).

    .venv/bin/python tests/browser/make_screenshots.py [--out docs/screenshots]

Starts ``rownav serve --sim`` on free ports (its own temporary database), drives the page in the
system chromium like an operator would and saves PNGs:

phone 360x740: ``phone-login``, ``phone-missions-preview`` (the validation preview of the
vineyard route), ``phone-status-run`` (status bar during a run: segment advancing, e_y live),
``phone-teleop`` (the hold-to-drive pad while held), ``phone-commissioning`` (a check passed),
``phone-access`` (the operator's logged-in browsers and tokens);
laptop 1280x800: ``laptop-run`` (the page during the run) and ``laptop-viser`` (the Viser 3-D view,
rendered with SwiftShader WebGL). Each shot checks that its screen shows what it claims (texts,
and for the 3-D view that the path colours and the robot's trail are on the canvas) and fails
loudly otherwise.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import conftest as harness  # noqa: E402  (the browser tests' helpers; plain functions)
from playwright.sync_api import expect, sync_playwright  # noqa: E402

OUT_DEFAULT = harness.REPO / "docs" / "screenshots"
SEGMENT_MIN = 2            # the phone status shot waits for this segment (after the first 40 m row)
SECOND_ROW = 5             # segment 5 is the second 40 m row: the laptop and 3-D shots are taken on it
# the 3-D view's segment class colours (app/viewer_scene.CLASS_COLORS) and the trail's
PATH_COLORS = {"pid": (47, 158, 68), "pp": (28, 126, 214), "nmpc": (232, 89, 12)}
COLOR_TOL = 40             # per channel, for antialiased lines
MIN_PATH_PIXELS = 200


def _context(browser, viewport):
    phone = viewport["width"] < 600
    ctx = browser.new_context(viewport=viewport, device_scale_factor=2 if phone else 1,
                              is_mobile=phone, has_touch=phone)
    ctx.set_default_timeout(30_000)
    return ctx


def _shoot(page, out: Path, name: str, full_page: bool = False) -> Path:
    path = out / f"{name}.png"
    # a leftover one-line toast of an earlier step would cover the bottom of the screen
    page.evaluate("() => { const t = document.querySelector('#toast'); if (t) t.hidden = true; }")
    page.screenshot(path=str(path), full_page=full_page)
    print(f"  {path.relative_to(harness.REPO) if path.is_relative_to(harness.REPO) else path}")
    return path


def _count_colour_pixels(png: Path, rgb: tuple[int, int, int]) -> int:
    import numpy as np
    from matplotlib import image

    img = image.imread(str(png))[..., :3]
    if img.dtype != np.uint8:
        img = (img * 255).round().astype(np.int16)
    diff = np.abs(img.astype(np.int16) - np.array(rgb, dtype=np.int16))
    return int(np.all(diff <= COLOR_TOL, axis=-1).sum())


def phone_login(browser, base: str, out: Path) -> None:
    ctx = _context(browser, harness.PHONE)
    page = ctx.new_page()
    page.goto(base + "/")
    expect(page.locator("#screen-login")).to_be_visible()
    page.locator("#login-token").fill("x" * 24)
    _shoot(page, out, "phone-login")
    ctx.close()


def phone_missions_preview(page, out: Path) -> None:
    page.locator("#tab-missions").click()
    page.locator("#mission-file").set_input_files(str(harness.GOOD_ROUTE))
    expect(page.locator("#preview-summary")).to_contain_text("16 segments")
    page.wait_for_timeout(300)  # the preview map draws after the answer
    page.evaluate("document.querySelector('#panel-missions h2').scrollIntoView({block: 'start'})")
    _shoot(page, out, "phone-missions-preview")
    page.locator("#save-mission").click()
    expect(page.locator("#toast")).to_contain_text("saved (16 segments)")


def start_run(page) -> None:
    page.locator("#tab-run").click()
    page.locator("#controller-select").select_option("hybrid")
    page.locator("#btn-start").click()
    if page.locator("#confirm-dialog").is_visible():
        page.locator("#confirm-ok").click()
    expect(page.locator("#toast")).to_contain_text("started")


def wait_tracking_on_segment(page, k: int) -> None:
    page.wait_for_function(
        """k => { const m = /(\\d+) of \\d+/.exec(document.querySelector('#status-segment').textContent);
                  const st = document.querySelector('#status-state').dataset.state;
                  const ey = document.querySelector('#status-ey').textContent;
                  return m && Number(m[1]) >= k && st === 'tracking' && ey.includes('cm'); }""",
        arg=k, timeout=90_000)


def phone_teleop(page, out: Path) -> None:
    page.locator("#tab-teleop").click()
    expect(page.locator("#reason-teleop")).to_be_hidden()
    pad = page.locator("#teleop-pad")
    box = pad.bounding_box()
    # hold the pad forward and a little to the left (a gentle left arc)
    page.mouse.move(box["x"] + box["width"] * 0.40, box["y"] + box["height"] * 0.22)
    page.mouse.down()
    try:
        expect(page.locator("#teleop-readout")).to_contain_text("DRIVING")
        expect(page.locator("#teleop-winner")).to_contain_text("keyboard")
        page.evaluate("document.querySelector('#panel-teleop h2').scrollIntoView({block: 'start'})")
        page.wait_for_timeout(200)
        _shoot(page, out, "phone-teleop")
    finally:
        page.mouse.up()
    expect(page.locator("#teleop-readout")).to_contain_text("Released")


def phone_commissioning(page, out: Path) -> None:
    """Check 1 (yaw increases on a left turn) done with the simulator's "turn left" helper."""
    page.locator("#tab-commissioning").click()
    card = page.locator("#check-yaw_left")
    page.locator("#cm-yaw_left-begin").click()
    page.locator("#cm-sim-turn-left").click()
    page.wait_for_timeout(1500)  # the turned pose reaches the status stream
    page.locator("#cm-yaw_left-finish").click()
    expect(page.locator("#cm-yaw_left-result")).to_contain_text("PASS")
    expect(card).to_have_attribute("data-result", "pass")
    page.evaluate("document.querySelector('#panel-commissioning').scrollIntoView({block: 'start'})")
    page.wait_for_timeout(300)
    _shoot(page, out, "phone-commissioning")


def phone_access(page, out: Path) -> None:
    """The operator's Access panel: the logged-in browsers (this one marked) and the tokens."""
    page.locator("#access-open").click()
    expect(page.locator("#panel-access")).to_be_visible()
    expect(page.locator("[data-testid=this-browser]")).to_be_visible()
    page.evaluate("window.scrollTo(0, 0)")
    page.wait_for_timeout(300)
    _shoot(page, out, "phone-access")


def laptop_viser(browser_gl, viewer_port: int, out: Path) -> None:
    ctx = browser_gl.new_context(viewport=harness.DESKTOP, device_scale_factor=1)
    page = ctx.new_page()
    page.goto(f"http://127.0.0.1:{viewer_port}/")
    page.wait_for_selector("canvas", state="attached", timeout=30_000)
    ok = page.wait_for_function(
        """() => { const c = [...document.querySelectorAll('canvas')].find(x => x.width > 300 && x.height > 300);
                   return c && (c.getContext('webgl2') !== null || c.getContext('webgl') !== null); }""",
        timeout=30_000)
    assert ok, "no WebGL canvas in the 3-D view"
    page.wait_for_timeout(2500)  # the scene arrives over the viewer's websocket, the trail grows
    # viser warns that WebGL runs in software (SwiftShader, no GPU here): close that notice
    notice = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
    if notice.count():
        notice.locator("button").first.click()
        expect(notice).to_have_count(0)
    path = _shoot(page, out, "laptop-viser")
    counts = {name: _count_colour_pixels(path, rgb) for name, rgb in PATH_COLORS.items()}
    print(f"    path pixels by class colour: {counts}")
    if sum(counts.values()) < MIN_PATH_PIXELS:
        raise SystemExit(f"the 3-D view screenshot does not show the path (pixels {counts}); see {path}")
    ctx.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT_DEFAULT)
    args = ap.parse_args(argv)
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    why = harness.chromium_missing_message()
    if why:
        print(why, file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="rownav-shots-") as tmp:
        srv = harness.ServerProcess(Path(tmp))
        print(f"starting rownav serve --sim on :{srv.port} ...")
        srv.start()
        try:
            api = harness.Api(srv.base_url)
            base = srv.base_url
            print(f"3-D view on :{srv.viewer_port}; writing to {out}")
            with sync_playwright() as pw:
                browser = harness.launch_chromium(pw)
                browser_gl = harness.launch_chromium(pw, webgl=True)
                phone_login(browser, base, out)

                phone_ctx = _context(browser, harness.PHONE)
                phone = phone_ctx.new_page()
                harness.login(phone, base)
                phone_missions_preview(phone, out)
                start_run(phone)
                wait_tracking_on_segment(phone, SEGMENT_MIN)
                _shoot(phone, out, "phone-status-run")

                laptop_ctx = _context(browser, harness.DESKTOP)
                laptop = laptop_ctx.new_page()
                harness.login(laptop, base)
                wait_tracking_on_segment(laptop, SECOND_ROW)
                laptop.wait_for_timeout(500)  # the run map redraws at 4 Hz
                wait_tracking_on_segment(laptop, SECOND_ROW)
                _shoot(laptop, out, "laptop-run", full_page=True)

                laptop_viser(browser_gl, srv.viewer_port, out)

                phone.locator("#btn-abort").click()
                expect(phone.locator("#status-state")).to_have_text("ABORTED")
                api.wait_for(lambda s: abs(s["sim"]["truth"]["v"]) < 1e-3, what="robot at rest")
                phone_teleop(phone, out)
                phone_commissioning(phone, out)
                phone_access(phone, out)
                laptop_ctx.close()
                phone_ctx.close()
                browser_gl.close()
                browser.close()
        finally:
            srv.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
