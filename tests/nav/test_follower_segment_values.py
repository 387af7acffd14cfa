"""Per-waypoint ``speed`` / ``controller`` in the follower (issue 4 item 3), hand-worked numbers.

Route (ENU metres): w1 = (0, 0), w2 = (10, 0), w3 = (10, 2): target segment 1 runs 10 m east
(eq. hybrid class PP), segment 2 runs 2 m north (class NMPC). The robot starts at (-2, 0), so the
connector (segment 0) is (-2, 0) -> (0, 0), 2 m east. A waypoint's values govern the segment
that ends at it: entry 0 (w1) the connector, entry 1 (w2) segment 1, entry 2 (w3) segment 2.

The shared schedule (v_ref 1.0, start ramp 0.5 -> 1 over 2 m, terminal ramp over 3 m, one floor
0.2), v_d = v_ref * max(0.2, f_start * f_goal), at the poses used here:
  connector at (-2, 0):   f_start 0.5, f_goal 2/3      -> 1/3 of v_ref
  segment 1 at (0, 0):    f_start 0.5, f_goal 1        -> 0.5
  segment 1 at (5, 0):    1 * 1                        -> 1
  segment 1 at (8.5, 0):  f_goal 1.5/3 = 0.5           -> 0.5
  segment 1 at (9.5, 0):  f_goal 0.5/3 = 0.167 < 0.2   -> the floor 0.2
  segment 2 at (10, 0.5): f_start 0.5 + 0.5*0.5/2 = 0.625, f_goal 1.5/3 = 0.5 -> 0.3125
"""

from __future__ import annotations

import math

import pytest

from nav.config import Config
from nav.follower import Follower
from nav.follower_types import FollowerError
from nav.types import ControlOutput, State

CFG = Config()
WPS = [(0.0, 0.0), (10.0, 0.0), (10.0, 2.0)]
EAST, NORTH, SOUTH = 0.0, math.pi / 2, -math.pi / 2


class FakeController:
    """The run's law: a fixed command; records the v_d it was given and its resets."""

    name = "fake"

    def __init__(self):
        self.v_d = []
        self.resets = 0

    def reset(self):
        self.resets += 1

    def compute(self, inp):
        self.v_d.append(inp.v_d_mps)
        return ControlOutput(inp.v_d_mps, 0.0, {})


class Drive:
    """A follower stepped at 10 Hz with fresh states at the poses the test puts the robot at."""

    def __init__(self, ctrl="fake", v_max_mps=math.inf, **kw):
        self.f = Follower(CFG.control, CFG.safety.runs, v_max_mps=v_max_mps)
        self.ctrl = FakeController() if ctrl == "fake" else ctrl
        self.f.start(WPS, self.ctrl, **kw)
        self.t = 0.0

    def at(self, x, y, psi):
        self.t += 0.1
        return self.f.step(State(x, y, psi, t_s=self.t, valid=True, reasons=()), self.t)


def test_a_segments_speed_replaces_v_ref_in_the_schedule_ramps_and_floor_unchanged():
    d = Drive(segment_speeds=[None, 0.5, None])  # w2's 0.5 m/s: segment 1 (w1 -> w2)
    r = d.at(-2, 0, EAST)
    assert (r.phase, r.segment, r.diagnostics["v_d"]) == ("tracking", 0, pytest.approx(1 / 3))  # w1: empty
    expected = [((0, 0), 0.5 * 0.5), ((5, 0), 0.5 * 1.0), ((8.5, 0), 0.5 * 0.5), ((9.5, 0), 0.5 * 0.2)]
    for (x, y), v_d in expected:
        r = d.at(x, y, EAST)
        assert (r.segment, r.controller) == (1, "fake")
        assert r.diagnostics["v_d"] == pytest.approx(v_d) and d.ctrl.v_d[-1] == pytest.approx(v_d)
        assert r.diagnostics["v_ref"] == 0.5
    r = d.at(10, 0.5, NORTH)  # segment 2: w3's cell is empty -> the configured v_ref 1.0
    assert (r.segment, r.diagnostics["v_d"], r.diagnostics["v_ref"]) == (2, pytest.approx(0.3125), 1.0)


def test_the_connector_uses_the_first_waypoints_values():
    d = Drive(segment_speeds=[0.4, None, None], segment_controllers=["pid", None, None])
    r = d.at(-2, 0, EAST)
    assert (r.segment, r.controller) == (0, "pid") and r.diagnostics["v_d"] == pytest.approx(0.4 / 3)
    r = d.at(0, 0, EAST)  # w1 reached: segment 1 with the run's law and v_ref
    assert (r.segment, r.controller, r.diagnostics["v_d"]) == (1, "fake", pytest.approx(0.5))


