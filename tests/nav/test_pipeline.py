"""The one step function: front end -> follower -> monitor + mux, with a stand-in front end."""

from __future__ import annotations

import csv
import json
import math

import pytest

from app.cli import main
from nav.config import Config
from nav.metrics import records_metrics
from nav.pipeline import RECORD_COLUMNS, Pipeline
from nav.types import Command, ControlOutput, State

CFG = Config()
WPS = [(0.0, 0.0), (10.0, 0.0)]
CONTRACT_COLUMNS = "t,phase,controller,segment,x,y,psi,e_y,e_psi,along,v_cmd,w_cmd,valid".split(",")


class StandInFrontEnd:
    """Returns whatever state the test set (or raises what it was told to raise)."""

    source = "single"
    datum = None

    def __init__(self):
        self.next: State | None = None
        self.boom: Exception | None = None

    def state(self, t_s):
        if self.boom is not None:
            raise self.boom
        return self.next

    def status(self, t_s):
        return {}


class FakeController:
    name = "fake"

    def __init__(self, v=0.6, w=0.05, fail=False):
        self.v, self.w, self.fail = v, w, fail
        self.inputs = []

    def reset(self):
        pass

    def compute(self, inp):
        if self.fail:
            raise RuntimeError("law blew up")
        self.inputs.append(inp)
        return ControlOutput(self.v, self.w, {})


def make(ctrl=None, start=True):
    fe = StandInFrontEnd()
    p = Pipeline(CFG, fe)
    ctrl = ctrl or FakeController()
    if start:
        p.follower.start(WPS, ctrl)
    return p, fe, ctrl


def test_navigation_drives_when_localization_is_valid():
    p, fe, _ = make()
    fe.next = State(0.1, 0.02, 0.0, 1.0)
    c = p.step(1.0)
    assert (c.command.v_mps, c.command.w_radps, c.command.source, c.command.priority) == (0.6, 0.05, "navigation", 10)
    assert tuple(c.record) == RECORD_COLUMNS and list(RECORD_COLUMNS[:13]) == CONTRACT_COLUMNS
    r = c.record
    assert (r["t"], r["phase"], r["controller"], r["segment"], r["valid"], r["source"]) == (1.0, "tracking", "fake", 1, 1, "navigation")
    assert (r["x"], r["y"], r["psi"]) == (0.1, 0.02, 0.0)
    assert r["e_y"] == pytest.approx(0.02) and r["along"] == pytest.approx(math.hypot(0.1, 0.02) + 0.1)  # connector + 0.1 on segment 1
    assert (r["v_cmd"], r["w_cmd"], r["v_nav"], r["w_nav"]) == (0.6, 0.05, 0.6, 0.05)
    assert r["nmpc_status"] is None and c.error is None
    kinds = [e.kind for e in c.events]
    assert kinds.count("segment_complete") == 1 and "transition" in kinds


def test_invalid_localization_is_stopped_by_the_monitor_every_cycle():
    p, fe, _ = make()
    fe.next = State(0.1, 0.0, 0.0, 1.0)
    p.step(1.0)
    for k in range(1, 6):
        t = 1.0 + 0.1 * k
        fe.next = State(0.1, 0.0, 0.0, t, valid=False, reasons=("rtk_fixed",))
        c = p.step(t)
        assert (c.command.v_mps, c.command.w_radps, c.command.source, c.command.stamp_s) == (0.0, 0.0, "safety", t)
        assert c.record["valid"] == 0 and c.record["phase"] == "holding"
        assert c.record["reasons"] == "rtk_fixed"


def test_teleop_supersedes_the_safety_stop_and_reaches_nmpc_as_last_command():
    p, fe, ctrl = make()
    fe.next = None  # no state at all
    teleop = Command(0.3, -0.1, source="whatever", priority=0, stamp_s=0.95)
    c = p.step(1.0, teleop=teleop)
    assert (c.command.v_mps, c.command.source, c.command.priority) == (0.3, "keyboard", 255)
    assert c.record["reasons"] == "no_state" and c.record["phase"] == "waiting"
    fe.next = State(0.1, 0.0, 0.0, 1.1)
    p.step(1.1)
    # the command applied in the previous cycle (teleop's) is what the law sees as (v_-1, w_-1)
    assert ctrl.inputs[-1].last_cmd == (0.3, -0.1)


def test_default_beats_navigation_and_idle_gives_none():
    p, fe, _ = make()
    fe.next = State(0.1, 0.0, 0.0, 1.0)
    c = p.step(1.0, default=Command(0.0, 0.0, stamp_s=1.0))
    assert c.command.source == "default"
    p2, fe2, _ = make(start=False)
    fe2.next = State(0.0, 0.0, 0.0, 1.0)
    c = p2.step(1.0)
    assert (c.command.source, c.command.v_mps, c.record["phase"], c.record["controller"]) == ("none", 0.0, "idle", "none")
    assert math.isnan(c.record["e_y"])


def test_front_end_exception_is_no_state_and_follower_exception_aborts_the_run():
    p, fe, _ = make()
    fe.boom = ValueError("decoder exploded")
    c = p.step(1.0)
    assert c.command.source == "safety" and c.command.v_mps == 0.0
    assert "front_end_error: ValueError: decoder exploded" in c.error
    assert "front_end_error" in c.record["reasons"]
    p, fe, _ = make(FakeController(fail=True))
    fe.next = State(0.1, 0.0, 0.0, 1.0)
    c = p.step(1.0)
    assert c.command.v_mps == 0.0 and c.command.source == "none"
    assert "follower_error: RuntimeError: law blew up" in c.error
    assert p.follower.phase == "aborted" and not p.follower.engaged
    c = p.step(1.1)
    assert [(e.to_phase, e.reason) for e in c.events] == [("aborted", "internal_error")]


def test_nmpc_diagnostics_are_logged():
    p, fe, _ = make(ctrl="nmpc")
    fe.next = State(0.1, 0.05, 0.02, 1.0)
    r = p.step(1.0).record
    assert r["controller"] == "nmpc"
    assert isinstance(r["nmpc_status"], str) and isinstance(r["nmpc_iter"], int)
    assert r["nmpc_ms"] >= 0.0 and "nmpc_fallback" in r


def test_a_pipeline_log_reads_back_through_rownav_metrics(tmp_path, capsys):
    p, fe, _ = make(FakeController(v=1.0, w=0.0))
    x, records = 0.1, []
    for k in range(200):
        t = 0.1 * k
        fe.next = State(x, 0.01, 0.0, t)
        c = p.step(t)
        records.append(c.record)
        if c.record["phase"] == "finished":
            break
        x += c.command.v_mps * 0.1
    assert records[-1]["phase"] == "finished"
    path = tmp_path / "log.csv"
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=RECORD_COLUMNS)
        w.writeheader()
        w.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in records)
    assert main(["metrics", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ref = records_metrics(records)
    assert out["acquired_index"] == ref.acquired_index == 0
    assert out["mae"] == pytest.approx(0.01) and out["completed"] is True
