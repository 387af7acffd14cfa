"""Simulated receivers and IMU (SIM.md "Sensors"): true pose in, ``nav.messages`` values out.

Each model is sampled at its epochs by ``nav.sim.world`` with the true pose at the epoch and the
active faults, and returns the messages of that epoch (``t_s`` = epoch + latency, the time they
leave the device). Noise comes from a seeded ``numpy.random.Generator`` per device (pre-drawn
buffers, so a sample costs microseconds); every noise process advances even while its output is
dropped by a fault, so a fault does not shift the noise of the rest of a run.

* Reach RS3 (port ``gnss``): GGA of the antenna (= chassis reference point). Error per axis: white
  sigma 5 mm plus Gauss-Markov sigma 4 mm, tau 60 s; vertical 2x. RTK fixed (4), satellites in a
  slow random walk, HDOP from the satellite count, differential age a sawtooth between
  ``diff_age_min_s`` and that plus ``correction_period_s`` (corrections at 1 Hz); UTC from the
  simulation clock (``start_gps_tow_s`` - leap seconds). Latitude/longitude from the true ENU
  position through ``nav.geo.Projection.to_geo`` of the sim world's origin.
* UM982 (port ``um982``): GGA of ANT1 (same error model, its own noise) and ``#UNIHEADINGA`` of the
  same epoch, leaving together. Mounting truth from ``sim.sensors``: baseline 1.18 m, ANT2 to the
  left of ANT1 (alpha_b = -90 deg), midpoint at the chassis reference point; so ANT1 = midpoint -
  (b/2) u(chi_b) with u the east/north unit vector of the bearing chi_b = chi + alpha_b. Heading
  noise sigma 0.10 deg, pitch 0.2 deg (flat ground), status SOL_COMPUTED / NARROW_INT.
* HWT905 (port ``imu``): 0x51 acceleration, 0x52 angular rate, 0x53 angle at 20 Hz. The mounting
  is such that eq. (imu-yaw) with the sign and offset ``imu_mount_*`` (paper: m = 1, psi_off =
  90 deg) recovers the ENU yaw: psi_imu = m (psi - psi_off). Yaw error: white sigma 0.25 deg plus
  a bias random walk of 0.3 deg/sqrt(min). Values are quantised on the int16 scales of the frames
  (angle 180/32768 deg), so bytes and values agree exactly.

Faults (``nav.sim.faults``): gnss drop/float, heading drop/bad, baseline wrong, diff_age stale,
imu drop, imu_yaw jump.
"""

from __future__ import annotations

import math

import numpy as np

from nav.config import Config
from nav.geo import Projection, yaw_to_heading
from nav.messages import Gga, ImuAccel, ImuAngle, ImuGyro, UniHeading
from nav.sim.faults import FaultState

_BUFFER = 2048
_WEEK_S = 604800.0
_DAY_S = 86400.0
# The g of the frames' acceleration scale, as drivers.hwt905.STANDARD_GRAVITY_MPS2 decodes it (nav may
# not import drivers); with the notes' 9.8 (§4.2) the values would not survive the bytes exactly.
GRAVITY_MPS2 = 9.80665
ANGLE_LSB_DEG = 180.0 / 32768.0
ACCEL_LSB_MPS2 = 16.0 * GRAVITY_MPS2 / 32768.0
GYRO_LSB_DEGPS = 2000.0 / 32768.0
# Cosmetic status fields (not used by navigation; chosen to look like the real receivers' output).
_SATS_RANGE = (14, 28)
_SATS_START = 21
_SATS_STEP_PROB = 1.0 / 300.0  # a satellite rises/sets about every 30 s at 10 Hz
_HEADING_EXTRA_TRACKED = 16
_IMU_TEMP_C = 25.0
_STATION_ID = "0001"