def test_a_segments_controller_is_used_and_reported_hybrid_dispatch_only_where_named():
    d = Drive(segment_controllers=[None, "pid", "hybrid"])
    r = d.at(-2, 0, EAST)
    assert (r.segment, r.controller) == (0, "fake")
    n_fake = len(d.ctrl.v_d)
    r = d.at(5, 0, EAST)
    assert (r.segment, r.controller) == (1, "pid")  # eq. pid-map on the line: v = v_d, w = 0
    assert (r.v_mps, r.w_radps) == (pytest.approx(1.0), pytest.approx(0.0))
    assert len(d.ctrl.v_d) == n_fake  # the run's law did not run on segment 1
    r = d.at(10, 0.5, NORTH)
    assert (r.segment, r.controller) == (2, "nmpc")  # hybrid on a 2 m segment: eq. hybrid picks NMPC
    assert r.diagnostics["status"] and r.diagnostics["v_d"] == pytest.approx(0.3125)


def test_hybrid_run_keeps_its_dispatch_on_empty_cells_and_yields_to_a_named_controller():
    d = Drive(ctrl="hybrid", segment_controllers=[None, "pid", None])
    assert (d.at(-2, 0, EAST).controller, d.at(5, 0, EAST).controller) == ("nmpc", "pid")  # 2 m connector: NMPC
    assert d.at(10, 0.5, NORTH).controller == "nmpc"


def test_speed_caps_bridge_clamp_and_nmpc_upper_bound():
    # v_max 1.2 (the pipeline passes the bridge clamp); NMPC's bound is v <= v_ref = 1.0 (eq. nmpc-cost)
    d = Drive(v_max_mps=1.2, segment_speeds=[None, 1.5, 1.5], segment_controllers=[None, None, "nmpc"])
    d.at(-2, 0, EAST)
    r = d.at(5, 0, EAST)
    assert r.diagnostics["v_d"] == pytest.approx(1.2) and r.v_mps == pytest.approx(1.2)
    r = d.at(10, 0.5, NORTH)
    assert (r.controller, r.diagnostics["v_ref"]) == ("nmpc", 1.0) and r.diagnostics["v_d"] == pytest.approx(0.3125)
    # a hybrid run: the cap follows the dispatch (PP on the 10 m segment: none; NMPC on the 2 m one)
    d = Drive(ctrl="hybrid", segment_speeds=[None, 1.5, 1.5])
    d.at(-2, 0, EAST)
    r = d.at(5, 0, EAST)
    assert (r.controller, r.v_mps) == ("pp", pytest.approx(1.5))  # eq. pp: v = v_d
    r = d.at(10, 0.5, NORTH)
    assert (r.controller, r.diagnostics["v_d"]) == ("nmpc", pytest.approx(0.3125))


def test_empty_cells_are_the_defaults():
    plain, empty = Drive(), Drive(segment_speeds=[None] * 3, segment_controllers=[None, "", None])
    poses = [(-2, 0, EAST), (0, 0, EAST), (5, 0, EAST), (9.5, 0, EAST), (10, 0.5, NORTH)]
    for p in poses:
        a, b = plain.at(*p), empty.at(*p)
        assert (a.controller, a.diagnostics["v_d"]) == (b.controller, b.diagnostics["v_d"])
    assert plain.ctrl.v_d == empty.ctrl.v_d == pytest.approx([1 / 3, 0.5, 1.0, 0.2, 0.3125])


def test_resume_keeps_them_and_a_rejoin_connector_uses_its_segments_values():
    d = Drive(segment_speeds=[None, 0.5, None], segment_controllers=[None, "pid", None])
    d.at(-2, 0, EAST)
    d.at(5, 0, EAST)
    d.f.pause(t_s=d.t)
    d.at(5, 0.6, EAST)
    d.f.resume(t_s=d.t)
    # rejoin connector (5, 0.6) -> (5, 0), 0.6 m south: segment 1's values (w2's), reported as 0
    r = d.at(5, 0.6, SOUTH)
    assert (r.phase, r.segment, r.controller) == ("tracking", 0, "pid")
    assert r.diagnostics["v_d"] == pytest.approx(0.5 * 0.2)  # f_start 0.5 * f_goal 0.6/3 = 0.1 -> floor 0.2
    r = d.at(5, 0, EAST)
    assert (r.segment, r.controller, r.diagnostics["v_d"]) == (1, "pid", pytest.approx(0.5))
    # a restart's resume from the persisted segment: start(first_target=2) with the stored values
    d = Drive(first_target=2, segment_speeds=[None, None, 0.7])
    r = d.at(10, 0.5, NORTH)  # on segment 2 (within r_g of the rejoin point: no connector)
    assert (r.segment, r.diagnostics["v_d"]) == (2, pytest.approx(0.7 * 0.3125))


@pytest.mark.parametrize("kw, needle", [
    ({"segment_speeds": [None, 0.5]}, "2 entries for 3 waypoints"),
    ({"segment_speeds": [None, -1.0, None]}, "waypoint 2: speed must be a positive finite number"),
    ({"segment_speeds": [None, None, math.nan]}, "waypoint 3: speed"),
    ({"segment_controllers": [None, "mpc", None]}, "waypoint 2: unknown controller 'mpc'"),
])
def test_bad_values_refuse_the_start_and_name_the_waypoint(kw, needle):
    f = Follower(CFG.control, CFG.safety.runs)
    with pytest.raises(FollowerError, match=needle):
        f.start(WPS, FakeController(), **kw)
    assert f.phase == "idle" and not f.engaged
