"""Browser tests of the phone page (issue 5 item 4): Playwright driving the system chromium
against the real ``rownav serve --sim`` in a subprocess.

Chromium comes from the Debian package (``.ci/run`` installs it as ``/usr/bin/chromium``);
Playwright's own browser download is never used. Without chromium the tests FAIL with a message
(CI installs it), they never skip.

The helpers at the top (``ServerProcess``, ``launch_chromium``, ``Api``) are plain functions so
``make_screenshots.py`` can use them without pytest.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest
from pyproj import Geod

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(__file__).resolve().parents[3] / "shared"
GOOD_ROUTE = SHARED / "routes" / "vineyard-199m.csv"
CHROMIUM = Path(os.environ.get("ROWNAV_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
]
# WebGL in headless chromium without a GPU: the software rasteriser (for the Viser view only)
WEBGL_ARGS = ["--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
TOKEN = "browser-test-operator-token-0123456789"
SIM_RATE = 10.0          # the simulated world and the loop run this many times real time
PHONE = {"width": 360, "height": 740}
DESKTOP = {"width": 1280, "height": 800}
HEALTH_TIMEOUT_S = 45.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def chromium_missing_message() -> str | None:
    if CHROMIUM.is_file() and os.access(CHROMIUM, os.X_OK):
        return None
    return (f"chromium not found at {CHROMIUM}: the browser tests need the system chromium "
            "(Debian: apt-get install chromium; .ci/run installs it). Playwright's own browser "
            "download is not used.")


@dataclass
class ServerProcess:
    """``rownav serve --sim`` in a subprocess on free ports with its own database."""

    workdir: Path
    sim_rate: float = SIM_RATE
    viewer: bool = True
    port: int = field(default_factory=free_port)
    viewer_port: int = 0
    proc: subprocess.Popen | None = None
    log_path: Path | None = None

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> "ServerProcess":
        self.workdir.mkdir(parents=True, exist_ok=True)
        if self.viewer:
            self.viewer_port = free_port()
        self.log_path = self.workdir / "serve.log"
        env = dict(os.environ, ROWNAV_TOKEN=TOKEN, PYTHONUNBUFFERED="1")
        exe = Path(sys.executable).with_name("rownav")
        cmd = [str(exe) if exe.exists() else str(REPO / ".venv" / "bin" / "rownav"),
               "serve", "--sim", "--sim-rate", str(self.sim_rate), "--port", str(self.port),
               "--viewer-port", str(self.viewer_port), "--db", str(self.workdir / "rownav.db")]
        log = open(self.log_path, "wb")  # noqa: SIM115 - the child writes to it until stop()
        self.proc = subprocess.Popen(cmd, cwd=self.workdir, env=env, stdout=log, stderr=subprocess.STDOUT)
        log.close()
        try:
            self._wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + HEALTH_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"rownav serve exited with {self.proc.returncode}:\n{self.log_tail()}")
            try:
                if httpx.get(f"{self.base_url}/api/health", timeout=1.0).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        else:
            raise RuntimeError(f"rownav serve did not answer /api/health in {HEALTH_TIMEOUT_S} s:\n{self.log_tail()}")
        try:
            Api(self.base_url).wait_localized()
        except AssertionError as exc:
            raise RuntimeError(f"{exc}\n{self.log_tail()}") from None

    def log_tail(self, n: int = 40) -> str:
        if self.log_path is None or not self.log_path.exists():
            return ""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


class Api:
    """The HTTP API with the operator token, for set-up and for reading the truth behind the page."""

    def __init__(self, base_url: str, token: str = TOKEN):
        self.client = httpx.Client(base_url=base_url, headers={"Authorization": f"Bearer {token}"}, timeout=5.0)

    def get(self, path: str) -> Any:
        r = self.client.get(path)
        r.raise_for_status()
        return r.json()

    def post(self, path: str, body: Any = None) -> Any:
        r = self.client.post(path, json=body if body is not None else {})
        r.raise_for_status()
        return r.json() if r.content else None

    def status(self) -> dict:
        return self.get("/api/status")

    def sim_t(self, s: dict | None = None) -> float:
        """Simulation time (s) of a status object."""
        s = s or self.status()
        return float(s["sim"]["t_s"]) if s.get("sim") else float(s["t_s"])

    def wait_for(self, pred, timeout_s: float = 20.0, what: str = "condition", period_s: float = 0.05) -> dict:
        deadline = time.monotonic() + timeout_s
        s = self.status()
        while not pred(s):
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; last status: "
                                     f"state={s.get('state')} segment={s.get('segment_index')} "
                                     f"command={s.get('command')} localization.valid={s.get('localization', {}).get('valid')}")
            time.sleep(period_s)
            s = self.status()
        return s

    def wait_sim_s(self, dt_s: float) -> dict:
        t0 = self.sim_t()
        return self.wait_for(lambda s: self.sim_t(s) >= t0 + dt_s, timeout_s=10 + dt_s, what=f"{dt_s} s of sim time")

    def wait_localized(self) -> dict:
        return self.wait_for(lambda s: s.get("localization", {}).get("valid") is True, timeout_s=30,
                             what="valid localization")

    def reset(self) -> None:
        """No run active or paused; the robot on the first waypoint of the test route, still."""
        s = self.status()
        if s.get("run_id") is not None and s.get("state") not in ("idle", "finished", "aborted"):
            self.post(f"/api/runs/{s['run_id']}/abort")
            self.wait_for(lambda st: st["state"] in ("idle", "finished", "aborted"), what="run ended")
        self.place_at_route_start()

    def place_at_route_start(self) -> None:
        """Put the simulated robot at rest on waypoint 1 facing waypoint 2 (north, psi = pi/2).

        ``/api/sim/pose`` takes the map frame (ENU at the session datum); east/north of the datum
        come from the geodesic (azimuth clockwise from north: east = d sin az, north = d cos az),
        exact enough at a few metres."""
        datum = self.status()["datum"]
        lat0, lon0 = _route_start()
        az_deg, _, dist_m = Geod(ellps="WGS84").inv(datum["lon"], datum["lat"], lon0, lat0)
        east_m = dist_m * math.sin(math.radians(az_deg))
        north_m = dist_m * math.cos(math.radians(az_deg))
        self.post("/api/sim/pose", {"x": east_m, "y": north_m, "psi": math.pi / 2})
        self.wait_sim_s(0.5)
        self.wait_localized()

    def ensure_mission(self, name: str = "vineyard-199m") -> int:
        for m in self.get("/api/missions"):
            if m["name"] == name:
                return m["id"]
        with open(GOOD_ROUTE, "rb") as fh:
            r = self.client.post("/api/missions", files={"file": (GOOD_ROUTE.name, fh, "text/csv")},
                                 data={"name": name})
        r.raise_for_status()
        return r.json()["id"]


def _route_start() -> tuple[float, float]:
    lines = GOOD_ROUTE.read_text().splitlines()
    lat, lon = lines[1].split(",")
    return float(lat), float(lon)


def launch_chromium(playwright, webgl: bool = False):
    args = CHROMIUM_ARGS + (WEBGL_ARGS if webgl else [])
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=args, headless=True)


def login(page, base_url: str, token: str = TOKEN) -> None:
    page.goto(base_url + "/")
    page.locator("#login-token").fill(token)
    page.locator("#login-submit").click()
    page.locator("#app").wait_for(state="visible")
    # the status socket is live: the state chip shows a state
    page.wait_for_function("document.querySelector('#status-state').dataset.state !== undefined")


def no_horizontal_scroll(page) -> tuple[int, int]:
    return page.evaluate("[document.documentElement.scrollWidth, window.innerWidth]")


def segment_number(text: str) -> int | None:
    """The active segment index shown in ``#status-segment`` ("approach · 0 of 16", "3 of 16")."""
    import re

    m = re.search(r"(\d+) of \d+", text or "")
    return int(m.group(1)) if m else None


