"""Dual-antenna front end: Unicore UM982 GGA (ANT1) + ``#UNIHEADINGA`` (ANT1 -> ANT2 baseline).

Paper Sec. "Dual-Antenna GNSS State Construction":

* heading, eq. (dual-yaw): chi = wrap(chi_b - alpha_b + delta_chi), psi = wrap(pi/2 - chi), with
  chi_b the receiver's clockwise bearing ANT1 -> ANT2 and alpha_b = -90 deg for ANT2 on the left;
* position: the 3-D baseline midpoint. r_h = (b/2) cos(theta_p), r_z = (b/2) sin(theta_p); the
  midpoint is the WGS-84 forward geodesic from ANT1 over r_h at bearing chi_b (the raw baseline
  bearing, before the layout offset), h_m = h_1 + r_z with h_1 the ellipsoidal height of the GGA
  (MSL + geoid separation, departure #19); then projected by eq. (projection). b is the configured
  (surveyed) baseline, not the reported one, which only has to pass the baseline gate;
* gates, all of them: GGA RTK fixed and differential age <= 3 s (``gates.gga_reasons_dual``);
  heading SOL_COMPUTED / NARROW_INT, baseline 1.18 +- 0.05 m, sigma <= 1 deg, >= 6 satellites
  (``gates.heading_reasons``); heading age <= 0.3 s at the evaluation time (``heading_age``); and
  position-heading skew <= 0.2 s between the GGA and the heading it is paired with (``skew``).

Timing, unlike the reference (departure #17, where both gates measured one quantity): *skew* is
the difference of the arrival times of the paired GGA and heading; *heading age* is the age of
that heading at the time the state is evaluated (``state(t_s)``; for the datum, the arrival time
of the message that completed the pair). Pairing: a GGA is paired with the heading received just
before it, and re-paired with the first heading received after it when that one is closer in time
(the heading of the same epoch arriving just after its GGA); the pair is re-evaluated when either
message arrives. Other reasons: ``no_heading`` (none paired yet), ``no_fix`` (no GGA within
``max_fix_age_s`` of the evaluation time), ``heading_vs_course`` (nav.localization.heading_check).

The datum is the first midpoint that passes every gate. An invalid state keeps the last accepted
pose (and its epoch as ``t_s``).
"""

from __future__ import annotations

import math

from nav.config import Config
from nav.geo import GeoPoint, forward_geodesic, heading_to_yaw, wrap
from nav.localization.assembly import accept_point, common_status, datum_from_config, gga_status
from nav.localization.gates import gga_reasons_dual, heading_reasons
from nav.localization.heading_check import HeadingCourseCheck
from nav.messages import FeatherFeedback, Gga, UniHeading
from nav.types import State


def dual_yaw(chi_b_deg: float, alpha_b_deg: float, delta_chi_deg: float = 0.0) -> tuple[float, float]:
    """Eq. (dual-yaw): (chi, psi) in radians from the baseline bearing chi_b and the mounting."""
    chi = wrap(math.radians(chi_b_deg - alpha_b_deg + delta_chi_deg))
    return chi, heading_to_yaw(chi)


def midpoint(
    lat1_deg: float, lon1_deg: float, h1_m: float, chi_b_deg: float, pitch_rad: float, baseline_m: float
) -> GeoPoint:
    """The baseline midpoint from ANT1: forward geodesic over (b/2)cos(theta_p) at chi_b, h + (b/2)sin."""
    half = 0.5 * baseline_m
    lat, lon = forward_geodesic(lat1_deg, lon1_deg, chi_b_deg, half * math.cos(pitch_rad))
    return GeoPoint(lat, lon, h1_m + half * math.sin(pitch_rad))


