"""The mission follower's state machine, on hand-made routes with hand-worked numbers.

Route used throughout (ENU metres): waypoints w1 = (0, 0), w2 = (10, 0), w3 = (10, 5), so target
segment 1 runs east along y = 0 and segment 2 north along x = 10. A robot starting at (-2, 0)
gets the connector (-2, 0) -> (0, 0) as segment 0; the mission's arc length is then
2 (connector) + 10 + 5.
"""

from __future__ import annotations

import math

import pytest

from nav.config import Config
from nav.controllers.base import ControllerError
from nav.follower import Follower
from nav.follower_types import FollowerError
from nav.types import ControlOutput, State

CFG = Config()
WPS = [(0.0, 0.0), (10.0, 0.0), (10.0, 5.0)]


class FakeController:
    """Stand-in law: a fixed command; records resets and inputs."""

    name = "fake"

    def __init__(self, v=0.5, w=0.1, diag=None):
        self.v, self.w, self.diag = v, w, diag or {}
        self.resets = 0
        self.inputs = []

    def reset(self):
        self.resets += 1

    def compute(self, inp):
        self.inputs.append(inp)
        return ControlOutput(self.v, self.w, dict(self.diag))


def st(x, y, psi, t, valid=True, reasons=()):
    return State(x, y, psi, t_s=t, valid=valid, reasons=reasons)


def started(ctrl=None, wps=WPS, **kw):
    f = Follower(CFG.control, CFG.safety.runs)
    ctrl = ctrl or FakeController()
    f.start(wps, ctrl, **kw)
    return f, ctrl


def transitions(res):
    return [(e.from_phase, e.to_phase, e.reason) for e in res.events if e.kind == "transition"]


def completions(res):
    return [(e.index, e.segments_done) for e in res.events if e.kind == "segment_complete"]


def test_idle_is_zero_and_silent():
    f = Follower(CFG.control, CFG.safety.runs)
    r = f.step(st(0, 0, 0, 0.0), 0.0)
    assert (r.v_mps, r.w_radps, r.phase, r.controller, r.events) == (0.0, 0.0, "idle", "none", ())
    assert not f.engaged


def test_waiting_until_a_valid_fresh_state_then_connector_is_segment_zero():
    f, ctrl = started()
    r = f.step(None, 0.0)
    assert r.phase == "waiting" and (r.v_mps, r.w_radps) == (0.0, 0.0)
    assert transitions(r) == [("idle", "waiting", "start")]  # operator events arrive with the next step
    assert r.events[0].t_s == 0.0
    assert f.step(st(-2, 0, 0, 0.1, valid=False, reasons=("rtk_fixed",)), 0.1).phase == "waiting"
    assert f.step(st(-2, 0, 0, 0.0), 0.3).phase == "waiting"  # 0.3 s old > 0.25 s
    # valid and fresh; heading 0 along the connector (-2,0)->(0,0): e_psi = 0 < 0.10 -> tracking now
    r = f.step(st(-2, 0, 0, 0.4), 0.4)
    assert transitions(r) == [("waiting", "aligning", "route_ready"), ("aligning", "tracking", "aligned")]
    assert (r.phase, r.segment, r.controller, r.segments_done, r.segment_count) == ("tracking", 0, "fake", 0, 2)
    assert (r.v_mps, r.w_radps) == (0.5, 0.1)
    assert r.e_y_m == 0.0 and r.along_m == 0.0
    assert f.mission_route.points[0] == (-2.0, 0.0)  # waypoint zero = where the robot stood
    assert ctrl.resets >= 1 and ctrl.inputs[-1].segment.length_m == 2.0
    # scheduled speed at the connector start: ramp 0.5 (start) * goal factor 2/3 = 1/3 > 0.2
    assert ctrl.inputs[-1].v_d_mps == pytest.approx(1.0 / 3.0)


