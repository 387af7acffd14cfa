"""The ``Runtime`` object the HTTP routes talk to (``app.state.runtime``).

It owns the threads (devices or the simulated world, the control loop, the recorder, the 3-D
view) and offers thread-safe calls; none waits on the control loop longer than
``safety.runs.action_timeout_s`` (wall): run actions are queued to the loop and answered through
futures; teleop and default commands are stamped here and picked up by the next cycle; status is
the loop's latest immutable snapshot. Errors are :class:`RuntimeConflict` with the HTTP status
the route answers (404 unknown, 409 refused, 422 bad value, 503 loop not answering).

Runs are created here (the row, with provenance) and ended by the loop/recorder. A refused start
leaves nothing stored (the row written just before the loop's final check is removed again).
"""

from __future__ import annotations

import logging
import math
import sys
import threading
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path
from typing import Any

from sqlalchemy import func, select

from app.api import mission_store
from app.db import make_engine, session_factory
from app.models import ACTIVE_RUN_STATES, Mission, Run, RunEvent, RunSample
from app.runtime.clock import MonotonicClock, ScaledClock
from nav.controllers.registry import CONTROLLER_NAMES, make_controller
from app.runtime.devices import build_devices
from app.runtime.gcslack import freeze_heap
from app.runtime.loop import ActionError, ControlLoop
from app.runtime.recorder import Recorder, build_provenance
from app.runtime.simstate import PoseStore, pose_path
from app.runtime.snapshot import empty_snapshot
from app.wiring import build_core
from nav.config import Config
from nav.geo import WGS84, GeoPoint, Projection
from nav.path import segment_class
from nav.types import Command

log = logging.getLogger("rownav.runtime")


class RuntimeConflict(Exception):
    def __init__(self, status: int, detail: str):
        super().__init__(detail)
        self.status = status
        self.detail = detail


def run_public(run: Run) -> dict:
    return {"id": run.id, "mission_id": run.mission_id, "controller": run.controller,
            "localization": run.localization, "state": run.state, "segment_index": run.segment_index,
            "segments_done": run.segments_done, "started_at": run.started_at, "ended_at": run.ended_at,
            "metrics": run.metrics, "provenance": run.provenance}