class DualFrontEnd:
    """``nav.localization.base.FrontEnd`` for the UM982 installation (``source = "dual"``)."""

    source = "dual"

    def __init__(self, cfg: Config):
        self._cfg = cfg.localization.dual
        self.datum = datum_from_config(cfg)
        self._check = HeadingCourseCheck(cfg.localization.heading_check)
        self._gga: Gga | None = None
        self._h_latest: UniHeading | None = None  # newest heading received
        self._h_before: UniHeading | None = None  # newest heading received before the current GGA
        self._h_after: UniHeading | None = None  # first heading received after the current GGA
        self._paired: UniHeading | None = None
        self._pair_reasons: tuple[str, ...] = ("no_fix",)
        self._pose: tuple[float, float, float, float, float] | None = None  # x, y, z, psi, t accepted
        self._last_chi_rad: float | None = None
        self.counts = {"gga": 0, "heading": 0, "pairs": 0, "accepted": 0}

    # ------------------------------------------------------------------ input

    def feed(self, msg) -> None:
        if isinstance(msg, Gga):
            self.counts["gga"] += 1
            self._gga = msg
            self._h_before = self._h_latest
            self._h_after = None
            self._assemble(self._h_before, msg.t_s)
        elif isinstance(msg, UniHeading):
            self.counts["heading"] += 1
            self._h_latest = msg
            gga = self._gga
            if gga is None or self._h_after is not None or msg.t_s < gga.t_s:
                return
            self._h_after = msg
            before = self._h_before
            if before is None or abs(msg.t_s - gga.t_s) <= abs(gga.t_s - before.t_s):
                self._assemble(msg, msg.t_s)
        elif isinstance(msg, FeatherFeedback):
            self._check.note_speed(msg.v_mps, msg.t_s)

    def _assemble(self, uh: UniHeading | None, t_eval_s: float) -> None:
        """Evaluate the pair (current GGA, uh); accept its pose when the gates pass."""
        cfg = self._cfg
        gga = self._gga
        self.counts["pairs"] += 1
        self._paired = uh
        reasons = gga_reasons_dual(gga, cfg)
        if uh is None:
            reasons.append("no_heading")
        else:
            reasons += heading_reasons(uh, cfg)
            if abs(gga.t_s - uh.t_s) > cfg.max_skew_s:
                reasons.append("skew")
        self._pair_reasons = tuple(reasons)
        if reasons:
            return
        if t_eval_s - uh.t_s > cfg.max_heading_age_s:  # cannot happen for a fresh pair; kept for the datum
            return
        chi_rad, psi_rad = dual_yaw(uh.heading_deg, cfg.alpha_b_deg, cfg.delta_chi_deg)
        mid = midpoint(
            gga.lat_deg,
            gga.lon_deg,
            gga.h_m,
            uh.heading_deg,
            math.radians(cfg.pitch_sign * uh.pitch_deg),
            cfg.baseline_m,
        )
        x_m, y_m, z_m = accept_point(self.datum, mid)
        self._pose = (x_m, y_m, z_m, psi_rad, gga.t_s)
        self._last_chi_rad = chi_rad
        self.counts["accepted"] += 1
        self._check.update(x_m, y_m, psi_rad, gga.t_s)

    # ------------------------------------------------------------------ output

    def _reasons(self, t_s: float) -> list[str]:
        cfg = self._cfg
        reasons = list(self._pair_reasons)
        gga = self._gga
        if gga is None:
            return ["no_fix"]
        if t_s - gga.t_s > cfg.max_fix_age_s and "no_fix" not in reasons:
            reasons.append("no_fix")
        uh = self._paired
        if uh is not None and t_s - uh.t_s > cfg.max_heading_age_s:
            reasons.append("heading_age")
        if self._check.failing:
            reasons.append("heading_vs_course")
        return reasons

    def state(self, t_s: float) -> State | None:
        """The assembled state at evaluation time ``t_s``; None before the first accepted pair."""
        if self._pose is None:
            return None
        reasons = self._reasons(t_s)
        x_m, y_m, z_m, psi_rad, t_pos = self._pose
        return State(x_m, y_m, psi_rad, t_pos, not reasons, tuple(reasons), z_m)

    def status(self, t_s: float) -> dict:
        gga = self._gga
        uh = self._paired
        reasons = self._reasons(t_s)
        return {
            "source": self.source,
            "valid": self._pose is not None and not reasons,
            "reasons": reasons,
            **gga_status(gga, t_s),
            "heading_age_s": None if uh is None else t_s - uh.t_s,
            "skew_s": None if (uh is None or gga is None) else uh.t_s - gga.t_s,
            "sol_status": None if uh is None else uh.sol_status,
            "pos_type": None if uh is None else uh.pos_type,
            "baseline_m": None if uh is None else uh.baseline_m,
            "heading_sd_deg": None if uh is None else uh.heading_sd_deg,
            "heading_sats": None if uh is None else uh.sats_used,
            "heading_deg": None if self._last_chi_rad is None else math.degrees(self._last_chi_rad) % 360.0,
            **common_status(self.datum, self._check, self.counts),
        }