def test_alignment_turn_then_tracking_then_segments_complete_and_finish():
    f, ctrl = started()
    # facing north at (-2, 0): e_psi = wrap(0 - pi/2) = -1.5708 -> turn at the 0.5 rad/s cap, v = 0
    r = f.step(st(-2, 0, math.pi / 2, 0.0), 0.0)
    assert (r.phase, r.controller, r.v_mps, r.w_radps) == ("aligning", "alignment_turn", 0.0, -0.5)
    assert r.e_psi_rad == pytest.approx(-math.pi / 2)
    assert ctrl.inputs == []
    # 0.05 rad off: aligned -> tracking in the same cycle
    r = f.step(st(-2, 0, 0.05, 0.1), 0.1)
    assert r.phase == "tracking" and r.controller == "fake" and ctrl.inputs
    resets_before = ctrl.resets
    # 0.25 m before w1: inside r_g = 0.30 -> connector complete, segment 1 starts (aligned at once)
    r = f.step(st(-0.25, 0.0, 0.0, 0.2), 0.2)
    assert completions(r) == [(0, 0)]
    assert transitions(r) == [("tracking", "aligning", "segment_complete"), ("aligning", "tracking", "aligned")]
    assert (r.segment, r.segments_done) == (1, 0)
    assert ctrl.resets == resets_before + 1  # reset at the segment start
    # along on segment 1: connector 2 m + clip(s)=0 -> 2.0
    assert r.along_m == 2.0
    # mid-segment: along = 2 + 5, e_y = +0.2 (left of an eastward segment)
    r = f.step(st(5.0, 0.2, 0.0, 0.3), 0.3)
    assert r.along_m == pytest.approx(7.0) and r.e_y_m == pytest.approx(0.2)
    # 9.75 m: complete; segment 2 heads north from (10, 0); the robot west of it is on its left
    r = f.step(st(9.75, 0.0, 0.0, 0.4), 0.4)
    assert completions(r) == [(1, 1)]
    assert (r.phase, r.segment, r.segments_done, r.controller) == ("aligning", 2, 1, "alignment_turn")
    assert r.e_y_m == pytest.approx(0.25) and r.e_psi_rad == pytest.approx(math.pi / 2)
    assert r.w_radps == 0.5
    # past the endpoint plane of segment 2 (s >= 1) though 0.5 m to the side: complete -> finished
    r = f.step(st(10.5, 5.0, math.pi / 2, 0.5), 0.5)
    assert completions(r) == [(2, 2)]
    assert transitions(r)[-1] == ("aligning", "finished", "route_complete")
    assert (r.phase, r.v_mps, r.w_radps, r.segments_done) == ("finished", 0.0, 0.0, 2)
    assert not f.engaged
    assert f.step(st(10.5, 5.0, 0, 0.6), 0.6).phase == "finished"


def test_robot_already_at_w1_passes_the_connector_without_turning():
    f, _ = started()
    # at w1 facing east: the connector (0,0)->(0,0) is complete at once, segment 1 is aligned
    r = f.step(st(0.1, 0.0, 0.0, 0.0), 0.0)
    assert completions(r) == [(0, 0)]
    assert (r.phase, r.segment) == ("tracking", 1)


def test_stale_state_holds_then_continues_after_the_debounce():
    f, ctrl = started()
    f.step(st(-2, 0, 0, 0.0), 0.0)
    r = f.step(st(-1.5, 0, 0, 0.7), 1.0)  # 0.3 s old
    assert (r.phase, r.reason, r.v_mps, r.w_radps) == ("holding", "stale_state", 0.0, 0.0)
    assert transitions(r) == [("tracking", "holding", "stale_state")]
    resets = ctrl.resets
    # valid from t = 1.1; debounce 1.0 s: still holding at 2.0, continuing at 2.1
    for t in (1.1, 1.5, 2.0):
        assert f.step(st(-1.5, 0, 0, t), t).phase == "holding"
    r = f.step(st(-1.5, 0, 0, 2.1), 2.1)
    assert transitions(r) == [("holding", "tracking", "localization_restored")]
    assert (r.phase, r.v_mps) == ("tracking", 0.5)
    assert ctrl.resets == resets + 1  # no stale integrals/warm starts after standing still


