"""One simulated run on a virtual clock, the whole stack in the loop (``rownav sim-eval``).

The loop is the appliance's control loop (DESIGN.md "One pipeline, two clocks") with the
simulator below the byte level::

    app.simbytes.SimBytes  (plant, sensors, Feather firmware; real encoders)
      -> receiver / IMU / Feather bytes -> drivers.streams decoders -> nav.messages
      -> front end (nav.localization.factory.make_front_end) -> nav.pipeline.Pipeline.step
         (follower + controller, safety monitor, mux) -> drivers.bridge.Bridge (clamps, watchdog)
      -> "v,w\\n" line bytes -> the simulated Feather (firmware core) -> chassis

Nothing here computes a command, gates a state or decodes a byte: it only moves bytes and time.
The control clock ticks every T_c = 0.1 s from a seeded phase in [0, T_c) (the appliance's loop
is not synchronised with the receivers' epochs either). The mission starts as soon as the front
end has its session datum (first accepted RTK-fixed fix), with the route projected through that
datum as the appliance does.

Start pose (config ``sim.run``, seeded): behind the first waypoint by 2-3 m against the first
target segment's direction, 0.3-0.5 m to one side, heading off the segment direction by 1-4 deg,
at rest, so each run starts with the paper's acquisition manoeuvre. ``start_pose`` overrides it
(ENU of the sim world, whose origin is the route's first waypoint). The run ends when the
follower has finished, aborted or paused (a pause needs an operator), or at the time limit
route length / (min_speed_ratio v_ref) + ``sim.run.time_limit_margin_s`` (v_ref: the slowest of
the configured one and the route's per-waypoint speeds).

Per-waypoint values: a route entry is ``(lat, lon)`` or ``(lat, lon, speed_mps, controller)``,
the mission file's optional ``speed`` / ``controller`` columns (None for an empty cell, as
``rownav sim-eval`` reads them); they go to the follower as on the appliance (``nav.follower``:
each governs the segment that ends at its waypoint).

NMPC deadline: on the robot a solve that overruns ``control.nmpc.deadline_ms`` (50 ms, wall
clock) is cut short and a fallback applies. On the virtual clock nothing waits for a solve, and
a wall-clock deadline would make a run depend on how busy the host is (a descheduled worker, or
a vCPU the hypervisor took away, trips it: wall solve times of 35-250 ms were seen on a loaded
2-core VM, against ~0.2 ms median) rather than
on its seed. So by default (``sim.run.nmpc_wall_deadline = False``) the deadline is lifted for
the run and the solves that took longer than it are counted (``nmpc_over_deadline``); the
reported solve times stay wall-clock milliseconds of this host.

Ground truth (SIM.md): the true pose of the chassis reference point is sampled at every control
tick and interpolated to each recorded state's fix epoch (its stamp minus the GNSS latency), then
expressed in the front end's own ENU frame (the datum's projection) so that recorded and true
positions compare directly. ``true_e_y`` is its cross-track error against the same segment as the
recorded ``e_y``; the noise floor is ``e_y - true_e_y``, the measurement error projected on the
path normal (e_y is affine in the position for a fixed segment).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pyproj import Transformer

from app.simbytes import SimBytes
from drivers.bridge import Bridge
from drivers.streams import DecodeErrorRecord
from nav.config import Config
from nav.geo import GeoPoint
from nav.localization.factory import make_front_end
from nav.metrics import RunMetrics, run_metrics
from nav.path import Route, segment_class
from nav.pipeline import RECORD_COLUMNS, Pipeline

END_PHASES = ("finished", "aborted", "paused")
TRUTH_COLUMNS = ("true_x", "true_y", "true_e_y")
# the columns every run keeps (plots, metrics); ``keep_log`` keeps all of RECORD_COLUMNS too
TRACE_COLUMNS = ("t", "segment", "e_y", "along", "valid", "true_e_y")
_NUMERIC = {"t", "segment", "x", "y", "psi", "e_y", "e_psi", "along", "v_cmd", "w_cmd", "valid",
            "segments_done", "v_nav", "w_nav", "nmpc_iter", "nmpc_ms"}


class SimRunError(ValueError):
    """A run that cannot be set up (route, controller or localization name)."""


@dataclass(frozen=True, slots=True)
class RunResult:
    controller: str
    localization: str
    seed: int
    metrics: RunMetrics  # from the recorded positions, as the paper (nav.metrics)
    true_mae: float | None  # same samples, ground-truth pose against the path
    noise_floor_mae: float | None  # same samples, |recorded - true| on the path normal
    completed: bool
    final_phase: str
    reason: str
    sim_s: float
    wall_s: float
    cpu_s: float  # CPU time of this process for the run (wall_s also counts waiting for a core)
    route_m: float  # mission route w1..wn (the connector excluded)
    start_pose: tuple[float, float, float]  # sim-world ENU x, y, psi
    nmpc_solve_ms: np.ndarray
    nmpc_deadline_hits: int  # solves cut short by the deadline (0 unless sim.run.nmpc_wall_deadline)
    nmpc_over_deadline: int  # solves that took longer than control.nmpc.deadline_ms on this host
    decode_errors: int
    class_mae: dict[str, float | None]  # post-acquisition MAE on segments of each eq.-hybrid class
    tracking: dict[str, float | None]  # MAE / P95 / max of the post-acquisition samples in phase "tracking"
    trace: dict[str, np.ndarray] = field(repr=False)
    log: dict[str, np.ndarray] | None = field(default=None, repr=False)


def start_pose_for(cfg: Config, first_xy: tuple[float, float], next_xy: tuple[float, float],
                   rng: np.random.Generator) -> tuple[float, float, float]:
    """Seeded start behind ``first_xy`` against the direction to ``next_xy`` (config ``sim.run``)."""
    r = cfg.sim.run
    dx, dy = next_xy[0] - first_xy[0], next_xy[1] - first_xy[1]
    length = math.hypot(dx, dy)
    ux, uy = (dx / length, dy / length) if length > 0 else (1.0, 0.0)
    behind = rng.uniform(r.start_behind_min_m, r.start_behind_max_m)
    side = rng.uniform(r.start_offset_min_m, r.start_offset_max_m) * rng.choice((-1.0, 1.0))
    dpsi = math.radians(rng.uniform(r.start_heading_min_deg, r.start_heading_max_deg)) * rng.choice((-1.0, 1.0))
    x = first_xy[0] - behind * ux - side * uy
    y = first_xy[1] - behind * uy + side * ux
    return x, y, math.atan2(uy, ux) + dpsi


def _tm(point: GeoPoint) -> str:
    # the same definition as nav.geo.Projection (eq. projection), for a vectorised frame change
    return (f"+proj=tmerc +lat_0={point.lat_deg!r} +lon_0={point.lon_deg!r} +k_0=1 "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")


def _to_frame(xs: np.ndarray, ys: np.ndarray, src: GeoPoint, dst: GeoPoint) -> tuple[np.ndarray, np.ndarray]:
    """ENU of the TM plane centred at ``src`` -> ENU of the one centred at ``dst``."""
    tf = Transformer.from_crs(_tm(src), _tm(dst), always_xy=True)
    x2, y2 = tf.transform(xs, ys)
    return np.asarray(x2, dtype=float), np.asarray(y2, dtype=float)


def _run_config(cfg: Config, localization: str, origin_latlon: tuple[float, float]) -> Config:
    loc = cfg.localization.model_copy(update={"source": localization})
    sim = cfg.sim.model_copy(update={"start_lat_deg": origin_latlon[0], "start_lon_deg": origin_latlon[1]})
    update = {"localization": loc, "sim": sim}
    if not cfg.sim.run.nmpc_wall_deadline:
        nmpc = cfg.control.nmpc.model_copy(update={"deadline_ms": math.inf})
        update["control"] = cfg.control.model_copy(update={"nmpc": nmpc})
    return cfg.model_copy(update=update)


def simulate_run(
    cfg: Config,
    route_latlon: list[tuple[float, float]],
    controller: str,
    localization: str,
    seed: int,
    *,
    start_pose: tuple[float, float, float] | None = None,
    time_limit_s: float | None = None,
    keep_log: bool = True,
) -> RunResult:
    """One run of ``controller`` with ``localization`` ("single" | "dual") over ``route_latlon``
    (entries ``(lat, lon)`` or ``(lat, lon, speed_mps, controller)``, module docstring)."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    if localization not in ("single", "dual"):
        raise SimRunError(f"unknown localization {localization!r}; known: single, dual")
    if len(route_latlon) < 2:
        raise SimRunError("a route needs at least two waypoints")
    route_latlon, speeds, controllers = split_route(route_latlon)
    deadline_ms = cfg.control.nmpc.deadline_ms
    cfg = _run_config(cfg, localization, route_latlon[0])
    seq_world, seq_start, seq_clock = np.random.SeedSequence(seed).spawn(3)
    sim_seed = int(seq_world.generate_state(1, np.uint64)[0] >> 1)
    sb = SimBytes(cfg, seed=sim_seed)
    world = sb.world
    sim_xy = [world.projection.to_enu(lat, lon) for lat, lon in route_latlon]
    if start_pose is None:
        start_pose = start_pose_for(cfg, sim_xy[0], sim_xy[1], np.random.default_rng(seq_start))
    world.set_pose(*start_pose)
    front_end = make_front_end(cfg)
    pipeline = Pipeline(cfg, front_end)
    follower = pipeline.follower
    bridge = Bridge(cfg.safety.bridge)
    common = cfg.control.common
    period_s = common.period_s
    if time_limit_s is None:
        approach = math.hypot(sim_xy[0][0] - start_pose[0], sim_xy[0][1] - start_pose[1])
        mission_m = Route(sim_xy[0], sim_xy).length_m
        v_slowest = min([common.v_ref_mps, *(v for v in speeds or () if v is not None)])
        time_limit_s = (approach + mission_m) / (common.min_speed_ratio * v_slowest) + cfg.sim.run.time_limit_margin_s
    latency_s = (world.rs3 if localization == "single" else world.um982).latency_s
    phase_s = float(np.random.default_rng(seq_clock).uniform(0.0, period_s))

    records: list[dict] = []
    state_t: list[float] = []
    truth_t: list[float] = []
    truth_x: list[float] = []
    truth_y: list[float] = []
    decode_errors = 0
    started = False
    k = 0
    t = phase_s
    feed = front_end.feed
    while t <= time_limit_s:
        for _port, item in sb.decode_until(t):
            if isinstance(item, DecodeErrorRecord):
                decode_errors += 1
            else:
                feed(item)  # front ends ignore message types they do not use
        tp = world.plant
        truth_t.append(tp.t_s)
        truth_x.append(tp.x_m)
        truth_y.append(tp.y_m)
        if not started and front_end.datum.is_set:
            proj = front_end.datum.projection
            follower.start([proj.to_enu(lat, lon) for lat, lon in route_latlon], controller, t_s=t,
                           segment_speeds=speeds, segment_controllers=controllers)
            started = True
        cycle = pipeline.step(t)
        records.append(cycle.record)
        state_t.append(cycle.state.t_s if cycle.state is not None else math.nan)
        cmd = cycle.command
        bridge.submit(cmd.v_mps, cmd.w_radps, t)
        out = bridge.tick(t)
        if out:
            sb.write("feather", out, t)
        if started and follower.phase in END_PHASES:
            break
        k += 1
        t = phase_s + k * period_s
    sim_s = t

    cols = _columns(records, keep_log)
    cols["state_t"] = np.asarray(state_t, dtype=float)
    mission = follower.mission_route
    true_e = np.full(len(records), math.nan)
    tx = ty = np.full(len(records), math.nan)
    if mission is not None and records:
        epoch = cols["state_t"] - latency_s
        sx = np.interp(epoch, truth_t, truth_x)
        sy = np.interp(epoch, truth_t, truth_y)
        tx, ty = _to_frame(sx, sy, world.origin, front_end.datum.datum)
        true_e = _cross_track(mission, cols["segment"], tx, ty)
    cols["true_x"], cols["true_y"], cols["true_e_y"] = tx, ty, true_e

    completed = follower.phase == "finished"
    valid = cols["valid"].astype(bool)
    metrics = run_metrics(cols["e_y"], cols["along"], cols["segment"], valid, cols["t"], completed=completed,
                          evaluation=cfg.evaluation)
    true_mae = noise_mae = None
    class_mae: dict[str, float | None] = {"pid": None, "pp": None, "nmpc": None}
    tracking: dict[str, float | None] = {"mae": None, "p95": None, "max": None}
    if metrics.acquired_index is not None:
        sel = valid & np.isfinite(cols["e_y"]) & np.isfinite(true_e)
        sel[: metrics.acquired_index] = False
        if sel.any():
            true_mae = float(np.mean(np.abs(true_e[sel])))
            noise_mae = float(np.mean(np.abs(cols["e_y"][sel] - true_e[sel])))
        assert mission is not None
        seg_cls = np.array(["none"] + [segment_class(sg.length_m, cfg.control.hybrid) for sg in mission.segments[1:]])
        cls = seg_cls[np.clip(cols["segment"], 0, len(seg_cls) - 1)]
        for name in class_mae:
            m = sel & (cls == name) & (cols["segment"] >= 1)
            if m.any():
                class_mae[name] = float(np.mean(np.abs(cols["e_y"][m])))
        m = sel & (cols["phase"] == "tracking")
        if m.any():
            a = np.abs(cols["e_y"][m])
            tracking = {"mae": float(a.mean()), "p95": float(np.percentile(a, cfg.evaluation.percentile)),
                        "max": float(a.max())}
    ctrl = cols["controller"]
    nmpc_ms = cols["nmpc_ms"][(ctrl == "nmpc") & np.isfinite(cols["nmpc_ms"])]
    deadline = int(np.count_nonzero(cols["nmpc_status"] == "deadline"))
    last = records[-1] if records else {}
    mission_m = 0.0 if mission is None else mission.length_m - mission.segments[0].length_m
    trace = {c: cols[c] for c in TRACE_COLUMNS}
    return RunResult(
        controller=controller, localization=localization, seed=seed, metrics=metrics,
        true_mae=true_mae, noise_floor_mae=noise_mae, completed=completed,
        final_phase=follower.phase, reason=str(last.get("reasons", "")), sim_s=float(sim_s),
        wall_s=time.perf_counter() - wall0, cpu_s=time.process_time() - cpu0, route_m=float(mission_m),
        start_pose=tuple(float(v) for v in start_pose), nmpc_solve_ms=nmpc_ms.astype(float),
        nmpc_deadline_hits=deadline, nmpc_over_deadline=int(np.count_nonzero(nmpc_ms > deadline_ms)),
        decode_errors=decode_errors, class_mae=class_mae, tracking=tracking,
        trace=trace,
        log=cols if keep_log else None,
    )


