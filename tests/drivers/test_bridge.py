"""drivers.bridge on a virtual clock: clamps, NaN, 0.6 s watchdog checked every 0.1 s,
repeated zeros while stale, final zero (paper Sec. Safety; departures #1, #2)."""

from __future__ import annotations

import math
import threading

from drivers.bridge import Bridge, BridgeRunner
from drivers.feather import FeatherDecoder
from drivers.transport import MockTransport
from nav.config import Config

CFG = Config().safety.bridge
ZERO = b"0.000000,0.000000\n"


def run_ticks(bridge: Bridge, t0: float, t1: float, dt: float = 0.01) -> list[tuple[float, bytes]]:
    out = []
    n = round((t1 - t0) / dt)
    for i in range(n + 1):
        t = round(t0 + i * dt, 6)
        b = bridge.tick(t)
        if b:
            out.append((t, b))
    return out


def test_paper_numbers_are_the_config_defaults():
    assert (CFG.v_clamp_mps, CFG.w_clamp_radps, CFG.watchdog_s, CFG.watchdog_check_s) == (2.0, 1.5, 0.6, 0.1)


def test_zeros_before_first_command():
    b = Bridge(CFG)
    writes = run_ticks(b, 0.0, 0.35)
    # stale from the start: a zero at every 0.1 s check (t = 0.0, 0.1, 0.2, 0.3)
    assert [t for t, _ in writes] == [0.0, 0.1, 0.2, 0.3]
    assert all(w == ZERO for _, w in writes)


def test_clamps_both_signs():
    b = Bridge(CFG)
    assert b.submit(3.7, -9.0, 1.0)
    assert b.tick(1.0) == b"2.000000,-1.500000\n"
    assert b.submit(-2.5, 1.6, 1.05)
    assert b.tick(1.05) == b"-2.000000,1.500000\n"
    assert b.submit(1.99, 1.49, 1.06)
    assert b.tick(1.06) == b"1.990000,1.490000\n"
    assert b.clamped == 2


def test_nan_refused_counted_keeps_previous_valid_time():
    b = Bridge(CFG)
    b.tick(0.0)
    assert b.submit(0.5, 0.1, 1.0)
    assert b.tick(1.0) == b"0.500000,0.100000\n"
    for t, (v, w) in [(1.1, (math.nan, 0.0)), (1.2, (0.3, math.inf)), (1.3, (-math.inf, 0.0)), (1.4, ("x", 0))]:
        assert not b.submit(v, w, t)
    assert b.rejected_nonfinite == 4
    assert b.command == (0.5, 0.1)  # the bad lines changed nothing
    # The watchdog still counts from t = 1.0 (the last valid command): zero at the first
    # check after 1.6 s. Checks fall at 1.0, 1.1, ... so the first stale check is 1.7.
    writes = run_ticks(b, 1.01, 1.8)
    assert writes[0] == (1.7, ZERO)


def test_watchdog_0p6_checked_every_0p1_repeats_zeros_then_recovers():
    b = Bridge(CFG)
    b.tick(0.0)  # first check at t = 0.0 (zero, nothing submitted yet)
    b.submit(1.0, 0.2, 0.05)
    assert b.tick(0.05) == b"1.000000,0.200000\n"
    writes = run_ticks(b, 0.06, 1.2)
    # last valid at 0.05; checks at 0.1, 0.2, ..., 0.6 see age <= 0.6; 0.7 sees 0.65 > 0.6
    zeros = [t for t, w in writes if w == ZERO]
    assert zeros == [0.7, 0.8, 0.9, 1.0, 1.1, 1.2]  # departure #2: zeros keep coming
    assert all(w == ZERO for _, w in writes)
    assert b.status(1.2)["stale"] is True
    assert b.submit(0.4, 0.0, 1.25)
    assert b.tick(1.25) == b"0.400000,0.000000\n"
    assert b.status(1.25)["stale"] is False


def test_each_command_written_once_and_no_replay_after_stale():
    b = Bridge(CFG)
    b.submit(0.5, 0.0, 0.0)
    writes = run_ticks(b, 0.0, 0.5)
    assert writes == [(0.0, b"0.500000,0.000000\n")]  # fresh and unchanged: nothing to re-send
    b2 = Bridge(CFG)
    b2.submit(0.5, 0.0, 0.0)
    run_ticks(b2, 0.0, 0.8)  # goes stale at 0.7
    assert b2.command == (0.0, 0.0)


def test_close_gives_final_zero_and_refuses_more():
    b = Bridge(CFG)
    b.submit(0.5, 0.1, 0.0)
    assert b.close() == ZERO
    assert not b.submit(0.5, 0.1, 0.1)
    assert b.tick(0.2) == b""


def test_runner_writes_lines_reads_feedback_and_final_zero():
    port = MockTransport([b"fb,AUTO_ACTIVE,0.480,0.09", b"0\r\nlog,hello\r\n"])
    got = []
    r = BridgeRunner(Bridge(CFG), port, FeatherDecoder(), on_feedback=got.append)
    r.submit(0.5, 0.1, 10.0)
    assert r.poll(10.0) == b"0.500000,0.100000\n"
    r.poll(10.01)
    assert len(got) == 1 and got[0].chassis_state == "AUTO_ACTIVE" and got[0].w_radps == 0.09
    st = r.status(10.02)
    assert st["chassis_state"] == "AUTO_ACTIVE" and abs(st["feedback_age_s"] - 0.01) < 1e-9
    port.lose()
    r.poll(11.0)  # stale zero cannot be written: counted, no exception
    assert r.write_errors == 1 and not port.connected
    port.restore()
    assert r.shutdown() == ZERO
    assert port.written[-1] == ZERO


def test_runner_run_loop_stops_and_writes_final_zero():
    port = MockTransport()
    r = BridgeRunner(Bridge(CFG), port)
    stop = threading.Event()
    clock_t = [0.0]

    def clock():
        clock_t[0] += 0.05
        if clock_t[0] > 1.0:
            stop.set()
        return clock_t[0]

    r.run(stop, clock, period_s=0.0)
    assert port.written[-1] == ZERO and not port.connected
    assert all(w == ZERO for w in port.written)
