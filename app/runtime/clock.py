"""The runtime's clocks and the rate keeper of the 10 Hz control cycle.

DESIGN.md "One pipeline, two clocks": ``rownav serve`` runs the pipeline on the monotonic clock;
``--sim-rate K`` runs the simulated world *and* the control loop on a scaled clock on which
simulated time passes K times faster than wall time. Every component of the appliance (device
readers' arrival stamps, the loop, the bridge watchdog, the mux timeouts, NTRIP back-off) reads
the same clock object, so all their timeouts are in the same (simulated) seconds.

:class:`RateKeeper` is openpilot's Ratekeeper idea: deadlines are absolute, ``t0 + k * period``,
so the loop never drifts (sleeping "one period" after the work would add the work's duration to
every period). A cycle that starts more than one period late skips the missed deadlines (no
burst of catch-up cycles that would all see the same sensor data) and counts each as an
overrun. It reports the measured periods (p50/p99 over a sliding window) in milliseconds of the
loop's clock, and the work time per cycle in wall milliseconds.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Protocol


class Clock(Protocol):
    rate: float  # clock seconds per wall second

    def now(self) -> float: ...

    def wait(self, dt_s: float, stop: threading.Event | None = None) -> bool:
        """Sleep ``dt_s`` clock seconds (less if ``stop`` is set); True when stopped."""


class MonotonicClock:
    """The hardware clock: ``time.monotonic()`` seconds."""

    rate = 1.0

    def now(self) -> float:
        return time.monotonic()

    def wait(self, dt_s: float, stop: threading.Event | None = None) -> bool:
        return _wait(max(0.0, dt_s), stop)


class ScaledClock:
    """Simulation time: starts at ``t0_s`` and runs ``rate`` times faster than the wall clock.

    ``max_lead_s`` (simulation seconds) paces the clock by the simulated world: once the world
    thread reports its time with :meth:`pace`, the clock never runs more than ``max_lead_s``
    ahead of it; it waits (everyone's time stands still) until the world catches up, then runs on
    at ``rate`` from there. The world advances every ``sim.world_step_s`` (10 ms), so this only
    bites when the host does not run the world thread (CPU starvation, a suspended laptop): that
    stretch is skipped instead of simulated, as a simulator's real-time factor drops when the CPU
    cannot keep up. Without it a 30 ms stall of the world thread at ``--sim-rate 10`` is 0.3 s of
    simulated driving without a single sensor byte, which the robot itself never meets, while the
    control loop (running) rightly stops the robot for stale localization. The clock stays
    monotonic; ``skipped_s`` totals what was skipped.
    """

    def __init__(self, rate: float = 1.0, t0_s: float = 0.0, max_lead_s: float | None = None,
                 monotonic=time.monotonic):
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"sim rate must be a positive number, got {rate!r}")
        if max_lead_s is not None and not (max_lead_s > 0):
            raise ValueError(f"max_lead_s must be positive, got {max_lead_s!r}")
        self.rate = float(rate)
        self.max_lead_s = max_lead_s
        self._t0_s = float(t0_s)
        self._mono = monotonic
        self._m0 = monotonic()
        self._debt_s = 0.0
        self._last_s = float(t0_s)
        self._pace_s: float | None = None
        self.skipped_s = 0.0
        self.skips = 0
        self._lock = threading.Lock()

    def now(self) -> float:
        raw = self._t0_s + self.rate * (self._mono() - self._m0)
        with self._lock:
            t = raw - self._debt_s
            if self._pace_s is not None and self.max_lead_s is not None:
                limit = self._pace_s + self.max_lead_s
                if t > limit:
                    excess = t - max(limit, self._last_s)
                    if excess > 0:
                        self._debt_s += excess
                        self.skipped_s += excess
                        self.skips += 1
                    t = raw - self._debt_s
            if t < self._last_s:
                t = self._last_s
            self._last_s = t
            return t

    def pace(self, t_s: float) -> None:
        """The simulated world has advanced to ``t_s`` (clock seconds)."""
        with self._lock:
            if self._pace_s is None or t_s > self._pace_s:
                self._pace_s = t_s

    def wait(self, dt_s: float, stop: threading.Event | None = None) -> bool:
        return _wait(max(0.0, dt_s) / self.rate, stop)


def _wait(wall_s: float, stop: threading.Event | None) -> bool:
    if stop is None:
        if wall_s > 0:
            time.sleep(wall_s)
        return False
    return stop.wait(wall_s) if wall_s > 0 else stop.is_set()


def percentile(values, q: float) -> float | None:
    """Linear-interpolation percentile (numpy's default) of a small sequence; None when empty."""
    xs = sorted(values)
    if not xs:
        return None
    pos = (len(xs) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


EARLY_WAKE_WALL_S = 0.0002  # a wake-up this close before the deadline counts as on time
REWAIT_MIN_WALL_S = 0.001  # a second (third, ...) wait for the same deadline sleeps at least this


class RateKeeper:
    """Absolute-deadline scheduler for one periodic loop on ``clock``."""

    def __init__(self, clock: Clock, period_s: float, window: int = 600):
        if not (period_s > 0):
            raise ValueError(f"period must be positive, got {period_s!r}")
        self.clock = clock
        self.period_s = float(period_s)
        self._next_s = clock.now()
        self._last_start_s: float | None = None
        self._work_start_wall: float | None = None
        self._periods_ms: deque[float] = deque(maxlen=window)
        self._work_ms: deque[float] = deque(maxlen=window)
        self.cycles = 0
        self.overruns = 0
        self.lag_ms = 0.0
        self._lock = threading.Lock()

    def wait(self, stop: threading.Event | None = None) -> float | None:
        """End the current cycle, sleep until the next deadline; returns the cycle's start time
        on the clock (None when ``stop`` was set while waiting)."""
        clock = self.clock
        if self._work_start_wall is not None:
            work_ms = (time.perf_counter() - self._work_start_wall) * 1000.0
            with self._lock:
                self._work_ms.append(work_ms)
        rewait = False
        while True:  # a clock that skipped host stalls, or is held by the world, wakes us early
            remaining = self._next_s - clock.now()
            if remaining <= 0 or (rewait and remaining < EARLY_WAKE_WALL_S * clock.rate):
                break
            # Again (the deadline did not come while we slept): never less than REWAIT_MIN_WALL_S,
            # or a clock standing still (paced by a stalled world) would turn this SCHED_FIFO
            # thread into a spin that starves the very threads it waits for.
            if clock.wait(max(remaining, REWAIT_MIN_WALL_S * clock.rate) if rewait else remaining, stop):
                return None
            rewait = True
        if stop is not None and stop.is_set():
            return None
        now = clock.now()
        late = now - self._next_s
        if late > self.period_s:  # missed whole deadlines: skip them, stay on the grid
            skipped = math.floor(late / self.period_s)
            self._next_s += skipped * self.period_s
            with self._lock:
                self.overruns += skipped
        self._next_s += self.period_s
        with self._lock:
            if self._last_start_s is not None:
                self._periods_ms.append((now - self._last_start_s) * 1000.0)
            self.lag_ms = max(0.0, late) * 1000.0
            self.cycles += 1
        self._last_start_s = now
        self._work_start_wall = time.perf_counter()
        return now

    def slack_wall_s(self) -> float:
        """Wall seconds left until the next deadline (negative: already late)."""
        return (self._next_s - self.clock.now()) / self.clock.rate

    def periods_ms(self) -> list[float]:
        """The measured periods of the window (clock ms), oldest first."""
        with self._lock:
            return list(self._periods_ms)

    def stats(self) -> dict:
        """``period_ms_p50``/``p99`` (clock ms), ``overruns``, ``work_ms_p50``/``p99`` (wall ms)."""
        with self._lock:
            periods = list(self._periods_ms)
            work = list(self._work_ms)
            out = {"cycles": self.cycles, "overruns": self.overruns, "lag_ms": self.lag_ms}
        out.update({
            "period_ms_p50": percentile(periods, 50),
            "period_ms_p99": percentile(periods, 99),
            "work_ms_p50": percentile(work, 50),
            "work_ms_p99": percentile(work, 99),
            "target_period_ms": self.period_s * 1000.0,
            "rate": self.clock.rate,
        })
        return out
