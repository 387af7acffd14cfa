"""A mission file's per-waypoint ``speed`` / ``controller`` reach the follower of a run (issue 4).

Through the ASGI app with the real :class:`app.runtime.service.Runtime` (database, control thread
at 10 Hz on the monotonic clock, recorder), only the devices and the front end stood in for: the
front end reports a fresh, valid state at a pose the test sets. Mission (ENU at the datum,
metres): w1 (0, 0) -> w2 (0, 10) -> w3 (0, 12); the CSV gives w2 ``speed`` 0.5 and ``controller``
pid, i.e. segment 1 (w1 -> w2, the one that ends at w2) runs PID at v_ref 0.5; w3's cells are
empty. At (0, 5), mid segment 1 (past the 2 m start ramp, 5 m before the 3 m terminal ramp),
v_d = 0.5 * max(0.2, 1 * 1) = 0.5 and, on the line with e_psi = 0, eq. pid-map gives v = v_d,
w = 0: the command is (0.5, 0) from "pid", where the run's own PP would drive 1.0 m/s.
"""

from __future__ import annotations

import csv
import io
import math
import time
from queue import SimpleQueue

import pytest
from fastapi.testclient import TestClient

import app.runtime.service as service
from app.server import create_app
from app.wiring import Core
from nav.config import Config
from nav.geo import GeoPoint, Projection, SessionDatum
from nav.pipeline import Pipeline
from nav.types import State

TOKEN = "operator-token-for-segment-values-7"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
NORTH = math.pi / 2
DATUM = GeoPoint(42.87702, -77.03115, 180.0)
WPS_ENU = [(0.0, 0.0), (0.0, 10.0), (0.0, 12.0)]


class FakeFrontEnd:
    source = "dual"

    def __init__(self):
        self.datum = SessionDatum(DATUM)
        self.pose = (0.0, -1.0, NORTH)

    def feed(self, msg):
        pass

    def state(self, t_s):
        x, y, psi = self.pose
        return State(x, y, psi, t_s, True, ())  # stamped now: always fresh

    def status(self, t_s):
        return {"fix_quality": 4, "age_s": 0.0}


class FakeBridgeIO:
    def send(self, v, w, t):
        return b""

    def status(self, t):
        return {}

    def close(self):
        pass


class FakeDevices:
    world = None

    def __init__(self):
        self.bridge = FakeBridgeIO()
        self.inbox = SimpleQueue()

    def start(self):
        pass

    def stop(self):
        pass

    def status(self, t_s):
        return {}

    def ports(self):
        return {}


@pytest.fixture
def rig(tmp_path, monkeypatch):
    monkeypatch.setenv("ROWNAV_TOKEN", TOKEN)
    fe = FakeFrontEnd()
    monkeypatch.setattr(service, "build_devices", lambda cfg, clock, **kw: FakeDevices())
    monkeypatch.setattr(service, "build_core", lambda cfg: Core(fe, Pipeline(cfg, fe), None))
    db = str(tmp_path / "m.db")

    def client():
        cfg = Config()
        rt = service.Runtime(cfg, db, viewer_port=0)
        return TestClient(create_app(cfg, db, runtime=rt, web_dir=tmp_path / "web"), headers=AUTH)

    return fe, client


def mission_csv() -> bytes:
    proj = Projection(DATUM)
    cells = [("", ""), ("0.5", "pid"), ("", "")]
    lines = ["latitude,longitude,speed,controller"]
    for (x, y), (speed, ctrl) in zip(WPS_ENU, cells):
        lat, lon = proj.to_geo(x, y)
        lines.append(f"{lat!r},{lon!r},{speed},{ctrl}")
    return ("\n".join(lines) + "\n").encode()


def wait_status(c: TestClient, pred, timeout_s: float = 10.0) -> dict:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        st = c.get("/api/status").json()
        if pred(st):
            return st
        time.sleep(0.05)
    raise AssertionError(f"status never matched; last: {st}")


def mid_segment_1_pid(st: dict) -> bool:
    nav = st.get("navigation") or {}
    return st["state"] == "tracking" and st["segment_index"] == 1 and nav.get("controller") == "pid" \
        and (st["pose"] or {}).get("y") == 5.0


def test_mission_speed_and_controller_columns_drive_the_run_and_survive_a_restart(rig):
    fe, client = rig
    with client() as c:
        up = c.post("/api/missions", files={"file": ("row.csv", mission_csv(), "text/csv")})
        assert up.status_code == 201, up.text
        m = up.json()
        # importer round trip: stored per waypoint, empty cells stay empty, the export re-imports equal
        assert [(w["speed"], w["controller"]) for w in m["waypoints"]] == [(None, None), (0.5, "pid"), (None, None)]
        exported = c.get(f"/api/missions/{m['id']}/export.csv").text
        rows = list(csv.DictReader(io.StringIO(exported)))
        assert [(r["speed"], r["controller"]) for r in rows] == [("", ""), ("0.5", "pid"), ("", "")]
        again = c.post("/api/missions", files={"file": ("again.csv", exported.encode(), "text/csv")}).json()
        assert again["waypoints"] == m["waypoints"]

        r = c.post(f"/api/missions/{m['id']}/start", json={"controller": "pp"})
        assert r.status_code == 202, r.text
        run_id = r.json()["id"]
        st = wait_status(c, lambda s: s["state"] == "tracking" and s["segment_index"] == 0)
        assert st["navigation"]["controller"] == "pp"  # the connector: w1's cells are empty
        # the 3-D view's route: connector + 2 target segments, each with the file's controller for it
        route = c.app.state.runtime.viewer_snapshot()["route"]
        assert [sg["controller"] for sg in route["segments"]] == [None, "pid", None]
        fe.pose = (0.0, 5.0, NORTH)
        st = wait_status(c, mid_segment_1_pid)
        assert st["command"]["source"] == "navigation"
        assert st["command"]["v"] == pytest.approx(0.5) and st["command"]["w"] == pytest.approx(0.0, abs=1e-9)
        prov = c.get(f"/api/runs/{run_id}").json()["provenance"]
        assert prov["mission"]["waypoint_values"] == {"speed": [None, 0.5, None], "controller": [None, "pid", None]}
        log = list(csv.DictReader(io.StringIO(c.get(f"/api/runs/{run_id}/log.csv").text)))
        seg1 = [row for row in log if row["segment"] == "1" and row["phase"] == "tracking"]
        assert seg1 and {row["controller"] for row in seg1} == {"pid"}
        assert float(seg1[-1]["v_cmd"]) == pytest.approx(0.5)
    # the process stops mid-run; after the restart the run is interrupted and resumes with them
    fe.pose = (0.0, 5.0, NORTH)
    with client() as c:
        assert c.get(f"/api/runs/{run_id}").json()["state"] == "interrupted"
        r = c.post(f"/api/runs/{run_id}/resume")
        assert r.status_code == 200, r.text
        st = wait_status(c, mid_segment_1_pid)
        assert st["command"]["v"] == pytest.approx(0.5)
        assert c.post(f"/api/runs/{run_id}/abort").status_code == 200
