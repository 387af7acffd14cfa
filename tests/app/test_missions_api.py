"""The missions API through httpx against the ASGI app (and once through a real ``rownav serve``)."""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from app.models import Run, utcnow
from app.server import create_app
from nav.config import Config

SHARED = Path(__file__).resolve().parents[3] / "shared"
VINEYARD = SHARED / "routes" / "vineyard-199m.csv"
TOKEN = "operator-token-for-mission-tests-42"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
# eq. (hybrid) on the vineyard route: 40 m rows (PID), 2 m / 2.8 m turns (NMPC), 5.6 m / 8.8 m (PP)
VINEYARD_CLASSES = ["pid", "nmpc", "pp", "nmpc", "pid", "nmpc", "nmpc", "nmpc",
                    "pid", "nmpc", "pp", "nmpc", "pid", "nmpc", "nmpc", "pp"]


@pytest.fixture
def client(tmp_path, monkeypatch):
    monkeypatch.setenv("ROWNAV_TOKEN", TOKEN)
    app = create_app(Config(), str(tmp_path / "m.db"), web_dir=tmp_path / "web")
    with TestClient(app, headers=AUTH) as c:
        yield c


def counts(c: TestClient) -> tuple[int, int]:
    con = sqlite3.connect(c.app.state.db_path)
    try:
        return tuple(con.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0] for t in ("missions", "waypoints"))
    finally:
        con.close()


def upload(c: TestClient, data: bytes, filename: str = "route.csv", name: str | None = None,
           path: str = "/api/missions"):
    return c.post(path, files={"file": (filename, data, "text/csv")}, data={"name": name} if name else None)


def test_upload_vineyard_route(client):
    r = upload(client, VINEYARD.read_bytes(), "vineyard-199m.csv")
    assert r.status_code == 201, r.text
    m = r.json()
    assert m["name"] == "vineyard-199m" and m["source_format"] == "csv" and m["source_name"] == "vineyard-199m.csv"
    assert len(m["waypoints"]) == 17 and m["segment_count"] == 16
    assert [s["class"] for s in m["segments"]] == VINEYARD_CLASSES
    assert m["segments"][0]["length_m"] == pytest.approx(40.0, abs=0.01)
    assert m["length_m"] == pytest.approx(199.6, abs=0.05)
    assert m["waypoints"][0] == {"lat": 42.87702, "lon": -77.03115, "speed": None, "controller": None}
    import hashlib

    assert m["file_hash"] == hashlib.sha256(VINEYARD.read_bytes()).hexdigest()
    assert client.get(f"/api/missions/{m['id']}").json() == {**m, "notes": []}
    assert [x["id"] for x in client.get("/api/missions").json()] == [m["id"]]


def test_export_round_trip(client):
    first = upload(client, VINEYARD.read_bytes(), name="row A").json()
    csv_text = client.get(f"/api/missions/{first['id']}/export.csv")
    assert csv_text.headers["content-type"].startswith("text/csv")
    assert 'filename="row_A.csv"' in csv_text.headers["content-disposition"]
    again = upload(client, csv_text.content, "again.csv").json()
    assert again["waypoints"] == first["waypoints"] and again["segments"] == first["segments"]
    gj = client.get(f"/api/missions/{first['id']}/export.geojson")
    assert gj.headers["content-type"] == "application/geo+json"
    back = upload(client, gj.content, "again.geojson").json()
    assert back["waypoints"] == first["waypoints"] and back["name"] == "row A" and back["source_format"] == "geojson"


def test_validate_previews_and_stores_nothing(client):
    before = counts(client)
    r = upload(client, VINEYARD.read_bytes(), path="/api/missions/validate")
    assert r.status_code == 200
    p = r.json()
    assert p["valid"] and p["errors"] == [] and p["segment_count"] == 16
    assert [s["class"] for s in p["segments"]] == VINEYARD_CLASSES
    bad = b"latitude,longitude\n42.1,-77\n42.1,abc\n91,-77\n"
    p = upload(client, bad, path="/api/missions/validate").json()
    assert not p["valid"] and p["waypoints"] == []
    assert [(e["line"], e["field"]) for e in p["errors"]] == [(3, "longitude"), (4, "latitude")]
    p = client.post("/api/missions/validate", json={"waypoints": [{"lat": 1, "lon": 2}, {"lat": 1, "lon": 2}]}).json()
    assert not p["valid"] and p["errors"][0]["field"] == "waypoints[1].lat"
    assert counts(client) == before == (0, 0)


