"""Loop timing helpers (issue 4 "make bench"): the collector run in the cycle's slack, the
per-cycle profile, the lazily serialised snapshot, the bridge's non-blocking write path.
Fake clocks and fake gc counters only; no timed assertions."""

from __future__ import annotations

import gc
import json
import math

import pytest

from app.runtime import gcslack
from app.runtime import profile as profmod
from app.runtime.clock import MonotonicClock, RateKeeper
from app.runtime.devices import BridgeIO
from app.runtime.gcslack import GcSlack
from app.runtime.profile import PHASES, CycleProfile
from app.runtime.snapshot import make_snapshot
from drivers.bridge import Bridge, BridgeRunner
from drivers.feather import FeatherDecoder
from drivers.transport import MockTransport, SerialTransport
from nav.config import Config
from tests.support.clocks import StepClock


# ---------------------------------------------------------------- GcSlack


class FakeGc:
    """gc.get_count / get_threshold / collect / disable / enable, recorded."""

    def __init__(self, counts, threshold=(700, 10, 10)):
        self.counts = list(counts)
        self.threshold = threshold
        self.collected: list[int] = []
        self.enabled = True

    def install(self, monkeypatch):
        monkeypatch.setattr(gcslack.gc, "get_count", lambda: tuple(self.counts))
        monkeypatch.setattr(gcslack.gc, "get_threshold", lambda: self.threshold)
        monkeypatch.setattr(gcslack.gc, "collect", lambda gen=2: self.collected.append(gen) or 0)
        monkeypatch.setattr(gcslack.gc, "disable", lambda: setattr(self, "enabled", False))
        monkeypatch.setattr(gcslack.gc, "enable", lambda: setattr(self, "enabled", True))
        monkeypatch.setattr(gcslack, "_installed", 0)


@pytest.mark.parametrize("counts, due", [
    ((700, 3, 2), None),   # exactly at threshold0: CPython collects only when count0 > 700
    ((701, 3, 2), 0),      # young generation only
    ((701, 11, 2), 1),     # an 11th generation-0 pass would be due: generation 1 (counts[1] > 10)
    ((701, 11, 11), 2),    # and an 11th generation-1 pass: the full collection
    ((701, 3, 11), 2),     # counts[2] > 10 alone already means a full pass (highest generation first)
    ((50, 11, 11), None),  # nothing new allocated: nothing is due whatever the older counters say
])
def test_due_follows_cpythons_rule(monkeypatch, counts, due):
    FakeGc(counts).install(monkeypatch)
    assert GcSlack(0.05).due() == due


def test_collects_in_the_slack_and_defers_when_the_deadline_is_near(monkeypatch):
    fake = FakeGc((701, 11, 2))
    fake.install(monkeypatch)
    g = GcSlack(min_slack_s=0.05)
    assert g.after_cycle(0.09) is None and fake.collected == []  # not installed: the automatic collector runs
    g.install()
    assert fake.enabled is False
    assert g.after_cycle(0.02) is None and g.deferred == 1 and fake.collected == []  # 20 ms left < 50 ms
    assert g.after_cycle(0.09) == 1 and fake.collected == [1] and g.passes == [0, 1, 0]
    # a loop that is always late: ten passes put off in a row, the eleventh is made anyway
    results = [g.after_cycle(0.0) for _ in range(gcslack.MAX_DEFERRED + 1)]
    assert results == [None] * gcslack.MAX_DEFERRED + [1] and fake.collected == [1, 1]
    assert g.deferred == 1 + gcslack.MAX_DEFERRED
    g.uninstall()
    assert fake.enabled is True


def test_the_collector_comes_back_only_when_the_last_loop_stops(monkeypatch):
    fake = FakeGc((0, 0, 0))
    fake.install(monkeypatch)
    a, b = GcSlack(0.05), GcSlack(0.05)
    a.install()
    b.install()
    a.uninstall()
    assert fake.enabled is False  # b still collects in its slack
    a.uninstall()  # twice: no effect
    assert fake.enabled is False
    b.uninstall()
    assert fake.enabled is True


def test_the_real_collector_is_off_while_installed_and_back_after():
    g = GcSlack(0.05)
    g.install()
    assert not gc.isenabled()
    g.uninstall()
    assert gc.isenabled()


# ---------------------------------------------------------------- CycleProfile