class Gauss:
    """Standard normal deviates from a seeded generator, drawn in buffers."""

    __slots__ = ("_rng", "_buf", "_i")

    def __init__(self, rng: np.random.Generator):
        self._rng = rng
        self._buf = rng.standard_normal(_BUFFER).tolist()
        self._i = 0

    def __call__(self) -> float:
        i = self._i
        if i == _BUFFER:
            self._buf = self._rng.standard_normal(_BUFFER).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]


def wrap_deg(a: float) -> float:
    a = (a + 180.0) % 360.0 - 180.0
    return -180.0 if a >= 180.0 else a


class GpsClock:
    """Simulation time -> GPS week / time of week and UTC seconds of the day."""

    __slots__ = ("week0", "tow0_s", "leap_s")

    def __init__(self, cfg: Config):
        s = cfg.sim.sensors
        self.week0, self.tow0_s, self.leap_s = s.start_gps_week, s.start_gps_tow_s, s.gps_utc_leap_s

    def week_tow(self, t_s: float) -> tuple[int, float]:
        tow = self.tow0_s + t_s
        weeks = math.floor(tow / _WEEK_S)
        return self.week0 + weeks, tow - weeks * _WEEK_S

    def utc_s(self, t_s: float) -> float:
        return (self.tow0_s + t_s - self.leap_s) % _DAY_S


class GnssError:
    """Per-axis white + first-order Gauss-Markov error (E, N, U); vertical twice the horizontal."""

    __slots__ = ("_g", "_w", "_a", "_b", "_e", "_n", "_u", "_float_sd")

    def __init__(self, cfg: Config, period_s: float, gauss: Gauss):
        s = cfg.sim.sensors
        self._g = gauss
        self._w = s.gnss_white_sd_m
        self._a = math.exp(-period_s / s.gnss_gm_tau_s)
        self._b = s.gnss_gm_sd_m * math.sqrt(1.0 - self._a**2)
        self._float_sd = s.float_sd_m
        sd = s.gnss_gm_sd_m
        self._e, self._n, self._u = sd * gauss(), sd * gauss(), 2.0 * sd * gauss()  # stationary start

    def next(self, rtk_float: bool) -> tuple[float, float, float]:
        g, a, b, w = self._g, self._a, self._b, self._w
        self._e = a * self._e + b * g()
        self._n = a * self._n + b * g()
        self._u = a * self._u + 2.0 * b * g()
        de, dn, du = self._e + w * g(), self._n + w * g(), self._u + 2.0 * w * g()
        fe, fn, fu = g(), g(), g()
        if rtk_float:
            f = self._float_sd
            de, dn, du = de + f * fe, dn + f * fn, du + 2.0 * f * fu
        return de, dn, du


class GgaStatus:
    """Satellites, HDOP and differential age of a receiver's GGA (the stale fault freezes corrections)."""

    __slots__ = ("_rng", "sats", "_period", "_min", "_phase", "_last_corr_s")

    def __init__(self, cfg: Config, rng: np.random.Generator):
        s = cfg.sim.sensors
        self._rng = rng
        self.sats = _SATS_START
        self._period = s.correction_period_s
        self._min = s.diff_age_min_s
        self._phase = float(rng.uniform(0.0, self._period))
        self._last_corr_s = -math.inf

    def next(self, t_s: float, stale: bool) -> tuple[int, float, float]:
        u = self._rng.random()
        if u < _SATS_STEP_PROB:
            self.sats = max(_SATS_RANGE[0], min(_SATS_RANGE[1], self.sats + (1 if u < 0.5 * _SATS_STEP_PROB else -1)))
        if not stale or self._last_corr_s == -math.inf:
            self._last_corr_s = math.floor((t_s - self._phase) / self._period) * self._period + self._phase
        diff_age = round(self._min + t_s - self._last_corr_s, 1)
        hdop = round(0.3 + 9.0 / self.sats, 1)
        return self.sats, hdop, diff_age


