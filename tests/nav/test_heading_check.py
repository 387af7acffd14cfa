"""Heading vs course-over-ground plausibility check (nav.localization.heading_check)."""

import math

import pytest

from nav.config import HeadingCheck
from nav.localization.heading_check import HeadingCourseCheck

DT = 0.1  # fixes at 10 Hz


def drive(check, n, speed=1.0, course_deg=0.0, heading_deg=None, yaw_rate_degps=0.0, t0=0.0, x0=0.0, y0=0.0):
    """Feed ``n`` fixes moving along ``course_deg`` (ENU, from east) with a reported heading."""
    flags = []
    c = math.radians(course_deg)
    for k in range(n):
        t = t0 + k * DT
        x, y = x0 + speed * t * math.cos(c), y0 + speed * t * math.sin(c)
        h = course_deg if heading_deg is None else heading_deg
        psi = math.radians(h + yaw_rate_degps * t)
        flags.append((t, check.update(x, y, psi, t)))
    return flags


def first_true(flags):
    return next((t for t, f in flags if f), None)


def test_agreeing_heading_never_fails():
    c = HeadingCourseCheck(HeadingCheck())
    flags = drive(c, 100, course_deg=37.0)
    assert first_true(flags) is None
    assert c.status()["evaluated"] and c.status()["disagreement_deg"] == pytest.approx(0.0, abs=1e-9)


def test_disagreement_beyond_10_deg_for_2_s_fails_and_clears():
    c = HeadingCourseCheck(HeadingCheck())
    # course east, heading 15 deg off. First comparison at t = 0.3 (0.3 m baseline at 1 m/s);
    # it must disagree for 2 s -> failing from t = 2.3, not before.
    flags = drive(c, 40, course_deg=0.0, heading_deg=15.0)
    assert first_true(flags) == pytest.approx(2.3)
    assert c.failing
    # agreeing again: cleared at the first agreeing comparison
    flags = drive(c, 10, course_deg=0.0, heading_deg=0.0, t0=4.0, x0=0.0)
    # while the baseline fix (>= 0.3 m back) still carries the old heading, a 15 deg change over
    # ~0.3 s reads as turning: no verdict; once both ends agree (4.3 or, with float rounding of
    # the 0.3 m baseline, 4.4) the flag clears
    assert [f for t, f in flags if t < 4.25] == [True, True, True]
    assert not any(f for t, f in flags if t > 4.35)


def test_small_disagreement_and_just_inside_the_limit_pass():
    for off in (5.0, 9.9):
        c = HeadingCourseCheck(HeadingCheck())
        assert first_true(drive(c, 60, course_deg=90.0, heading_deg=90.0 + off)) is None


def test_turning_and_slow_motion_give_no_verdict():
    cfg = HeadingCheck()
    c = HeadingCourseCheck(cfg)
    # turning at 5 deg/s (0.087 rad/s > 0.05): heading 40 deg off the course but no comparison
    flags = drive(c, 60, course_deg=0.0, heading_deg=40.0, yaw_rate_degps=5.0)
    assert first_true(flags) is None and c.status()["why"] == "turning"
    # creeping at 0.2 m/s: no comparison
    c = HeadingCourseCheck(cfg)
    assert first_true(drive(c, 60, speed=0.2, course_deg=0.0, heading_deg=90.0)) is None
    assert c.status()["why"] == "slow"


def test_verdict_holds_while_standing():
    c = HeadingCourseCheck(HeadingCheck())
    drive(c, 40, heading_deg=30.0)
    assert c.failing
    for k in range(30):  # standing still: no comparison, the flag stays
        t = 4.0 + k * DT
        assert c.update(3.9, 0.0, math.radians(30.0), t) is True


def test_reverse_with_feedback_is_not_a_heading_error():
    # Reversing east (course 0) while facing west (heading 180): with feedback saying v < 0
    # the course is flipped and the heading agrees; without it, it is a 180 deg disagreement.
    c = HeadingCourseCheck(HeadingCheck())
    flags = []
    for k in range(40):
        t = k * DT
        c.note_speed(-1.0, t)
        flags.append((t, c.update(-t, 0.0, 0.0, t)))  # moving west, facing east -> backwards
    assert first_true(flags) is None
    c = HeadingCourseCheck(HeadingCheck())
    flags = [(k * DT, c.update(-k * DT, 0.0, 0.0, k * DT)) for k in range(40)]
    assert first_true(flags) == pytest.approx(2.3)


def test_same_epoch_is_replaced_not_added():
    c = HeadingCourseCheck(HeadingCheck())
    drive(c, 10)
    c.update(0.9, 0.0, 0.0, 0.9)  # the same epoch again (re-paired heading)
    assert len(c._fixes) == 10


def test_disabled_check_never_fails():
    c = HeadingCourseCheck(HeadingCheck(enabled=False))
    assert first_true(drive(c, 60, heading_deg=90.0)) is None
