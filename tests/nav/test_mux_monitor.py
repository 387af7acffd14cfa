"""Priority arbitration and the refreshed safety stop (paper Sec. Safety, Arbitration ...)."""

from __future__ import annotations

import math

import pytest

from nav.config import Config, Mux
from nav.monitor import SafetyMonitor, state_problems
from nav.mux import MuxError, arbitrate
from nav.types import Command, State

MUX = Config().safety.mux  # keyboard 255 / 0.5 s, safety 200 / 0.5 s, default 20 / 1.0 s, navigation 10 / 0.5 s


def cmd(v, w, source, stamp):
    return Command(v, w, source=source, stamp_s=stamp)


def test_highest_fresh_priority_wins_and_reports_its_source():
    t = 10.0
    sources = {
        "keyboard": cmd(0.3, 0.0, "keyboard", 9.6),
        "safety": cmd(0.0, 0.0, "safety", 10.0),
        "default": cmd(0.1, 0.0, "default", 9.9),
        "navigation": cmd(1.0, 0.2, "navigation", 10.0),
    }
    win = arbitrate(sources, t, MUX)
    assert (win.v_mps, win.source, win.priority) == (0.3, "keyboard", 255)  # a human supersedes the stop
    sources["keyboard"] = cmd(0.3, 0.0, "keyboard", 9.4)  # 0.6 s old > 0.5 s
    win = arbitrate(sources, t, MUX)
    assert (win.v_mps, win.source, win.priority) == (0.0, "safety", 200)
    sources["safety"] = None
    assert arbitrate(sources, t, MUX).source == "default"  # 20 beats navigation 10
    sources["default"] = cmd(0.1, 0.0, "default", 8.95)  # 1.05 s old > 1.0 s
    win = arbitrate(sources, t, MUX)
    assert (win.v_mps, win.w_radps, win.source, win.priority) == (1.0, 0.2, "navigation", 10)


def test_per_source_timeouts_are_inclusive_and_from_config():
    assert arbitrate({"default": cmd(0.1, 0, "default", 9.0)}, 10.0, MUX).source == "default"  # exactly 1.0 s
    assert arbitrate({"navigation": cmd(0.1, 0, "navigation", 9.5)}, 10.0, MUX).source == "navigation"
    assert arbitrate({"navigation": cmd(0.1, 0, "navigation", 9.49)}, 10.0, MUX).source == "none"
    longer = Mux(navigation_timeout_s=1.0)
    assert arbitrate({"navigation": cmd(0.1, 0, "navigation", 9.2)}, 10.0, longer).source == "navigation"


def test_nothing_fresh_gives_zero_from_none():
    win = arbitrate({"keyboard": None, "navigation": cmd(1.0, 0.3, "navigation", 0.0)}, 5.0, MUX)
    assert (win.v_mps, win.w_radps, win.source, win.priority, win.stamp_s) == (0.0, 0.0, "none", 0, 5.0)
    assert arbitrate([], 5.0, MUX).source == "none"


def test_slot_names_the_source_and_config_sets_the_priority():
    # a teleop client cannot claim a higher priority or another source name
    forged = Command(2.0, 0.0, source="keyboard", priority=999, stamp_s=1.0)
    win = arbitrate({"navigation": forged, "default": cmd(0.1, 0, "default", 1.0)}, 1.0, MUX)
    assert win.source == "default"
    win = arbitrate([Command(0.2, 0.1, source="keyboard", priority=1, stamp_s=1.0)], 1.0, MUX)
    assert (win.source, win.priority) == ("keyboard", 255)


def test_future_stamps_and_non_finite_commands_are_not_fresh():
    assert arbitrate({"keyboard": cmd(0.3, 0, "keyboard", 11.0)}, 10.0, MUX).source == "none"  # 1 s ahead
    assert arbitrate({"keyboard": cmd(0.3, 0, "keyboard", 10.2)}, 10.0, MUX).source == "keyboard"
    nan_kb = cmd(math.nan, 0, "keyboard", 10.0)
    assert arbitrate({"keyboard": nan_kb, "navigation": cmd(0.5, 0, "navigation", 10.0)}, 10.0, MUX).source == "navigation"


def test_unknown_source_is_an_error_naming_the_known_ones():
    with pytest.raises(MuxError, match="known sources: keyboard, safety, default, navigation"):
        arbitrate({"joystick": cmd(0, 0, "joystick", 0.0)}, 0.0, MUX)


# ------------------------------------------------------------------ monitor


def test_state_problems_names_each_reason():
    assert state_problems(None, 1.0, 0.25) == ("no_state",)
    assert state_problems(State(0, 0, 0, 1.0), 1.25, 0.25) == ()  # exactly 0.25 s old is accepted
    assert state_problems(State(0, 0, 0, 1.0), 1.26, 0.25) == ("stale_state",)
    assert state_problems(State(0, 0, 0, 2.0), 1.0, 0.25) == ("future_state",)
    assert state_problems(State(0, 0, 0, 1.0, valid=False, reasons=("rtk_fixed", "skew")), 1.0, 0.25) == ("rtk_fixed", "skew")
    assert state_problems(State(0, 0, 0, 1.0, valid=False), 1.0, 0.25) == ("invalid_state",)
    assert state_problems(State(math.nan, 0, 0, 1.0), 1.0, 0.25) == ("nonfinite_state",)


def test_monitor_refreshes_a_zero_every_cycle_while_invalid_and_is_silent_when_valid():
    cfg = Config()
    mon = SafetyMonitor(cfg.control.common, cfg.safety.mux)
    nav = cmd(1.0, 0.2, "navigation", 0.0)
    bad = State(0, 0, 0, 0.0, valid=False, reasons=("rtk_fixed",))
    # 3 s of invalid localization at 10 Hz: a stop stamped at every cycle, never aged out
    for k in range(30):
        t = k * 0.1
        stop = mon.command(State(0, 0, 0, t, valid=False, reasons=("rtk_fixed",)), t)
        assert stop == Command(0.0, 0.0, source="safety", priority=200, stamp_s=t)
        nav = cmd(1.0, 0.2, "navigation", t)
        assert arbitrate({"safety": stop, "navigation": nav}, t, MUX).v_mps == 0.0
    assert mon.command(bad, 0.0) is not None
    assert mon.command(None, 5.0).stamp_s == 5.0
    assert mon.command(State(0, 0, 0, 4.0), 5.0) is not None  # stale
    assert mon.command(State(0, 0, 0, 5.0), 5.0) is None
    # the last stop ages out 0.5 s after localization is back: navigation regains control
    last_stop = mon.command(None, 5.0)
    assert arbitrate({"safety": last_stop, "navigation": cmd(1.0, 0, "navigation", 5.4)}, 5.4, MUX).source == "safety"
    assert arbitrate({"safety": last_stop, "navigation": cmd(1.0, 0, "navigation", 5.6)}, 5.6, MUX).source == "navigation"