def _gga(t_emit: float, t_epoch: float, lat: float, lon: float, h_m: float, quality: int, status, geoid: float, clock) -> Gga:
    sats, hdop, diff_age = status
    return Gga(
        t_s=t_emit,
        lat_deg=lat,
        lon_deg=lon,
        quality=quality,
        sats=sats,
        hdop=hdop,
        alt_msl_m=h_m - geoid,
        geoid_sep_m=geoid,
        diff_age_s=diff_age,
        utc_s=clock.utc_s(t_epoch),
        station_id=_STATION_ID,
    )


class _GgaReceiver:
    """What both receivers share: GGA period and latency, the error and status models, the clock.

    ``_g`` is the receiver's one Gauss stream (the UM982 draws its heading noise from it too).
    """

    def __init__(self, cfg: Config, projection: Projection, rng: np.random.Generator):
        s = cfg.sim.sensors
        self.period_s = cfg.receivers.gnss_period_s
        self.latency_s = s.gnss_latency_s
        self._proj = projection
        self._h0 = projection.datum.h_m
        self._geoid = s.geoid_sep_m
        self._clock = GpsClock(cfg)
        self._g = Gauss(rng)
        self._err = GnssError(cfg, self.period_s, self._g)
        self._status = GgaStatus(cfg, rng)

    def _errors(self, t_epoch: float, faults: FaultState) -> tuple[tuple[float, float, float], tuple]:
        """This epoch's position error (E, N, U) and GGA status; drawn even when the GGA is dropped."""
        return self._err.next(faults.gnss == "float"), self._status.next(t_epoch, faults.diff_age == "stale")

    def _gga(self, t_epoch: float, x_m: float, y_m: float, z_m: float, err, status, faults: FaultState) -> Gga:
        """The GGA of the antenna at (x, y, z) plus the error; RTK float (5) under the float fault."""
        de, dn, du = err
        lat, lon = self._proj.to_geo(x_m + de, y_m + dn)
        quality = 5 if faults.gnss == "float" else 4
        h = self._h0 + z_m + du
        return _gga(t_epoch + self.latency_s, t_epoch, lat, lon, h, quality, status, self._geoid, self._clock)


class Rs3Sensor(_GgaReceiver):
    """Emlid Reach RS3: GGA at 10 Hz (port ``gnss``)."""

    port = "gnss"

    def sample(self, t_epoch: float, x_m: float, y_m: float, z_m: float, faults: FaultState) -> list:
        err, status = self._errors(t_epoch, faults)
        if faults.gnss == "drop":
            return []
        return [self._gga(t_epoch, x_m, y_m, z_m, err, status, faults)]


class Um982Sensor(_GgaReceiver):
    """Unicore UM982: GGA of ANT1 + #UNIHEADINGA at 10 Hz, leaving together (port ``um982``)."""

    port = "um982"

    def __init__(self, cfg: Config, projection: Projection, rng: np.random.Generator):
        super().__init__(cfg, projection, rng)
        s = cfg.sim.sensors
        self._s = s
        self._alpha_b_rad = math.radians(s.dual_alpha_b_deg)
        self._half_b = 0.5 * s.dual_baseline_m

    def sample(self, t_epoch: float, x_m: float, y_m: float, z_m: float, psi_rad: float, faults: FaultState) -> list:
        s, g = self._s, self._g
        err, status = self._errors(t_epoch, faults)
        n_heading, n_pitch, n_sd, n_base = g(), g(), g(), g()
        chi_b = yaw_to_heading(psi_rad) + self._alpha_b_rad  # bearing ANT1 -> ANT2
        ue, un = math.sin(chi_b), math.cos(chi_b)
        out = []
        t_emit = t_epoch + self.latency_s
        if faults.gnss != "drop":  # ANT1 = midpoint - (b/2) u(chi_b)
            out.append(self._gga(t_epoch, x_m - self._half_b * ue, y_m - self._half_b * un, z_m, err, status, faults))
        if faults.heading != "drop":
            bad = faults.heading == "bad"
            sd = s.bad_heading_sd_deg if bad else s.dual_heading_sd_deg
            baseline = s.wrong_baseline_m if faults.baseline == "wrong" else s.dual_baseline_m
            week, tow = self._clock.week_tow(t_epoch)
            sats = status[0]
            out.append(
                UniHeading(
                    t_s=t_emit,
                    sol_status="SOL_COMPUTED",
                    pos_type="L1_INT" if bad else "NARROW_INT",
                    baseline_m=round(baseline + s.dual_baseline_sd_m * n_base, 4),
                    heading_deg=round((math.degrees(chi_b) + sd * n_heading) % 360.0, 4),
                    pitch_deg=round(s.dual_pitch_sd_deg * n_pitch, 4),
                    heading_sd_deg=round(sd * (1.0 + 0.1 * abs(n_sd)), 4),
                    pitch_sd_deg=round(s.dual_pitch_sd_deg * (1.0 + 0.1 * abs(n_sd)), 4),
                    sats_tracked=sats + _HEADING_EXTRA_TRACKED,
                    sats_used=sats,
                    gps_week=week,
                    gps_tow_ms=int(round(tow * 1000.0)),
                )
            )
        return out


