"""The paper's route end to end through the real server in simulation (``--sim-rate 10``).

One run of the hybrid controller over ``vineyard-199m.csv`` with, on the way: a GNSS drop (the
bridge must write zero within the freshness budget and the run continue by itself after the
fix returns), an operator pause and resume, and keyboard teleop overriding navigation and
handing back after its 0.5 s timeout. The run must finish with the paper's metrics, a CSV log
that ``rownav metrics`` reproduces, an MCAP log Foxglove can read, a trace and provenance.

All times compared here are simulated seconds of the server's clock (``t_s`` of the status pushed
on WS /api/ws/status every control cycle, the simulator's Feather tap), never wall-clock ones.
"""

from __future__ import annotations

import csv
import io
import json
import math
import subprocess
import time

from mcap.reader import make_reader
from websockets.sync.client import connect


from pathlib import Path

ROWNAV = Path(__file__).resolve().parents[2] / ".venv" / "bin" / "rownav"
MAX_STATE_AGE_S = 0.25  # control.common.max_state_age_s (paper Sec. Safety)
PERIOD_S = 0.1  # control.common.period_s
KEYBOARD_TIMEOUT_S = 0.5  # safety.mux.keyboard_timeout_s

# Segment lengths of the route, worked out by hand from the CSV: a latitude step of 0.000360067 deg
# is 40.0 m (111.1 km/deg at 42.88 deg N), 0.000018004 deg is 2.0 m, a longitude step of 0.000068541
# deg is 5.6 m (81.7 km/deg there), 0.000034271 deg 2.8 m; eq. (hybrid): <= 3 m NMPC, >= 15 m PID.
EXPECTED_CLASSES = ["pid", "nmpc", "pp", "nmpc", "pid", "nmpc", "nmpc", "nmpc",
                    "pid", "nmpc", "pp", "nmpc", "pid", "nmpc", "nmpc", "pp"]


def _events(srv, run_id):
    r = srv.client.get(f"/api/runs/{run_id}/events")
    assert r.status_code == 200
    return [(e["from_state"], e["to_state"], e["reason"]) for e in r.json()]


