"""``kill -9`` in the middle of a run, restart on the same database, resume (CONTRACT.md Sec. 3).

After the restart the run is ``interrupted`` (event reason ``process_restart``), the robot stands
still (the simulated pose was restored, the bridge writes only zeros) until an operator calls
``resume``, which continues with the first segment not yet completed according to the
**persisted** ``segments_done`` -- never ahead of what the stored log shows the robot completed,
never driving back over a completed segment -- and the run finishes with its metrics.
"""

from __future__ import annotations

import csv
import io
import math
import time


def _rows(srv, run_id):
    return list(csv.DictReader(io.StringIO(srv.client.get(f"/api/runs/{run_id}/log.csv").text)))


def test_kill9_mid_run_restart_interrupted_then_resume(server, vineyard):
    srv = server
    srv.wait(lambda s: s["localization"]["valid"], "valid localization")
    # the first six waypoints: segments of 40, 2.0, 5.6, 2.0 and 40 m (about 90 m)
    mission = srv.json_mission("first rows", vineyard[:6])
    assert mission["segment_count"] == 5
    r = srv.client.post(f"/api/missions/{mission['id']}/start", json={"controller": "hybrid"})
    assert r.status_code == 202, r.text
    run_id = r.json()["id"]
    before = srv.wait(lambda s: (s["segments_done"] or 0) >= 2 and s["state"] in ("aligning", "tracking"),
                      "two persisted segments", timeout_s=90)
    srv.wait_sim_s(1.5)  # on segment 3 or later, moving
    last = srv.status()
    assert last["command"]["v"] > 0 or last["command"]["w"] != 0
    srv.kill9()

    srv.restart()
    st = srv.wait(lambda s: s["state"] == "interrupted", "the interrupted run after the restart", timeout_s=30)
    assert st["run_id"] == run_id and st["mission_id"] == mission["id"] and st["segment_count"] == 5
    persisted = st["segments_done"]
    run = srv.client.get(f"/api/runs/{run_id}").json()
    assert run["state"] == "interrupted" and run["segments_done"] == persisted
    assert persisted >= before["segments_done"]  # nothing confirmed before the kill was lost
    events = srv.client.get(f"/api/runs/{run_id}/events").json()
    assert events[-1]["to_state"] == "interrupted" and events[-1]["reason"] == "process_restart"
    rows = _rows(srv, run_id)
    # the stored log shows segment persisted+1 (or later) entered: the commit was never ahead of it
    assert max(int(r["segment"]) for r in rows) >= persisted + 1

    # ---- no motion until resume: >= 5 s simulated (and >= 0.5 s wall)
    srv.wait(lambda s: s["sim"]["truth"] is not None, "the simulated pose")
    a = srv.status()
    t_wall = time.monotonic()
    b = srv.wait(lambda s: s["t_s"] >= a["t_s"] + 5.0 and time.monotonic() - t_wall >= 0.5, "5 s of stillness")
    moved = math.hypot(b["sim"]["truth"]["x"] - a["sim"]["truth"]["x"], b["sim"]["truth"]["y"] - a["sim"]["truth"]["y"])
    assert moved < 0.005, f"the robot moved {moved:.3f} m while interrupted"
    assert b["state"] == "interrupted" and b["command"]["v"] == 0.0 and b["command"]["w"] == 0.0
    assert b["sim"]["feather_rx"]["v"] == 0.0 and b["sim"]["feather_rx"]["w"] == 0.0
    assert b["sim"]["restored_pose"] is True

    # ---- resume from the persisted segment
    r = srv.client.post(f"/api/runs/{run_id}/resume")
    assert r.status_code == 200, r.text
    assert r.json()["state"] in ("waiting", "aligning", "tracking")
    done = srv.wait(lambda s: s["state"] in ("finished", "aborted", "paused"), "the resumed run to end", timeout_s=120)
    assert done["state"] == "finished", done
    final = srv.wait_run(run_id, lambda r: r["metrics"] is not None, "the run's metrics")
    assert final["state"] == "finished" and final["segments_done"] == 5 and final["metrics"]["completed"] is True
    events = [(e["from_state"], e["to_state"], e["reason"]) for e in srv.client.get(f"/api/runs/{run_id}/events").json()]
    assert ("interrupted", "waiting", "operator_resume") in events
    resumes = final["provenance"]["resumes"]
    assert len(resumes) == 1 and resumes[0]["segments_done"] == persisted
    rows = _rows(srv, run_id)
    ts = [float(r["t"]) for r in rows]
    assert all(b > a for a, b in zip(ts, ts[1:])), "run-log time runs on across the restart"
    after = [r for r in rows if float(r["t"]) >= resumes[0]["t"]]
    assert after, "rows after the resume"
    targets = {int(r["segment"]) for r in after} - {0}  # 0: the rejoin connector
    assert min(targets) == persisted + 1, f"resumed on {sorted(targets)} with {persisted} persisted"
