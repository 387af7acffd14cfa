"""Heading plausibility: the heading against the course over ground (rownav's own gate).

None of the reference systems has this check. A misconfigured yaw offset (psi_off, alpha_b), a
reversed IMU, a receiver that swapped ANT1/ANT2, or an IMU yaw jump all give a state that passes
every per-message gate of the paper and still points the controller the wrong way. While the
robot drives straight above ``min_speed_mps``, the course over ground from successive fixes is an
independent heading measurement: if the two disagree by more than ``max_disagreement_deg`` for
``hold_s`` the state is made invalid with the reason ``heading_vs_course``; the reason clears at
the first comparison that agrees again.

The course comes from two fixes at least ``min_baseline_m`` apart (so position noise of a few
millimetres gives a course error of about a degree), taken from a short window of recent fixes.
"Driving straight" means the heading changed by less than ``max_yaw_rate_radps`` over that
baseline; the heading compared is the mean of the two headings at its ends. Turning, standing or
creeping gives no comparison, and the check keeps its verdict: a flagged heading stays flagged
until the robot has driven straight with an agreeing heading (an operator can do so by teleop).

Reversing: a reported negative measured speed (chassis feedback, :meth:`note_speed`) flips the
course by pi, so driving backwards by teleop is not mistaken for a 180-degree heading error. No
feedback means forward, the only direction the path followers command.
"""

from __future__ import annotations

import math
from collections import deque

from nav.config import HeadingCheck
from nav.geo import wrap


class HeadingCourseCheck:
    """Heading vs course-over-ground; ``update`` once per position epoch, returns True while failing."""

    __slots__ = (
        "_cfg",
        "_fixes",
        "_window_s",
        "_max_dis_rad",
        "_bad_since_s",
        "_failing",
        "_reverse_t_s",
        "_forward_t_s",
        "last",
    )

    def __init__(self, cfg: HeadingCheck):
        self._cfg = cfg
        self._fixes: deque[tuple[float, float, float, float]] = deque()
        # Long enough to hold the baseline at the minimum speed twice over.
        self._window_s = 2.0 * cfg.min_baseline_m / cfg.min_speed_mps
        self._max_dis_rad = math.radians(cfg.max_disagreement_deg)
        self._bad_since_s: float | None = None
        self._failing = False
        self._reverse_t_s = -math.inf  # last feedback time with v <= -min_speed
        self._forward_t_s = -math.inf  # last feedback time with v > -min_speed
        self.last: dict = {}

    @property
    def failing(self) -> bool:
        return self._failing

    def reset(self) -> None:
        self._fixes.clear()
        self._bad_since_s = None
        self._failing = False
        self.last = {}

    def note_speed(self, v_mps: float, t_s: float) -> None:
        """Measured (signed) forward speed from the chassis, used only for the direction of travel."""
        if v_mps <= -self._cfg.min_speed_mps:
            self._reverse_t_s = t_s
        else:
            self._forward_t_s = t_s

    def update(self, x_m: float, y_m: float, psi_rad: float, t_s: float) -> bool:
        """Add the fix of one position epoch with the heading used for it; True while failing.

        Calling again with the same ``t_s`` replaces that epoch (the dual front end re-pairs a GGA
        with the heading of its own epoch when that arrives just after it).
        """
        cfg = self._cfg
        if not cfg.enabled:
            return False
        fixes = self._fixes
        if fixes and t_s <= fixes[-1][0]:
            if t_s == fixes[-1][0]:
                fixes.pop()
            else:  # time went backwards (a new clock): start over, keep no verdict
                self.reset()
        fixes.append((t_s, x_m, y_m, psi_rad))
        while t_s - fixes[0][0] > self._window_s:
            fixes.popleft()

        base = None
        for fix in reversed(fixes):
            if math.hypot(x_m - fix[1], y_m - fix[2]) >= cfg.min_baseline_m:
                base = fix
                break
        if base is None:
            self.last = {"evaluated": False, "why": "baseline"}
            return self._failing
        t0, x0, y0, psi0 = base
        dt = t_s - t0
        dist = math.hypot(x_m - x0, y_m - y0)
        speed = dist / dt
        if speed < cfg.min_speed_mps:
            self.last = {"evaluated": False, "why": "slow", "speed_mps": speed}
            return self._failing
        dpsi = wrap(psi_rad - psi0)
        if abs(dpsi) / dt > cfg.max_yaw_rate_radps:
            self.last = {"evaluated": False, "why": "turning", "speed_mps": speed}
            return self._failing

        course = math.atan2(y_m - y0, x_m - x0)
        if self._reverse_t_s >= t0 and self._reverse_t_s >= self._forward_t_s:
            course = wrap(course + math.pi)
        heading = wrap(psi0 + 0.5 * dpsi)
        disagreement = abs(wrap(heading - course))
        if disagreement > self._max_dis_rad:
            if self._bad_since_s is None:
                self._bad_since_s = t_s
            if t_s - self._bad_since_s >= cfg.hold_s:
                self._failing = True
        else:
            self._bad_since_s = None
            self._failing = False
        self.last = {
            "evaluated": True,
            "speed_mps": speed,
            "course_rad": course,
            "disagreement_deg": math.degrees(disagreement),
        }
        return self._failing

    def status(self) -> dict:
        return {"enabled": self._cfg.enabled, "failing": self._failing, "bad_since_s": self._bad_since_s, **self.last}
