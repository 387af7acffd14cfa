"""Dual-antenna front end: eq. (dual-yaw), the midpoint construction, every gate, pairing, datum."""

import math

import pytest
from pyproj import Geod

from nav.config import Config
from nav.localization.dual import DualFrontEnd, dual_yaw, midpoint
from nav.localization.factory import make_front_end
from nav.messages import Gga, UniHeading

LAT1, LON1 = 42.0, -76.0
GEOD = Geod(ellps="WGS84")


def gga(t, lat=LAT1, lon=LON1, quality=4, diff_age=0.8, alt=134.0, sep=-34.0):
    return Gga(t_s=t, lat_deg=lat, lon_deg=lon, quality=quality, sats=20, hdop=0.7, alt_msl_m=alt, geoid_sep_m=sep, diff_age_s=diff_age)


def heading(t, chi_b=300.0, pitch=0.0, **kw):
    fields = dict(
        sol_status="SOL_COMPUTED", pos_type="NARROW_INT", baseline_m=1.18, heading_deg=chi_b, pitch_deg=pitch,
        heading_sd_deg=0.1, pitch_sd_deg=0.2, sats_tracked=30, sats_used=20,
    )
    fields.update(kw)
    return UniHeading(t_s=t, **fields)


def front(**loc):
    return make_front_end(Config.model_validate({"localization": {"source": "dual", **loc}}))


def started(t=1.0):
    """A front end with one accepted pair at ``t`` (heading of the same epoch just after the GGA)."""
    fe = front()
    fe.feed(gga(t))
    fe.feed(heading(t + 0.002))
    assert fe.state(t + 0.01).valid
    return fe


def test_factory_default_is_dual():
    fe = make_front_end(Config())
    assert isinstance(fe, DualFrontEnd) and fe.source == "dual"


@pytest.mark.parametrize(
    "chi_b, alpha_b, delta, psi_deg",
    [
        # ANT2 left (alpha_b = -90): chi = chi_b + 90. Robot heading 30 deg -> chi_b 300 (notes §11.3.5),
        # psi = 90 - 30 = 60 deg.
        (300.0, -90.0, 0.0, 60.0),
        # facing east (chi 90): ANT2 is north of ANT1, chi_b = 0 -> psi = 0
        (0.0, -90.0, 0.0, 0.0),
        # facing north: ANT2 west, chi_b = 270 -> chi = 360 = 0 -> psi = 90 deg
        (270.0, -90.0, 0.0, 90.0),
        # facing south: chi_b = 90 -> chi = 180 -> psi = -90 deg
        (90.0, -90.0, 0.0, -90.0),
        # the notes' layout table: (120, 90, +2.5) -> chi 32.5 -> psi 57.5
        (120.0, 90.0, 2.5, 57.5),
        # facing west: chi 270, psi = 90 - 270 = -180 (wrap to [-pi, pi))
        (180.0, -90.0, 0.0, -180.0),
    ],
)
def test_dual_yaw_hand_values(chi_b, alpha_b, delta, psi_deg):
    _, psi = dual_yaw(chi_b, alpha_b, delta)
    assert psi == pytest.approx(math.radians(psi_deg), abs=1e-12)


def test_midpoint_hand_value_and_geometry():
    # notes §11.3.5: ANT1 (42, -76, 100), bearing 300, b = 1.18, pitch 0
    m = midpoint(42.0, -76.0, 100.0, 300.0, 0.0, 1.18)
    assert m.lat_deg == pytest.approx(42.0000026559, abs=1e-10)
    assert m.lon_deg == pytest.approx(-76.0000061672, abs=1e-10)
    assert m.h_m == pytest.approx(100.0)
    az, _, dist = GEOD.inv(-76.0, 42.0, m.lon_deg, m.lat_deg)
    assert dist == pytest.approx(0.59, abs=1e-8) and az % 360 == pytest.approx(300.0, abs=1e-7)
    # pitch 30 deg: r_h = 0.59 cos 30 = 0.510955 m, r_z = 0.59 sin 30 = 0.295 m
    m = midpoint(42.0, -76.0, 100.0, 90.0, math.radians(30.0), 1.18)
    _, _, dist = GEOD.inv(-76.0, 42.0, m.lon_deg, m.lat_deg)
    assert dist == pytest.approx(0.510955, abs=1e-6)
    assert m.h_m == pytest.approx(100.295)


def test_state_is_the_projected_midpoint_and_the_datum_is_set_once():
    fe = started()
    s = fe.state(1.01)
    assert s.psi_rad == pytest.approx(math.radians(60.0))
    d = fe.datum.datum  # the first accepted midpoint; ellipsoidal height 134 - 34 = 100
    assert (d.lat_deg, d.lon_deg, d.h_m) == (
        pytest.approx(42.0000026559, abs=1e-10), pytest.approx(-76.0000061672, abs=1e-10), pytest.approx(100.0))
    assert (s.x_m, s.y_m, s.z_m) == (pytest.approx(0.0, abs=1e-7), pytest.approx(0.0, abs=1e-7), pytest.approx(0.0))
    # robot 1 m further north (same heading): midpoint moves 1 m north, the datum does not
    lon2, lat2, _ = GEOD.fwd(LON1, LAT1, 0.0, 1.0)
    fe.feed(gga(1.1, lat=lat2, lon=lon2))
    fe.feed(heading(1.102, pitch=10.0))
    s = fe.state(1.11)
    assert s.valid
    # r_h shrinks by 0.59 (1 - cos 10) along the bearing 300 (unit vector (-sin 60, cos 60)), so the
    # midpoint moves back toward ANT1: +0.59 sin 60 (1 - cos 10) east, -0.295 (1 - cos 10) north
    assert s.x_m == pytest.approx(0.59 * math.sin(math.radians(60)) * (1 - math.cos(math.radians(10))), abs=2e-4)
    assert s.y_m == pytest.approx(1.0 - 0.295 * (1 - math.cos(math.radians(10))), abs=2e-4)
    assert s.z_m == pytest.approx(0.59 * math.sin(math.radians(10)), abs=1e-6)
    assert fe.datum.datum == d


