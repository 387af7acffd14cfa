"""Conventions of nav.geo, nav.path and nav.schedule against values worked out by hand.

Paper eqs. (heading-conversion), (projection), (projection-on-path), (cte), (heading-error),
(hybrid), the completion rule (r_g strict, s >= 1) and the shared speed schedule.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from nav.config import CommonControl, Hybrid
from nav.geo import WGS84, GeoPoint, Projection, SessionDatum, forward_geodesic, heading_to_yaw, wrap, yaw_to_heading
from nav.path import Route, Segment, segment_class, segment_complete, segment_errors
from nav.schedule import scheduled_speed

PI = math.pi
R2 = math.sqrt(2.0)

# ---------------------------------------------------------------- wrap and heading conversion


@pytest.mark.parametrize(
    "angle, expected",
    [
        (0.0, 0.0),
        (PI, -PI),  # the range is half-open: +pi maps to -pi
        (-PI, -PI),
        (3 * PI, -PI),
        (-3 * PI, -PI),
        (2 * PI, 0.0),
        (PI / 2, PI / 2),
        (-3 * PI / 2, PI / 2),  # -270 deg == +90 deg
        (3 * PI / 2, -PI / 2),
        (7.0, 7.0 - 2 * PI),
        (-7.0, -7.0 + 2 * PI),
    ],
)
def test_wrap_hand_values(angle, expected):
    assert wrap(angle) == pytest.approx(expected, abs=1e-12)


def test_wrap_just_below_minus_pi_stays_in_range():
    # (a + pi) is -4.4e-16 here; the float mod rounds up to 2pi, which gave +pi before the fix.
    a = math.nextafter(-PI, -math.inf)
    assert -PI <= wrap(a) < PI


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_wrap_range_and_congruence(a):
    w = wrap(a)
    assert -PI <= w < PI
    k = (a - w) / (2 * PI)
    assert k == pytest.approx(round(k), abs=1e-6)


@pytest.mark.parametrize(
    "chi_deg, psi_rad",
    [
        (0.0, PI / 2),  # north -> +y
        (90.0, 0.0),  # east -> +x
        (180.0, -PI / 2),  # south
        (270.0, -PI),  # west: pi/2 - 3pi/2 = -pi, already in range
        (45.0, PI / 4),  # north-east
        (315.0, 3 * PI / 4),  # north-west: pi/2 - 7pi/4 = -5pi/4 -> +3pi/4
    ],
)
def test_heading_conversion(chi_deg, psi_rad):
    chi = math.radians(chi_deg)
    assert heading_to_yaw(chi) == pytest.approx(psi_rad, abs=1e-12)
    assert yaw_to_heading(heading_to_yaw(chi)) == pytest.approx(chi % (2 * PI), abs=1e-12)


def test_yaw_to_heading_range_at_north():
    # psi just above pi/2 -> chi a hair below 0 -> must stay in [0, 2pi)
    for k in range(1, 40):
        chi = yaw_to_heading(PI / 2 + k * 1e-17)
        assert 0.0 <= chi < 2 * PI


# ---------------------------------------------------------------- projection and datum

DATUM = GeoPoint(42.877020000, -77.031150000, 150.0)  # the simulator's start (Geneva, NY)


@pytest.mark.parametrize("azimuth_deg", [0.0, 37.0, 90.0, 135.0, 180.0, 225.0, 270.0, 333.0])
def test_projection_round_trip_5km(azimuth_deg):
    proj = Projection(DATUM)
    lat, lon = forward_geodesic(DATUM.lat_deg, DATUM.lon_deg, azimuth_deg, 5000.0)
    x, y = proj.to_enu(lat, lon)
    # k0 = 1 at the datum: the plane distance equals the geodesic one to the TM scale error
    # x^2 / (2 R^2) ~ 3e-7 at 5 km, i.e. ~1.5 mm.
    assert math.hypot(x, y) == pytest.approx(5000.0, abs=0.01)
    # ENU: x east, y north, so the bearing of (x, y) is the azimuth (to meridian convergence,
    # ~ dlon * sin(lat) = 0.06 deg * 0.68 ~ 0.04 deg here).
    assert math.degrees(math.atan2(x, y)) % 360.0 == pytest.approx(azimuth_deg, abs=0.1)
    lat2, lon2 = proj.to_geo(x, y)
    _, _, back_m = WGS84.inv(lon, lat, lon2, lat2)
    assert back_m < 1e-3
    x2, y2 = proj.to_enu(lat2, lon2)
    assert math.hypot(x2 - x, y2 - y) < 1e-3


def test_projection_axes():
    proj = Projection(DATUM)
    assert proj.to_enu(DATUM.lat_deg, DATUM.lon_deg) == pytest.approx((0.0, 0.0), abs=1e-6)
    # Due north stays on the central meridian: x = 0 exactly (to float noise).
    x, y = proj.to_enu(*forward_geodesic(DATUM.lat_deg, DATUM.lon_deg, 0.0, 100.0))
    assert x == pytest.approx(0.0, abs=1e-6) and y == pytest.approx(100.0, abs=1e-4)
    # Due east: x = +100, y >= 0 tiny (the geodesic bends toward the equator: y < 0 by ~0.1 mm).
    x, y = proj.to_enu(*forward_geodesic(DATUM.lat_deg, DATUM.lon_deg, 90.0, 100.0))
    assert x == pytest.approx(100.0, abs=1e-4) and abs(y) < 0.01


def test_session_datum_is_immutable():
    first = GeoPoint(42.0, -77.0, 100.0)
    later = GeoPoint(42.001, -77.001, 101.0)
    sd = SessionDatum()
    assert not sd.is_set and sd.projection is None
    assert sd.offer(first) is True
    proj = sd.projection
    xy_before = proj.to_enu(42.0005, -77.0005)
    assert sd.offer(later) is False  # a later fix (quality change, reconnection) is ignored
    assert sd.datum == first and sd.projection is proj
    assert proj.to_enu(42.0005, -77.0005) == xy_before
    with pytest.raises(AttributeError):
        sd.datum = later  # type: ignore[misc]
    with pytest.raises(AttributeError):
        proj.datum = later  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        first.lat_deg = 0.0  # type: ignore[misc]


def test_surveyed_datum_is_set_at_construction():
    sd = SessionDatum(surveyed=DATUM)
    assert sd.is_set and sd.datum == DATUM
    assert sd.offer(GeoPoint(0.0, 0.0)) is False


# ---------------------------------------------------------------- e_y sign, eq. (cte)

# Each row: a directed segment placed in one of the four quadrants (start p0, direction),
# a robot offset from a point on the segment, and the hand value of e_y (positive = left).
# Left of travel is the direction rotated +90 deg: E -> N, N -> W, W -> S, S -> E.
_QUADRANT_ORIGINS = [(100.0, 50.0), (-100.0, 50.0), (-100.0, -50.0), (100.0, -50.0)]
_CASES = [
    # heading, unit direction, left unit normal
    ("E", (1.0, 0.0), (0.0, 1.0)),
    ("N", (0.0, 1.0), (-1.0, 0.0)),
    ("W", (-1.0, 0.0), (0.0, -1.0)),
    ("S", (0.0, -1.0), (1.0, 0.0)),
    ("NE", (1 / R2, 1 / R2), (-1 / R2, 1 / R2)),
    ("NW", (-1 / R2, 1 / R2), (-1 / R2, -1 / R2)),
    ("SW", (-1 / R2, -1 / R2), (1 / R2, -1 / R2)),
    ("SE", (1 / R2, -1 / R2), (1 / R2, 1 / R2)),
]


@pytest.mark.parametrize("origin", _QUADRANT_ORIGINS)
@pytest.mark.parametrize("label, u, n", _CASES, ids=[c[0] for c in _CASES])
@pytest.mark.parametrize("side_m", [0.4, -0.7])
def test_cross_track_sign(origin, label, u, n, side_m):
    x0, y0 = origin
    seg = Segment(x0, y0, x0 + 10 * u[0], y0 + 10 * u[1])
    # 3 m along the segment, side_m along the left normal.
    x = x0 + 3 * u[0] + side_m * n[0]
    y = y0 + 3 * u[1] + side_m * n[1]
    err = segment_errors(seg, x, y, 0.0)
    assert err.e_y_m == pytest.approx(side_m, abs=1e-9)
    assert err.s == pytest.approx(0.3, abs=1e-12)
    assert (err.x_hat_m, err.y_hat_m) == pytest.approx((x0 + 3 * u[0], y0 + 3 * u[1]), abs=1e-9)


def test_cross_track_explicit_examples():
    # Reference notes Sec. 11.8 on (0,0)->(10,0).
    seg = Segment(0.0, 0.0, 10.0, 0.0)
    e = segment_errors(seg, 2.0, 0.5, 0.1)
    assert (e.e_y_m, e.e_psi_rad, e.progress) == pytest.approx((0.5, -0.1, 0.2))
    assert e.dist_to_goal_m == pytest.approx(math.hypot(8.0, 0.5))  # 8.01561
    e = segment_errors(seg, 2.0, -0.5, -0.2)
    assert (e.e_y_m, e.e_psi_rad) == pytest.approx((-0.5, 0.2))
    e = segment_errors(seg, -1.0, 0.0, 0.0)
    assert (e.s, e.progress, e.dist_to_goal_m) == pytest.approx((-0.1, 0.0, 11.0))
    # Heading north-west segment (0,0)->(-3,4): L = 5, psi_i = atan2(4,-3) = 2.2143 rad.
    # Robot at (0, 5): s = (0*-3 + 5*4)/25 = 0.8 -> p_hat = (-2.4, 3.2);
    # e_y = (dx (y - y_hat) - dy (x - x_hat)) / L = (-3*1.8 - 4*2.4)/5 = -3.0 (right side).
    e = segment_errors(Segment(0.0, 0.0, -3.0, 4.0), 0.0, 5.0, 2.0)
    assert (e.s, e.x_hat_m, e.y_hat_m, e.e_y_m) == pytest.approx((0.8, -2.4, 3.2, -3.0))
    assert e.e_psi_rad == pytest.approx(math.atan2(4.0, -3.0) - 2.0)


@pytest.mark.parametrize(
    "seg_heading, psi, expected",
    [
        (0.0, 0.3, -0.3),  # robot turned left of the path -> negative e_psi (turn right)
        (PI / 2, 0.0, PI / 2),
        (PI, -PI + 0.1, -0.1),  # across the +-pi cut: pi - (-pi + 0.1) = 2pi - 0.1 -> -0.1
        (-PI / 2, PI / 2, -PI),  # exactly opposite -> -pi (half-open range)
    ],
)
def test_heading_error_wraps(seg_heading, psi, expected):
    seg = Segment(0.0, 0.0, 10 * math.cos(seg_heading), 10 * math.sin(seg_heading))
    assert segment_errors(seg, 1.0, 1.0, psi).e_psi_rad == pytest.approx(expected, abs=1e-9)


# ---------------------------------------------------------------- completion


def test_completion_by_goal_radius_is_strict():
    r_g = CommonControl().goal_radius_m
    seg = Segment(-10.0, 0.0, 0.0, 0.0)
    # Distance exactly r_g (0 - (-0.3) == 0.3 in floats) with s = 0.97 < 1: not complete.
    assert not segment_complete(seg, -r_g, 0.0, r_g)
    assert segment_complete(seg, -0.2999, 0.0, r_g)
    # Reference notes Sec. 11.8 on (0,0)->(10,0).
    seg = Segment(0.0, 0.0, 10.0, 0.0)
    assert segment_complete(seg, 9.75, 0.0, r_g)  # 0.25 m < 0.30, s = 0.975
    assert not segment_complete(seg, 9.69, 0.1, r_g)  # hypot(0.31, 0.1) = 0.326 m
    assert segment_complete(seg, 9.9, 0.25, r_g)  # hypot(0.1, 0.25) = 0.269 m


def test_completion_by_endpoint_plane():
    r_g = CommonControl().goal_radius_m
    seg = Segment(0.0, 0.0, 10.0, 0.0)
    assert segment_complete(seg, 11.0, 0.2, r_g)  # s = 1.1 (overshoot): complete
    assert segment_complete(seg, 10.0, 5.0, r_g)  # s = 1 exactly, 5 m off: complete (s >= 1)
    assert not segment_complete(seg, 9.999, 5.0, r_g)  # s = 0.9999, far: not yet
    # A diagonal segment: the plane is perpendicular to d through p1.
    seg = Segment(0.0, 0.0, 3.0, 4.0)  # L = 5
    # (7, 1): s = (21 + 4)/25 = 1.0 -> complete; (6, 1): s = 22/25 = 0.88, dist 4.24 -> not.
    assert segment_complete(seg, 7.0, 1.0, r_g)
    assert not segment_complete(seg, 6.0, 1.0, r_g)


def test_route_inserts_waypoint_zero():
    route = Route((1.0, 1.0), [(1.0, 4.0), (5.0, 4.0)])
    assert route.points[0] == (1.0, 1.0)
    assert route.segment_count == 2 and route.target_segment_count == 1
    assert [s.length_m for s in route.segments] == [3.0, 4.0]
    assert route.length_m == 7.0
    with pytest.raises(ValueError):
        Route((0.0, 0.0), [])


# ---------------------------------------------------------------- eq. (hybrid) classes


@pytest.mark.parametrize(
    "length_m, expected",
    [
        (0.0, "nmpc"),
        (2.999999, "nmpc"),
        (3.0, "nmpc"),  # L <= 3 m
        (math.nextafter(3.0, 4.0), "pp"),
        (3.000001, "pp"),
        (14.999999, "pp"),
        (math.nextafter(15.0, 0.0), "pp"),
        (15.0, "pid"),  # L >= 15 m
        (15.000001, "pid"),
        (199.0, "pid"),
    ],
)
def test_hybrid_class_boundaries(length_m, expected):
    assert segment_class(length_m, Hybrid()) == expected


def test_hybrid_class_of_segments():
    # 3-4-5 triangles give exact lengths: (1.8, 2.4) -> 3.0, (9, 12) -> 15.0.
    assert segment_class(Segment(0.0, 0.0, 1.8, 2.4).length_m, Hybrid()) == "nmpc"
    assert segment_class(Segment(0.0, 0.0, 9.0, 12.0).length_m, Hybrid()) == "pid"
    assert segment_class(Segment(0.0, 0.0, 9.0, 11.99).length_m, Hybrid()) == "pp"


# ---------------------------------------------------------------- speed schedule


def _v_d(common, seg, x, y=0.0):
    return scheduled_speed(common, seg, segment_errors(seg, x, y, 0.0))


@pytest.mark.parametrize(
    "x, y, expected",
    [
        # (0,0)->(10,0); v_ref 1, start ramp 2 m from 0.5, terminal ramp 3 m, floor 0.2.
        (0.0, 0.0, 0.5),  # f_start = 0.5, f_goal = 1
        (1.0, 0.0, 0.75),  # f_start = 0.5 + 0.5 * 1/2
        (-1.0, 0.0, 0.5),  # behind the start: progress clamps to 0
        (2.0, 0.0, 1.0),
        (5.0, 0.0, 1.0),
        (8.5, 0.0, 0.5),  # f_goal = 1.5/3
        (8.5, 0.8, math.hypot(1.5, 0.8) / 3.0),  # Euclidean robot -> endpoint: 1.7/3 = 0.5667
        (9.7, 0.0, 0.2),  # f_goal = 0.1 -> floor 0.2
        (12.0, 0.0, 2.0 / 3.0),  # past the end: progress 1 (f_start 1), 2 m from p1 again
    ],
)
def test_schedule_hand_values(x, y, expected):
    common = CommonControl()
    seg = Segment(0.0, 0.0, 10.0, 0.0)
    assert _v_d(common, seg, x, y) == pytest.approx(expected, abs=1e-12)


def test_schedule_one_floor_on_the_product():
    common = CommonControl()
    seg = Segment(0.0, 0.0, 1.0, 0.0)
    # At 0.5 m: f_start = 0.5 + 0.5 * 0.25 = 0.625, f_goal = 0.5 / 3 = 0.1667,
    # product 0.1042 -> the single floor gives 0.2 (a floor per factor would give 0.125).
    assert _v_d(common, seg, 0.5) == pytest.approx(0.2, abs=1e-12)
    seg = Segment(0.0, 0.0, 2.0, 0.0)
    # At 1 m: f_start = 0.75, f_goal = 1/3 -> 0.25 (above the floor).
    assert _v_d(common, seg, 1.0) == pytest.approx(0.25, abs=1e-12)


def test_schedule_scales_with_v_ref_and_ramps_can_be_disabled():
    seg = Segment(0.0, 0.0, 10.0, 0.0)
    common = CommonControl(v_ref_mps=0.8)
    assert _v_d(common, seg, 1.0) == pytest.approx(0.8 * 0.75)
    assert _v_d(common, seg, 9.7) == pytest.approx(0.8 * 0.2)
    flat = CommonControl(start_ramp_m=0.0, terminal_ramp_m=0.0)
    assert _v_d(flat, seg, 0.0) == 1.0 and _v_d(flat, seg, 9.9) == 1.0