def test_bad_file_is_4xx_naming_the_line_and_stores_nothing(client):
    upload(client, VINEYARD.read_bytes())
    before = counts(client)
    # line 19 (one past the 17 waypoints and the header) duplicates line 18
    lines = VINEYARD.read_text().splitlines()
    r = upload(client, ("\n".join(lines + [lines[-1]]) + "\n").encode())
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail["line"] == 19 and "line 19" in detail["message"] and "zero-length" in detail["message"]
    r = upload(client, b"latitude,longitude\n42.1,-77\n42.2,-77,3\n")
    assert r.status_code == 422 and r.json()["detail"]["line"] == 3
    assert upload(client, b"\x00\x01\x02garbage").status_code == 422
    assert upload(client, b"PK\x03\x04zip", "route.kmz").status_code == 415
    assert counts(client) == before


def test_size_limits(tmp_path, monkeypatch):
    monkeypatch.setenv("ROWNAV_TOKEN", TOKEN)
    cfg = Config.model_validate({"server": {"max_upload_bytes": 2000}})
    with TestClient(create_app(cfg, str(tmp_path / "s.db")), headers=AUTH) as c:
        body = b"latitude,longitude\n" + b"".join(f"42.{i:05d},-77\n".encode() for i in range(200))
        assert 2000 < len(body) < 2000 + 64 * 1024
        r = upload(c, body)
        assert r.status_code == 413 and "over the limit of 2000 bytes" in r.json()["detail"]["message"]
        r = upload(c, body * 40)  # past the whole-request limit (Content-Length): refused before reading
        assert r.status_code == 413 and r.json()["detail"]

        def chunked():  # no Content-Length: counted while streaming
            yield b'--x\r\nContent-Disposition: form-data; name="file"; filename="a.csv"\r\n\r\n'
            yield from (b"42.1,-77\n" for _ in range(20000))
            yield b"\r\n--x--\r\n"

        r = c.post("/api/missions", content=chunked(), headers={"content-type": "multipart/form-data; boundary=x"})
        assert r.status_code == 413 and "request body over" in r.json()["detail"]
        assert counts(c) == (0, 0)


