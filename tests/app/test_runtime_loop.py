"""The control thread's bookkeeping, cycle by cycle with fakes (no threads, no clock, no I/O).

``ControlLoop.cycle(t)`` is called by hand on a stand-in front end whose pose the test sets; the
recorder is a list of the work items the loop hands it. Mission (ENU at the datum, metres):
w1 (0, 0) -> w2 (0, 10) -> w3 (0, 12): target segment 1 is 10 m north, segment 2 is 2 m north.
"""

from __future__ import annotations

import json
import math

import pytest

from app.runtime.loop import ActionError, ControlLoop
from nav.config import Config
from nav.geo import GeoPoint, SessionDatum
from nav.pipeline import Pipeline
from nav.types import State
from tests.support.clocks import StepClock

NORTH = math.pi / 2
DATUM = GeoPoint(42.87702, -77.03115, 180.0)
WPS_ENU = [(0.0, 0.0), (0.0, 10.0), (0.0, 12.0)]


class FakeFrontEnd:
    source = "dual"

    def __init__(self):
        self.datum = SessionDatum(DATUM)
        self.pose = (0.0, 0.0, NORTH)
        self.t_fix = 0.0
        self.valid = True

    def feed(self, msg):
        pass

    def state(self, t_s):
        x, y, psi = self.pose
        return State(x, y, psi, self.t_fix, self.valid, () if self.valid else ("no_fix",))

    def status(self, t_s):
        return {"fix_quality": 4, "age_s": t_s - self.t_fix}


class FakeBridge:
    def __init__(self):
        self.sent = []

    def send(self, v, w, t):
        self.sent.append((v, w, t))

    def status(self, t):
        return {}


class FakeRecorder:
    def __init__(self):
        self.items = []

    def put(self, kind, run_id, *args):
        self.items.append((kind, run_id, args))

    def sample(self, run_id, record):
        self.items.append(("sample", run_id, (record,)))

    def kinds(self, kind):
        return [args for k, _r, args in self.items if k == kind]


class Rig:
    def __init__(self, cfg: Config = Config()):
        self.fe = FakeFrontEnd()
        self.wall = 0.0
        self.bridge = FakeBridge()
        self.rec = FakeRecorder()
        from queue import SimpleQueue

        self.loop = ControlLoop(cfg, StepClock(), Pipeline(cfg, self.fe), self.bridge, SimpleQueue(), self.rec, mode="sim")
        self.loop.runs.wall = lambda: self.wall
        self.t = 0.0
        proj = self.fe.datum.projection
        self.latlon = [proj.to_geo(x, y) for x, y in WPS_ENU]

    def cycle(self, n=1):
        for _ in range(n):
            self.t += 0.1
            self.fe.t_fix = self.t  # a fresh fix every cycle
            self.loop.cycle(self.t)
        return self.loop.snapshot.data

    def act(self, name, **kw):
        fut = self.loop.submit(name, 10.0, **kw)
        self.cycle()
        return fut.result(0)

    def start(self, run_id=1, controller="pp"):
        return self.act("start", run_id=run_id, mission_id=7, controller=controller, waypoints=self.latlon)

    def events(self, run_id=None):
        return [args[1:] for k, r, args in self.rec.items if k == "event" and run_id in (None, r)]


def test_start_is_refused_with_the_reason_and_nothing_is_handed_to_the_recorder():
    rig = Rig()
    rig.fe.valid = False
    with pytest.raises(ActionError, match="localization is not valid") as exc:
        rig.start()
    assert exc.value.status == 409
    rig.fe.valid = True
    rig.fe.pose = (0.0, -40.0, NORTH)  # 40 m from w1, the limit is 30 m
    with pytest.raises(ActionError, match="approach limit"):
        rig.start()
    assert rig.rec.items == []
    assert rig.cycle()["state"] == "idle"


def test_segment_commit_counts_only_when_confirmed_and_follows_the_samples():
    rig = Rig()
    assert rig.start() == {"state": "waiting"}
    st = rig.cycle(3)
    assert st["run_id"] == 1 and st["state"] in ("aligning", "tracking") and st["segment_index"] == 1
    assert rig.events()[0] == ("idle", "waiting", "start")
    rig.fe.pose = (0.0, 10.0, NORTH)  # at w2: segment 1 complete
    st = rig.cycle()
    (done, index, token), = rig.rec.kinds("commit")
    assert (done, index) == (1, 2)
    kinds = [k for k, _r, _a in rig.rec.items]
    last_commit = max(i for i, k in enumerate(kinds) if k == "commit")
    assert kinds[last_commit - 1] == "sample"  # the cycle that entered segment 2 is queued first
    assert rig.rec.items[last_commit - 1][2][0]["segment"] == 2
    assert st["segments_completed"] == 1 and st["segments_done"] == 0 and st["commits_pending"] == 1
    rig.loop.on_commit(1, 1, token)  # the recorder thread's confirmation
    st = rig.cycle()
    assert st["segments_done"] == 1 and st["commits_pending"] == 0
    json.loads(rig.loop.snapshot.json)  # valid JSON (NaN made null)