def split_route(route: list[tuple]) -> tuple[list[tuple[float, float]], list | None, list | None]:
    """Route entries -> (lat, lon) pairs and the per-waypoint speeds / controllers (None when the
    route has none of them)."""
    for i, p in enumerate(route, start=1):
        if len(p) not in (2, 4):
            raise SimRunError(f"route entry {i}: expected (lat, lon) or (lat, lon, speed, controller), got {p!r}")
    latlon = [(float(p[0]), float(p[1])) for p in route]
    speeds = [p[2] if len(p) == 4 else None for p in route]
    controllers = [p[3] if len(p) == 4 else None for p in route]
    return (latlon, None if all(v is None for v in speeds) else speeds,
            None if all(c is None for c in controllers) else controllers)


def _columns(records: list[dict], keep_all: bool) -> dict[str, np.ndarray]:
    """Run-log records -> column arrays (numbers as float, None as NaN; text as object)."""
    names = RECORD_COLUMNS if keep_all else ("t", "segment", "e_y", "along", "valid", "phase", "controller",
                                             "nmpc_ms", "nmpc_status")
    n = len(records)
    out: dict[str, np.ndarray] = {}
    for name in names:
        if name in _NUMERIC:
            arr = np.fromiter((math.nan if r.get(name) is None else r[name] for r in records), float, n)
            out[name] = arr.astype(int) if name in ("segment", "valid", "segments_done") else arr
        else:
            out[name] = np.array([r.get(name) for r in records], dtype=object)
    return out


def _cross_track(route: Route, segment: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Eq. (cte) of (x, y) against ``route.segments[segment]``, vectorised (NaN where unknown)."""
    segs = route.segments
    x0 = np.array([s.x0_m for s in segs])
    y0 = np.array([s.y0_m for s in segs])
    dx = np.array([s.dx_m for s in segs])
    dy = np.array([s.dy_m for s in segs])
    length = np.hypot(dx, dy)
    idx = np.clip(segment, 0, len(segs) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        e = (dx[idx] * (y - y0[idx]) - dy[idx] * (x - x0[idx])) / length[idx]
    return np.where(length[idx] > 0, e, 0.0)


def to_rows(log: dict[str, np.ndarray]) -> list[dict]:
    """Column arrays back to run-log rows (CONTRACT.md Sec. 1 columns plus the truth columns)."""
    names = [c for c in (*RECORD_COLUMNS, *TRUTH_COLUMNS) if c in log]
    n = len(log[names[0]]) if names else 0
    return [{c: log[c][i].item() if hasattr(log[c][i], "item") else log[c][i] for c in names} for i in range(n)]