def test_vineyard_hybrid_run_with_dropout_pause_and_teleop(server):
    srv = server
    srv.wait(lambda s: s["localization"]["valid"], "valid localization")
    mission = srv.upload()
    assert mission["segment_count"] == 16 and len(mission["waypoints"]) == 17
    assert [s["class"] for s in mission["segments"]] == EXPECTED_CLASSES
    assert abs(mission["segments"][0]["length_m"] - 40.0) < 0.1
    assert abs(mission["segments"][2]["length_m"] - 5.6) < 0.1
    assert abs(mission["length_m"] - 199.6) < 0.3

    rec = srv.record_status()
    r = srv.client.post(f"/api/missions/{mission['id']}/start", json={"controller": "hybrid"})
    assert r.status_code == 202, r.text
    run = r.json()
    assert run["controller"] == "hybrid" and run["state"] in ("waiting", "aligning", "tracking")
    again = srv.client.post(f"/api/missions/{mission['id']}/start", json={"controller": "pp"})
    assert again.status_code == 409 and f"run {run['id']}" in again.json()["detail"]

    # ---- GNSS drop while driving on segment 1: zero at the bridge, hold, continue by itself
    srv.wait(lambda s: s["state"] == "tracking" and s["segment_index"] == 1 and s["command"]["v"] > 0.3,
             "tracking on segment 1")
    srv.wait_sim_s(2.0)
    fault = srv.client.post("/api/sim/faults", json={"gnss": "drop"})
    assert fault.status_code == 200, fault.text
    t_fault = fault.json()["t_s"]
    held = srv.wait(lambda s: s["state"] == "holding" and (s["sim"]["feather_rx"]["zero_since_s"] or -1) >= t_fault,
                    "hold after the GNSS drop")
    srv.wait_sim_s(1.0)
    pushes = rec.since(t_fault - 0.5)
    last_fix = max(p["pose"]["t_s"] for p in pushes)  # the newest GGA the front end ever got
    zero_at_feather = srv.status()["sim"]["feather_rx"]["zero_since_s"]
    # logic: every cycle whose state is older than the freshness limit commands zero
    for p in pushes:
        if p["t_s"] - last_fix > MAX_STATE_AGE_S + 1e-9:
            assert p["command"]["v"] == 0.0 and p["command"]["w"] == 0.0, p["command"]
            assert p["command"]["source"] == "safety"
    latency_fault = zero_at_feather - t_fault
    latency_fix = zero_at_feather - last_fix
    print(f"\nGNSS drop -> zero line at the Feather: {latency_fault:.3f} s after the fault, "
          f"{latency_fix:.3f} s after the last fix (sim time)")
    assert 0.0 < latency_fix <= MAX_STATE_AGE_S + PERIOD_S + 0.05, latency_fix
    assert latency_fault <= MAX_STATE_AGE_S + PERIOD_S + 0.05 + 0.05, latency_fault  # + GGA latency 30 ms
    assert held["segments_done"] == 0 and held["run_id"] == run["id"]
    assert srv.client.post("/api/sim/faults", json={"gnss": "ok"}).status_code == 200
    srv.wait(lambda s: s["state"] == "tracking", "tracking again after the fix returned", timeout_s=30)

    # ---- operator pause: zero command, progress kept; resume rejoins
    before = srv.status()
    paused = srv.client.post(f"/api/runs/{run['id']}/pause")
    assert paused.status_code == 200 and paused.json()["state"] == "paused", paused.text
    srv.wait_sim_s(2.0)
    p1 = srv.status()
    srv.wait_sim_s(1.0)
    p2 = srv.status()
    assert p2["state"] == "paused" and p2["command"]["v"] == 0.0 and p2["command"]["w"] == 0.0
    assert p2["segments_done"] >= before["segments_done"]
    moved = math.hypot(p2["sim"]["truth"]["x"] - p1["sim"]["truth"]["x"], p2["sim"]["truth"]["y"] - p1["sim"]["truth"]["y"])
    assert moved < 0.005, f"robot moved {moved:.3f} m while paused"
    resumed = srv.client.post(f"/api/runs/{run['id']}/resume")
    assert resumed.status_code == 200, resumed.text
    srv.wait(lambda s: s["state"] == "tracking" and s["command"]["source"] == "navigation", "tracking after resume")

    # ---- teleop: one lease; keyboard (255) overrides navigation, hands back 0.5 s after the last message
    with connect(srv.ws_url("/api/ws/teleop"), open_timeout=10) as ws:
        assert json.loads(ws.recv(timeout=5))["lease"] == "granted"
        with connect(srv.ws_url("/api/ws/teleop"), open_timeout=10) as ws2:
            assert json.loads(ws2.recv(timeout=5)) == {"error": "teleop lease held by another operator"}
            try:
                ws2.recv(timeout=5)
            except Exception as exc:  # noqa: BLE001 - ConnectionClosed carries the close frame
                assert getattr(exc, "rcvd", None) is not None and exc.rcvd.code == 4409
        t_teleop = srv.status()["t_s"]
        for _ in range(40):  # every 10 ms wall = 0.1 s simulated at rate 10, i.e. 10 Hz simulated
            ws.send(json.dumps({"v": 0.0, "w": 0.0}))
            time.sleep(0.01)
        srv.wait(lambda s: s["command"]["source"] == "navigation", "navigation to drive again")
        srv.wait_sim_s(0.5)
        pushes = [p for p in rec.since(t_teleop) if p["state"] == "tracking" and p["teleop"]["stamp_s"] is not None]
        kb = [p for p in pushes if p["command"]["source"] == "keyboard"]
        assert kb, "keyboard never won the mux"
        assert any(p["navigation"]["v"] > 0.05 for p in kb), "navigation was not asking to move"
        assert all(p["command"]["v"] == 0.0 for p in kb)
        for p in pushes:  # each cycle: the keyboard wins while |t - stamp| <= 0.5 s, then navigation
            age = p["t_s"] - p["teleop"]["stamp_s"]
            assert p["command"]["source"] == ("keyboard" if age <= KEYBOARD_TIMEOUT_S else "navigation"), (age, p["command"])
        stamp = max(p["teleop"]["stamp_s"] for p in pushes)  # the last message
        handback = min(p["t_s"] for p in pushes if p["t_s"] > stamp and p["command"]["source"] == "navigation") - stamp
        assert handback > KEYBOARD_TIMEOUT_S
        print(f"teleop hand-back {handback:.3f} s after the last message (sim time)")

    # ---- to the end
    done = srv.wait(lambda s: s["state"] in ("finished", "aborted", "paused"), "the run to end", timeout_s=150)
    assert done["state"] == "finished", done
    final = srv.wait_run(run["id"], lambda r: r["metrics"] is not None, "the run's metrics")
    assert final["state"] == "finished" and final["segments_done"] == 16 and final["ended_at"]
    m = final["metrics"]
    assert m["completed"] is True and m["n"] > 1000 and m["evaluated_m"] > 150
    for key in ("mae", "rmse", "p95", "max"):
        assert m[key] is not None and 0 < m[key] < 0.5, (key, m[key])
    assert m["mae"] <= m["rmse"] <= m["max"] and m["p95"] <= m["max"]
    assert m["true_mae"] is not None and m["noise_floor_mae"] is not None
    ev = _events(srv, run["id"])
    assert ("idle", "waiting", "start") in ev
    assert ("tracking", "holding", "stale_state") in ev or any(e[:2] == ("tracking", "holding") for e in ev)
    assert ("holding", "tracking", "localization_restored") in ev
    assert any(e[1:] == ("paused", "operator_pause") for e in ev)
    assert ("paused", "waiting", "operator_resume") in ev
    assert ev[-1] == ("tracking", "finished", "route_complete")

    # ---- provenance (paper: Implementation and Reuse Guidance)
    prov = final["provenance"]
    version = srv.client.get("/api/health").json()["version"]
    assert prov["software"]["version"] == version and prov["mode"] == "sim" and prov["controller"] == "hybrid"
    assert prov["mission"]["file_hash"] == mission["file_hash"] and prov["mission"]["waypoints"] == 17
    assert set(prov["ports"]) == {"um982", "feather"} and prov["ports"]["um982"]["baud"] == 115200
    assert prov["message_periods"]["gnss_period_s"] == 0.1 and prov["datum"]["lat"] is not None
    assert prov["config"]["control"]["hybrid"]["nmpc_max_m"] == 3.0 and prov["waypoint_zero"]

    # ---- the CSV log: CONTRACT.md columns, and `rownav metrics` reproduces the stored metrics
    text = srv.client.get(f"/api/runs/{run['id']}/log.csv").text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert list(rows[0])[:13] == ["t", "phase", "controller", "segment", "x", "y", "psi", "e_y", "e_psi", "along",
                                  "v_cmd", "w_cmd", "valid"]
    assert len(rows) == m["samples"]
    ts = [float(r["t"]) for r in rows]
    assert all(b > a for a, b in zip(ts, ts[1:]))
    assert {"keyboard", "safety", "navigation"} <= {r["source"] for r in rows}
    assert any(r["nmpc_status"] for r in rows if r["controller"] == "nmpc")
    assert all(r["true_x"] for r in rows[10:])
    log_path = srv.db.parent / "runs" / str(run["id"]) / "log.csv"
    assert log_path.is_file()
    out = subprocess.run([str(ROWNAV), "metrics", str(log_path), "--json"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    cli = json.loads(out.stdout)
    for key in ("mae", "rmse", "p95", "max", "n", "acquired_index"):
        assert cli[key] == m[key] or abs(cli[key] - m[key]) < 1e-12, (key, cli[key], m[key])

    # ---- MCAP: JSON-schema channels a Foxglove reader understands
    data = srv.client.get(f"/api/runs/{run['id']}/log.mcap").content
    reader = make_reader(io.BytesIO(data))
    counts: dict[str, int] = {}
    first_cycle = None
    for schema, channel, message in reader.iter_messages():
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "/rownav/cycle" and first_cycle is None:
            first_cycle = json.loads(message.data)
    assert counts["/rownav/cycle"] == len(rows) and counts["/rownav/events"] == len(ev)
    assert counts["/rownav/run"] == 2  # provenance at the start, metrics at the end
    assert set(first_cycle) >= {"t", "e_y", "along", "valid", "source"}

    # ---- trace for the page's plots
    tr = srv.client.get(f"/api/runs/{run['id']}/trace").json()
    assert len(tr["along"]) == len(tr["e_y"]) == len(tr["x"]) == len(tr["y"]) == len(rows)
    assert len(tr["path"]) == 18  # waypoint zero + 17 waypoints
    assert math.hypot(tr["path"][1][0] - tr["x"][-1], tr["path"][1][1] - tr["y"][-1]) > 5  # ended far from w1
    assert math.hypot(tr["path"][-1][0] - tr["x"][-1], tr["path"][-1][1] - tr["y"][-1]) < 0.6  # ...at the last one
    rec.close()
