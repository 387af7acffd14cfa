"""End-to-end harness: the real server as a subprocess, real HTTP (httpx) and websockets.

``rownav serve --sim --sim-rate 10 --port P --viewer-port 0 --db <tmp>`` is started with a known
operator token (``ROWNAV_TOKEN``); :class:`Server` waits for ``/api/health``, offers an httpx
client, ``kill9()`` / ``restart()`` on the same database, and a status-websocket recorder that
keeps every pushed status (one per control cycle) for checks in simulated time.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import httpx
import pytest
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[2]
ROWNAV = ROOT / ".venv" / "bin" / "rownav"
VINEYARD = ROOT.parent / "shared" / "routes" / "vineyard-199m.csv"
TOKEN = "e2e-operator-token-0123456789abcdef"
SIM_RATE = 10
START_TIMEOUT_S = 60.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class StatusRecorder:
    """Collects every status pushed on WS /api/ws/status in a background thread."""

    def __init__(self, url: str):
        self.items: list[dict] = []
        self._stop = threading.Event()
        self._ws = connect(url, open_timeout=10, max_size=None)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                try:
                    msg = self._ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                self.items.append(json.loads(msg))
        except Exception:  # noqa: BLE001 - connection closed at the end
            return

    def since(self, t_s: float) -> list[dict]:
        return [s for s in list(self.items) if s["t_s"] >= t_s]

    def close(self) -> None:
        self._stop.set()
        try:
            self._ws.close()
        except Exception:  # noqa: BLE001
            pass
        self._thread.join(2)


class Server:
    """``serve_args`` replaces ``--sim --sim-rate <rate>`` (e.g. ``["--config", FILE]``: hardware mode)."""

    def __init__(self, db: Path, rate: int = SIM_RATE, serve_args: list[str] | None = None):
        self.db = db
        self.rate = rate
        self.serve_args = ["--sim", "--sim-rate", str(rate)] if serve_args is None else list(serve_args)
        self.port = free_port()
        self.proc: subprocess.Popen | None = None
        self.log_path = db.parent / f"server-{self.port}.log"
        self.base = f"http://127.0.0.1:{self.port}"
        self.client = httpx.Client(base_url=self.base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=20)
        self.recorders: list[StatusRecorder] = []

    def start(self) -> "Server":
        env = dict(os.environ, ROWNAV_TOKEN=TOKEN)
        self._log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            [str(ROWNAV), "serve", *self.serve_args, "--port", str(self.port),
             "--viewer-port", "0", "--db", str(self.db)],
            cwd=str(ROOT), env=env, stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited {self.proc.returncode}: {self.log()}")
            try:
                if self.client.get("/api/health").status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        raise RuntimeError(f"server did not come up: {self.log()}")

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-4000:]
        except OSError:
            return ""

    def kill9(self) -> None:
        for r in self.recorders:
            r.close()
        self.recorders.clear()
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)

    def stop(self) -> None:
        for r in self.recorders:
            r.close()
        self.recorders.clear()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()

    def restart(self) -> "Server":
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.client.close()
        self.client = httpx.Client(base_url=self.base, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=20)
        return self.start()

    def ws_url(self, path: str, token: str | None = TOKEN) -> str:
        url = f"ws://127.0.0.1:{self.port}{path}"
        return f"{url}?token={token}" if token else url

    def record_status(self) -> StatusRecorder:
        rec = StatusRecorder(self.ws_url("/api/ws/status"))
        self.recorders.append(rec)
        return rec

    # ------------------------------------------------------------------ helpers

    def status(self) -> dict:
        r = self.client.get("/api/status")
        r.raise_for_status()
        return r.json()

    def wait(self, pred, what: str, timeout_s: float = 60.0, period_s: float = 0.02) -> dict:
        deadline = time.monotonic() + timeout_s
        st = None
        while time.monotonic() < deadline:
            st = self.status()
            if pred(st):
                return st
            time.sleep(period_s)
        raise AssertionError(f"timed out waiting for {what}; last status: state={st and st.get('state')} "
                             f"reason={st and st.get('reason')} loc={st and st.get('localization', {}).get('reasons')}")

    def wait_run(self, run_id: int, pred, what: str, timeout_s: float = 30.0) -> dict:
        """Poll GET /api/runs/{id} until ``pred(run)`` (the recorder writes off the control thread)."""
        deadline = time.monotonic() + timeout_s
        run = None
        while time.monotonic() < deadline:
            run = self.client.get(f"/api/runs/{run_id}").json()
            if pred(run):
                return run
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}; run: state={run and run.get('state')}")

    def wait_sim_s(self, dt_s: float) -> dict:
        t0 = self.status()["t_s"]
        return self.wait(lambda s: s["t_s"] >= t0 + dt_s, f"{dt_s} s of simulated time")

    def upload(self, path: Path = VINEYARD) -> dict:
        r = self.client.post("/api/missions", files={"file": (path.name, path.read_bytes(), "text/csv")})
        assert r.status_code == 201, r.text
        return r.json()

    def json_mission(self, name: str, latlon: list[tuple[float, float]]) -> dict:
        r = self.client.post("/api/missions", json={"name": name, "waypoints": [{"lat": a, "lon": b} for a, b in latlon]})
        assert r.status_code == 201, r.text
        return r.json()


def vineyard_latlon() -> list[tuple[float, float]]:
    lines = VINEYARD.read_text().strip().splitlines()[1:]
    return [tuple(float(x) for x in line.split(",")) for line in lines]


@pytest.fixture
def vineyard() -> list[tuple[float, float]]:
    return vineyard_latlon()


@pytest.fixture
def viewer_token(server) -> str:
    r = server.client.post("/api/tokens", json={"role": "viewer", "label": "e2e viewer"})
    assert r.status_code == 201, r.text
    return r.json()["token"]


def _start_localized(tmp_path, serve_args: list[str] | None = None) -> Server:
    """A server (``serve_args`` as :class:`Server`; default ``serve --sim``) whose receivers have
    produced a valid state within 20 s, else the test fails with the devices' status and the log.

    (A fresh ``serve --sim`` that sometimes never localized was a pacing deadlock in
    app.runtime.simworld, fixed there: a stuck start is a bug again, not something to retry.)
    """
    srv = Server(tmp_path / "rownav.db", serve_args=serve_args).start()
    try:
        srv.wait(lambda s: s["localization"]["valid"], "valid localization", timeout_s=20.0)
    except AssertionError as exc:
        devices = json.dumps(srv.status().get("devices"))
        log = srv.log()
        srv.stop()
        raise AssertionError(f"{exc}\ndevices: {devices}\nserver log:\n{log}") from None
    return srv


@pytest.fixture
def server(tmp_path):
    srv = _start_localized(tmp_path)
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture
def start_localized(tmp_path):
    """A factory: ``start_localized(serve_args)`` starts a server with those ``serve`` arguments
    instead of ``--sim`` (e.g. ``["--config", FILE]``: hardware mode) and waits for a valid state
    (:func:`_start_localized`); every server it started is stopped at the end."""
    started: list[Server] = []

    def start(serve_args: list[str]) -> Server:
        srv = _start_localized(tmp_path, serve_args)
        started.append(srv)
        return srv

    try:
        yield start
    finally:
        for srv in started:
            srv.stop()