GATE_CASES = [
    ("rtk_fixed", dict(quality=5), {}),
    ("diff_age", dict(diff_age=3.2), {}),
    ("diff_age", dict(diff_age=None), {}),
    ("sol_status", {}, dict(sol_status="INSUFFICIENT_OBS")),
    ("pos_type", {}, dict(pos_type="NARROW_FLOAT")),
    ("pos_type", {}, dict(pos_type="L1_INT")),
    ("baseline", {}, dict(baseline_m=1.24)),
    ("baseline", {}, dict(baseline_m=1.12)),
    ("heading_sd", {}, dict(heading_sd_deg=1.05)),
    ("heading_sats", {}, dict(sats_used=5)),
]


@pytest.mark.parametrize("reason, gga_kw, heading_kw", GATE_CASES)
def test_each_message_gate_alone(reason, gga_kw, heading_kw):
    fe = started()
    fe.feed(gga(1.1, **gga_kw))
    fe.feed(heading(1.102, **heading_kw))
    s = fe.state(1.11)
    assert not s.valid and s.reasons == (reason,)
    # the last accepted pose is kept: a bad GGA leaves the 1.0 pose; a bad heading of epoch 1.1
    # arrives after its GGA, which had already been accepted with the (good) 1.002 heading
    assert s.t_s == (1.0 if gga_kw else 1.1)


def test_gates_at_their_limits_pass():
    fe = started()
    fe.feed(gga(1.1, diff_age=3.0))
    fe.feed(heading(1.102, baseline_m=1.23, heading_sd_deg=1.0, sats_used=6))
    assert fe.state(1.11).valid


def test_skew_alone_and_heading_age_alone_are_different_things():
    # skew: the paired heading arrived 0.25 s before its GGA; at 1.26 it is 0.26 s old (<= 0.3)
    fe = front()
    fe.feed(heading(1.0))
    fe.feed(gga(1.25))
    s_status = fe.status(1.26)
    assert s_status["reasons"] == ["skew"] and s_status["skew_s"] == pytest.approx(-0.25)
    assert fe.state(1.26) is None  # never accepted: no pose yet
    # heading age: pair 0.15 s apart (skew fine), evaluated when the heading is 0.31 s old
    fe = started()
    fe.feed(heading(1.85))
    fe.feed(gga(2.0))
    assert fe.state(2.0).valid
    s = fe.state(2.16)
    assert s.reasons == ("heading_age",)
    assert s.t_s == 2.0


def test_no_fix_and_no_heading():
    fe = front()
    assert fe.state(0.0) is None and fe.status(0.0)["reasons"] == ["no_fix"]
    fe.feed(gga(1.0))
    assert fe.status(1.0)["reasons"] == ["no_heading"]
    fe = started()
    assert fe.state(1.31).reasons == ("no_fix", "heading_age")  # the stream stopped


def test_pairing_uses_the_heading_of_the_same_epoch():
    fe = started()
    fe.feed(heading(1.202, chi_b=300.0))  # epoch 1.2 heading arrives before its GGA (rare)
    fe.feed(gga(1.3))  # paired with the 1.202 heading: skew 0.098
    assert fe.status(1.3)["skew_s"] == pytest.approx(-0.098)
    fe.feed(heading(1.301, chi_b=310.0))  # the same epoch's heading, just after: re-paired
    st = fe.status(1.31)
    assert st["skew_s"] == pytest.approx(0.001)
    assert fe.state(1.31).psi_rad == pytest.approx(math.radians(50.0))  # chi = 310 - (-90) = 40
    fe.feed(heading(1.401, chi_b=320.0))  # a later heading without a new GGA: not paired
    assert fe.status(1.41)["skew_s"] == pytest.approx(0.001)
    # a heading arriving long after its GGA does not replace a closer earlier one
    fe.feed(gga(1.45))  # paired with 1.401 (0.049 before)
    fe.feed(heading(1.52, chi_b=330.0))  # 0.07 after: farther than the one before
    assert fe.status(1.53)["skew_s"] == pytest.approx(-0.049)


def test_datum_waits_for_every_gate():
    fe = front()
    fe.feed(gga(1.0))
    fe.feed(heading(1.002, pos_type="NARROW_FLOAT"))
    assert not fe.datum.is_set and fe.state(1.01) is None
    fe.feed(gga(1.1, quality=5))
    fe.feed(heading(1.102))
    assert not fe.datum.is_set
    fe.feed(gga(1.2))
    fe.feed(heading(1.202))
    assert fe.datum.is_set and fe.state(1.21).valid


def test_surveyed_datum_and_alpha_from_config():
    fe = front(datum={"mode": "surveyed", "lat_deg": LAT1, "lon_deg": LON1, "h_m": 90.0}, dual={"alpha_b_deg": 0.0})
    fe.feed(gga(1.0))
    fe.feed(heading(1.0, chi_b=0.0))  # ANT2 in front, chi_b 0 -> facing north
    s = fe.state(1.0)
    assert s.psi_rad == pytest.approx(math.pi / 2)
    assert s.y_m == pytest.approx(0.59, abs=1e-4) and s.x_m == pytest.approx(0.0, abs=1e-6)
    assert s.z_m == pytest.approx(10.0)
