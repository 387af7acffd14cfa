"""Simulator fault switches (SIM.md "Faults", CONTRACT.md ``POST /api/sim/faults``).

Each fault is a switch with a value; ``"ok"`` is normal. The four of the HTTP API:

==========  ==========================================================================
``gnss``     ``ok`` | ``drop`` (no GGA at all) | ``float`` (quality 5, noise sigma 0.15 m)
``heading``  ``ok`` | ``drop`` (no UNIHEADINGA) | ``bad`` (SOL_COMPUTED with L1_INT, sigma 3 deg)
``imu``      ``ok`` | ``drop`` (no HWT905 frames)
``bridge``   ``ok`` | ``drop`` (the Feather's serial link: commands and feedback lost)
==========  ==========================================================================

and the others of SIM.md: ``baseline`` ``ok`` | ``wrong`` (reported length
``sim.sensors.wrong_baseline_m``); ``diff_age`` ``ok`` | ``stale`` (corrections stop: the
differential age grows); ``imu_yaw`` ``ok`` | ``jump`` (the IMU yaw steps by
``sim.sensors.imu_yaw_jump_deg``); ``garbage`` ``ok`` | a port name | ``all`` (random-byte bursts
of ``garbage_burst_bytes`` every ``garbage_period_s`` in that port's stream, applied by
``app.simbytes``). ``gnss`` applies to both receivers' GGA (RS3 and UM982 ANT1).

Manual switches (:meth:`Faults.set`, what the API calls) hold until changed. Scheduled faults
(:meth:`Faults.schedule` or a scenario list ``[{"at_s": 10, "for_s": 5, "gnss": "float"}, ...]``)
override the manual value of their switch while ``at_s <= t < at_s + for_s``; when two overlap,
the one scheduled later in the list wins. Everything is a function of the simulation time, so runs
are reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

SWITCHES: dict[str, tuple[str, ...]] = {
    "gnss": ("ok", "drop", "float"),
    "heading": ("ok", "drop", "bad"),
    "imu": ("ok", "drop"),
    "bridge": ("ok", "drop"),
    "baseline": ("ok", "wrong"),
    "diff_age": ("ok", "stale"),
    "imu_yaw": ("ok", "jump"),
    "garbage": ("ok", "gnss", "imu", "um982", "feather", "all"),
}


class FaultError(ValueError):
    """A fault switch or scenario entry that does not exist or has an impossible value."""


@dataclass(frozen=True, slots=True)
class FaultState:
    """The value of every switch at one time."""

    gnss: str = "ok"
    heading: str = "ok"
    imu: str = "ok"
    bridge: str = "ok"
    baseline: str = "ok"
    diff_age: str = "ok"
    imu_yaw: str = "ok"
    garbage: str = "ok"

    def garbage_on(self, port: str) -> bool:
        return self.garbage == "all" or self.garbage == port

    def as_dict(self) -> dict[str, str]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


NOMINAL = FaultState()


@dataclass(frozen=True, slots=True)
class ScheduledFault:
    switch: str
    value: str
    at_s: float
    for_s: float

    @property
    def end_s(self) -> float:
        return self.at_s + self.for_s


def _check(switch: str, value: str) -> None:
    if switch not in SWITCHES:
        raise FaultError(f"unknown fault switch {switch!r}; known: {', '.join(SWITCHES)}")
    if value not in SWITCHES[switch]:
        raise FaultError(f"fault {switch}: unknown value {value!r}; allowed: {', '.join(SWITCHES[switch])}")


class Faults:
    """Manual switches plus a schedule; ``active(t_s)`` gives the FaultState at a time (cached)."""

    def __init__(self, scenario=()):
        self._manual = NOMINAL
        self._scheduled: list[ScheduledFault] = []
        self._cache_lo = self._cache_hi = math.nan
        self._cached = NOMINAL
        for i, entry in enumerate(scenario):
            self.add_entry(entry, index=i)

    @property
    def manual(self) -> FaultState:
        return self._manual

    @property
    def scheduled(self) -> tuple[ScheduledFault, ...]:
        return tuple(self._scheduled)

    def set(self, **switches: str) -> FaultState:
        """Set manual switches (the API body); unknown names or values -> FaultError, nothing set."""
        for name, value in switches.items():
            _check(name, value)
        self._manual = replace(self._manual, **switches)
        self._invalidate()
        return self._manual

    def clear(self) -> None:
        self._manual = NOMINAL
        self._scheduled.clear()
        self._invalidate()

    def schedule(self, switch: str, value: str, at_s: float, for_s: float) -> ScheduledFault:
        _check(switch, value)
        if not (math.isfinite(at_s) and math.isfinite(for_s)) or at_s < 0 or for_s <= 0:
            raise FaultError(f"fault {switch}={value}: at_s must be >= 0 and for_s > 0, got {at_s}, {for_s}")
        item = ScheduledFault(switch, value, float(at_s), float(for_s))
        self._scheduled.append(item)
        self._invalidate()
        return item

    def add_entry(self, entry, index: int = 0) -> None:
        """One scenario entry: a ScheduledFault or ``{"at_s", "for_s", <switch>: <value>, ...}``."""
        if isinstance(entry, ScheduledFault):
            self.schedule(entry.switch, entry.value, entry.at_s, entry.for_s)
            return
        if not isinstance(entry, dict):
            raise FaultError(f"scenario entry {index}: expected an object, got {type(entry).__name__}")
        rest = dict(entry)
        try:
            at_s = float(rest.pop("at_s"))
            for_s = float(rest.pop("for_s"))
        except KeyError as exc:
            raise FaultError(f"scenario entry {index}: missing {exc.args[0]!r}") from None
        except (TypeError, ValueError):
            raise FaultError(f"scenario entry {index}: at_s and for_s must be numbers") from None
        if not rest:
            raise FaultError(f"scenario entry {index}: no fault switch given")
        for switch, value in rest.items():
            try:
                self.schedule(switch, value, at_s, for_s)
            except FaultError as exc:
                raise FaultError(f"scenario entry {index}: {exc}") from None

    def _invalidate(self) -> None:
        self._cache_lo = self._cache_hi = math.nan

    def active(self, t_s: float) -> FaultState:
        if self._cache_lo <= t_s < self._cache_hi:
            return self._cached
        state = self._manual
        lo, hi = -math.inf, math.inf
        changes = {}
        for item in self._scheduled:
            if item.at_s <= t_s < item.end_s:
                changes[item.switch] = item.value
                lo = max(lo, item.at_s)
                hi = min(hi, item.end_s)
            elif t_s < item.at_s:
                hi = min(hi, item.at_s)
            else:
                lo = max(lo, item.end_s)
        if changes:
            state = replace(state, **changes)
        self._cached, self._cache_lo, self._cache_hi = state, lo, hi
        return state
