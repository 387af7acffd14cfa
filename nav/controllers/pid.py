"""Cross-track PID with virtual-point mapping: eqs. (pid) and (pid-map), config ``control.pid``.

Eq. (pid), with Delta t_c the PID update interval (``ControlInput.dt_s``):

    I_k     = I_{k-1} + e_{y,k} dt
    de_k    = (e_{y,k} - e_{y,k-1}) / dt        (0 on the first call after reset)
    v_perp  = sat_[-v_perp_max, v_perp_max](-K_p e_{y,k} - K_i I_k - K_d de_k)

Path frame -> ENU, with v_par the desired tangential velocity = the scheduled speed v_d:

    [v_x, v_y] = R(psi_i) [v_par, v_perp]

Eq. (pid-map), the virtual point eps ahead of the chassis plus the heading term (the heading gain
does *not* multiply the inverse-kinematic term):

    v = v_x cos psi + v_y sin psi
    w = sat_[-w_max, w_max]((-v_x sin psi + v_y cos psi) / eps + K_psi e_psi)

Anti-windup (the paper is silent; SIM.md shows a plain running integral with K_i = 0.05 winds
up during the approach to the line). Policy, with the paper's K_i = 0.05 kept:

1. Conditional integration: the term e_{y,k} dt is added only while |e_y| <= ``integral_band_m``
   (the approach, where e_y is large, never charges the integral), and only if the output
   computed with the *previous* integral, -K_p e - K_i I_{k-1} - K_d de, is not already
   saturated (|u| >= v_perp_max) in the direction the increment -K_i e dt would push it.
   Otherwise I_k = I_{k-1} (frozen, not reset).
2. Clamp: |K_i I_k| <= v_perp_max, so the integral alone can at most use the full lateral
   authority and unwinds within bounded time.
3. Reset to zero at every segment start (``reset``, called by the follower).
With the band and no saturation this is eq. (pid) exactly. A plain running integral gave 27-80 mm
post-acquisition MAE on a 40 m line with the SIM.md lags, slip, latency and noise (0.3-0.9 m
initial offset, 16 seeds). The default band, 0.25 m, keeps the approach and the 0.3 m corner
offsets out of the integral while letting it remove the steady offset that an IMU yaw bias gives
the virtual-point law (about 2.6 cm per degree): ``rownav sim-eval`` on the vineyard route, 6 runs,
PID-class rows MAE single/dual 18.2/12.0 mm with a 0.02 m band, 12.1/10.0 mm with 0.25 m.

Other choices:
* v_par = v_d, the shared schedule (not the reference code's regulated sqrt(v_ref^2 - v_perp^2)
  with its own ramps and heading factor, reference notes Sec. 7.8 #7).
* Never reverse: v is clamped to >= 0 (the paper's v goes negative when |psi_i - psi| > 90 deg;
  the unicycle must then turn, which the angular term already commands). v is otherwise not
  capped; |v| <= hypot(v_d, v_perp_max).
* A non-positive or non-finite dt neither integrates nor differentiates (de = 0).
* A degenerate segment (L ~ 0) or a non-finite/invalid state gives a zero command.
* The hard |e_y| > 1.0 m abort is the follower's, shared by all modes.
"""

from __future__ import annotations

import math

from nav.config import PID, CommonControl
from nav.controllers.base import ControlInput
from nav.types import ControlOutput

_DEGENERATE_M = 1e-9  # same guard as nav.path on d.d


def _sat(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)


class PIDController:
    """Eqs. (pid) + (pid-map) with conditional integration and an integral clamp."""

    name = "pid"

    def __init__(self, pid: PID, common: CommonControl):
        self._cfg = pid
        self._omega_max = common.omega_max_radps
        # |K_i I| <= v_perp_max; with K_i = 0 the integral has no effect and is held at zero.
        self._integral_limit = pid.v_perp_max_mps / abs(pid.ki) if pid.ki != 0.0 else 0.0
        self.reset()

    def reset(self) -> None:
        self._integral = 0.0
        self._e_prev: float | None = None

    @property
    def integral(self) -> float:
        """I_k, the running integral of e_y in m*s."""
        return self._integral

    def compute(self, inp: ControlInput) -> ControlOutput:
        cfg = self._cfg
        st, seg, err = inp.state, inp.segment, inp.errors
        e_y, e_psi, v_d, dt = err.e_y_m, err.e_psi_rad, inp.v_d_mps, inp.dt_s
        finite = all(math.isfinite(a) for a in (st.x_m, st.y_m, st.psi_rad, e_y, e_psi, v_d))
        if not (finite and st.valid):
            return ControlOutput(0.0, 0.0, {"reason": "invalid_state"})
        if seg.length_m <= _DEGENERATE_M:
            return ControlOutput(0.0, 0.0, {"reason": "degenerate_segment"})

        dt_ok = math.isfinite(dt) and dt > 0.0
        e_dot = (e_y - self._e_prev) / dt if (dt_ok and self._e_prev is not None) else 0.0
        self._e_prev = e_y

        # Anti-windup step 1: decide on the previous integral's output.
        u_prev = -cfg.kp * e_y - cfg.ki * self._integral - cfg.kd * e_dot
        push = -cfg.ki * e_y * dt if dt_ok else 0.0
        saturated_same_way = abs(u_prev) >= cfg.v_perp_max_mps and push * u_prev > 0.0
        integrating = dt_ok and abs(e_y) <= cfg.integral_band_m and not saturated_same_way
        if integrating:
            # Step 2: clamp |K_i I| <= v_perp_max.
            self._integral = _sat(self._integral + e_y * dt, self._integral_limit)

        v_perp = _sat(-cfg.kp * e_y - cfg.ki * self._integral - cfg.kd * e_dot, cfg.v_perp_max_mps)
        v_par = v_d

        c_i, s_i = math.cos(seg.heading_rad), math.sin(seg.heading_rad)
        vx = c_i * v_par - s_i * v_perp
        vy = s_i * v_par + c_i * v_perp
        c, s = math.cos(st.psi_rad), math.sin(st.psi_rad)
        v_raw = vx * c + vy * s
        w_raw = (-vx * s + vy * c) / cfg.epsilon_m + cfg.k_psi * e_psi
        v = max(v_raw, 0.0)  # never command reverse
        w = _sat(w_raw, self._omega_max)
        return ControlOutput(
            v,
            w,
            {
                "v_perp": v_perp,
                "v_par": v_par,
                "integral": self._integral,
                "e_dot": e_dot,
                "integrating": integrating,
                "v_raw": v_raw,
                "w_raw": w_raw,
            },
        )
