"""Single GNSS+IMU front end: eq. (imu-yaw), the RTK-fixed gate, the skew rule, the datum."""

import math

import pytest

from nav.config import Config
from nav.geo import Projection, GeoPoint
from nav.localization.factory import make_front_end
from nav.localization.single import SingleFrontEnd
from nav.messages import Gga, ImuAngle

LAT0, LON0 = 42.0, -76.0


def gga(t, lat=LAT0, lon=LON0, quality=4, alt=100.0, sep=-34.0):
    return Gga(t_s=t, lat_deg=lat, lon_deg=lon, quality=quality, sats=20, hdop=0.7, alt_msl_m=alt, geoid_sep_m=sep, diff_age_s=0.8)


def imu(t, yaw_deg=0.0):
    return ImuAngle(t_s=t, roll_deg=0.0, pitch_deg=0.0, yaw_deg=yaw_deg)


def front(**loc):
    cfg = Config.model_validate({"localization": {"source": "single", **loc}})
    return make_front_end(cfg)


def test_factory_picks_single():
    assert isinstance(front(), SingleFrontEnd)
    assert front().source == "single"


@pytest.mark.parametrize(
    "yaw_imu_deg, psi_deg",
    # eq. (imu-yaw), m = 1, psi_off = 90 deg (notes §11.6): 0 -> 90, 90 -> 180 = -180 (wrap [-pi, pi)),
    # -45 -> 45, 10 -> 100, -90 -> 0 (east)
    [(0.0, 90.0), (90.0, -180.0), (-45.0, 45.0), (10.0, 100.0), (-90.0, 0.0)],
)
def test_imu_yaw_equation(yaw_imu_deg, psi_deg):
    fe = front()
    fe.feed(imu(0.95, yaw_imu_deg))
    fe.feed(gga(1.0))
    s = fe.state(1.0)
    assert s.valid, s.reasons
    assert s.psi_rad == pytest.approx(math.radians(psi_deg), abs=1e-12)


def test_yaw_sign_and_offset_from_config():
    fe = front(single={"yaw_sign": -1.0, "yaw_offset_deg": 0.0})
    fe.feed(imu(0.95, 30.0))
    fe.feed(gga(1.0))
    assert fe.state(1.0).psi_rad == pytest.approx(math.radians(-30.0))


def test_valid_state_and_datum_from_first_fixed_fix():
    fe = front()
    assert fe.state(0.0) is None
    fe.feed(gga(0.9, quality=5))  # float: not accepted, no datum
    assert not fe.datum.is_set and fe.state(0.9) is None
    fe.feed(imu(0.95))
    fe.feed(gga(1.0))  # first RTK-fixed fix: the datum, ellipsoidal height 100 + (-34) = 66
    assert fe.datum.datum == GeoPoint(LAT0, LON0, 66.0)
    s = fe.state(1.0)
    assert s.valid and s.reasons == ()
    assert (s.x_m, s.y_m, s.z_m, s.t_s) == (pytest.approx(0.0, abs=1e-9), pytest.approx(0.0, abs=1e-9), 0.0, 1.0)
    # notes §11.1.6: datum (42, -76): (42.00001, -76.0) -> (0.0, 1.11073 m); 0.5 m higher antenna
    fe.feed(imu(1.05))
    fe.feed(gga(1.1, lat=42.00001, alt=100.5))
    s = fe.state(1.1)
    assert s.valid
    assert s.x_m == pytest.approx(0.0, abs=1e-6)
    assert s.y_m == pytest.approx(1.11073, abs=1e-5)
    assert s.z_m == pytest.approx(0.5)
    assert fe.datum.datum.lat_deg == LAT0  # set once