class Runtime:
    def __init__(self, cfg: Config, db_path: str | Path, *, sim: bool = False, sim_rate: float = 1.0,
                 viewer_port: int | None = None, seed: int | None = None, tune_gc: bool = False):
        self.cfg = cfg
        self.db_path = Path(db_path)
        self.tune_gc = tune_gc
        self.sim = bool(sim)
        self.mode = "sim" if self.sim else "hardware"
        self.clock = ScaledClock(sim_rate, max_lead_s=cfg.sim.max_clock_lead_s) if self.sim else MonotonicClock()
        self.sim_rate = self.clock.rate
        self.viewer_port = cfg.server.viewer_port if viewer_port is None else int(viewer_port)
        self.seed = seed
        self._lock = threading.Lock()  # start / resume / teleop lease
        self._teleop_owner: str | None = None
        self._projections: dict[tuple, Projection] = {}
        self.loop: ControlLoop | None = None
        self.devices = None
        self.recorder: Recorder | None = None
        self._viewer = None
        self.started = False

    # ------------------------------------------------------------------ life cycle

    def start(self) -> None:
        cfg = self.cfg
        if self.sim and self.sim_rate > 1.0:
            # the control period is period/K in wall time: hand the GIL over faster than the 5 ms
            # default so the loop and the device threads are not kept waiting behind each other
            sys.setswitchinterval(min(sys.getswitchinterval(), cfg.server.gil_switch_interval_s))
        # Import every controller law now (NMPC pulls in scipy, ~1 s on a loaded Pi): a first
        # start must not pay for it inside the control thread while the API waits for the answer.
        for name in CONTROLLER_NAMES:
            make_controller(name, cfg.control)
        self.engine = make_engine(self.db_path, cfg.server.db_busy_timeout_s)
        self.sessions = session_factory(self.engine)
        pose_store = PoseStore(pose_path(self.db_path)) if self.sim else None
        self.devices = build_devices(cfg, self.clock, sim=self.sim, pose_store=pose_store, seed=self.seed)
        core = build_core(cfg)
        holder: dict = {}
        self.recorder = Recorder(cfg, self.engine, self.db_path.parent / "runs",
                                 on_commit=lambda *a: holder["loop"].on_commit(*a))
        static = {"sim_rate": self.sim_rate, "viewer_port": self.viewer_port or None}
        self.loop = ControlLoop(cfg, self.clock, core.pipeline, self.devices.bridge, self.devices.inbox,
                                self.recorder, mode=self.mode, world=self.devices.world,
                                extra_status=self._slow_status, static_status=static,
                                gc_in_slack=self.tune_gc)
        holder["loop"] = self.loop
        self._load_interrupted()
        self.recorder.start()
        self.devices.start()
        self.loop.start()
        self.started = True
        self._start_viewer()
        if self.tune_gc:
            freeze_heap()

    def stop(self) -> None:
        if not self.started:
            return
        self.started = False
        if self._viewer is not None:
            try:
                self._viewer()
            except Exception:  # noqa: BLE001
                log.exception("stopping the 3-D view")
        self.loop.stop()
        self.devices.stop()  # the bridge's final zero
        self.recorder.stop()
        self.engine.dispose()

    def _start_viewer(self) -> None:
        if not self.viewer_port:
            return
        try:
            from app.viewer import start_viewer
        except ImportError:
            log.info("3-D view not available (app.viewer missing)")
            return
        try:
            self._viewer = start_viewer(self.viewer_port, self.viewer_snapshot, self.cfg.server.host, cfg=self.cfg)
        except Exception:  # noqa: BLE001 - the view is optional, the robot is not
            log.exception("3-D view could not start")

    def _slow_status(self, t_s: float) -> dict:
        out = self.devices.status(t_s)
        rec = self.recorder
        out["recorder"] = {**rec.stats, "backlog": rec.backlog()}
        return out

    def _load_interrupted(self) -> None:
        with self.sessions() as s:
            run = s.scalars(select(Run).where(Run.state == "interrupted").order_by(Run.id.desc())).first()
            if run is None:
                return
            mission = s.get(Mission, run.mission_id)
            n = len(mission.segment_lengths_m) if mission is not None else 0
            self.loop.submit("load_interrupted", 60.0, run_id=run.id, mission_id=run.mission_id,
                             controller=run.controller, segment_count=n, segments_done=run.segments_done,
                             segment_index=run.segment_index)

    # ------------------------------------------------------------------ status

    def status(self) -> dict:
        return self.loop.snapshot.data if self.loop is not None else empty_snapshot(self.mode).data

    def status_json(self) -> str:
        return self.loop.snapshot.json if self.loop is not None else empty_snapshot(self.mode).json

    def status_body(self) -> bytes:
        """The latest status as JSON bytes (serialised once per cycle, shared by all readers)."""
        return self.loop.snapshot.body if self.loop is not None else empty_snapshot(self.mode).body

    @property
    def status_seq(self) -> int:
        return self.loop.snapshot.seq

    @property
    def status_period_wall_s(self) -> float:
        return self.cfg.control.common.period_s / self.sim_rate

    def viewer_snapshot(self) -> dict:
        data = dict(self.loop.snapshot.data)
        ctx = self.loop.runs.ctx
        if ctx is not None and ctx.route is not None:
            data["route"] = ctx.route
        return data

    @property
    def active_run_id(self) -> int | None:
        st = self.status()
        return st.get("run_id") if st.get("state") in ACTIVE_RUN_STATES else None

    @property
    def active_mission_id(self) -> int | None:
        st = self.status()
        return st.get("mission_id") if st.get("state") in ACTIVE_RUN_STATES else None

    # ------------------------------------------------------------------ runs

    def _wait(self, fut) -> dict:
        try:
            return fut.result(timeout=self.cfg.safety.runs.action_timeout_s)
        except ActionError as exc:
            raise RuntimeConflict(exc.status, exc.detail) from None
        except FutureTimeout:
            fut.cancel()
            raise RuntimeConflict(503, "the control loop did not answer in time; nothing was done") from None

    def _submit(self, name: str, **payload: Any) -> dict:
        return self._wait(self.loop.submit(name, self.cfg.safety.runs.action_timeout_s, **payload))

    def get_run(self, run_id: int) -> dict:
        with self.sessions() as s:
            run = s.get(Run, run_id)
            if run is None:
                raise RuntimeConflict(404, f"no run {run_id}")
            return self._live(run_public(run))

    def list_runs(self) -> list[dict]:
        with self.sessions() as s:
            return [self._live(run_public(r)) for r in s.scalars(select(Run).order_by(Run.id))]

    def _live(self, out: dict) -> dict:
        st = self.status()
        if st.get("run_id") == out["id"] and st.get("state") not in (None, "idle"):
            out["state"] = st["state"]
            if st.get("segment_index") is not None:
                out["segment_index"] = st["segment_index"]
            if st.get("segments_done") is not None:
                out["segments_done"] = max(out["segments_done"], st["segments_done"])
        return out

    def start_run(self, mission_id: int, controller: str) -> dict:
        with self._lock:
            with self.sessions() as s:
                mission = mission_store.get_mission(s, mission_id)
                if mission is None:
                    raise RuntimeConflict(404, f"no mission {mission_id}")
                rows = mission_store.waypoint_rows(s, mission_id)
                wps = [(w.lat, w.lon) for w in rows]
                speeds, controllers = [w.speed for w in rows], [w.controller for w in rows]  # per-waypoint columns
                mission_info = {"id": mission.id, "name": mission.name, "file_hash": mission.file_hash,
                                "source_name": mission.source_name, "source_format": mission.source_format,
                                "waypoints": len(wps), "length_m": mission.length_m,
                                "segments": [{"length_m": L, "class": segment_class(L, self.cfg.control.hybrid)}
                                             for L in mission.segment_lengths_m]}
                if any(v is not None for v in speeds + controllers):  # what the follower is given
                    mission_info["waypoint_values"] = {"speed": speeds, "controller": controllers}
            if not wps:
                raise RuntimeConflict(409, f"mission {mission_id} has no waypoints")
            self._precheck_start(wps[0])
            prov = build_provenance(self.cfg, mode=self.mode, sim_rate=self.sim_rate if self.sim else None,
                                    ports=self.devices.ports(), mission=mission_info, controller=controller,
                                    datum=self.status().get("datum"))
            with self.sessions() as s, s.begin():
                run = Run(mission_id=mission_id, controller=controller, localization=self.cfg.localization.source,
                          state="waiting", provenance=prov)
                s.add(run)
                s.flush()
                run_id, started_epoch_s = run.id, run.started_at.timestamp()
            try:
                answer = self._submit("start", run_id=run_id, mission_id=mission_id, controller=controller,
                                      waypoints=wps, started_epoch_s=started_epoch_s, speeds=speeds,
                                      controllers=controllers)
            except RuntimeConflict:
                with self.sessions() as s, s.begin():
                    row = s.get(Run, run_id)
                    if row is not None:
                        s.delete(row)
                raise
            return self._after(run_id, answer)

    def _precheck_start(self, first_wp: tuple[float, float]) -> None:
        """The loop decides; this only answers the obvious cases without writing anything."""
        st = self.status()
        if st.get("state") in ACTIVE_RUN_STATES and st.get("run_id") is not None:
            raise RuntimeConflict(409, f"run {st['run_id']} is {st['state']}; resume or abort it first")
        loc = st.get("localization") or {}
        if not loc.get("valid"):
            reasons = ", ".join(loc.get("reasons") or []) or "unknown"
            raise RuntimeConflict(409, f"localization is not valid ({reasons}); wait for RTK fixed and a valid heading")
        pose = st.get("pose") or {}
        if pose.get("lat") is not None:
            _, _, dist = WGS84.inv(pose["lon"], pose["lat"], first_wp[1], first_wp[0])
            limit = self.cfg.safety.runs.approach_limit_m
            if dist > limit:
                raise RuntimeConflict(409, f"the first waypoint is {dist:.1f} m from the robot, farther than the "
                                           f"approach limit {limit:g} m (safety.runs.approach_limit_m)")

    def pause(self, run_id: int) -> dict:
        self._check_run(run_id)
        return self._after(run_id, self._submit("pause", run_id=run_id))

    def abort(self, run_id: int) -> dict:
        run = self._check_run(run_id)
        if self.status().get("run_id") != run_id:
            if run["state"] != "interrupted":
                raise RuntimeConflict(409, f"run {run_id} is {run['state']}")
            self._abort_stored(run_id)
            return self._after(run_id, {"state": "aborted"})
        return self._after(run_id, self._submit("abort", run_id=run_id))

    def _abort_stored(self, run_id: int) -> None:
        """An interrupted run that is not the loop's current one: ended by the recorder alone."""
        with self.sessions() as s:
            t_s = self._t_base(s, run_id)
        self.recorder.put("event", run_id, t_s, "interrupted", "aborted", "operator_abort")
        self.recorder.put("end", run_id, "aborted")

    def resume(self, run_id: int) -> dict:
        with self._lock:
            run = self._check_run(run_id)
            st = self.status()
            if st.get("run_id") == run_id and st.get("state") != "interrupted":
                return self._after(run_id, self._submit("resume", run_id=run_id))
            if run["state"] != "interrupted":
                raise RuntimeConflict(409, f"run {run_id} is {run['state']}; only a paused or interrupted run resumes")
            with self.sessions() as s:
                row = s.get(Run, run_id)
                rows = mission_store.waypoint_rows(s, row.mission_id)
                wps = [(w.lat, w.lon) for w in rows]
                prov = row.provenance or {}
                info = {"mission_id": row.mission_id, "controller": row.controller, "waypoints": wps,
                        "speeds": [w.speed for w in rows], "controllers": [w.controller for w in rows],
                        "segments_done": row.segments_done, "segment_index": row.segment_index,
                        "t_base_s": self._t_base(s, run_id), "started_epoch_s": row.started_at.timestamp(),
                        "origin": prov.get("waypoint_zero")}
            return self._after(run_id, self._submit("resume", run_id=run_id, interrupted=info))

    def _after(self, run_id: int, answer: dict) -> dict:
        """The run as stored, with the state the loop answered (the snapshot is a cycle older)."""
        out = self.get_run(run_id)
        out["state"] = answer.get("state", out["state"])
        return out

    def _t_base(self, s, run_id: int) -> float:
        t_sample = s.scalar(select(func.max(RunSample.t)).where(RunSample.run_id == run_id))
        t_event = s.scalar(select(func.max(RunEvent.t)).where(RunEvent.run_id == run_id))
        last = max([t for t in (t_sample, t_event) if t is not None], default=0.0)
        return last + self.cfg.control.common.period_s

    def _check_run(self, run_id: int) -> dict:
        with self.sessions() as s:
            run = s.get(Run, run_id)
            if run is None:
                raise RuntimeConflict(404, f"no run {run_id}")
            return run_public(run)

    # ------------------------------------------------------------------ command sources

    def set_default_command(self, v_mps: float, w_radps: float) -> dict:
        _check_command(self.cfg, v_mps, w_radps)
        mux = self.cfg.safety.mux
        self.loop.default = Command(float(v_mps), float(w_radps), "default", mux.default_priority, self.clock.now())
        return {"v": float(v_mps), "w": float(w_radps), "source": "default", "priority": mux.default_priority,
                "timeout_s": mux.default_timeout_s}

    def teleop_acquire(self, owner: str) -> bool:
        with self._lock:
            if self._teleop_owner is not None and self._teleop_owner != owner:
                return False
            self._teleop_owner = owner
            self.loop.teleop_holder = owner
            return True

    def teleop_release(self, owner: str) -> None:
        with self._lock:
            if self._teleop_owner == owner:
                self._teleop_owner = None
                self.loop.teleop_holder = None

    def teleop_command(self, owner: str, v_mps: float, w_radps: float) -> None:
        if self._teleop_owner != owner:
            raise RuntimeConflict(409, "teleop lease held by another operator")
        _check_command(self.cfg, v_mps, w_radps)
        mux = self.cfg.safety.mux
        self.loop.teleop = Command(float(v_mps), float(w_radps), "keyboard", mux.keyboard_priority, self.clock.now())

    # ------------------------------------------------------------------ simulation

    def _world(self):
        if not self.sim:
            raise RuntimeConflict(409, "simulation only: this server drives real hardware (start it with --sim)")
        return self.devices.world

    def sim_faults(self, switches: dict) -> dict:
        world = self._world()
        from nav.sim.faults import FaultError

        try:
            manual, t_world = self._wait_world(world.call(lambda sb: (sb.faults.set(**switches), sb.t_s)))
        except FaultError as exc:
            raise RuntimeConflict(422, str(exc)) from None
        return {"faults": manual.as_dict(), "t_s": world.clock_time(t_world)}

    def sim_pose(self, x_m: float, y_m: float, psi_rad: float) -> dict:
        world = self._world()
        datum = self.status().get("datum")
        frame = "map" if datum else "sim"
        point = GeoPoint(datum["lat"], datum["lon"], datum.get("h") or 0.0) if datum else world.world.origin
        key = (point.lat_deg, point.lon_deg, point.h_m)
        proj = self._projections.get(key)
        if proj is None:
            proj = self._projections[key] = Projection(point)
        lat, lon = proj.to_geo(x_m, y_m)
        t_world = self._wait_world(world.call(lambda sb: (sb.world.set_pose_geo(lat, lon, psi_rad), sb.t_s)[1]))
        return {"x": x_m, "y": y_m, "psi": psi_rad, "lat": lat, "lon": lon, "frame": frame,
                "t_s": world.clock_time(t_world)}

    def _wait_world(self, fut):
        try:
            return fut.result(timeout=self.cfg.safety.runs.action_timeout_s)
        except FutureTimeout:
            raise RuntimeConflict(503, "the simulated world did not answer in time") from None


def _check_command(cfg: Config, v_mps: Any, w_radps: Any) -> None:
    for name, x in (("v", v_mps), ("w", w_radps)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise RuntimeConflict(422, f"{name} must be a finite number, got {x!r}")
    b = cfg.safety.bridge
    if abs(v_mps) > b.v_clamp_mps or abs(w_radps) > b.w_clamp_radps:
        raise RuntimeConflict(422, f"command ({v_mps}, {w_radps}) outside the bridge limits "
                                   f"|v| <= {b.v_clamp_mps:g} m/s, |w| <= {b.w_clamp_radps:g} rad/s")