class Hwt905Sensor:
    """WitMotion HWT905: accel, gyro and angle frames at 20 Hz (port ``imu``)."""

    port = "imu"

    def __init__(self, cfg: Config, rng: np.random.Generator):
        s = cfg.sim.sensors
        self._s = s
        self.period_s = 1.0 / cfg.receivers.imu_rate_hz
        self.latency_s = s.imu_latency_s
        self._g = Gauss(rng)
        self._sign = s.imu_mount_yaw_sign
        self._off_rad = math.radians(s.imu_mount_offset_deg)
        self._rw_deg = s.imu_bias_rw_deg_per_sqrt_min * math.sqrt(self.period_s / 60.0)
        self.bias_deg = 0.0  # calibrated at start; drifts as a random walk

    def sample(self, t_epoch: float, psi_rad: float, v_mps: float, yaw_rate_radps: float, a_mps2: float, faults: FaultState) -> list:
        s, g, m = self._s, self._g, self._sign
        self.bias_deg += self._rw_deg * g()
        n0, n1, n2, n3, n4, n5, n6, n7, n8 = g(), g(), g(), g(), g(), g(), g(), g(), g()
        if faults.imu == "drop":
            return []
        t = t_epoch + self.latency_s
        # Eq. (imu-yaw) inverted: psi = m psi_imu + psi_off  =>  psi_imu = m (psi - psi_off) for m = +-1.
        yaw = math.degrees(m * (psi_rad - self._off_rad)) + self.bias_deg + s.imu_yaw_sd_deg * n0
        if faults.imu_yaw == "jump":
            yaw += s.imu_yaw_jump_deg
        yaw_q = round(wrap_deg(yaw) / ANGLE_LSB_DEG) * ANGLE_LSB_DEG  # int16 scale; +180 is -180
        if yaw_q >= 180.0:
            yaw_q -= 360.0
        tilt, acc, gyr = s.imu_tilt_sd_deg, s.imu_accel_sd_mps2, s.imu_gyro_sd_degps
        wz = m * math.degrees(yaw_rate_radps)  # an upside-down mount (m = -1) sees -omega
        # Physical values stay far inside the int16 ranges (16 g, 2000 deg/s): plain rounding.
        qa, qg, qt = ACCEL_LSB_MPS2, GYRO_LSB_DEGPS, ANGLE_LSB_DEG
        return [
            ImuAccel(
                t,
                round((a_mps2 + acc * n1) / qa) * qa,
                round((m * v_mps * yaw_rate_radps + acc * n2) / qa) * qa,
                round((m * GRAVITY_MPS2 + acc * n3) / qa) * qa,
                _IMU_TEMP_C,
            ),
            ImuGyro(t, round(gyr * n4 / qg) * qg, round(gyr * n5 / qg) * qg, round((wz + gyr * n6) / qg) * qg, _IMU_TEMP_C),
            ImuAngle(t, round(tilt * n7 / qt) * qt, round(tilt * n8 / qt) * qt, yaw_q),
        ]