def test_surveyed_datum():
    fe = front(datum={"mode": "surveyed", "lat_deg": 42.0, "lon_deg": -76.0, "h_m": 60.0})
    assert fe.datum.is_set
    fe.feed(imu(0.95))
    fe.feed(gga(1.0, lat=42.00001))
    s = fe.state(1.0)
    assert s.y_m == pytest.approx(1.11073, abs=1e-5)
    assert s.z_m == pytest.approx(6.0)  # 66 - 60


def _running(fe, t=1.0):
    fe.feed(imu(t - 0.05))
    fe.feed(gga(t))
    assert fe.state(t).valid


def test_rtk_fixed_gate_alone_keeps_last_position():
    fe = front()
    _running(fe)
    fe.feed(imu(1.05))
    fe.feed(gga(1.1, lat=42.0001, quality=5))
    s = fe.state(1.1)
    assert not s.valid and s.reasons == ("rtk_fixed",)
    assert (s.x_m, s.y_m, s.t_s) == (pytest.approx(0.0, abs=1e-9), pytest.approx(0.0, abs=1e-9), 1.0)


def test_no_imu_alone():
    fe = front()
    fe.feed(gga(1.0))
    s = fe.state(1.0)
    assert not s.valid and s.reasons == ("no_imu",)


def test_skew_rule_absolute_value():
    # With the default limits (0.25 s each) an IMU sample 0.3 s older than the fix is also 0.3 s
    # old at the evaluation; a longer IMU age limit isolates the skew rule.
    fe = front(single={"max_imu_age_s": 0.5})
    fe.feed(imu(0.70))  # 0.30 s before the fix
    fe.feed(gga(1.0))
    assert fe.state(1.0).reasons == ("skew",)
    fe = front()
    fe.feed(imu(0.70))
    fe.feed(gga(1.0))
    assert fe.state(1.0).reasons == ("skew", "imu_age")
    fe = front()
    fe.feed(imu(0.76))  # 0.24 s before: fine
    fe.feed(gga(1.0))
    assert fe.state(1.0).valid
    fe.feed(imu(1.2))  # newer than the fix by 0.2 s: fine (|dt|)
    assert fe.state(1.2).valid
    fe.feed(imu(1.27))  # newer by 0.27 s: skew (the fix stopped)
    assert fe.state(1.27).reasons == ("no_fix", "skew")


def test_imu_age_alone():
    fe = front()
    fe.feed(imu(0.80))
    fe.feed(gga(1.0))  # skew 0.20: fine
    assert fe.state(1.05).valid  # imu age 0.25: still fine
    assert fe.state(1.06).reasons == ("imu_age",)


def test_no_fix_alone():
    fe = front()
    _running(fe)
    fe.feed(imu(1.2))
    assert fe.state(1.2).valid  # fix age 0.2
    fe.feed(imu(1.24))
    assert fe.state(1.26).reasons == ("no_fix",)


def test_heading_vs_course_flags_a_wrong_imu_yaw():
    """Driving east at 1 m/s while the IMU claims north-east (45 deg off) -> invalid after 2 s."""
    fe = front()
    proj = Projection(GeoPoint(LAT0, LON0))
    first_bad = None
    for k in range(60):
        t = 1.0 + 0.1 * k
        fe.feed(imu(t - 0.02, -45.0))  # psi = 45 deg
        lat, lon = proj.to_geo(0.1 * k, 0.0)
        fe.feed(gga(t, lat=lat, lon=lon))
        s = fe.state(t)
        if not s.valid and first_bad is None:
            first_bad = t
            assert s.reasons == ("heading_vs_course",)
    # course from fixes 0.3 m apart: first comparison at t = 1.3; flagged once it disagreed for 2 s
    assert first_bad == pytest.approx(3.3)


def test_status_reports_gates():
    fe = front()
    _running(fe)
    st = fe.status(1.0)
    assert st["source"] == "single" and st["valid"] and st["reasons"] == []
    assert st["fix_quality"] == 4 and st["datum"] == {"lat": LAT0, "lon": LON0, "h": 66.0}
    assert st["skew_s"] == pytest.approx(-0.05)