def test_flickering_localization_restarts_the_debounce_and_pauses_after_10s():
    f, _ = started()
    f.step(st(-2, 0, 0, 0.0), 0.0)
    r = f.step(st(-2, 0, 0, 1.0, valid=False, reasons=("rtk_fixed", "diff_age")), 1.0)
    assert (r.phase, r.reason) == ("holding", "rtk_fixed,diff_age")
    f.step(st(-2, 0, 0, 1.5), 1.5)  # valid 0.5 s ...
    f.step(st(-2, 0, 0, 2.0), 2.0)
    assert f.step(st(-2, 0, 0, 2.1, valid=False), 2.1).phase == "holding"  # ... lost again
    assert f.step(st(-2, 0, 0, 2.6), 2.6).phase == "holding"  # debounce starts over at 2.6
    assert f.step(st(-2, 0, 0, 3.5), 3.5).phase == "holding"
    assert f.step(st(-2, 0, 0, 3.6), 3.6).phase == "tracking"
    # a long dropout: 10 s after entering holding the run pauses and waits for the operator
    f.step(st(-2, 0, 0, 4.0, valid=False), 4.0)
    assert f.step(None, 14.0).phase == "holding"
    r = f.step(None, 14.1)
    assert (r.phase, r.reason) == ("paused", "localization_lost")
    assert transitions(r) == [("holding", "paused", "localization_lost")]
    assert f.step(st(-2, 0, 0, 15.0), 15.0).phase == "paused"  # valid again: still paused
    f.resume()
    r = f.step(st(-2, 0, 0, 15.1), 15.1)
    assert transitions(r)[:2] == [("paused", "waiting", "operator_resume"), ("waiting", "aligning", "route_ready")]
    assert r.phase == "tracking"


def test_cross_track_abort_is_latched_until_the_operator_acts():
    f, _ = started()
    f.step(st(0.1, 0, 0, 0.0), 0.0)  # on segment 1
    r = f.step(st(5.0, 1.2, 0.0, 0.1), 0.1)
    assert (r.phase, r.reason, r.v_mps, r.w_radps) == ("aborted", "cross_track", 0.0, 0.0)
    assert r.e_y_m == pytest.approx(1.2)
    # back within 1 m: still aborted (the reference would drive on by itself, departure #15)
    r = f.step(st(5.0, 0.5, 0.0, 0.2), 0.2)
    assert r.phase == "aborted" and r.v_mps == 0.0
    assert f.engaged
    with pytest.raises(FollowerError):
        f.start(WPS, FakeController())
    # resume from 1.2 m off: a connector to the nearest point (5, 0) of segment 1, reported as 0
    f.resume()
    r = f.step(st(5.0, 1.2, -math.pi / 2, 0.3), 0.3)
    assert (r.phase, r.segment, r.segments_done) == ("tracking", 0, 0)
    assert r.e_y_m == 0.0  # against the connector, not the target line
    assert r.along_m == pytest.approx(5.1)  # mission coordinate of (5, 0): connector 0.1 + 5
    # within r_g of (5, 0): connector done, segment 1 continues from there (the full segment)
    r = f.step(st(5.0, 0.25, -math.pi / 2, 0.4), 0.4)
    assert completions(r) == [(0, 0)]
    assert (r.phase, r.segment, r.controller) == ("aligning", 1, "alignment_turn")
    assert r.e_y_m == pytest.approx(0.25) and r.along_m == pytest.approx(5.1)


def test_pause_on_the_line_resumes_the_same_segment_without_a_connector():
    f, ctrl = started()
    f.step(st(0.1, 0, 0, 0.0), 0.0)
    f.step(st(5.0, 0.1, 0.0, 0.1), 0.1)
    f.pause()
    r = f.step(st(5.0, 0.1, 0.0, 0.2), 0.2)
    assert transitions(r) == [("tracking", "paused", "operator_pause")]
    assert (r.phase, r.reason, r.v_mps) == ("paused", "operator_pause", 0.0)
    f.pause()  # idempotent
    f.resume(st(5.2, 0.1, 0.0, 0.3))
    r = f.step(st(5.2, 0.1, 0.0, 0.3), 0.3)
    assert (r.phase, r.segment, r.segments_done) == ("tracking", 1, 0)
    assert completions(r) == []
    assert r.along_m == pytest.approx(5.3) and r.e_y_m == pytest.approx(0.1)  # 0.1 + 5.2
    assert ctrl.inputs[-1].segment.length_m == 10.0  # the mission's own segment 1


def test_pause_on_the_first_connector_resumes_towards_w1():
    f, _ = started()
    f.step(st(-2, 0, 0, 0.0), 0.0)
    f.pause()
    f.step(st(-1, 0, 0, 0.1), 0.1)
    f.resume()
    # pushed aside meanwhile to (-1, 1): a new connector (-1,1)->(0,0); along on the original one
    r = f.step(st(-1, 1, -math.pi / 4, 0.2), 0.2)
    assert (r.segment, r.phase) == (0, "tracking")
    assert r.along_m == pytest.approx(1.0)  # projection of (-1,1) on (-2,0)->(0,0)


