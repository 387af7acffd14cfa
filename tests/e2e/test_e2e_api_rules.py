"""The runtime's API rules through the real server: who may do what, and what is refused.

* every mutating route answers 401 without a token and 403 for a viewer (login/logout excepted:
  they are how a token becomes a cookie); the teleop websocket refuses both;
* start is refused (409, with the reason) for a first waypoint beyond the approach limit, while
  localization is invalid, and while another run is active; abort is final;
* the default command source (``POST /api/command``), the simulation endpoints, commissioning.
"""

from __future__ import annotations

import json

import httpx
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

# the paths of the runtime and their methods that change something (checked against openapi.json)
MUTATING = {"post", "put", "patch", "delete"}
OPEN = {"/api/auth/login", "/api/auth/logout"}


def _fill(path: str) -> str:
    return path.replace("{mission_id}", "1").replace("{run_id}", "1").replace("{token_id}", "1")


def test_auth_matrix_conflicts_abort_and_side_routes(server, viewer_token, vineyard):
    srv = server
    spec = srv.client.get("/openapi.json").json()
    routes = [(m, p) for p, ops in spec["paths"].items() for m in ops if m in MUTATING and p not in OPEN]
    assert len(routes) >= 12
    for path in ("/api/missions/{mission_id}/start", "/api/runs/{run_id}/pause", "/api/runs/{run_id}/resume",
                 "/api/runs/{run_id}/abort", "/api/command", "/api/sim/faults", "/api/sim/pose", "/api/commissioning"):
        assert ("post", path) in routes, path
    anon = httpx.Client(base_url=srv.base, timeout=20)
    viewer = httpx.Client(base_url=srv.base, headers={"Authorization": f"Bearer {viewer_token}"}, timeout=20)
    for method, path in routes:
        url = _fill(path)
        r = anon.request(method.upper(), url, json={})
        assert r.status_code == 401 and "detail" in r.json(), (method, path, r.status_code)
        r = viewer.request(method.upper(), url, json={})
        assert r.status_code == 403 and "detail" in r.json(), (method, path, r.status_code)
    assert viewer.get("/api/status").status_code == 200 and anon.get("/api/status").status_code == 401
    for token in (None, viewer_token):
        with pytest.raises(InvalidStatus) as exc:
            connect(srv.ws_url("/api/ws/teleop", token=token), open_timeout=10).close()
        assert exc.value.response.status_code == 403
    with connect(srv.ws_url("/api/ws/status", token=viewer_token), open_timeout=10) as ws:
        assert json.loads(ws.recv(timeout=5))["mode"] == "sim"

    srv.wait(lambda s: s["localization"]["valid"], "valid localization")
    # ---- approach limit: a mission 100 m north of the robot
    far = srv.json_mission("far", [(lat + 0.0009, lon) for lat, lon in vineyard[:3]])
    r = srv.client.post(f"/api/missions/{far['id']}/start", json={"controller": "pp"})
    assert r.status_code == 409 and "approach limit" in r.json()["detail"], r.text
    assert srv.client.get("/api/runs").json() == []  # a refused start stores nothing

    # ---- invalid localization
    near = srv.json_mission("near", vineyard[:3])
    assert srv.client.post("/api/sim/faults", json={"gnss": "drop"}).status_code == 200
    srv.wait(lambda s: not s["localization"]["valid"], "invalid localization")
    r = srv.client.post(f"/api/missions/{near['id']}/start", json={"controller": "pp"})
    assert r.status_code == 409 and "localization is not valid" in r.json()["detail"], r.text
    assert srv.client.post("/api/sim/faults", json={"gnss": "ok"}).status_code == 200
    srv.wait(lambda s: s["localization"]["valid"], "valid localization again")

    # ---- start, a second start refused, abort is final
    r = srv.client.post(f"/api/missions/{near['id']}/start", json={"controller": "pp"})
    assert r.status_code == 202, r.text
    run_id = r.json()["id"]
    assert srv.client.post(f"/api/missions/{far['id']}/start", json={}).status_code == 409
    assert srv.client.delete(f"/api/missions/{near['id']}").status_code == 409  # its run is active
    r = srv.client.post(f"/api/runs/{run_id}/abort")
    assert r.status_code == 200 and r.json()["state"] == "aborted", r.text
    srv.wait(lambda s: s["state"] == "aborted", "aborted")
    for action in ("resume", "pause", "abort"):
        r = srv.client.post(f"/api/runs/{run_id}/{action}")
        assert r.status_code == 409, (action, r.status_code, r.text)
    assert srv.client.post("/api/runs/999/resume").status_code == 404
    events = [(e["from_state"], e["to_state"], e["reason"]) for e in srv.client.get(f"/api/runs/{run_id}/events").json()]
    assert events[-1][1:] == ("aborted", "operator_abort")

    # ---- the default command source (20): drives when nothing higher is fresh, times out after 1 s
    r = srv.client.post("/api/command", json={"v": 0.1, "w": 0.0})
    assert r.status_code == 200 and r.json()["source"] == "default", r.text
    srv.wait(lambda s: s["command"]["source"] == "default" and s["command"]["v"] == 0.1, "the default command")
    srv.wait(lambda s: s["command"]["source"] == "none", "the default command to time out")
    assert srv.client.post("/api/command", json={"v": 5.0, "w": 0.0}).status_code == 422  # beyond the 2 m/s clamp
    assert srv.client.post("/api/command", json={"v": "fast", "w": 0.0}).status_code == 422

    # ---- simulation endpoints
    assert srv.client.post("/api/sim/faults", json={"gnss": "sideways"}).status_code == 422
    assert srv.client.post("/api/sim/faults", json={"teleport": "ok"}).status_code == 422
    pose = srv.status()["pose"]
    target = (pose["x"] + 3.0, pose["y"] - 1.0, 0.5)
    r = srv.client.post("/api/sim/pose", json=dict(zip(("x", "y", "psi"), target)))
    assert r.status_code == 200 and r.json()["frame"] == "map", r.text
    moved = srv.wait(lambda s: abs(s["pose"]["x"] - target[0]) < 0.05 and abs(s["pose"]["y"] - target[1]) < 0.05,
                     "the measured pose at the new place")
    assert abs(moved["pose"]["psi"] - 0.5) < 0.02
    assert srv.client.post("/api/sim/pose", json={"x": "nan", "y": 0, "psi": 0}).status_code == 422

    # ---- commissioning results stored with a timestamp
    r = srv.client.post("/api/commissioning", json={"check": "ey_sign", "passed": True, "readings": {"e_y_left_m": 0.5}})
    assert r.status_code == 201 and r.json()["at"], r.text
    got = srv.client.get("/api/commissioning").json()
    assert got["latest"]["ey_sign"]["passed"] is True and got["results"][-1]["readings"] == {"e_y_left_m": 0.5}
    assert srv.client.post("/api/commissioning", json={"check": "Bad Name", "passed": True}).status_code == 422
