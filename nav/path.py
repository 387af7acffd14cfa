"""Waypoint and path geometry (paper Sec. "Waypoint and Path Geometry").

A :class:`Route` is the list of ENU waypoints with the robot's position inserted as waypoint
zero; segment ``i`` runs from point ``i`` to point ``i + 1`` (segment 0 is the inserted connector,
segments 1..n-1 are the mission's target segments, CONTRACT.md Sec. 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence

from nav.config import Hybrid
from nav.geo import wrap

SegmentClass = Literal["nmpc", "pp", "pid"]
_DEGENERATE_M2 = 1e-18


def segment_class(length_m: float, hybrid: Hybrid) -> SegmentClass:
    """Eq. (hybrid): L <= 3 m -> NMPC class, 3 < L < 15 m -> PP class, L >= 15 m -> PID class."""
    if length_m <= hybrid.nmpc_max_m:
        return "nmpc"
    if length_m >= hybrid.pid_min_m:
        return "pid"
    return "pp"


@dataclass(frozen=True, slots=True)
class Segment:
    """A directed segment p_i -> p_{i+1} with d_i, L_i and psi_i precomputed."""

    x0_m: float
    y0_m: float
    x1_m: float
    y1_m: float

    @property
    def dx_m(self) -> float:
        return self.x1_m - self.x0_m

    @property
    def dy_m(self) -> float:
        return self.y1_m - self.y0_m

    @property
    def length_m(self) -> float:
        return math.hypot(self.dx_m, self.dy_m)

    @property
    def heading_rad(self) -> float:
        """psi_i = atan2(d_y, d_x)."""
        return math.atan2(self.dy_m, self.dx_m)


@dataclass(frozen=True, slots=True)
class SegmentErrors:
    """Path-relative quantities of a pose against one segment."""

    s: float  # unbounded projection coordinate, eq. (projection-on-path)
    x_hat_m: float
    y_hat_m: float
    e_y_m: float  # eq. (cte), positive left of travel
    e_psi_rad: float  # eq. (heading-error)
    dist_to_goal_m: float  # Euclidean robot -> endpoint
    progress: float  # clip(s, 0, 1)


def segment_errors(seg: Segment, x_m: float, y_m: float, psi_rad: float) -> SegmentErrors:
    """Eqs. (projection-on-path), (cte), (heading-error)."""
    dx, dy = seg.dx_m, seg.dy_m
    dd = dx * dx + dy * dy
    goal = math.hypot(seg.x1_m - x_m, seg.y1_m - y_m)
    if dd <= _DEGENERATE_M2:
        return SegmentErrors(1.0, seg.x0_m, seg.y0_m, 0.0, 0.0, goal, 1.0)
    s = ((x_m - seg.x0_m) * dx + (y_m - seg.y0_m) * dy) / dd
    xh = seg.x0_m + s * dx
    yh = seg.y0_m + s * dy
    length = math.sqrt(dd)
    e_y = (dx * (y_m - yh) - dy * (x_m - xh)) / length
    e_psi = wrap(math.atan2(dy, dx) - psi_rad)
    return SegmentErrors(s, xh, yh, e_y, e_psi, goal, min(max(s, 0.0), 1.0))


def segment_complete(seg: Segment, x_m: float, y_m: float, goal_radius_m: float) -> bool:
    """Complete inside the goal radius r_g of the endpoint, or past the endpoint plane s >= 1."""
    err = segment_errors(seg, x_m, y_m, 0.0)
    return err.dist_to_goal_m < goal_radius_m or err.s >= 1.0


class Route:
    """ENU waypoints with waypoint zero (the start position) inserted; immutable."""

    __slots__ = ("points", "segments", "_cum_m")

    def __init__(self, start_xy: tuple[float, float], waypoints_xy: Sequence[tuple[float, float]]):
        if len(waypoints_xy) < 1:
            raise ValueError("a route needs at least one waypoint")
        pts = [(float(start_xy[0]), float(start_xy[1]))] + [(float(x), float(y)) for x, y in waypoints_xy]
        self.points: tuple[tuple[float, float], ...] = tuple(pts)
        self.segments: tuple[Segment, ...] = tuple(
            Segment(a[0], a[1], b[0], b[1]) for a, b in zip(pts[:-1], pts[1:])
        )
        cum = [0.0]
        for seg in self.segments:
            cum.append(cum[-1] + seg.length_m)
        self._cum_m = tuple(cum)

    @property
    def segment_count(self) -> int:
        """All segments, the connector (index 0) included."""
        return len(self.segments)

    @property
    def target_segment_count(self) -> int:
        return len(self.segments) - 1

    @property
    def length_m(self) -> float:
        return self._cum_m[-1]

    def segment_start_along_m(self, index: int) -> float:
        return self._cum_m[index]

    def along_m(self, index: int, errors: SegmentErrors) -> float:
        """Route arc-length coordinate of the projection point on segment ``index``."""
        return self._cum_m[index] + errors.progress * self.segments[index].length_m