def test_profile_splits_a_cycle_into_phases_and_off_cpu_time(monkeypatch):
    wall = iter([10.000, 10.001, 10.001, 10.003, 10.004, 10.004, 10.010])  # begin + 6 marks (s)
    cpu = iter([5.000, 5.002])  # the thread ran 2 ms of the 10 ms
    monkeypatch.setattr(profmod.time, "perf_counter", lambda: next(wall))
    monkeypatch.setattr(profmod.time, "thread_time", lambda: next(cpu))
    p = CycleProfile()
    p.begin(wake_late_ms=3.0)
    for phase in PHASES:
        p.mark(phase)
    p.end()
    (c,) = p.recent(5)
    # drain 1 ms, actions 0, step 2 ms, bridge 1 ms, runs 0, publish 6 ms; work 10 ms, cpu 2 ms
    expect = {"drain": 1.0, "actions": 0.0, "step": 2.0, "bridge": 1.0, "runs": 0.0, "publish": 6.0,
              "work": 10.0, "cpu": 2.0, "off_cpu": 8.0, "wake_late": 3.0}
    for key, ms in expect.items():
        assert c[key] == pytest.approx(ms, abs=1e-6), key
    stats = p.percentiles()
    assert stats["off_cpu"]["p50"] == pytest.approx(8.0) and stats["publish"]["max"] == pytest.approx(6.0)


def test_rate_keeper_reports_its_periods_and_the_slack_to_the_next_deadline():
    clock = StepClock(rate=2.0)  # simulated seconds per wall second
    rk = RateKeeper(clock, 0.1)
    rk.wait()  # first cycle at t = 0
    rk.wait()  # second at 0.1: one period of 100 ms
    assert rk.periods_ms() == [pytest.approx(100.0)]
    clock.t += 0.03  # 30 clock ms of work: 70 clock ms = 35 wall ms to the deadline at 0.2
    assert rk.slack_wall_s() == pytest.approx(0.035)


# ---------------------------------------------------------------- Snapshot


def test_snapshot_json_is_built_once_on_first_read_and_cleaned():
    snap = make_snapshot(7, 1.5, {"a": math.nan, "b": [1.0, math.inf], "c": "x"})
    assert snap._json is None  # nothing serialised in the control thread
    body = snap.body
    assert json.loads(body) == {"a": None, "b": [1.0, None], "c": "x"}
    assert snap.json == body.decode() and snap.body is body  # cached: 50 readers, one json.dumps
    assert snap.data == {"a": None, "b": [1.0, None], "c": "x"} and snap.seq == 7 and snap.t_s == 1.5


# ---------------------------------------------------------------- the bridge's write path


def test_send_only_writes_and_the_bridge_thread_reads_the_feedback():
    cfg = Config().safety.bridge
    port = MockTransport([b"fb,READY,0.000,0.000\n"])
    got = []
    runner = BridgeRunner(Bridge(cfg), port, FeatherDecoder(), on_feedback=got.append)
    io = BridgeIO(runner, MonotonicClock(), cfg.watchdog_check_s)
    assert io.send(0.5, 0.1, 0.0) == b"0.500000,0.100000\n"
    assert got == [] and port.bytes_in == 0  # the control thread read nothing
    assert io.watchdog_step(0.05) is True  # the bridge thread: feedback read, no poll due yet
    assert len(got) == 1 and got[0].t_s == 0.05 and io.watchdog_polls == 0
    assert port.written == [b"0.500000,0.100000\n"]


def test_transport_without_drain_never_waits_for_the_bytes_to_leave(monkeypatch):
    flushes = []
    for drain, expected in ((True, 1), (False, 0)):
        t = SerialTransport("loop://", 115200, drain=drain)
        t.open()
        flushes.clear()
        monkeypatch.setattr(t._port, "flush", lambda: flushes.append(1))
        t.write(b"0.000000,0.000000\n")
        assert len(flushes) == expected  # flush() is pyserial's tcdrain on a tty
        assert t.bytes_out == 18 and t.read(64) == b"0.000000,0.000000\n"
        t.close()


# ---------------------------------------------------------------- the status routes


def test_status_route_keeps_its_auth_and_offline_answers(tmp_path, monkeypatch):
    from fastapi.testclient import TestClient

    from app.server import create_app

    token = "status-route-token-for-timing-tests"
    monkeypatch.setenv("ROWNAV_TOKEN", token)
    app = create_app(Config(), str(tmp_path / "s.db"), web_dir=tmp_path / "web")
    for _ in range(2):  # two event loops in a row: the token-lookup limiter is per loop
        with TestClient(app) as c:
            assert c.get("/api/status").status_code == 401
            assert c.get("/api/status", headers={"Authorization": "Bearer wrong-token-wrong-token"}).status_code == 401
            r = c.get("/api/status", headers={"Authorization": f"Bearer {token}"})
            assert r.status_code == 200 and r.headers["content-type"] == "application/json"
            assert r.json()["localization"]["reasons"] == ["control_loop_not_running"]
            d = c.get("/api/debug/loop", headers={"Authorization": f"Bearer {token}"})
            assert d.status_code == 200 and d.json() == {"running": False, "periods_ms": [], "phases_ms": {}}
            assert c.get("/api/debug/loop").status_code == 401
