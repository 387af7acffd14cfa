"""Pure pursuit, eq. (pp) of the paper (Sec. "Pure Pursuit"), config ``control.pp``.

    L_d   = sat_[L_min, L_max](k_L * v_d)              v_d: the *scheduled* speed
    alpha = wrap(atan2(y_t - y, x_t - x) - psi)       wrapped angle robot heading -> target
    kappa = 2 sin(alpha) / max(L~_d, eps_L)           L~_d: actual distance robot -> target
    v     = v_d,   w = sat_[-w_max, w_max](v * kappa)

Choices where the paper is silent (and departures from the reference code that we do *not*
repeat, reference notes Sec. 7.8):

* The look-ahead uses the scheduled v_d, as the paper writes, not the nominal v_ref (#8): the
  look-ahead shortens with the start and terminal ramps.
* v = v_d with no extra heading factor (#10); the speed schedule lives in ``nav.schedule``.
* Target point: "a point ahead of the path projection" -- L_d ahead of the projection point
  along the directed segment line, with the projection coordinate clamped to s >= 0 (a robot
  behind the start aims at the segment, not behind it). Near and beyond the endpoint the point is
  *not* clamped to the endpoint (#9): it stays on the line's extension, so the robot converges
  onto the line instead of cutting the corner toward p_{i+1}. The segment still ends at the
  endpoint (goal radius or the s >= 1 endpoint plane, ``nav.path.segment_complete``), which the
  follower checks every cycle.
* A degenerate segment (L ~ 0) or a non-finite/invalid state gives a zero command.
* The hard |e_y| > 1.0 m abort is the follower's, shared by all modes, not repeated here.
"""

from __future__ import annotations

import math

from nav.config import CommonControl, PurePursuit
from nav.controllers.base import ControlInput, ControllerError
from nav.geo import wrap
from nav.types import ControlOutput

_DEGENERATE_M = 1e-9  # same guard as nav.path on d.d


def lookahead_m(pp: PurePursuit, v_d_mps: float) -> float:
    """L_d = sat_[L_min, L_max](k_L * v_d) (eq. pp)."""
    return min(max(pp.lookahead_gain_s * v_d_mps, pp.lookahead_min_m), pp.lookahead_max_m)


class PurePursuitController:
    """Eq. (pp) with the look-ahead point on the directed segment line."""

    name = "pp"

    def __init__(self, pp: PurePursuit, common: CommonControl):
        if pp.lookahead_min_m > pp.lookahead_max_m:
            raise ControllerError(
                f"control.pp: lookahead_min_m {pp.lookahead_min_m} > lookahead_max_m {pp.lookahead_max_m}"
            )
        self._pp = pp
        self._omega_max = common.omega_max_radps

    def reset(self) -> None:
        """Memoryless; nothing to forget."""

    def compute(self, inp: ControlInput) -> ControlOutput:
        st, seg = inp.state, inp.segment
        length = seg.length_m
        v_d = inp.v_d_mps
        finite = all(math.isfinite(a) for a in (st.x_m, st.y_m, st.psi_rad, v_d, inp.errors.s, length))
        if not (finite and st.valid):
            return ControlOutput(0.0, 0.0, {"reason": "invalid_state"})
        if length <= _DEGENERATE_M:
            return ControlOutput(0.0, 0.0, {"reason": "degenerate_segment"})
        v = max(v_d, 0.0)  # never reverse
        l_d = lookahead_m(self._pp, v)
        # Arc length of the target point along the directed line; s clamped only from below.
        along_m = max(inp.errors.s, 0.0) * length + l_d
        ux, uy = seg.dx_m / length, seg.dy_m / length
        tx = seg.x0_m + along_m * ux
        ty = seg.y0_m + along_m * uy
        rx, ry = tx - st.x_m, ty - st.y_m
        alpha = wrap(math.atan2(ry, rx) - st.psi_rad)
        l_actual = math.hypot(rx, ry)
        kappa = 2.0 * math.sin(alpha) / max(l_actual, self._pp.epsilon_l_m)
        w = min(max(v * kappa, -self._omega_max), self._omega_max)
        return ControlOutput(
            v,
            w,
            {
                "alpha": alpha,
                "kappa": kappa,
                "lookahead_m": l_d,
                "lookahead_actual_m": l_actual,
                "target_x": tx,
                "target_y": ty,
            },
        )
