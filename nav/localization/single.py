"""Single GNSS + IMU front end: Emlid Reach RS3 position, WitMotion HWT905 yaw.

Paper Sec. "Single-GNSS--IMU State Construction": GGA is accepted only when its quality is RTK
fixed (``gates.gga_reasons_single``); the projected antenna position (eq. projection, the RS3
antenna being the chassis reference point) supplies (x, y); the latest HWT905 orientation supplies
yaw through eq. (imu-yaw), psi = wrap(m_psi * psi_imu + psi_off); the state is valid only when
the heading and position times differ by no more than 0.25 s (the skew rule: an IMU sample newer
than the fix is fine, hence the absolute value). The first accepted RTK-fixed fix initialises the
session datum (or a surveyed one from config), which never moves afterwards.

Times are the messages' host arrival times (``t_s``), the same clock as ``state(t_s)``.

Reasons an assembled state is invalid (``State.reasons``):

* ``rtk_fixed`` - the latest GGA is not RTK fixed;
* ``no_fix``    - no GGA within ``max_fix_age_s`` of the evaluation time;
* ``no_imu``    - no HWT905 angle sample yet;
* ``skew``      - |t_imu - t_gga| > ``max_skew_s``;
* ``imu_age``   - the latest angle sample is older than ``max_imu_age_s`` at the evaluation time;
* ``heading_vs_course`` - :mod:`nav.localization.heading_check` flags the yaw.

An invalid state keeps the last accepted position (and its epoch as ``t_s``) so the operator
still sees where the robot was; yaw is the latest IMU yaw when there is one.
"""

from __future__ import annotations

import math

from nav.config import Config
from nav.geo import GeoPoint, wrap
from nav.localization.assembly import accept_point, common_status, datum_from_config, gga_status
from nav.localization.gates import gga_reasons_single
from nav.localization.heading_check import HeadingCourseCheck
from nav.messages import FeatherFeedback, Gga, ImuAngle
from nav.types import State


class SingleFrontEnd:
    """``nav.localization.base.FrontEnd`` for the RS3 + HWT905 installation (``source = "single"``)."""

    source = "single"

    def __init__(self, cfg: Config):
        self._cfg = cfg.localization.single
        self.datum = datum_from_config(cfg)
        self._check = HeadingCourseCheck(cfg.localization.heading_check)
        self._yaw_sign = self._cfg.yaw_sign
        self._yaw_offset_rad = math.radians(self._cfg.yaw_offset_deg)
        self._gga: Gga | None = None
        self._gga_reasons: tuple[str, ...] = ()
        self._imu_t_s: float | None = None
        self._imu_psi_rad = 0.0
        self._pos: tuple[float, float, float, float] | None = None  # x, y, z, t of the last accepted fix
        self.counts = {"gga": 0, "gga_accepted": 0, "imu": 0}

    # ------------------------------------------------------------------ input

    def imu_yaw(self, yaw_imu_deg: float) -> float:
        """Eq. (imu-yaw): psi = wrap(m_psi * psi_imu + psi_off), in radians."""
        return wrap(self._yaw_sign * math.radians(yaw_imu_deg) + self._yaw_offset_rad)

    def feed(self, msg) -> None:
        if isinstance(msg, Gga):
            self._feed_gga(msg)
        elif isinstance(msg, ImuAngle):
            self.counts["imu"] += 1
            self._imu_t_s = msg.t_s
            self._imu_psi_rad = self.imu_yaw(msg.yaw_deg)
        elif isinstance(msg, FeatherFeedback):
            self._check.note_speed(msg.v_mps, msg.t_s)

    def _feed_gga(self, gga: Gga) -> None:
        self.counts["gga"] += 1
        self._gga = gga
        reasons = gga_reasons_single(gga, self._cfg)
        self._gga_reasons = tuple(reasons)
        if reasons:
            return
        self.counts["gga_accepted"] += 1
        x_m, y_m, z_m = accept_point(self.datum, GeoPoint(gga.lat_deg, gga.lon_deg, gga.h_m))
        self._pos = (x_m, y_m, z_m, gga.t_s)
        if self._imu_t_s is not None and abs(self._imu_t_s - gga.t_s) <= self._cfg.max_skew_s:
            self._check.update(x_m, y_m, self._imu_psi_rad, gga.t_s)

    # ------------------------------------------------------------------ output

    def _reasons(self, t_s: float) -> list[str]:
        cfg = self._cfg
        gga = self._gga
        reasons = list(self._gga_reasons)
        if gga is None or t_s - gga.t_s > cfg.max_fix_age_s:
            reasons.append("no_fix")
        if self._imu_t_s is None:
            reasons.append("no_imu")
        else:
            if gga is not None and abs(self._imu_t_s - gga.t_s) > cfg.max_skew_s:
                reasons.append("skew")
            if t_s - self._imu_t_s > cfg.max_imu_age_s:
                reasons.append("imu_age")
        if self._check.failing:
            reasons.append("heading_vs_course")
        return reasons

    def state(self, t_s: float) -> State | None:
        """The assembled state at evaluation time ``t_s``; None before the first accepted fix."""
        if self._pos is None:
            return None
        reasons = self._reasons(t_s)
        x_m, y_m, z_m, t_pos = self._pos
        return State(x_m, y_m, self._imu_psi_rad, t_pos, not reasons, tuple(reasons), z_m)

    def status(self, t_s: float) -> dict:
        gga = self._gga
        reasons = self._reasons(t_s)
        return {
            "source": self.source,
            "valid": self._pos is not None and not reasons,
            "reasons": reasons,
            **gga_status(gga, t_s),
            "imu_age_s": None if self._imu_t_s is None else t_s - self._imu_t_s,
            "skew_s": None if (gga is None or self._imu_t_s is None) else self._imu_t_s - gga.t_s,
            "yaw_deg": None if self._imu_t_s is None else math.degrees(self._imu_psi_rad),
            **common_status(self.datum, self._check, self.counts),
        }
