"""The mission follower: a pure state machine advanced with ``step(state, t_s)`` every 0.1 s.

Paper Sec. "Waypoint and Path Geometry" and Sec. "Safety, Arbitration, and Operational Behavior";
segments and indices as CONTRACT.md Sec. 3. Phases::

    idle --start--> waiting --first valid, fresh state--> aligning --|e_psi| < 0.10 rad--> tracking
       tracking --segment complete--> aligning (next segment) ... --last segment--> finished
    aligning/tracking --state invalid or older than 0.25 s--> holding (zero command)
       holding --valid again for dropout_debounce_s (1 s)--> the phase it left (by itself)
       holding --longer than dropout_pause_s (10 s)--> paused (reason localization_lost)
    aligning/tracking --|e_y| > 1.0 m--> aborted (latched: only an operator resumes or aborts)
    operator: pause() -> paused; resume() -> waiting (rejoin); abort() -> aborted (final)

Route and indices. With mission waypoints w1..wn the route is ``Route(start_xy, [w1..wn])``:
segment 0 is the inserted connector from where the robot stood (the paper's waypoint zero),
target segments 1..n-1 run w_i -> w_{i+1}; ``segments_done`` counts completed *target*
segments. A segment is complete per ``nav.path.segment_complete`` (inside r_g = 0.30 m of its
endpoint, or past the endpoint plane s >= 1). The check runs at the start of every aligning or
tracking cycle, so a segment that is already complete when it becomes active (e.g. the robot
stands within r_g of w1) is passed without turning toward it. The active controller and the
alignment turn are ``reset()`` at every segment start, and also when driving continues after a
hold (the robot stood still; integrals and warm starts are stale).

Resume (departure #23 / hazard notes Sec. 6.3: the reference re-enters the *original* line from
wherever the robot is, without a connector, and trips the 1 m abort when it is off the line).
Here a resume at segment k (the first target segment not completed) **rejoins segment k from
where the robot stands**: a connector from the robot to the point on segment k nearest to it
(clamped to the segment), then the rest of segment k (the full segment geometry, so e_y, e_psi,
the hybrid class and the completion test are those of the mission's segment k; the start ramp
does not apply again past its first 2 m) and the following segments. Completed segments are never
driven again. The connector is skipped when the robot is already within r_g of the rejoin point
(the same acceptance rule as a waypoint, so a robot paused on the line continues at once).
Connectors report ``segment`` 0: their e_y is against the connector, not a target line, so they
can never count as path acquisition (CONTRACT.md Sec. 1). ``along`` always stays on the original
mission route's arc length: on a rejoin connector it is the mission coordinate of the robot's
projection on segment k.

Departure #15: the reference zeroes the command while |e_y| > 1 m and resumes by itself when the
error is back within 1 m; here the abort is latched. Departure #16: the state's age is measured
from its own stamp (``t_s - state.t_s``), not from its arrival.

Per-waypoint ``speed`` / ``controller`` (mission file columns; ``start(segment_speeds=,
segment_controllers=)``, one entry per waypoint, None = empty = the configured v_ref / the run's
controller) apply to the segment that **ends** at the waypoint (segment j: w_{j+1}'s; the
connector: w1's; a rejoin connector into segment k: segment k's). ``speed`` replaces v_ref in the
shared schedule (ramps, single 0.2 floor unchanged), capped at ``v_max_mps`` (the bridge clamp)
and, where the law is NMPC (named, or by the hybrid's dispatch), at NMPC's bound on v;
``controller`` replaces the run's controller there (the hybrid's dispatch only where it is
``hybrid``) and is what the result reports as ``controller``. See ``nav.segment_values``.

Events: one ``transition`` (from, to, reason) per phase change and one ``segment_complete``
(index, segments_done) per completed segment (connectors included, index 0, segments_done
unchanged) — the app persists them. Events from operator actions are delivered with the next
``step`` result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

from nav.config import Control, Runs
from nav.controllers.base import ControlInput, Controller
from nav.controllers.registry import make_alignment, make_controller
from nav.follower_types import DRIVING, NO_CONTROLLER, FollowerError, FollowerEvent, FollowerResult
from nav.monitor import state_problems
from nav.path import Route, Segment, SegmentErrors, segment_complete, segment_errors
from nav.schedule import scheduled_speed
from nav.segment_values import SegmentValues
from nav.types import State

_NAN = float("nan")


@dataclass(frozen=True, slots=True)
class _Leg:
    seg: Segment
    index: int  # mission segment index reported (0 = a connector)
    along_ref: int  # mission segment whose projection gives ``along``
    values: int  # mission segment whose speed / controller apply (a connector: of the waypoint it heads for)


class Follower:
    """The mission state machine. Pure: no clock, no I/O; time arrives with each ``step``."""

    def __init__(self, control: Control, runs: Runs, *, v_max_mps: float = math.inf):
        self._control = control
        self._common = control.common
        self._runs = runs
        self._v_max_mps = float(v_max_mps)  # cap of per-segment speeds: the bridge clamp (pipeline)
        self._alignment = make_alignment(control)
        self._values: SegmentValues | None = None  # per-segment speeds / controllers of the run
        self._phase: str = "idle"
        self._final = False  # operator abort: resume refused
        self._waypoints: tuple[tuple[float, float], ...] = ()
        self._mission: Route | None = None
        self._legs: list[_Leg] = []
        self._cursor = 0
        self._segments_done = 0
        self._plan: tuple[str, int] | None = None  # ("fresh", k) or ("rejoin", k), built at the next valid state
        self._origin_xy: tuple[float, float] | None = None
        self._reason = ""
        self._hold_since_s = 0.0
        self._valid_since_s: float | None = None
        self._held_phase = "aligning"
        self._last_compute_s: float | None = None
        self._last_out = (0.0, 0.0)
        self._events: list[FollowerEvent] = []
        self._queued: list[FollowerEvent] = []

    # ------------------------------------------------------------------ properties

    @property
    def phase(self) -> str:
        return self._phase

    @property
    def segments_done(self) -> int:
        return self._segments_done

    @property
    def segment_count(self) -> int:
        return max(len(self._waypoints) - 1, 0)

    @property
    def segment_index(self) -> int:
        return self._legs[self._cursor].index if self._cursor < len(self._legs) else 0

    @property
    def first_incomplete(self) -> int:
        """The first target segment not yet completed (what a resume continues with)."""
        return self._segments_done + 1

    @property
    def engaged(self) -> bool:
        """A run is in progress (navigation should keep its zero/driving command on the mux)."""
        return self._phase not in ("idle", "finished") and not self._final

    @property
    def controller(self) -> Controller | None:
        return None if self._values is None else self._values.run_controller

    @property
    def segment_controllers(self) -> tuple[str | None, ...]:
        """The mission file's controller per route segment (entry j: segment j, 0 the connector;
        None: the run's controller); empty before a start."""
        return () if self._values is None else self._values.controllers

    @property
    def mission_route(self) -> Route | None:
        return self._mission

    # ------------------------------------------------------------------ operator actions

    def start(
        self,
        route_waypoints_xy: Sequence[tuple[float, float]],
        controller: Controller | str,
        first_target: int = 1,
        *,
        rejoin: bool | None = None,
        origin_xy: tuple[float, float] | None = None,
        t_s: float | None = None,
        segment_speeds: Sequence[float | None] | None = None, segment_controllers: Sequence[str | None] | None = None,
    ) -> None:
        """Begin a mission over ENU waypoints w1..wn with ``controller`` (instance or name).

        ``first_target = 1`` is a fresh start: waypoint zero is the robot's position at the first
        valid state, segment 0 the connector to w1. ``first_target = k > 1`` (a resume after a
        restart, ``segments_done = k - 1`` persisted) rejoins segment k from where the robot
        stands; ``rejoin=True`` asks the same for k = 1 (the robot had entered segment 1),
        ``rejoin=False`` drives a connector to w_k instead. ``origin_xy`` is the original start
        position, so that ``along`` stays on the original route's arc length across a restart
        (default: w1 for a rejoin, i.e. a zero-length connector). Per-waypoint values: module docstring.
        """
        if self.engaged:
            raise FollowerError(f"a run is active (phase {self._phase}); abort it first")
        wps = tuple((float(x), float(y)) for x, y in route_waypoints_xy)
        if not wps:
            raise FollowerError("a mission needs at least one waypoint")
        for i, (x, y) in enumerate(wps, start=1):
            if not (math.isfinite(x) and math.isfinite(y)):
                raise FollowerError(f"waypoint {i} is not finite: ({x}, {y})")
        n_targets = len(wps) - 1
        if not (1 <= first_target <= max(n_targets, 0) + 1):
            raise FollowerError(f"first_target {first_target} outside 1..{n_targets + 1}")
        if isinstance(controller, str):
            controller = make_controller(controller, self._control)
        try:  # checked before anything changes: a refused start leaves the follower as it was
            self._values = SegmentValues(self._control, controller, len(wps), segment_speeds, segment_controllers, self._v_max_mps)
        except ValueError as exc:
            raise FollowerError(str(exc)) from None
        if rejoin is None:
            rejoin = first_target > 1
        self._waypoints = wps
        self._origin_xy = None if origin_xy is None else (float(origin_xy[0]), float(origin_xy[1]))
        self._mission = None
        self._legs, self._cursor = [], 0
        self._segments_done = first_target - 1
        self._final = False
        self._plan = ("rejoin" if rejoin else "fresh", first_target)
        self._last_out = (0.0, 0.0)
        self._transition("waiting", "start", t_s, queued=True)

    def pause(self, t_s: float | None = None) -> None:
        if self._phase == "paused":
            return
        if self._phase not in ("waiting", "aligning", "tracking", "holding"):
            raise FollowerError(f"cannot pause in phase {self._phase}")
        self._reason = "operator_pause"
        self._transition("paused", "operator_pause", t_s, queued=True)

    def resume(self, state: State | None = None, t_s: float | None = None) -> None:
        """Continue a paused run, or a run aborted by the cross-track limit, by rejoining.

        The route is rebuilt from the robot's position at the next valid, fresh state (``state``
        is accepted for symmetry with ``step``; the rejoin uses the state the next step sees).
        """
        if self._final or self._phase not in ("paused", "aborted"):
            raise FollowerError(f"cannot resume in phase {self._phase}" + (" (aborted by the operator)" if self._final else ""))
        leg = self._legs[self._cursor] if self._cursor < len(self._legs) else None
        if self._mission is None:
            pass  # paused while still waiting: the original plan stands
        elif leg is None:
            self._plan = ("rejoin", self._segments_done + 1)
        else:
            # on a connector towards segment k (or the first connector, along_ref 0): rejoin k
            self._plan = ("rejoin", leg.along_ref if leg.index == 0 else leg.index)
        self._reason = ""
        self._transition("waiting", "operator_resume", t_s, queued=True)

    def abort(self, reason: str = "operator_abort", t_s: float | None = None) -> None:
        """Abort by the operator (or the runtime): final, the run cannot be resumed."""
        if self._phase in ("idle", "finished") or self._final:
            raise FollowerError(f"cannot abort in phase {self._phase}")
        self._final = True
        self._reason = reason
        self._transition("aborted", reason, t_s, queued=True)

    # ------------------------------------------------------------------ the control cycle

    def step(self, state: State | None, t_s: float, last_cmd: tuple[float, float] | None = None) -> FollowerResult:
        """One control cycle. ``last_cmd`` is the command applied last cycle (mux winner) for
        NMPC's (v_-1, w_-1); default: this follower's own previous output."""
        self._events = [replace(e, t_s=t_s) if math.isnan(e.t_s) else e for e in self._queued]
        self._queued = []
        phase = self._phase
        if phase in ("idle", "finished", "paused", "aborted"):
            return self._stopped(state)
        problems = state_problems(state, t_s, self._common.max_state_age_s)
        if phase == "waiting":
            if problems:
                self._reason = ",".join(problems)
                return self._stopped(state)
            assert state is not None
            self._build(state.x_m, state.y_m)
            if self._cursor >= len(self._legs):
                self._transition("finished", "route_complete", t_s)
                return self._stopped(state)
            self._enter_leg()
            self._transition("aligning", "route_ready", t_s)
        elif phase == "holding":
            if t_s - self._hold_since_s > self._runs.dropout_pause_s:
                self._reason = "localization_lost"
                self._transition("paused", "localization_lost", t_s)
                return self._stopped(state)
            if problems:
                self._valid_since_s = None
                self._reason = ",".join(problems)
                return self._stopped(state)
            if self._valid_since_s is None:
                self._valid_since_s = t_s
            if t_s - self._valid_since_s < self._runs.dropout_debounce_s:
                self._reason = "debounce"
                return self._stopped(state)
            self._reset_laws()
            self._transition(self._held_phase, "localization_restored", t_s)
        elif problems:  # aligning / tracking
            self._held_phase = phase
            self._hold_since_s = t_s
            self._valid_since_s = None
            self._reason = ",".join(problems)
            self._transition("holding", problems[0], t_s)
            return self._stopped(state)
        assert state is not None
        return self._drive(state, t_s, last_cmd)

    def _drive(self, state: State, t_s: float, last_cmd: tuple[float, float] | None) -> FollowerResult:
        common = self._common
        x, y, psi = state.x_m, state.y_m, state.psi_rad
        while True:
            leg = self._legs[self._cursor]
            if not segment_complete(leg.seg, x, y, common.goal_radius_m):
                break
            self._complete_leg(t_s)
            if self._cursor >= len(self._legs):
                self._transition("finished", "route_complete", t_s)
                return self._stopped(state)
            self._enter_leg()
            if self._phase != "aligning":
                self._transition("aligning", "segment_complete", t_s)
        err = segment_errors(leg.seg, x, y, psi)
        along = self._along(leg, err, x, y, psi)
        if abs(err.e_y_m) > common.cross_track_abort_m:
            self._reason = "cross_track"
            self._transition("aborted", "cross_track", t_s)
            return self._result(0.0, 0.0, NO_CONTROLLER, leg, err, along)
        last = self._last_out if last_cmd is None else (float(last_cmd[0]), float(last_cmd[1]))
        dt_s = common.period_s if self._last_compute_s is None else t_s - self._last_compute_s
        if self._phase == "aligning":
            if abs(err.e_psi_rad) >= common.alignment_threshold_rad:
                out = self._alignment.compute(ControlInput(state, leg.seg, err, 0.0, dt_s, last))
                return self._emit(out.v_mps, out.w_radps, self._alignment.name, leg, err, along, out.diagnostics)
            self._transition("tracking", "aligned", t_s)
        law = self._values.law(leg.values)
        v_ref = self._values.v_ref(leg.values, law, leg.seg.length_m)
        v_d = scheduled_speed(common, leg.seg, err, v_ref)
        out = law.compute(ControlInput(state, leg.seg, err, v_d, dt_s, last))
        self._last_compute_s = t_s
        label = out.diagnostics.get("constituent", law.name)
        diag = {**out.diagnostics, "v_d": v_d, "v_ref": common.v_ref_mps if v_ref is None else v_ref}
        return self._emit(out.v_mps, out.w_radps, label, leg, err, along, diag)

    # ------------------------------------------------------------------ helpers

    def _build(self, x_m: float, y_m: float) -> None:
        kind, k = self._plan if self._plan is not None else ("rejoin", self._segments_done + 1)
        self._plan = None
        wps = self._waypoints
        self._cursor = 0
        if self._mission is None:
            if kind == "fresh" and k == 1:  # the paper's waypoint zero: the robot's position
                self._mission = Route((x_m, y_m), wps)
                self._legs = [_Leg(s, i, i, i) for i, s in enumerate(self._mission.segments)]
                return
            self._mission = Route(self._origin_xy if self._origin_xy is not None else wps[0], wps)
        segs = self._mission.segments
        n = len(segs)
        if k >= n:  # every target segment is done
            self._legs = []
            return
        # k == 0: back to w1 (paused on the first connector); else the nearest point of segment k
        if k == 0:
            qx, qy = wps[0]
            first, values = 1, 0
        elif kind == "fresh":
            qx, qy = segs[k].x0_m, segs[k].y0_m
            first, values = k, k - 1
        else:
            e = segment_errors(segs[k], x_m, y_m, 0.0)
            seg_k = segs[k]
            qx, qy = seg_k.x0_m + e.progress * seg_k.dx_m, seg_k.y0_m + e.progress * seg_k.dy_m
            first, values = k, k
        legs: list[_Leg] = []
        if math.hypot(qx - x_m, qy - y_m) >= self._common.goal_radius_m:
            legs.append(_Leg(Segment(x_m, y_m, qx, qy), 0, 0 if k == 0 else k, values))
        legs.extend(_Leg(segs[i], i, i, i) for i in range(first, n))
        self._legs = legs

    def _enter_leg(self) -> None:
        """Segment start: the alignment turn and the controller forget their memory."""
        self._reset_laws()

    def _reset_laws(self) -> None:
        self._alignment.reset()
        if self._values is not None:  # the run's controller and the segments' own ones
            self._values.reset()
        self._last_compute_s = None

    def _complete_leg(self, t_s: float) -> None:
        leg = self._legs[self._cursor]
        if leg.index >= 1:
            self._segments_done = max(self._segments_done, leg.index)
        self._events.append(FollowerEvent("segment_complete", t_s, index=leg.index, segments_done=self._segments_done))
        self._cursor += 1

    def _along(self, leg: _Leg, err: SegmentErrors, x: float, y: float, psi: float) -> float:
        assert self._mission is not None
        ref = self._mission.segments[leg.along_ref]
        if ref is not leg.seg:
            err = segment_errors(ref, x, y, psi)
        return self._mission.along_m(leg.along_ref, err)

    def _transition(self, to: str, reason: str, t_s: float | None, queued: bool = False) -> None:
        ev = FollowerEvent("transition", _NAN if t_s is None else t_s, self._phase, to, reason)
        (self._queued if queued else self._events).append(ev)
        self._phase = to
        if to in DRIVING or to in ("waiting", "finished"):
            self._reason = ""

    def _emit(self, v: float, w: float, label: str, leg: _Leg, err: SegmentErrors, along: float, diag: dict) -> FollowerResult:
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w, diag = 0.0, 0.0, {**diag, "guard": "nonfinite_command"}
        # the paper's bounds, enforced once more here: never reverse, |w| <= omega_max
        w_max = self._common.omega_max_radps
        v, w = max(v, 0.0), min(max(w, -w_max), w_max)
        return self._result(v, w, label, leg, err, along, diag)

    def _result(self, v: float, w: float, label: str, leg: _Leg | None, err: SegmentErrors | None,
                along: float, diag: dict | None = None) -> FollowerResult:
        self._last_out = (v, w)
        return FollowerResult(
            v, w, self._phase, label,
            leg.index if leg is not None else 0,
            self._segments_done, self.segment_count,
            err.e_y_m if err is not None else _NAN,
            err.e_psi_rad if err is not None else _NAN,
            along, "" if self._phase in DRIVING else self._reason,
            diag or {}, tuple(self._events),
        )

    def _stopped(self, state: State | None) -> FollowerResult:
        """Zero command; path errors of the last known pose against the active leg, for display."""
        leg = self._legs[self._cursor] if self._cursor < len(self._legs) else None
        err, along = None, _NAN
        if leg is not None and state is not None and math.isfinite(state.x_m) and math.isfinite(state.y_m):
            err = segment_errors(leg.seg, state.x_m, state.y_m, state.psi_rad)
            along = self._along(leg, err, state.x_m, state.y_m, state.psi_rad)
        return self._result(0.0, 0.0, NO_CONTROLLER, leg, err, along)
