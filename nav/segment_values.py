"""Per-segment speed and controller from a mission file's optional columns (see ``nav.follower``).

A waypoint's ``speed`` (m/s) and ``controller`` apply to the segment that ends at it; they are
held as one entry per waypoint w1..wn, entry j governing mission segment j (segment 0 the
connector to w1). ``None`` is an empty cell: the configured v_ref, the run's controller.

:class:`SegmentValues` is the run's set: the checked lists, one controller instance per name
(the run's own instance included, so a segment naming the run's controller continues with it),
and the capped v_ref of a segment. Errors are ``ValueError`` naming the waypoint (w_i, 1-based);
the follower reports them as ``FollowerError``.
"""

from __future__ import annotations

import math
from typing import Sequence

from nav.config import Control
from nav.controllers.base import Controller
from nav.controllers.hybrid import HybridController
from nav.controllers.registry import CONTROLLER_NAMES, make_controller


def check_speeds(speeds: Sequence[float | None] | None, n: int) -> tuple[float | None, ...]:
    """One entry per waypoint: None, or a positive finite speed in m/s."""
    if speeds is None:
        return (None,) * n
    if len(speeds) != n:
        raise ValueError(f"segment_speeds has {len(speeds)} entries for {n} waypoints")
    out: list[float | None] = []
    for i, v in enumerate(speeds, start=1):
        if v is None:
            out.append(None)
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"waypoint {i}: speed must be a positive finite number (m/s), got {v!r}")
        else:
            out.append(float(v))
    return tuple(out)


def check_controllers(names: Sequence[str | None] | None, n: int) -> tuple[str | None, ...]:
    """One entry per waypoint: None (or blank), or one of ``CONTROLLER_NAMES`` (case-insensitive)."""
    if names is None:
        return (None,) * n
    if len(names) != n:
        raise ValueError(f"segment_controllers has {len(names)} entries for {n} waypoints")
    out: list[str | None] = []
    for i, name in enumerate(names, start=1):
        if name is None or (isinstance(name, str) and not name.strip()):
            out.append(None)
        elif isinstance(name, str) and name.strip().lower() in CONTROLLER_NAMES:
            out.append(name.strip().lower())
        else:
            raise ValueError(f"waypoint {i}: unknown controller {name!r}; known: {', '.join(CONTROLLER_NAMES)}")
    return tuple(out)


def law_v_max(law: Controller, length_m: float) -> float:
    """The upper bound the active law puts on v on a segment of ``length_m``: NMPC's input bound
    of eq. nmpc-cost (``nav.controllers.nmpc.bounds``: v <= v_ref as configured), also when the
    hybrid's dispatch (eq. hybrid) picks NMPC for this length; none (inf) for PP and PID.

    A v_d above it would only pull the NMPC cost term r_v (v - v_d)^2 towards a speed the solver
    may not plan, and the logged v_d would not be the reference actually tracked."""
    if isinstance(law, HybridController):
        law = law.select(length_m)
    if getattr(law, "name", "") == "nmpc" and hasattr(law, "nmpc") and hasattr(law, "common"):
        from nav.controllers.nmpc import bounds  # already imported: an NMPC instance exists

        return bounds(law.nmpc, law.common)[1][0]
    return math.inf


def segment_v_ref(speed_mps: float | None, law: Controller, length_m: float, v_max_mps: float) -> float | None:
    """The v_ref the shared schedule uses on a segment: its waypoint's speed, capped at the bridge
    clamp ``v_max_mps`` and at the law's own bound (:func:`law_v_max`); None for an empty cell
    (the schedule then uses the configured v_ref, unchanged)."""
    if speed_mps is None:
        return None
    return min(speed_mps, v_max_mps, law_v_max(law, length_m))


class SegmentValues:
    """The per-segment speeds and controllers of one run (entry j: mission segment j)."""

    def __init__(self, control: Control, controller: Controller, n_waypoints: int,
                 speeds: Sequence[float | None] | None = None, controllers: Sequence[str | None] | None = None,
                 v_max_mps: float = math.inf):
        self.speeds = check_speeds(speeds, n_waypoints)
        self.controllers = check_controllers(controllers, n_waypoints)
        self.run_controller = controller
        self.v_max_mps = float(v_max_mps)
        self._laws: dict[str, Controller] = {controller.name: controller}
        for name in self.controllers:
            if name is not None and name not in self._laws:
                self._laws[name] = make_controller(name, control)  # ControllerError is a ValueError

    def law(self, j: int) -> Controller:
        """Segment j's controller: its waypoint's ``controller``, else the run's."""
        name = self.controllers[j] if 0 <= j < len(self.controllers) else None
        return self.run_controller if name is None else self._laws[name]

    def v_ref(self, j: int, law: Controller, length_m: float) -> float | None:
        """Segment j's v_ref for the schedule (:func:`segment_v_ref`); None = the configured one."""
        speed = self.speeds[j] if 0 <= j < len(self.speeds) else None
        return segment_v_ref(speed, law, length_m, self.v_max_mps)

    def reset(self) -> None:
        """Every instance of the run forgets its memory (the follower calls it at segment starts)."""
        for law in self._laws.values():
            law.reset()
