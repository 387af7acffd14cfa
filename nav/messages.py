"""Decoded sensor messages: the values that cross from drivers/ (decoders) into nav/ (front ends).

Immutable values. ``t_s`` is the host arrival time on the caller's clock (monotonic in the
appliance, virtual in sim-eval), set by whoever read the bytes; receiver times are kept apart
(``utc_s`` for GGA, ``gps_week``/``gps_tow_ms`` for UNIHEADINGA), as the reference notes §2.7 ask.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Gga:
    """NMEA GGA. ``h_m`` is the ellipsoidal height: MSL altitude plus geoid separation."""

    t_s: float
    lat_deg: float
    lon_deg: float
    quality: int
    sats: int
    hdop: float | None
    alt_msl_m: float
    geoid_sep_m: float
    diff_age_s: float | None
    utc_s: float | None = None  # seconds of the UTC day
    station_id: str | None = None

    @property
    def h_m(self) -> float:
        return self.alt_msl_m + self.geoid_sep_m


@dataclass(frozen=True, slots=True)
class UniHeading:
    """Unicore ``#UNIHEADINGA``: ANT1 -> ANT2 baseline, heading clockwise from true north."""

    t_s: float
    sol_status: str
    pos_type: str
    baseline_m: float
    heading_deg: float
    pitch_deg: float
    heading_sd_deg: float
    pitch_sd_deg: float
    sats_tracked: int
    sats_used: int
    gps_week: int | None = None
    gps_tow_ms: int | None = None


@dataclass(frozen=True, slots=True)
class ImuAngle:
    """HWT905 0x53: Euler angles in degrees (yaw as the sensor reports it)."""

    t_s: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    version: int = 0


@dataclass(frozen=True, slots=True)
class ImuAccel:
    """HWT905 0x51: acceleration in m/s^2 and temperature in deg C."""

    t_s: float
    ax_mps2: float
    ay_mps2: float
    az_mps2: float
    temp_c: float


@dataclass(frozen=True, slots=True)
class ImuGyro:
    """HWT905 0x52: angular rate in deg/s and temperature in deg C."""

    t_s: float
    wx_degps: float
    wy_degps: float
    wz_degps: float
    temp_c: float


@dataclass(frozen=True, slots=True)
class FeatherFeedback:
    """A Feather M4 feedback line: chassis state and measured speed and yaw rate."""

    t_s: float
    chassis_state: str
    v_mps: float
    w_radps: float
    raw: str = ""


SensorMessage = Gga | UniHeading | ImuAngle | ImuAccel | ImuGyro
