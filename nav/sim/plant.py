"""The simulated farm-ng Amiga (SIM.md "Plant"): a skid-steer chassis commanded by (v, omega).

Kinematics: the unicycle of the paper's eq. (unicycle), integrated on a fixed grid of
``sim.plant.rate_hz`` (>= 100 Hz) steps, t_k = k * dt, so a run does not depend on how a caller
slices time. On top of the paper's model, the effects it neglects (SIM.md):

* command latency (serial + CAN, 40 ms): a command received at t is applied from the first grid
  step at or after t + latency;
* actuation: first-order lags tau_v = 0.20 s, tau_w = 0.12 s on the wheel speed and yaw rate
  (exact discretisation 1 - exp(-dt/tau)), each change limited by the acceleration limits
  1.0 m/s^2 and 2.0 rad/s^2;
* skid-steer: yaw-rate slip, realised omega = (1 - 0.08) * omega_wheels; a lateral drift
  v_lat = -0.02 s * v * omega (outward of the turn, as a skidding chassis slides); a terrain
  heading disturbance added to the yaw rate, Gauss-Markov with sigma = 0.2 deg/s, tau = 5 s;
* the chassis' own clamps (``chassis_v_max_mps``, ``chassis_w_max_radps``);
* the dashboard state machine: MANUAL_READY until the operator enables auto (sim: ``auto_enabled``)
  and commands arrive, then AUTO_ACTIVE while they keep arriving; AUTO_READY (zero command) when
  none came for ``rpdo_timeout_s``, back to AUTO_ACTIVE with the next one.

``command`` is the chassis (CAN RPDO1) input: the Feather firmware's clamps and 0.75 s watchdog sit
in front of it in ``app.simbytes`` (the real firmware core runs there).

Speed: one step is a handful of float operations on locals (no numpy per step; normal deviates
come from a pre-drawn buffer of the seeded ``numpy.random.Generator``).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from nav.config import SimPlant

TWO_PI = 2.0 * math.pi
_EPS_S = 1e-9
_NORMAL_BUFFER = 4096

MANUAL_READY = "MANUAL_READY"
AUTO_READY = "AUTO_READY"
AUTO_ACTIVE = "AUTO_ACTIVE"
STATE_CODES = {"BOOT": 0, MANUAL_READY: 1, "MANUAL_ACTIVE": 2, "CC_ACTIVE": 3, AUTO_READY: 4, AUTO_ACTIVE: 5, "ESTOPPED": 6}


def _wrap(a: float) -> float:
    a = (a + math.pi) % TWO_PI - math.pi
    return -math.pi if a >= math.pi else a


class Plant:
    """Chassis state on the fixed grid; attributes are read directly by the world and the sensors.

    ``x_m, y_m, psi_rad``: pose of the chassis reference point (ENU of the sim world).
    ``v_mps, w_radps``: wheel speed and wheel yaw rate (what the chassis measures and reports).
    ``yaw_rate_radps``: realised yaw rate (slip and disturbance included; what a gyro sees).
    ``a_mps2``: forward acceleration of the last step. ``prev_*``: pose one step earlier.
    """

    __slots__ = (
        "cfg", "dt_s", "k", "t_s", "x_m", "y_m", "psi_rad", "v_mps", "w_radps", "yaw_rate_radps",
        "a_mps2", "d_radps", "prev_x_m", "prev_y_m", "prev_psi_rad", "state", "_queue", "_cmd_v",
        "_cmd_w", "_cmd_t", "_rng", "_nbuf", "_ni", "_kv", "_kw", "_dv_max", "_dw_max", "_slip",
        "_drift", "_gm_a", "_gm_b", "_latency", "_timeout", "_vmax", "_wmax", "_auto",
    )

    def __init__(self, cfg: SimPlant, rng: np.random.Generator, x_m: float = 0.0, y_m: float = 0.0, psi_rad: float = 0.0):
        self.cfg = cfg
        h = 1.0 / cfg.rate_hz
        self.dt_s = h
        self.k = 0
        self.t_s = 0.0
        self._kv = 1.0 - math.exp(-h / cfg.tau_v_s)
        self._kw = 1.0 - math.exp(-h / cfg.tau_w_s)
        self._dv_max = cfg.accel_max_mps2 * h
        self._dw_max = cfg.alpha_max_radps2 * h
        self._slip = 1.0 - cfg.yaw_slip
        self._drift = cfg.lateral_drift_s
        sd = math.radians(cfg.heading_disturbance_sd_degps)
        self._gm_a = math.exp(-h / cfg.heading_disturbance_tau_s)
        self._gm_b = sd * math.sqrt(1.0 - self._gm_a**2)
        self._latency = cfg.latency_s
        self._timeout = cfg.rpdo_timeout_s
        self._vmax = cfg.chassis_v_max_mps
        self._wmax = cfg.chassis_w_max_radps
        self._auto = cfg.auto_enabled
        self._rng = rng
        self._nbuf = rng.standard_normal(_NORMAL_BUFFER).tolist()
        self._ni = 0
        self.d_radps = sd * self._normal()  # the disturbance starts in its stationary distribution
        self.state = MANUAL_READY
        self._queue: deque[tuple[float, float, float]] = deque()
        self._cmd_v = self._cmd_w = 0.0
        self._cmd_t = -math.inf
        self.set_pose(x_m, y_m, psi_rad)

    def _normal(self) -> float:
        i = self._ni
        if i == _NORMAL_BUFFER:
            self._nbuf = self._rng.standard_normal(_NORMAL_BUFFER).tolist()
            i = 0
        self._ni = i + 1
        return self._nbuf[i]

    # ------------------------------------------------------------------ inputs

    def command(self, v_mps: float, w_radps: float, t_s: float) -> None:
        """A chassis command received at ``t_s`` (non-finite values are ignored: zero is safer)."""
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            return
        v = max(-self._vmax, min(self._vmax, v_mps))
        w = max(-self._wmax, min(self._wmax, w_radps))
        self._queue.append((t_s + self._latency, v, w))

    def set_pose(self, x_m: float, y_m: float, psi_rad: float) -> None:
        """Put the robot at rest at a pose (pending commands dropped)."""
        self.x_m, self.y_m, self.psi_rad = float(x_m), float(y_m), _wrap(float(psi_rad))
        self.prev_x_m, self.prev_y_m, self.prev_psi_rad = self.x_m, self.y_m, self.psi_rad
        self.v_mps = self.w_radps = self.yaw_rate_radps = self.a_mps2 = 0.0
        self._queue.clear()
        self._cmd_v = self._cmd_w = 0.0
        self._cmd_t = -math.inf

    # ------------------------------------------------------------------ integration

    def steps_until(self, t_s: float) -> int:
        """Number of grid steps from now up to the last grid time <= t_s."""
        return max(0, int(math.floor(t_s / self.dt_s + _EPS_S)) - self.k)

    def run(self, n: int) -> None:
        """Integrate ``n`` grid steps."""
        if n <= 0:
            return
        h = self.dt_s
        k = self.k
        x, y, psi = self.x_m, self.y_m, self.psi_rad
        v, w, d = self.v_mps, self.w_radps, self.d_radps
        kv, kw, dvm, dwm = self._kv, self._kw, self._dv_max, self._dw_max
        slip, drift, gma, gmb = self._slip, self._drift, self._gm_a, self._gm_b
        q = self._queue
        buf, ni = self._nbuf, self._ni
        state = self.state
        cmd_v, cmd_w, cmd_t = self._cmd_v, self._cmd_w, self._cmd_t
        timeout, auto = self._timeout, self._auto
        px = py = ppsi = 0.0
        wr = dv = 0.0
        for _ in range(n):
            t = k * h
            if q and q[0][0] <= t + _EPS_S:
                while q and q[0][0] <= t + _EPS_S:
                    cmd_t, cmd_v, cmd_w = q.popleft()
                if auto:
                    state = AUTO_ACTIVE
            if state == AUTO_ACTIVE and t - cmd_t > timeout:
                state = AUTO_READY
            if state == AUTO_ACTIVE:
                dv = (cmd_v - v) * kv
                dw = (cmd_w - w) * kw
            else:
                dv = -v * kv
                dw = -w * kw
            if dv > dvm:
                dv = dvm
            elif dv < -dvm:
                dv = -dvm
            if dw > dwm:
                dw = dwm
            elif dw < -dwm:
                dw = -dwm
            v += dv
            w += dw
            wr = slip * w + d
            vlat = -drift * v * wr
            px, py, ppsi = x, y, psi
            pm = psi + 0.5 * wr * h
            c = math.cos(pm)
            s = math.sin(pm)
            x += (v * c - vlat * s) * h
            y += (v * s + vlat * c) * h
            psi += wr * h
            if psi >= math.pi or psi < -math.pi:
                psi = _wrap(psi)
            if ni == _NORMAL_BUFFER:
                buf = self._nbuf = self._rng.standard_normal(_NORMAL_BUFFER).tolist()
                ni = 0
            d = gma * d + gmb * buf[ni]
            ni += 1
            k += 1
        self.k = k
        self.t_s = k * h
        self.x_m, self.y_m, self.psi_rad = x, y, psi
        self.prev_x_m, self.prev_y_m, self.prev_psi_rad = px, py, ppsi
        self.v_mps, self.w_radps, self.d_radps = v, w, d
        self.yaw_rate_radps = wr
        self.a_mps2 = dv / h
        self._ni = ni
        self.state = state
        self._cmd_v, self._cmd_w, self._cmd_t = cmd_v, cmd_w, cmd_t

    def pose_at(self, t_s: float) -> tuple[float, float, float]:
        """Pose at a time within the last step (linear interpolation; exact at grid times)."""
        t1 = self.t_s
        if t_s >= t1 - _EPS_S or self.k == 0:
            return self.x_m, self.y_m, self.psi_rad
        f = 1.0 - (t1 - t_s) / self.dt_s
        if f < 0.0:
            f = 0.0
        dpsi = _wrap(self.psi_rad - self.prev_psi_rad)
        return (
            self.prev_x_m + f * (self.x_m - self.prev_x_m),
            self.prev_y_m + f * (self.y_m - self.prev_y_m),
            _wrap(self.prev_psi_rad + f * dpsi),
        )

    @property
    def state_code(self) -> int:
        return STATE_CODES[self.state]
