"""The simulated world: plant + sensors + faults on a virtual clock (SIM.md).

``SimWorld(cfg, seed)`` owns the chassis (``nav.sim.plant``), the sensor models
(``nav.sim.sensors``) and the fault switches (``nav.sim.faults``). Time only moves when the caller
says so: ``advance(dt_s)`` / ``advance_until(t_s)`` integrate the plant on its fixed grid, sample
every sensor at its epochs (GNSS every ``receivers.gnss_period_s``, the IMU at
``receivers.imu_rate_hz``, epochs at multiples of the period from t = 0) and return the messages
whose emission time (epoch + latency) has come, in time order, each with its port:

* ``"gnss"``   - Reach RS3 GGA;
* ``"imu"``    - HWT905 ImuAccel, ImuGyro, ImuAngle;
* ``"um982"``  - UM982 GGA (ANT1) and UniHeading of the same epoch, leaving together;
* ``"feather"`` - the chassis report (dashboard TPDO1: state, measured v and omega) as a
  ``FeatherFeedback``, at ``safety.bridge.can_rate_hz``; ``app.simbytes`` passes it through the
  Feather firmware, which turns it into the feedback line.

Messages carry the emission time as ``t_s`` (the host would stamp that arrival time).
``command(v, w, t_s)`` is the chassis input (CAN level); the Feather's serial line, clamps and
watchdog are in ``app.simbytes``. ``truth()`` is the pose at the plant's current grid time.

Coordinates: the sim world's ENU frame is the TM projection centred at ``sim.start_lat_deg /
start_lon_deg`` (height ``start_h_m``); the robot starts at its origin facing ``start_yaw_rad``.
The front ends' datum (first accepted fix) lies within millimetres of it.

Randomness: one ``numpy.random.SeedSequence(seed)`` spawns a generator per device, so a run is a
function of (config, seed, commands, faults), and which ports are simulated does not change the
noise of the others.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from nav.config import Config
from nav.geo import GeoPoint, Projection
from nav.messages import FeatherFeedback
from nav.sim.faults import Faults
from nav.sim.plant import Plant
from nav.sim.sensors import Hwt905Sensor, Rs3Sensor, Um982Sensor

PORTS = ("gnss", "imu", "um982", "feather")
PORTS_FOR_SOURCE = {"single": ("gnss", "imu", "feather"), "dual": ("um982", "feather")}
_EPS_S = 1e-9


@dataclass(frozen=True, slots=True)
class Emission:
    """One message leaving a simulated device at ``t_s`` on ``port``."""

    t_s: float
    port: str
    msg: object


@dataclass(frozen=True, slots=True)
class TruePose:
    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    v_mps: float
    w_radps: float  # realised yaw rate
    chassis_state: str


class _Schedule:
    """Epochs n * period of one device."""

    __slots__ = ("period_s", "n", "next_s", "sample")

    def __init__(self, period_s: float, sample):
        self.period_s = period_s
        self.n = 0
        self.next_s = 0.0
        self.sample = sample

    def bump(self) -> None:
        self.n += 1
        self.next_s = self.n * self.period_s


class SimWorld:
    def __init__(self, cfg: Config, seed: int | None = None, ports: Iterable[str] | None = None, faults: Faults | None = None):
        self.cfg = cfg
        self.seed = cfg.sim.seed if seed is None else int(seed)
        self.ports = tuple(PORTS_FOR_SOURCE[cfg.localization.source] if ports is None else ports)
        unknown = [p for p in self.ports if p not in PORTS]
        if unknown:
            raise ValueError(f"unknown sim port(s) {unknown}; known: {', '.join(PORTS)}")
        self.faults = faults if faults is not None else Faults()
        self.origin = GeoPoint(cfg.sim.start_lat_deg, cfg.sim.start_lon_deg, cfg.sim.start_h_m)
        self.projection = Projection(self.origin)
        rng_plant, rng_rs3, rng_imu, rng_um982 = (np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(4))
        self.plant = Plant(cfg.sim.plant, rng_plant, 0.0, 0.0, cfg.sim.start_yaw_rad)
        self.rs3 = Rs3Sensor(cfg, self.projection, rng_rs3)
        self.imu = Hwt905Sensor(cfg, rng_imu)
        self.um982 = Um982Sensor(cfg, self.projection, rng_um982)
        self._t_s = 0.0
        self._pending: list[tuple[float, int, Emission]] = []
        self._seq = 0
        self._schedules: list[_Schedule] = []
        if "gnss" in self.ports:
            self._schedules.append(_Schedule(self.rs3.period_s, self._sample_rs3))
        if "imu" in self.ports:
            self._schedules.append(_Schedule(self.imu.period_s, self._sample_imu))
        if "um982" in self.ports:
            self._schedules.append(_Schedule(self.um982.period_s, self._sample_um982))
        if "feather" in self.ports:
            self._schedules.append(_Schedule(1.0 / cfg.safety.bridge.can_rate_hz, self._sample_chassis))

    # ------------------------------------------------------------------ clock

    @property
    def t_s(self) -> float:
        return self._t_s

    def advance(self, dt_s: float) -> list[Emission]:
        return self.advance_until(self._t_s + dt_s)

    def advance_until(self, t_s: float) -> list[Emission]:
        """Run the world to ``t_s``; the emissions with emission time <= t_s, in time order."""
        if not math.isfinite(t_s):
            raise ValueError(f"advance_until: time must be finite, got {t_s}")
        plant = self.plant
        self._sample_due()
        while True:
            n_target = plant.steps_until(t_s)
            if n_target <= 0:
                break
            # Run the plant in one tight loop up to the next epoch (or the target time).
            next_epoch = min((s.next_s for s in self._schedules), default=math.inf)
            n_epoch = max(1, int(math.ceil(next_epoch / plant.dt_s - _EPS_S)) - plant.k)
            plant.run(min(n_target, n_epoch))
            self._sample_due()
        if t_s > self._t_s:
            self._t_s = t_s
        out = []
        pending = self._pending
        while pending and pending[0][0] <= t_s + _EPS_S:
            out.append(heapq.heappop(pending)[2])
        return out

    def _sample_due(self) -> None:
        t_plant = self.plant.t_s
        for sched in self._schedules:
            while sched.next_s <= t_plant + _EPS_S:
                sched.sample(sched.next_s)
                sched.bump()

    def _emit(self, msgs: list, port: str) -> None:
        for msg in msgs:
            self._seq += 1
            heapq.heappush(self._pending, (msg.t_s, self._seq, Emission(msg.t_s, port, msg)))

    # ------------------------------------------------------------------ sensors

    def _sample_rs3(self, t_epoch: float) -> None:
        x, y, _ = self.plant.pose_at(t_epoch)
        self._emit(self.rs3.sample(t_epoch, x, y, 0.0, self.faults.active(t_epoch)), "gnss")

    def _sample_um982(self, t_epoch: float) -> None:
        x, y, psi = self.plant.pose_at(t_epoch)
        self._emit(self.um982.sample(t_epoch, x, y, 0.0, psi, self.faults.active(t_epoch)), "um982")

    def _sample_imu(self, t_epoch: float) -> None:
        p = self.plant
        _, _, psi = p.pose_at(t_epoch)
        self._emit(self.imu.sample(t_epoch, psi, p.v_mps, p.yaw_rate_radps, p.a_mps2, self.faults.active(t_epoch)), "imu")

    def _sample_chassis(self, t_epoch: float) -> None:
        p = self.plant
        self._emit([FeatherFeedback(t_epoch, p.state, p.v_mps, p.w_radps)], "feather")

    # ------------------------------------------------------------------ inputs and truth

    def command(self, v_mps: float, w_radps: float, t_s: float | None = None) -> None:
        """Chassis command (CAN level) received at ``t_s`` (default: the world's time)."""
        self.plant.command(v_mps, w_radps, self._t_s if t_s is None else t_s)

    def truth(self) -> TruePose:
        p = self.plant
        return TruePose(p.t_s, p.x_m, p.y_m, p.psi_rad, p.v_mps, p.yaw_rate_radps, p.state)

    def truth_geo(self) -> tuple[float, float]:
        """True (lat, lon) of the chassis reference point."""
        return self.projection.to_geo(self.plant.x_m, self.plant.y_m)

    def set_pose(self, x_m: float, y_m: float, psi_rad: float) -> None:
        """Put the robot at rest at an ENU pose of the sim world (e.g. POST /api/sim/pose, restore)."""
        for name, value in (("x", x_m), ("y", y_m), ("psi", psi_rad)):
            if not math.isfinite(value):
                raise ValueError(f"set_pose: {name} must be finite, got {value!r}")
        self.plant.set_pose(x_m, y_m, psi_rad)

    def set_pose_geo(self, lat_deg: float, lon_deg: float, psi_rad: float) -> None:
        x_m, y_m = self.projection.to_enu(lat_deg, lon_deg)
        self.set_pose(x_m, y_m, psi_rad)