def test_pause_stops_recording_resume_rejoins_and_abort_is_final():
    rig = Rig()
    rig.start()
    rig.cycle(3)
    rig.fe.pose = (0.0, 4.0, NORTH)
    rig.cycle(2)
    assert rig.act("pause", run_id=1) == {"state": "paused"}
    n_samples = len(rig.rec.kinds("sample"))
    st = rig.cycle(5)
    assert st["state"] == "paused" and st["command"] == {"v": 0.0, "w": 0.0, "source": "navigation"}  # a held zero
    assert len(rig.rec.kinds("sample")) == n_samples  # a parked robot's error is not tracking error
    with pytest.raises(ActionError, match="resume or abort"):
        rig.act("start", run_id=2, mission_id=7, controller="pp", waypoints=rig.latlon)
    assert rig.act("resume", run_id=1)["state"] == "waiting"
    st = rig.cycle(2)
    assert st["state"] in ("aligning", "tracking") and st["segment_index"] == 1
    assert ("tracking", "paused", "operator_pause") in rig.events() or ("aligning", "paused", "operator_pause") in rig.events()
    assert ("paused", "waiting", "operator_resume") in rig.events()
    assert rig.act("abort", run_id=1) == {"state": "aborted"}
    st = rig.cycle()
    assert st["state"] == "aborted" and rig.rec.kinds("end") == [("aborted",)]
    with pytest.raises(ActionError, match="not paused or interrupted"):
        rig.act("resume", run_id=1)
    assert rig.act("start", run_id=2, mission_id=7, controller="pp", waypoints=rig.latlon) == {"state": "waiting"}
    rig.cycle()
    assert rig.events(run_id=2)[0] == ("idle", "waiting", "start")  # not "aborted -> waiting"


def test_cross_track_stop_ends_the_run_aborted_with_its_reason():
    rig = Rig()
    rig.start()
    rig.cycle(3)
    rig.fe.pose = (1.5, 5.0, NORTH)  # 1.5 m right of segment 1 (limit 1.0 m)
    st = rig.cycle(2)
    assert st["state"] == "aborted" and st["reason"] == "cross_track"
    assert rig.events()[-1][1:] == ("aborted", "cross_track") and rig.rec.kinds("end") == [("aborted",)]
    st = rig.cycle(2)
    assert st["command"]["v"] == 0.0 and len(rig.rec.kinds("end")) == 1


def test_unconfirmed_commit_pauses_the_run_persist_failed():
    rig = Rig(Config.model_validate({"safety": {"runs": {"commit_timeout_s": 5.0}}}))
    rig.start()
    rig.cycle(3)
    rig.fe.pose = (0.0, 10.0, NORTH)
    rig.cycle()
    assert rig.rec.kinds("commit")
    rig.wall = 4.0
    assert rig.cycle()["state"] != "paused"
    rig.wall = 5.5  # > 5 s without the recorder's confirmation
    st = rig.cycle(2)
    assert st["state"] == "paused" and rig.events()[-1][1:] == ("paused", "persist_failed")


def test_interrupted_run_stays_still_then_resumes_from_the_persisted_segment():
    rig = Rig()
    rig.act("load_interrupted", run_id=5, mission_id=7, controller="pp", segment_count=2, segments_done=1,
            segment_index=2)
    st = rig.cycle(3)
    assert (st["state"], st["run_id"], st["segments_done"], st["segment_count"]) == ("interrupted", 5, 1, 2)
    assert st["command"]["v"] == 0.0 and all(v == 0.0 and w == 0.0 for v, w, _t in rig.bridge.sent)
    with pytest.raises(ActionError, match="run 5 is interrupted"):
        rig.start(run_id=6)
    rig.fe.pose = (0.2, 10.5, NORTH)  # just past w2, on segment 2
    info = {"mission_id": 7, "controller": "pp", "waypoints": rig.latlon, "segments_done": 1, "segment_index": 2,
            "t_base_s": 30.0, "started_epoch_s": 1.0e9, "origin": None}
    assert rig.act("resume", run_id=5, interrupted=info) == {"state": "waiting"}
    st = rig.cycle(2)
    assert st["segment_index"] in (0, 2) and st["segments_done"] == 1  # a rejoin connector, then segment 2
    assert rig.events()[0] == ("interrupted", "waiting", "operator_resume")
    assert rig.rec.kinds("begin")[-1] == (1.0e9, True)  # the log files are rebuilt from the database
    t_rows = [args[0]["t"] for args in rig.rec.kinds("sample")]
    assert t_rows and min(t_rows) >= 30.0  # run time continues after the stored rows
    rig.fe.pose = (0.0, 12.0, NORTH)
    st = rig.cycle(2)
    assert st["state"] == "finished" and rig.rec.kinds("commit")[-1][:2] == (2, 2)


def test_abort_of_an_interrupted_run_needs_no_follower():
    rig = Rig()
    rig.act("load_interrupted", run_id=5, mission_id=7, controller="pp", segment_count=2, segments_done=0,
            segment_index=1)
    assert rig.act("abort", run_id=5) == {"state": "aborted"}
    assert rig.events() == [("interrupted", "aborted", "operator_abort")]
    assert rig.cycle()["state"] == "aborted"


def test_localization_dropout_holds_continues_by_itself_or_pauses_after_10_s():
    rig = Rig()
    rig.start()
    rig.cycle(3)
    rig.fe.pose = (0.0, 3.0, NORTH)
    rig.cycle(2)
    rig.fe.valid = False
    st = rig.cycle(3)
    assert st["state"] == "holding" and st["command"]["v"] == 0.0 and st["command"]["source"] == "safety"
    rig.fe.valid = True
    st = rig.cycle(5)  # 0.5 s valid: still debouncing (1 s)
    assert st["state"] == "holding"
    st = rig.cycle(7)
    assert st["state"] in ("tracking", "aligning")
    assert rig.events()[-1][2] == "localization_restored"
    rig.fe.valid = False
    st = rig.cycle(102)  # > 10 s without valid localization
    assert st["state"] == "paused" and st["reason"] == "localization_lost"
    rig.fe.valid = True
    st = rig.cycle(30)
    assert st["state"] == "paused"  # an operator must resume
    assert rig.act("resume", run_id=1)["state"] == "waiting"
