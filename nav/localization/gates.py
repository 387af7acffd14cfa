"""Per-message quality gates and their names (paper Sec. "Dual-Antenna GNSS State Construction").

Each function returns the list of failed gate names; empty means the message passes. The same
names appear in State.reasons, in /api/status and in ``rownav replay --json``:

==================  =====================================================================
``rtk_fixed``       GGA quality is not RTK fixed (4)
``diff_age``        differential age missing or above the limit (dual: 3 s)
``sol_status``      UNIHEADINGA solution status is not SOL_COMPUTED
``pos_type``        UNIHEADINGA position/heading type is not NARROW_INT
``baseline``        measured baseline outside baseline_m +- tolerance (1.18 +- 0.05 m)
``heading_sd``      heading standard deviation above the limit (1 deg)
``heading_sats``    fewer satellites support the heading than the minimum (6)
==================  =====================================================================

Timing gates (``heading_age``, ``skew``, ``imu_age``), missing streams (``no_fix``,
``no_heading``, ``no_imu``) and ``heading_vs_course`` are decided by the front ends.
"""

from __future__ import annotations

from nav.config import DualGnss, SingleGnssImu
from nav.messages import Gga, UniHeading


def gga_reasons_single(gga: Gga, cfg: SingleGnssImu) -> list[str]:
    """Single branch: the RS3 publisher accepts GGA only when the quality equals RTK fixed."""
    return [] if gga.quality == cfg.required_quality else ["rtk_fixed"]


def gga_reasons_dual(gga: Gga, cfg: DualGnss) -> list[str]:
    reasons = []
    if gga.quality != cfg.required_quality:
        reasons.append("rtk_fixed")
    if gga.diff_age_s is None or not (gga.diff_age_s <= cfg.max_diff_age_s):
        reasons.append("diff_age")
    return reasons


def heading_reasons(uh: UniHeading, cfg: DualGnss) -> list[str]:
    reasons = []
    if uh.sol_status != cfg.required_sol_status:
        reasons.append("sol_status")
    if uh.pos_type != cfg.required_pos_type:
        reasons.append("pos_type")
    # 1e-9 m: a reported 1.2300 m is inside 1.18 +- 0.05 (1.23 - 1.18 is 0.05000000000000004 in floats)
    if not (abs(uh.baseline_m - cfg.baseline_m) <= cfg.baseline_tolerance_m + 1e-9):
        reasons.append("baseline")
    if not (uh.heading_sd_deg <= cfg.max_heading_sd_deg):
        reasons.append("heading_sd")
    if uh.sats_used < cfg.min_heading_sats:
        reasons.append("heading_sats")
    return reasons
