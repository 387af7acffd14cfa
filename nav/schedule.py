"""The shared speed schedule (paper Sec. "Common Model, Scheduling, and Bounds").

v_d = v_ref * max(r_min, f_start * f_goal): the initial ramp grows from ``start_ramp_initial_ratio``
to 1 over the first ``start_ramp_m`` of the segment, the terminal ramp falls linearly over the
final ``terminal_ramp_m`` (eq. pp: "v_d is reduced over the final 3 m"), and the minimum slowdown
ratio 0.2 is one floor on the scheduled speed as a whole, not a floor per factor.

``v_ref_mps`` replaces the configured v_ref for one segment (a mission file's per-waypoint
``speed``, see ``nav.follower``); the ramps and the floor are the same fractions of it.
"""

from __future__ import annotations

from nav.config import CommonControl
from nav.path import Segment, SegmentErrors


def scheduled_speed(common: CommonControl, seg: Segment, err: SegmentErrors, v_ref_mps: float | None = None) -> float:
    """Scheduled forward-speed reference v_d in m/s (``v_ref_mps``: this segment's v_ref, default
    ``common.v_ref_mps``)."""
    from_start_m = err.progress * seg.length_m
    f_start = 1.0
    if common.start_ramp_m > 0.0 and from_start_m < common.start_ramp_m:
        r0 = common.start_ramp_initial_ratio
        f_start = r0 + (1.0 - r0) * from_start_m / common.start_ramp_m
    f_goal = 1.0
    if common.terminal_ramp_m > 0.0 and err.dist_to_goal_m < common.terminal_ramp_m:
        f_goal = err.dist_to_goal_m / common.terminal_ramp_m
    v_ref = common.v_ref_mps if v_ref_mps is None else v_ref_mps
    return v_ref * max(common.min_speed_ratio, f_start * f_goal)
