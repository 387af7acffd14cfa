"""One control cycle, the same on both clocks (DESIGN.md "One pipeline, two clocks").

``rownav serve`` calls :meth:`Pipeline.step` at 10 Hz on the monotonic clock, ``rownav
sim-eval`` on a virtual clock; nothing here reads a clock. One step: take the front end's
latest state, run the follower, the safety monitor and the mux, and return the winning command,
the run-log record (CONTRACT.md Sec. 1 columns plus ``source``, ``reasons`` and NMPC
diagnostics) and the follower's events.

Sources per cycle (paper Sec. "Safety, Arbitration, and Operational Behavior"): ``keyboard``
(the caller's teleop command, with its own stamp), ``safety`` (the monitor's zero, refreshed
every cycle while localization is unusable), ``default`` (the caller's), ``navigation`` (the
follower's command, stamped now, while a run is engaged). Slots decide the source name: a
command handed in as teleop is arbitrated as ``keyboard`` whatever it says about itself.

Any doubt ends in a zero: an exception from the front end counts as no state (the monitor
stops the robot); an exception from the follower aborts the run (final) and the cycle drives
nothing; both are reported in ``Cycle.error`` and the record's ``reasons``.
"""

from __future__ import annotations

from dataclasses import dataclass

from nav.config import Config
from nav.follower import Follower
from nav.follower_types import FollowerError, FollowerEvent, FollowerResult
from nav.localization.base import FrontEnd
from nav.monitor import SafetyMonitor
from nav.mux import arbitrate
from nav.types import Command, State

#: Columns of the run log, in order: CONTRACT.md Sec. 1 first, then the extensions.
RECORD_COLUMNS: tuple[str, ...] = (
    "t", "phase", "controller", "segment", "x", "y", "psi", "e_y", "e_psi", "along",
    "v_cmd", "w_cmd", "valid",
    "source", "reasons", "segments_done", "v_nav", "w_nav",
    "nmpc_status", "nmpc_iter", "nmpc_ms", "nmpc_fallback",
)

_NAN = float("nan")


@dataclass(frozen=True, slots=True)
class Cycle:
    command: Command  # the mux winner: what goes to the bridge
    record: dict  # one run-log row (RECORD_COLUMNS)
    events: tuple[FollowerEvent, ...]
    state: State | None
    follower: FollowerResult | None
    error: str | None = None


class Pipeline:
    """Front end -> follower -> monitor + mux, one call per control cycle."""

    def __init__(self, config: Config, front_end: FrontEnd, follower: Follower | None = None,
                 monitor: SafetyMonitor | None = None):
        self.config = config
        self.front_end = front_end
        self.follower = follower if follower is not None else Follower(
            config.control, config.safety.runs, v_max_mps=config.safety.bridge.v_clamp_mps)
        self.monitor = monitor if monitor is not None else SafetyMonitor(config.control.common, config.safety.mux)
        self._mux = config.safety.mux
        self._last_applied = (0.0, 0.0)

    def step(self, t_s: float, teleop: Command | None = None, default: Command | None = None) -> Cycle:
        errors: list[str] = []
        try:
            state = self.front_end.state(t_s)
        except Exception as exc:  # noqa: BLE001 - the loop must never die on a front-end bug
            state = None
            errors.append(f"front_end_error: {type(exc).__name__}: {exc}")
        result: FollowerResult | None
        try:
            result = self.follower.step(state, t_s, last_cmd=self._last_applied)
        except Exception as exc:  # noqa: BLE001 - stop the run, keep the loop
            result = None
            errors.append(f"follower_error: {type(exc).__name__}: {exc}")
            try:
                self.follower.abort("internal_error", t_s=t_s)
            except FollowerError:
                pass
        nav_cmd = None
        if result is not None and self.follower.engaged:
            nav_cmd = Command(result.v_mps, result.w_radps, "navigation", self._mux.navigation_priority, t_s)
        safety = self.monitor.command(state, t_s)
        sources = {
            "keyboard": teleop,
            "safety": safety,
            "default": default,
            "navigation": nav_cmd,
        }
        winner = arbitrate(sources, t_s, self._mux)
        self._last_applied = (winner.v_mps, winner.w_radps)
        reasons = list(self.monitor.reasons(state, t_s)) + errors
        if result is not None and result.reason and result.reason not in reasons:
            reasons.append(result.reason)
        record = self._record(t_s, state, result, winner, reasons)
        events = result.events if result is not None else ()
        return Cycle(winner, record, events, state, result, "; ".join(errors) or None)

    def _record(self, t_s: float, state: State | None, res: FollowerResult | None, cmd: Command,
                reasons: list[str]) -> dict:
        valid = not self.monitor.reasons(state, t_s)
        diag = res.diagnostics if res is not None else {}
        is_nmpc = res is not None and res.controller == "nmpc"
        return {
            "t": t_s,
            "phase": res.phase if res is not None else self.follower.phase,
            "controller": res.controller if res is not None else "none",
            "segment": res.segment if res is not None else 0,
            "x": state.x_m if state is not None else _NAN,
            "y": state.y_m if state is not None else _NAN,
            "psi": state.psi_rad if state is not None else _NAN,
            "e_y": res.e_y_m if res is not None else _NAN,
            "e_psi": res.e_psi_rad if res is not None else _NAN,
            "along": res.along_m if res is not None else _NAN,
            "v_cmd": cmd.v_mps,
            "w_cmd": cmd.w_radps,
            "valid": 1 if valid else 0,
            "source": cmd.source,
            "reasons": ";".join(reasons),
            "segments_done": res.segments_done if res is not None else self.follower.segments_done,
            "v_nav": res.v_mps if res is not None else 0.0,
            "w_nav": res.w_radps if res is not None else 0.0,
            "nmpc_status": diag.get("status") if is_nmpc else None,
            "nmpc_iter": diag.get("iterations") if is_nmpc else None,
            "nmpc_ms": diag.get("solve_ms") if is_nmpc else None,
            "nmpc_fallback": diag.get("fallback") if is_nmpc else None,
        }

