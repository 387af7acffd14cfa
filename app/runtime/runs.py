"""Run bookkeeping inside the control thread: operator actions, events, commits, samples.

One run at a time is *current*: live (the follower drives it), interrupted (left active by a
previous process: the robot does not move until ``resume``), or ended (finished / aborted, shown
until the next start). Rules (CONTRACT.md Sec. 3, issue 4):

* start: refused (409) while the current run is live or interrupted, while localization is not
  valid (the monitor's reasons), or when the first waypoint is farther than
  ``safety.runs.approach_limit_m`` from the robot. Waypoints are projected with this session's
  datum.
* a mission's per-waypoint ``speed`` / ``controller`` (``speeds`` / ``controllers``, one entry
  per waypoint, None for an empty cell) go to the follower with the waypoints, on start and on the
  resume of an interrupted run (a pause keeps them in the follower); ``nav.follower`` says which
  segment each governs.
* pause: zero command, progress kept. resume: rejoins the first segment not yet completed from
  where the robot stands (``nav.follower``); the rejoin point must also be within the approach
  limit and localization valid. An interrupted run resumes from its **persisted** ``segments_done``
  (never from anything newer), in this process's datum frame.
* abort: final. The follower's cross-track stop (|e_y| > 1 m) is also final here: the run ends
  ``aborted`` with reason ``cross_track`` and its metrics are computed.
* every follower transition becomes a run event with its reason (``interrupted -> waiting``
  ``operator_resume`` for a resume after a restart); every completed segment asks the recorder to
  commit ``segments_done``; the persisted value counts only once the recorder confirms. A commit
  unconfirmed for ``safety.runs.commit_timeout_s`` (wall) pauses the run (reason
  ``persist_failed``): a restart would otherwise resume behind the robot.
* samples are recorded for every cycle of a live run except while paused (a parked robot's
  error is not tracking error); the run-log time ``t`` is seconds since the run started,
  continued across a restart; in simulation the ground-truth columns are added.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from nav.config import Config
from nav.follower_types import FollowerError
from nav.geo import Projection
from nav.path import Segment, segment_class, segment_errors

TERMINAL = ("finished", "aborted")


def _action_error(status: int, detail: str):
    from app.runtime.loop import ActionError

    return ActionError(status, detail)


@dataclass
class RunCtx:
    run_id: int
    mission_id: int
    controller: str
    segment_count: int
    t0_s: float  # loop time when this process took the run over
    t_base_s: float = 0.0  # run time at t0_s
    live: bool = True
    state: str = "waiting"
    persisted_done: int = 0
    segment_index: int = 0
    requested_done: int = 0
    token: int = 0
    pending: dict = field(default_factory=dict)  # token -> (segments_done, wall time requested)
    reason: str = ""
    resumed_from_interrupt: bool = False
    route: dict | None = None  # for the 3-D view: points (waypoint zero first), segments, run_id
    route_src: object = None
    fresh: bool = True
    origin_saved: bool = False
    pause_override: str | None = None
    started: bool = False  # the follower's start transition has been recorded

    def run_t(self, t_s: float) -> float:
        return t_s - self.t0_s + self.t_base_s


class RunBook:
    def __init__(self, cfg: Config, pipeline, recorder, world=None, wall=time.monotonic):
        self.cfg = cfg
        self.wall = wall  # wall clock for the commit time-out (the database is wall-clock I/O)
        self.pipeline = pipeline
        self.follower = pipeline.follower
        self.front_end = pipeline.front_end
        self.recorder = recorder
        self.world = world
        self.ctx: RunCtx | None = None
        self._world_proj: Projection | None = None  # created and used in this thread only
        self._truth_map: tuple | None = None

    # ------------------------------------------------------------------ checks

    def _valid_state(self, t_s: float):
        state = self.front_end.state(t_s)
        problems = self.pipeline.monitor.reasons(state, t_s)
        if problems:
            raise _action_error(409, f"localization is not valid ({', '.join(problems)}); wait for RTK fixed and a valid heading")
        if not self.front_end.datum.is_set:
            raise _action_error(409, "no session datum yet (waiting for the first RTK-fixed fix)")
        return state

    def _project(self, latlon: list) -> list[tuple[float, float]]:
        proj = self.front_end.datum.projection
        return [proj.to_enu(lat, lon) for lat, lon in latlon]

    def _approach(self, state, seg: Segment | None, what: str) -> None:
        if seg is None:
            return
        e = segment_errors(seg, state.x_m, state.y_m, state.psi_rad)
        qx, qy = seg.x0_m + e.progress * seg.dx_m, seg.y0_m + e.progress * seg.dy_m
        dist = math.hypot(qx - state.x_m, qy - state.y_m)
        limit = self.cfg.safety.runs.approach_limit_m
        if dist > limit:
            raise _action_error(409, f"{what} is {dist:.1f} m from the robot, farther than the approach limit "
                                     f"{limit:g} m (safety.runs.approach_limit_m); drive closer first")

    def _busy(self) -> None:
        c = self.ctx
        if c is not None and (c.live or c.state == "interrupted") and c.state not in TERMINAL:
            raise _action_error(409, f"run {c.run_id} is {c.state}; resume or abort it first")

    # ------------------------------------------------------------------ actions (loop thread)

    def action(self, name: str, t_s: float, **kw) -> dict:
        return getattr(self, f"_a_{name}")(t_s, **kw)

    def _a_load_interrupted(self, t_s: float, run_id: int, mission_id: int, controller: str, segment_count: int,
                            segments_done: int, segment_index: int) -> dict:
        if self.ctx is None or self.ctx.state in TERMINAL:
            self.ctx = RunCtx(run_id, mission_id, controller, segment_count, t_s, live=False, state="interrupted",
                              persisted_done=segments_done, segment_index=segment_index,
                              requested_done=segments_done, reason="process_restart")
        return {"state": self.ctx.state}

    def _a_start(self, t_s: float, run_id: int, mission_id: int, controller: str, waypoints: list,
                 started_epoch_s: float | None = None, speeds: list | None = None,
                 controllers: list | None = None) -> dict:
        self._busy()
        state = self._valid_state(t_s)
        wps = self._project(waypoints)
        self._approach(state, Segment(wps[0][0], wps[0][1], wps[0][0], wps[0][1]), "the first waypoint")
        try:
            self.follower.start(wps, controller, t_s=t_s, segment_speeds=speeds, segment_controllers=controllers)
        except FollowerError as exc:
            raise _action_error(409, str(exc)) from None
        self.ctx = RunCtx(run_id, mission_id, controller, len(wps) - 1, t_s)
        self.recorder.put("begin", run_id, time.time() if started_epoch_s is None else started_epoch_s, False)
        return {"state": "waiting"}

    def _a_pause(self, t_s: float, run_id: int) -> dict:
        c = self._current(run_id)
        if not c.live:
            raise _action_error(409, f"run {run_id} is {c.state} (not moving); resume or abort it")
        try:
            self.follower.pause(t_s=t_s)
        except FollowerError as exc:
            raise _action_error(409, str(exc)) from None
        return {"state": self.follower.phase}

    def _a_resume(self, t_s: float, run_id: int, interrupted: dict | None = None) -> dict:
        c = self.ctx
        if c is not None and c.run_id == run_id and c.live:
            if c.state not in ("paused",):
                raise _action_error(409, f"run {run_id} is {c.state}; only a paused or interrupted run resumes")
            state = self._valid_state(t_s)
            route = self.follower.mission_route
            k = self.follower.first_incomplete
            if route is not None and k < len(route.segments):
                self._approach(state, route.segments[k], f"segment {k}")
            try:
                self.follower.resume(t_s=t_s)
            except FollowerError as exc:
                raise _action_error(409, str(exc)) from None
            return {"state": self.follower.phase}
        if interrupted is None:
            raise _action_error(409, f"run {run_id} is not paused or interrupted")
        return self._resume_interrupted(t_s, run_id, interrupted)

    def _resume_interrupted(self, t_s: float, run_id: int, info: dict) -> dict:
        c = self.ctx
        if c is not None and c.run_id != run_id:
            self._busy()
        state = self._valid_state(t_s)
        wps = self._project(info["waypoints"])
        k = int(info["segments_done"]) + 1
        if k <= len(wps) - 1:
            a, b = wps[k - 1], wps[k]
            self._approach(state, Segment(a[0], a[1], b[0], b[1]), f"segment {k}")
        origin = None
        if info.get("origin"):
            origin = self._project([info["origin"]])[0]
        rejoin = k > 1 or int(info.get("segment_index", 0)) >= 1
        try:
            self.follower.start(wps, info["controller"], first_target=k, rejoin=rejoin, origin_xy=origin, t_s=t_s,
                                segment_speeds=info.get("speeds"), segment_controllers=info.get("controllers"))
        except FollowerError as exc:
            raise _action_error(409, str(exc)) from None
        self.ctx = RunCtx(run_id, info["mission_id"], info["controller"], len(wps) - 1, t_s,
                          t_base_s=float(info.get("t_base_s", 0.0)), persisted_done=k - 1, requested_done=k - 1,
                          segment_index=int(info.get("segment_index", 0)), resumed_from_interrupt=True,
                          fresh=False, origin_saved=True)
        self.recorder.put("begin", run_id, float(info.get("started_epoch_s", time.time())), True)
        self.recorder.put("provenance", run_id, {"resumes": [{"t": self.ctx.t_base_s, "segments_done": k - 1,
                                                               "datum": self._datum()}]})
        return {"state": "waiting"}

    def _a_abort(self, t_s: float, run_id: int) -> dict:
        c = self._current(run_id)
        if c.state in TERMINAL:
            raise _action_error(409, f"run {run_id} already {c.state}")
        if c.live:
            try:
                self.follower.abort("operator_abort", t_s=t_s)
            except FollowerError as exc:
                raise _action_error(409, str(exc)) from None
            return {"state": "aborted"}
        self._event(c, t_s, c.state, "aborted", "operator_abort")
        self._end(c, "aborted")
        return {"state": "aborted"}

    def _current(self, run_id: int) -> RunCtx:
        c = self.ctx
        if c is None or c.run_id != run_id:
            raise _action_error(409, f"run {run_id} is not the current run")
        return c

    # ------------------------------------------------------------------ per cycle

    def confirmed(self, run_id: int, done: int, token: int) -> None:
        c = self.ctx
        if c is None or c.run_id != run_id:
            return
        c.persisted_done = max(c.persisted_done, done)
        for k in [k for k in c.pending if k <= token]:
            del c.pending[k]

    def after_step(self, cyc, t_s: float) -> None:
        c = self.ctx
        if c is None or not c.live or c.state in TERMINAL:
            return
        if cyc.record.get("phase") != "paused":
            # queued before this cycle's commit: the stored log shows the segment entered first
            self.recorder.sample(c.run_id, self._row(c, cyc, t_s))
        for ev in cyc.events:
            if ev.kind == "segment_complete":
                self._segment_done(c, ev.segments_done)
            elif ev.from_phase != ev.to_phase:
                self._transition(c, ev, t_s)
        if self.follower.segment_index != c.segment_index and c.state not in TERMINAL:
            c.segment_index = self.follower.segment_index
            self.recorder.put("segment_index", c.run_id, c.segment_index)
        if c.fresh and not c.origin_saved and self.follower.mission_route is not None:
            c.origin_saved = True
            seg0 = self.follower.mission_route.segments[0]
            lat, lon = self.front_end.datum.projection.to_geo(seg0.x0_m, seg0.y0_m)
            self.recorder.put("provenance", c.run_id, {"waypoint_zero": [lat, lon], "datum": self._datum()})
        mr = self.follower.mission_route
        if mr is not None and c.route_src is not mr:
            c.route_src = mr
            hybrid = self.cfg.control.hybrid
            named = self.follower.segment_controllers
            c.route = {"run_id": c.run_id, "points": [list(p) for p in mr.points],
                       "segments": [{"length_m": sg.length_m, "class": segment_class(sg.length_m, hybrid),
                                     "controller": named[j] if j < len(named) else None}
                                    for j, sg in enumerate(mr.segments)]}
        self._check_commits(c, t_s)
        if c.state in TERMINAL:
            self._end(c, c.state)

    def _transition(self, c: RunCtx, ev, t_s: float) -> None:
        frm, reason = ev.from_phase, ev.reason
        if not c.started:  # the follower's start: from wherever its previous run left it
            c.started = True
            frm = "idle"
            if c.resumed_from_interrupt:
                frm, reason = "interrupted", "operator_resume"
        if ev.to_phase == "paused" and c.pause_override:
            reason, c.pause_override = c.pause_override, None
        self._event(c, ev.t_s, frm, ev.to_phase, reason)
        if ev.to_phase == "aborted" and reason == "cross_track":
            try:  # the runtime makes the cross-track stop final (see the module docstring)
                self.follower.abort("cross_track", t_s=t_s)
            except FollowerError:
                pass

    def _event(self, c: RunCtx, t_s: float, frm: str, to: str, reason: str) -> None:
        c.state, c.reason = to, reason
        self.recorder.put("event", c.run_id, c.run_t(t_s), frm, to, reason)

    def _end(self, c: RunCtx, state: str) -> None:
        c.live = False
        c.state = state
        self.recorder.put("end", c.run_id, state)

    def _segment_done(self, c: RunCtx, done: int | None) -> None:
        if done is None or done <= c.requested_done:
            return
        c.requested_done = done
        c.token += 1
        c.pending[c.token] = (done, self.wall())
        index = c.segment_count if self.follower.phase == "finished" else self.follower.segment_index
        self.recorder.put("commit", c.run_id, done, index, c.token)

    def _check_commits(self, c: RunCtx, t_s: float) -> None:
        if not c.pending or c.state not in ("waiting", "aligning", "tracking", "holding"):
            return
        oldest = min(w for _d, w in c.pending.values())
        if self.wall() - oldest > self.cfg.safety.runs.commit_timeout_s:
            c.pause_override = "persist_failed"
            try:
                self.follower.pause(t_s=t_s)
            except FollowerError:
                c.pause_override = None

    def _datum(self) -> dict | None:
        d = self.front_end.datum.datum
        return None if d is None else {"lat": d.lat_deg, "lon": d.lon_deg, "h": d.h_m}

    def _row(self, c: RunCtx, cyc, t_s: float) -> dict:
        rec = dict(cyc.record)
        rec["t"] = c.run_t(t_s)
        if self.world is not None:
            rec.update(self._truth_columns(cyc, rec))
        return rec

    def _truth_columns(self, cyc, rec: dict) -> dict:
        """True pose at the recorded state's fix epoch in this session's map frame (SIM.md)."""
        state = cyc.state
        if state is None or not self.front_end.datum.is_set:
            return {}
        xy = self.world.truth_xy_at(state.t_s - self.cfg.sim.sensors.gnss_latency_s)
        if xy is None:
            return {}
        tx, ty = self._world_to_map(*xy)
        out = {"true_x": tx, "true_y": ty}
        route = self.follower.mission_route
        seg_i = rec.get("segment")
        if route is not None and isinstance(seg_i, int) and 0 <= seg_i < len(route.segments):
            out["true_e_y"] = segment_errors(route.segments[seg_i], tx, ty, 0.0).e_y_m
        return out

    def _world_to_map(self, x: float, y: float) -> tuple[float, float]:
        if self._world_proj is None:
            self._world_proj = Projection(self.world.world.origin)
        lat, lon = self._world_proj.to_geo(x, y)
        return self.front_end.datum.projection.to_enu(lat, lon)

    # ------------------------------------------------------------------ status

    def status_fields(self) -> dict:
        c = self.ctx
        if c is None:
            return {"state": "idle", "mission_id": None, "run_id": None, "segment_index": None, "segments_done": None,
                    "segment_count": None, "segments_completed": None, "controller": None, "reason": "",
                    "commits_pending": 0}
        f = self.follower
        live = c.live and c.state not in TERMINAL
        return {
            "state": f.phase if live else c.state,
            "mission_id": c.mission_id, "run_id": c.run_id,
            "segment_index": f.segment_index if live else c.segment_index,
            "segments_done": c.persisted_done,
            "segment_count": c.segment_count,
            "segments_completed": f.segments_done if live else c.persisted_done,
            "controller": c.controller, "reason": c.reason, "commits_pending": len(c.pending),
        }

    def sim_status(self, projection) -> dict:
        st = self.world.status()
        tw = st.get("truth_world") or {}
        truth = None
        if projection is not None and tw.get("x") is not None:
            x, y = self._world_to_map(tw["x"], tw["y"])
            truth = {"x": x, "y": y, "psi": tw["psi"], "v": tw["v"], "w": tw["w"], "chassis_state": tw["chassis_state"]}
        st["truth"] = truth
        return st
