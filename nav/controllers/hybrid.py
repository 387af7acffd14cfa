"""The segment-dependent row hybrid, eq. (hybrid): a dispatcher, not a fourth control law.

    pi_hyb(L_i) = NMPC  if L_i <= 3 m,   PP  if 3 m < L_i < 15 m,   PID  if L_i >= 15 m

(classes from ``nav.path.segment_class`` with config ``control.hybrid``). For each call the
active segment's length selects one constituent, which runs with its own law and memory
unmodified; its output is returned as is, with ``constituent`` (the constituent's name) added to
the diagnostics. The inserted connector (segment 0) is classified like any segment. ``reset``
(called by the follower at each segment start) resets all three, so a constituent never carries
memory from an earlier segment of its class.
"""

from __future__ import annotations

from nav.config import Hybrid
from nav.controllers.base import ControlInput, Controller
from nav.path import SegmentClass, segment_class
from nav.types import ControlOutput


class HybridController:
    name = "hybrid"

    def __init__(self, hybrid: Hybrid, *, nmpc: Controller, pp: Controller, pid: Controller):
        self._cfg = hybrid
        self._by_class: dict[SegmentClass, Controller] = {"nmpc": nmpc, "pp": pp, "pid": pid}

    @property
    def constituents(self) -> dict[SegmentClass, Controller]:
        return dict(self._by_class)

    def select(self, length_m: float) -> Controller:
        """The constituent eq. (hybrid) assigns to a segment of this length."""
        return self._by_class[segment_class(length_m, self._cfg)]

    def reset(self) -> None:
        for ctrl in self._by_class.values():
            ctrl.reset()

    def compute(self, inp: ControlInput) -> ControlOutput:
        ctrl = self.select(inp.segment.length_m)
        out = ctrl.compute(inp)
        return ControlOutput(out.v_mps, out.w_radps, {**out.diagnostics, "constituent": ctrl.name})