def test_restart_resume_rejoins_segment_k_and_never_drives_back():
    # persisted segments_done = 1 -> first_target = 2; the robot stands at (10, 2) on segment 2
    f, ctrl = started(first_target=2)
    r = f.step(st(10.0, 2.0, math.pi / 2, 0.0), 0.0)
    assert (r.phase, r.segment, r.segments_done) == ("tracking", 2, 1)
    # origin unknown -> w1 (a zero-length connector): along = 10 + 2
    assert r.along_m == pytest.approx(12.0)
    assert ctrl.inputs[-1].segment.length_m == 5.0
    # with the original start passed in, along stays on the original route: 2 + 10 + 2
    f, _ = started(first_target=2, origin_xy=(-2.0, 0.0))
    assert f.step(st(10.0, 2.0, math.pi / 2, 0.0), 0.0).along_m == pytest.approx(14.0)


def test_restart_resume_behind_segment_start_gets_a_connector_to_its_start():
    f, _ = started(first_target=2)
    r = f.step(st(10.0, -3.0, math.pi / 2, 0.0), 0.0)  # nearest clamped point of segment 2 is (10, 0)
    assert (r.segment, r.phase, r.segments_done) == (0, "tracking", 1)
    assert r.along_m == pytest.approx(10.0)
    r = f.step(st(10.0, -0.2, math.pi / 2, 0.1), 0.1)
    assert completions(r) == [(0, 1)] and r.segment == 2


def test_resume_with_everything_done_finishes():
    f, _ = started(first_target=3)
    r = f.step(st(10, 5, 0, 0.0), 0.0)
    assert r.phase == "finished" and r.segments_done == 2


def test_operator_abort_is_final():
    f, _ = started()
    f.step(st(0.1, 0, 0, 0.0), 0.0)
    f.abort()
    r = f.step(st(0.2, 0, 0, 0.1), 0.1)
    assert transitions(r) == [("tracking", "aborted", "operator_abort")]
    assert r.phase == "aborted" and r.v_mps == 0.0 and not f.engaged
    with pytest.raises(FollowerError):
        f.resume()
    f.start(WPS, FakeController())  # a new run may start
    assert f.phase == "waiting"


def test_bad_missions_and_actions_are_refused():
    f = Follower(CFG.control, CFG.safety.runs)
    with pytest.raises(FollowerError):
        f.pause()
    with pytest.raises(FollowerError):
        f.start([], FakeController())
    with pytest.raises(FollowerError):
        f.start([(0, 0), (math.nan, 1)], FakeController())
    with pytest.raises(FollowerError):
        f.start(WPS, FakeController(), first_target=0)
    with pytest.raises(FollowerError):
        f.start(WPS, FakeController(), first_target=4)
    with pytest.raises(ControllerError, match="known controllers"):
        f.start(WPS, "lqr")


def test_controller_label_is_the_hybrid_constituent_and_last_cmd_reaches_the_law():
    f = Follower(CFG.control, CFG.safety.runs)
    f.start(WPS, "hybrid")
    r = f.step(st(0.1, 0.0, 0.0, 0.0), 0.0, last_cmd=(0.3, 0.0))
    assert (r.segment, r.controller) == (1, "pp")  # 10 m: 3 < L < 15 -> PP class
    r = f.step(st(9.75, 0.0, math.pi / 2, 0.1), 0.1)
    assert (r.segment, r.controller) == (2, "pp")  # 5 m
    f2, ctrl = started()
    f2.step(st(-2, 0, 0, 0.0), 0.0, last_cmd=(0.4, -0.2))
    assert ctrl.inputs[-1].last_cmd == (0.4, -0.2)
    assert ctrl.inputs[-1].dt_s == pytest.approx(0.1)  # T_c on the first call after a reset
    f2.step(st(-1.9, 0, 0, 0.15), 0.15)
    assert ctrl.inputs[-1].last_cmd == (0.5, 0.1)  # default: the follower's own previous output
    assert ctrl.inputs[-1].dt_s == pytest.approx(0.15)


def test_non_finite_or_out_of_bound_law_output_is_guarded():
    f, _ = started(FakeController(v=math.nan, w=0.1))
    r = f.step(st(-2, 0, 0, 0.0), 0.0)
    assert (r.v_mps, r.w_radps, r.diagnostics["guard"]) == (0.0, 0.0, "nonfinite_command")
    f, _ = started(FakeController(v=-0.3, w=2.0))
    r = f.step(st(-2, 0, 0, 0.0), 0.0)
    assert (r.v_mps, r.w_radps) == (0.0, 0.65)
