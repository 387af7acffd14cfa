"""The in-place alignment turn before forward motion on a new segment.

Paper Sec. "Waypoint and Path Geometry": "before forward motion on a new segment, an in-place
proportional turn reduces |e_psi| below 0.10 rad". The paper gives neither the gain nor any rate
limit; the details follow the reference notes Sec. 7.1 (config ``control.alignment``):

    v = 0,   w = sign(e_psi) * clip(max(gain * |e_psi|, w_floor), 0, w_cap)

with ``e_psi = wrap(psi_i - psi)`` (eq. heading-error: the segment direction, not the bearing to
the endpoint), ``w_cap = min(max_rate, omega_max)`` so the turn never exceeds the common angular
limit, and the floor ``w_floor = min(min_rate, w_cap)`` so a small residual error still finishes
against skid-steer friction instead of stalling.

The follower decides when the turn ends (|e_psi| < ``alignment_threshold_rad``); this law also
returns w = 0 inside that threshold, so calling it once too often can never make the robot hunt
around the segment direction.
"""

from __future__ import annotations

import math

from nav.config import AlignmentTurn, CommonControl
from nav.controllers.base import ControlInput
from nav.types import ControlOutput


class AlignmentController:
    """Proportional in-place turn toward the segment heading psi_i (v = 0 always)."""

    name = "alignment_turn"

    def __init__(self, alignment: AlignmentTurn, common: CommonControl):
        self._gain = alignment.gain
        self._cap_radps = min(alignment.max_rate_radps, common.omega_max_radps)
        self._floor_radps = min(alignment.min_rate_radps, self._cap_radps)
        self._threshold_rad = common.alignment_threshold_rad

    def reset(self) -> None:
        """Memoryless; nothing to forget."""

    def compute(self, inp: ControlInput) -> ControlOutput:
        e_psi = inp.errors.e_psi_rad
        if not math.isfinite(e_psi) or not inp.state.valid:
            # Any doubt about the state ends in a zero command.
            return ControlOutput(0.0, 0.0, {"e_psi": e_psi, "aligned": False, "reason": "invalid_state"})
        aligned = abs(e_psi) < self._threshold_rad
        if aligned:
            w = 0.0
        else:
            rate = min(max(self._gain * abs(e_psi), self._floor_radps), self._cap_radps)
            w = math.copysign(rate, e_psi)
        return ControlOutput(0.0, w, {"e_psi": e_psi, "aligned": aligned})