# ------------------------------------------------------------------ pytest fixtures

@pytest.fixture(scope="session")
def helpers():
    """The helpers above for the test modules (pytest's importlib mode cannot import conftest)."""
    import types

    return types.SimpleNamespace(TOKEN=TOKEN, GOOD_ROUTE=GOOD_ROUTE, PHONE=PHONE, DESKTOP=DESKTOP,
                                 login=login, no_horizontal_scroll=no_horizontal_scroll,
                                 segment_number=segment_number)


@pytest.fixture(scope="session")
def chromium_path() -> Path:
    why = chromium_missing_message()
    if why:
        pytest.fail(why, pytrace=False)
    return CHROMIUM


@pytest.fixture(scope="session")
def server(tmp_path_factory, chromium_path) -> ServerProcess:
    srv = ServerProcess(tmp_path_factory.mktemp("rownav-serve"))
    try:
        srv.start()
    except RuntimeError as exc:
        pytest.fail(str(exc), pytrace=False)
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="session")
def api(server) -> Api:
    return Api(server.base_url)


@pytest.fixture(scope="session")
def browser(chromium_path):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = launch_chromium(pw)
        yield b
        b.close()


def _context(browser, viewport):
    ctx = browser.new_context(viewport=viewport, device_scale_factor=1,
                              is_mobile=viewport["width"] < 600, has_touch=viewport["width"] < 600)
    ctx.set_default_timeout(15_000)
    return ctx


@pytest.fixture(params=["phone", "desktop"])
def viewport(request) -> dict:
    return PHONE if request.param == "phone" else DESKTOP


@pytest.fixture
def page(browser, viewport):
    ctx = _context(browser, viewport)
    pg = ctx.new_page()
    yield pg
    ctx.close()


@pytest.fixture
def phone_page(browser):
    ctx = _context(browser, PHONE)
    pg = ctx.new_page()
    yield pg
    ctx.close()


@pytest.fixture
def desktop_page(browser):
    ctx = _context(browser, DESKTOP)
    pg = ctx.new_page()
    yield pg
    ctx.close()