def test_json_missions(client):
    r = client.post("/api/missions", json={"name": "recorded", "waypoints": [
        {"lat": 42.87702, "lon": -77.03115}, {"lat": 42.87738, "lon": -77.03115, "speed": 0.8, "controller": "pid"}]})
    assert r.status_code == 201, r.text
    m = r.json()
    assert m["source_format"] == "json" and m["segment_count"] == 1
    assert m["waypoints"][1] == {"lat": 42.87738, "lon": -77.03115, "speed": 0.8, "controller": "pid"}
    r = client.post("/api/missions", json={"waypoints": [{"lat": 91, "lon": 0}]})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "waypoints", 0, "lat"]
    r = client.post("/api/missions", json={"waypoints": []})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "waypoints"]
    r = client.post("/api/missions", content=b'{"waypoints": [{"lat": NaN, "lon": 1}]}',
                    headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"][0]["input"] == "nan"  # JSON-safe
    r = client.post("/api/missions", json={"waypoints": [{"lat": 1, "lon": 2, "speed": 2.5}]})
    assert r.status_code == 422 and r.json()["detail"]["field"] == "waypoints[0].speed"
    r = client.post("/api/missions", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"][0]["type"] == "json_invalid"
    r = client.post("/api/missions", content=b"lat,lon\n1,2\n", headers={"content-type": "text/csv"})
    assert r.status_code == 415
    r = client.post("/api/missions", files={"other": ("a.csv", b"x")})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"]
    assert counts(client) == (1, 2)


def test_real_formats_upload(client):
    td = SHARED / "testdata"
    r = upload(client, (td / "ardupilot/rover1.txt").read_bytes(), "rover1.txt")
    assert r.status_code == 201 and r.json()["source_format"] == "wpl" and len(r.json()["waypoints"]) == 16
    assert r.json()["notes"][0] == "line 2: item 0 is the home position, skipped"
    r = upload(client, (td / "qgroundcontrol/simple_square.plan").read_bytes(), "simple_square.plan")
    assert r.status_code == 201 and r.json()["segment_count"] == 3
    r = upload(client, (td / "togeojson/linestring.kml").read_bytes(), "linestring.kml")
    assert r.status_code == 201 and r.json()["name"] == "LineString.kml"
    r = upload(client, (td / "qgroundcontrol/PolygonGood.kml").read_bytes(), "PolygonGood.kml")
    assert r.status_code == 422 and r.json()["detail"]["field"] == "Placemark[0]"


def _add_run(c: TestClient, mission_id: int, state: str) -> int:
    with c.app.state.sessions() as s:
        run = Run(mission_id=mission_id, controller="hybrid", localization="dual", state=state, started_at=utcnow())
        s.add(run)
        s.commit()
        return run.id


def test_delete(client):
    a = upload(client, VINEYARD.read_bytes()).json()["id"]
    assert client.delete(f"/api/missions/{a}").status_code == 204
    assert client.get(f"/api/missions/{a}").status_code == 404
    assert counts(client) == (0, 0)  # no runs: erased, waypoints with it

    b = upload(client, VINEYARD.read_bytes()).json()["id"]
    run = _add_run(client, b, "paused")
    r = client.delete(f"/api/missions/{b}")
    assert r.status_code == 409 and f"run {run} is active" in r.json()["detail"]
    with client.app.state.sessions() as s:
        s.get(Run, run).state = "finished"
        s.commit()
    assert client.delete(f"/api/missions/{b}").status_code == 204
    assert client.get(f"/api/missions/{b}").status_code == 404
    assert client.get("/api/missions").json() == []
    assert counts(client) == (1, 17)  # archived: the finished run keeps its geometry


def test_ids_and_unknown_missions(client):
    r = client.get("/api/missions/7")
    assert r.status_code == 404 and r.json() == {"detail": "no mission 7"}
    assert client.get(f"/api/missions/{2**63}").status_code == 422
    assert client.get("/api/missions/abc").status_code == 422
    assert client.get("/api/missions/7/export.csv").status_code == 404


def test_restart_interrupts_active_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("ROWNAV_TOKEN", TOKEN)
    db = str(tmp_path / "r.db")
    with TestClient(create_app(Config(), db), headers=AUTH) as c:
        mid = upload(c, VINEYARD.read_bytes()).json()["id"]
        tracking, done = _add_run(c, mid, "tracking"), _add_run(c, mid, "finished")
    with TestClient(create_app(Config(), db), headers=AUTH) as c:
        con = sqlite3.connect(db)
        states = dict(con.execute("SELECT id, state FROM runs").fetchall())
        events = con.execute("SELECT run_id, from_state, to_state FROM run_events").fetchall()
        con.close()
    assert states == {tracking: "interrupted", done: "finished"}
    assert events == [(tracking, "tracking", "interrupted")]


def test_unexpected_errors_are_json_500_and_routes_added_later_win_over_the_page(tmp_path, monkeypatch):
    monkeypatch.setenv("ROWNAV_TOKEN", TOKEN)
    web = tmp_path / "web"
    web.mkdir()
    (web / "index.html").write_text("<!doctype html><title>rownav</title>")
    app = create_app(Config(), str(tmp_path / "e.db"), web_dir=web)

    @app.get("/api/boom")
    def boom() -> dict:
        raise RuntimeError("secret internals")

    @app.get("/late")
    def late() -> dict:
        return {"late": True}

    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/api/boom")
        assert r.status_code == 500 and r.json() == {"detail": "internal server error"}
        assert "secret" not in r.text
        assert c.get("/").text.startswith("<!doctype html>")
        assert c.get("/late").json() == {"late": True}
        assert c.get("/missing.js").json() == {"detail": "Not Found"}
        assert c.get("/api/missing").json() == {"detail": "Not Found"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_real_server_end_to_end(tmp_path):
    port = _free_port()
    env = {**os.environ, "ROWNAV_TOKEN": TOKEN}
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--db",
                             str(tmp_path / "e2e.db")], env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        base = f"http://127.0.0.1:{port}"
        for _ in range(200):
            try:
                if httpx.get(f"{base}/api/health", timeout=0.5).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.05)
        with httpx.Client(base_url=base, headers=AUTH, timeout=5) as h:
            r = h.post("/api/missions", files={"file": ("v.csv", VINEYARD.read_bytes())})
            assert r.status_code == 201 and r.json()["segment_count"] == 16
            assert h.get("/api/missions/1/export.csv").text.splitlines()[0] == "latitude,longitude"
            assert httpx.get(f"{base}/api/missions").status_code == 401
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=10)
    assert "operator token: the value of ROWNAV_TOKEN" in out
    assert json.dumps(TOKEN) not in out


def test_segments_carry_the_file_values_of_the_waypoint_they_end_at(client):
    # w1 -> w2 (40 m north, pid class) ends at w2: speed 0.6, PP; w2 -> w3 (5.6 m east) ends at w3: none.
    # w1's own values govern the connector from wherever the robot starts, not a target segment.
    csv = b"lat,lon,speed,controller\n42.87702,-77.03115,0.9,nmpc\n42.87738,-77.03115,0.6,PP\n42.87738,-77.03108,,\n"
    preview = upload(client, csv, path="/api/missions/validate").json()
    stored = upload(client, csv).json()
    for m in (preview, stored):
        segs = m["segments"]
        assert [s["class"] for s in segs] == ["pid", "pp"]  # the class stays the length's (eq. hybrid)
        assert [(s["controller"], s["speed"]) for s in segs] == [("pp", 0.6), (None, None)]
    again = client.get(f"/api/missions/{stored['id']}").json()
    assert again["segments"] == stored["segments"]
