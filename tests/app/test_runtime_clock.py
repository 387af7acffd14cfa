"""Runtime clocks and the rate keeper, on fake time (no sleeping, no timed assertions)."""

from __future__ import annotations

import pytest

from app.runtime.clock import RateKeeper, ScaledClock, percentile
from tests.support.clocks import StepClock


class FakeMono:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_scaled_clock_runs_rate_times_faster():
    mono = FakeMono()
    clock = ScaledClock(10.0, monotonic=mono)
    assert clock.now() == 0.0
    mono.t += 0.25  # a quarter wall second = 2.5 simulated seconds
    assert clock.now() == pytest.approx(2.5)
    with pytest.raises(ValueError):
        ScaledClock(0.0)


def test_paced_clock_waits_for_the_world_and_then_runs_on_without_jumping():
    mono = FakeMono()
    clock = ScaledClock(10.0, max_lead_s=0.05, monotonic=mono)
    clock.pace(0.0)
    mono.t += 0.004  # 40 ms simulated: within the 50 ms lead
    assert clock.now() == pytest.approx(0.04)
    mono.t += 0.030  # the world thread did not run for 30 ms wall (300 ms simulated)
    assert clock.now() == pytest.approx(0.05)  # held at the world's time + lead
    assert clock.skipped_s == pytest.approx(0.29)
    clock.pace(0.05)  # the world catches up
    mono.t += 0.001
    assert clock.now() == pytest.approx(0.06)  # and time runs on at rate 10 from there
    ts = [clock.now() for _ in range(3)]
    assert ts == sorted(ts)


def test_rate_keeper_holds_absolute_deadlines_and_skips_missed_ones():
    clock = StepClock()
    rk = RateKeeper(clock, 0.1)
    starts = [rk.wait()]  # the first cycle starts at once (t = 0)
    for _ in range(2):
        clock.t += 0.03  # 30 ms of work
        starts.append(rk.wait())
    assert starts == pytest.approx([0.0, 0.1, 0.2])  # on the grid, the work does not add up
    clock.t += 0.35  # a 350 ms cycle (t = 0.55): deadlines 0.3 and 0.4 missed...
    starts.append(rk.wait())
    assert starts[-1] == pytest.approx(0.55)  # ...it starts at once, serving the 0.5 deadline
    assert rk.overruns == 2
    clock.t += 0.01
    assert rk.wait() == pytest.approx(0.6)  # back on the grid, no burst of catch-up cycles
    st = rk.stats()
    assert st["cycles"] == 5 and st["overruns"] == 2 and st["target_period_ms"] == 100.0
    assert st["period_ms_p50"] == pytest.approx(100.0)


def test_percentile_matches_linear_interpolation():
    assert percentile([], 50) is None
    assert percentile([4.0, 1.0, 3.0, 2.0], 50) == pytest.approx(2.5)
    assert percentile([1.0, 2.0, 3.0, 4.0, 5.0], 99) == pytest.approx(4.96)


class HeldClock:
    """A sim clock held still by a stalled world (ScaledClock.pace): now() moves only when told."""

    def __init__(self, rate: float):
        self.rate = rate
        self.t = 0.0
        self.waits: list[float] = []  # clock seconds asked for

    def now(self):
        return self.t

    def wait(self, dt, stop=None):
        self.waits.append(dt)
        if len(self.waits) == 6:  # the world moves again: the clock passes the deadline
            self.t += 1.0
        return False


@pytest.mark.parametrize("rate", [1.0, 10.0])
def test_a_clock_standing_still_short_of_the_deadline_is_not_a_spin(rate):
    """A SCHED_FIFO loop re-waiting microseconds on a clock held still (a stalled sim world paces
    it) would starve the threads it waits for: a re-wait sleeps at least 1 ms of wall time, and a
    wake-up within 0.2 ms of the deadline counts as on time."""
    clock = HeldClock(rate)
    rk = RateKeeper(clock, 0.1)
    assert rk.wait() == 0.0  # the first deadline is now
    clock.t = 0.1 - 0.0005 * rate  # held 0.5 ms (wall) before the next one
    assert rk.wait() == pytest.approx(1.0 + 0.1 - 0.0005 * rate)  # the world moved at the 6th wait
    first, *again = clock.waits
    assert first == pytest.approx(0.0005 * rate)  # the first sleep is exact
    assert len(again) == 5 and all(dt == pytest.approx(0.001 * rate) for dt in again)  # 1 ms, not 0.5 ms


@pytest.mark.parametrize("rate", [1.0, 10.0])
def test_a_wake_up_a_hair_early_counts_as_on_time(rate):
    clock = HeldClock(rate)
    rk = RateKeeper(clock, 0.1)
    rk.wait()
    clock.t = 0.1 - 0.00005 * rate  # 50 us (wall) early, and the clock stands still: go
    assert rk.wait() == pytest.approx(0.1 - 0.00005 * rate)
    assert len(clock.waits) == 1  # one exact sleep, no re-wait
