"""Controllers against hand-derived commands: alignment turn, eq. (pp), eqs. (pid)/(pid-map),
eq. (hybrid), the registry, and a property test that every output is finite and bounded.

Unless a test says otherwise: Table 2 defaults (omega_max 0.65, L_min 1.5, L_max 6.0, k_L 2.5,
K_p 0.45, K_i 0.05, K_d 0.20, v_perp_max 0.4, eps 0.5, K_psi 1.35), alignment gain 1.0, floor
0.3 rad/s, cap 0.5 rad/s, PID integral band 0.25 m.
"""

from __future__ import annotations

import math
import sys
import types

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nav.config import PID, AlignmentTurn, CommonControl, Control, Hybrid, PurePursuit
from nav.controllers.alignment import AlignmentController
from nav.controllers.base import ControlInput, Controller, ControllerError
from nav.controllers.hybrid import HybridController
from nav.controllers.pid import PIDController
from nav.controllers.pure_pursuit import PurePursuitController, lookahead_m
from nav.controllers.registry import CONTROLLER_NAMES, make_alignment, make_controller
from nav.path import Segment, segment_errors
from nav.schedule import scheduled_speed
from nav.types import ControlOutput, State

PI = math.pi
COMMON = CommonControl()
EAST = Segment(0.0, 0.0, 10.0, 0.0)
TOL = 1e-6


def inp(seg, x, y, psi, v_d=None, dt=0.1, valid=True):
    err = segment_errors(seg, x, y, psi)
    if v_d is None:
        v_d = scheduled_speed(COMMON, seg, err)
    return ControlInput(State(x, y, psi, 0.0, valid=valid), seg, err, v_d, dt)


class FakeNMPC:
    """Stand-in with the NMPC controller's protocol (the real one is another engineer's)."""

    name = "nmpc"

    def __init__(self, nmpc=None, common=None):
        self.resets = 0
        self.calls = 0

    def reset(self):
        self.resets += 1

    def compute(self, inp):
        self.calls += 1
        return ControlOutput(0.3, 0.1, {"status": "fake"})


# ---------------------------------------------------------------- alignment turn


@pytest.mark.parametrize(
    "psi, expected_w",
    [
        (0.05, 0.0),  # e = -0.05: |e| < 0.10 -> aligned, no turn
        (-0.0999, 0.0),  # e = 0.0999 -> aligned
        (0.2, -0.3),  # e = -0.2: k|e| = 0.2 < floor 0.3 -> -0.3
        (-0.2, 0.3),
        (-0.4, 0.4),  # e = 0.4: k|e| = 0.4 between floor and cap
        (0.45, -0.45),
        (1.0, -0.5),  # e = -1.0: capped at 0.5
        (-2.0, 0.5),
        (PI - 0.01, -0.5),  # e = wrap(0 - (pi - 0.01)) = -pi + 0.01 -> turn right, capped
    ],
)
def test_alignment_turn_hand_values(psi, expected_w):
    out = AlignmentController(AlignmentTurn(), COMMON).compute(inp(EAST, 0.0, 0.0, psi))
    assert out.v_mps == 0.0
    assert out.w_radps == pytest.approx(expected_w, abs=1e-12)
    assert out.diagnostics["aligned"] == (expected_w == 0.0)


def test_alignment_never_above_omega_max_and_floor_below_cap():
    fast = AlignmentController(AlignmentTurn(max_rate_radps=2.0), COMMON)
    # e = 2.0: min(k|e| = 2.0, cap = min(2.0, omega_max 0.65)) = 0.65
    assert fast.compute(inp(EAST, 0.0, 0.0, -2.0)).w_radps == pytest.approx(0.65)
    odd = AlignmentController(AlignmentTurn(min_rate_radps=0.6, max_rate_radps=0.5), COMMON)
    # floor 0.6 > cap 0.5 -> floor limited to the cap: e = -0.2 -> -0.5
    assert odd.compute(inp(EAST, 0.0, 0.0, 0.2)).w_radps == pytest.approx(-0.5)


def test_alignment_uses_segment_direction_not_bearing_to_endpoint():
    # Robot 5 m left of a north-heading segment, facing north: the bearing to the endpoint
    # differs, but e_psi = psi_i - psi = 0 -> aligned.
    seg = Segment(0.0, 0.0, 0.0, 10.0)
    out = AlignmentController(AlignmentTurn(), COMMON).compute(inp(seg, -0.5, 0.0, PI / 2))
    assert out.w_radps == 0.0


# ---------------------------------------------------------------- pure pursuit, eq. (pp)


def pp(**cfg):
    return PurePursuitController(PurePursuit(**cfg), COMMON)


def test_pp_hand_value_mid_segment():
    # (5, 0.3, psi 0.05) on (0,0)->(10,0): schedule v_d = 1.0 (5 m from start, 5.01 m to go).
    # L_d = sat(2.5 * 1.0) = 2.5; projection (5, 0) -> target (7.5, 0); rel = (2.5, -0.3)
    # alpha = atan2(-0.3, 2.5) - 0.05 = -0.119429 - 0.05 = -0.169429
    # L~ = hypot(2.5, 0.3) = 2.517936; kappa = 2 sin(alpha) / L~ = -0.133935; w = v kappa.
    out = pp().compute(inp(EAST, 5.0, 0.3, 0.05))
    d = out.diagnostics
    assert out.v_mps == pytest.approx(1.0)
    assert d["lookahead_m"] == pytest.approx(2.5)
    assert (d["target_x"], d["target_y"]) == pytest.approx((7.5, 0.0))
    assert d["alpha"] == pytest.approx(-0.169429, abs=TOL)
    assert d["kappa"] == pytest.approx(-0.133935, abs=TOL)
    assert out.w_radps == pytest.approx(-0.133935, abs=TOL)


def test_pp_lookahead_uses_scheduled_speed_and_lmin_behind_start():
    # v_d = 0.5 -> k_L v_d = 1.25 -> L_min 1.5 (not 2.5 from v_ref: departure #8).
    # Robot (-1, 0.5, 0): s = -0.1 clamps to 0 -> target (1.5, 0); rel = (2.5, -0.5)
    # sin(alpha) = -0.5 / L~, so kappa = 2 (-0.5) / L~^2 = -1 / 6.5 = -0.153846; w = 0.5 kappa.
    out = pp().compute(inp(EAST, -1.0, 0.5, 0.0, v_d=0.5))
    d = out.diagnostics
    assert d["lookahead_m"] == pytest.approx(1.5)
    assert (d["target_x"], d["target_y"]) == pytest.approx((1.5, 0.0))
    assert d["kappa"] == pytest.approx(-1 / 6.5, abs=TOL)
    assert out.v_mps == 0.5 and out.w_radps == pytest.approx(-0.076923, abs=TOL)


def test_pp_lookahead_lmax():
    # k_L = 10 s, v_d = 1 -> 10 m -> L_max 6.0. (0,0)->(20,0), robot (5, 0.3, 0) -> target (11, 0)
    # rel = (6, -0.3): kappa = 2 (-0.3) / (36 + 0.09) = -0.016625
    seg = Segment(0.0, 0.0, 20.0, 0.0)
    out = pp(lookahead_gain_s=10.0).compute(inp(seg, 5.0, 0.3, 0.0, v_d=1.0))
    assert out.diagnostics["lookahead_m"] == pytest.approx(6.0)
    assert out.diagnostics["target_x"] == pytest.approx(11.0)
    assert out.w_radps == pytest.approx(-0.016625, abs=TOL)
    assert lookahead_m(PurePursuit(), 0.2) == 1.5 and lookahead_m(PurePursuit(), 0.8) == pytest.approx(2.0)


def test_pp_target_stays_on_the_line_beyond_the_endpoint():
    # Robot (9.5, 0.2, 0), v_d 0.2 -> L_d 1.5; s = 0.95 -> along 9.5 + 1.5 = 11 -> target (11, 0),
    # on the extension, not the endpoint (10, 0). rel = (1.5, -0.2):
    # kappa = 2 (-0.2) / (2.25 + 0.04) = -0.174672; w = 0.2 kappa = -0.034934
    out = pp().compute(inp(EAST, 9.5, 0.2, 0.0, v_d=0.2))
    assert (out.diagnostics["target_x"], out.diagnostics["target_y"]) == pytest.approx((11.0, 0.0))
    assert out.w_radps == pytest.approx(-0.034934, abs=TOL)
    # Already past the plane (s = 1.05): target (10.5 + 1.5, 0) = (12, 0).
    out = pp().compute(inp(EAST, 10.5, 0.1, 0.0, v_d=0.2))
    assert out.diagnostics["target_x"] == pytest.approx(12.0)


def test_pp_saturates_at_omega_max():
    # Robot (5, 0, pi/2) facing north across the line: target (7.5, 0), alpha = -pi/2,
    # kappa = 2 (-1) / 2.5 = -0.8, v kappa = -0.8 -> saturated at -0.65.
    out = pp().compute(inp(EAST, 5.0, 0.0, PI / 2, v_d=1.0))
    assert out.diagnostics["alpha"] == pytest.approx(-PI / 2)
    assert out.diagnostics["kappa"] == pytest.approx(-0.8)
    assert out.w_radps == pytest.approx(-0.65)
    out = pp().compute(inp(EAST, 5.0, 0.0, -PI / 2, v_d=1.0))
    assert out.w_radps == pytest.approx(0.65)


def test_pp_west_segment_sign():
    # (0,0)->(-10,0) heading west; robot (-5, -0.3, pi) is 0.3 m LEFT (south) of travel.
    # target (-7.5, 0): bearing atan2(0.3, -2.5) = pi - 0.119429 -> alpha = -0.119429
    # kappa = 2 (-0.3 / 2.517936) / 2.517936 = -0.6 / 6.34 = -0.094637 -> turn right, toward the line.
    seg = Segment(0.0, 0.0, -10.0, 0.0)
    out = pp().compute(inp(seg, -5.0, -0.3, PI, v_d=1.0))
    assert out.w_radps == pytest.approx(-0.094637, abs=TOL)


def test_pp_zero_on_degenerate_segment_or_invalid_state():
    seg = Segment(1.0, 1.0, 1.0, 1.0)
    assert pp().compute(inp(seg, 0.0, 0.0, 0.0, v_d=1.0)).v_mps == 0.0
    out = pp().compute(inp(EAST, 5.0, 0.3, 0.0, v_d=1.0, valid=False))
    assert (out.v_mps, out.w_radps) == (0.0, 0.0)


def test_pp_config_error():
    with pytest.raises(ControllerError, match="lookahead_min_m"):
        pp(lookahead_min_m=7.0)


# ---------------------------------------------------------------- PID, eqs. (pid), (pid-map)


def pid(**cfg):
    return PIDController(PID(**cfg), COMMON)


def test_pid_hand_value_first_call():
    # (5, 0.3, 0.05) on (0,0)->(10,0), v_d 1.0. e_y 0.3 > band 0.25 -> I stays 0; de = 0 (first).
    # v_perp = -0.45 * 0.3 = -0.135; psi_i = 0 -> (v_x, v_y) = (1.0, -0.135)
    # v = 1.0 cos 0.05 - 0.135 sin 0.05 = 0.998750 - 0.006747 = 0.992003
    # w = (-1.0 sin 0.05 - 0.135 cos 0.05) / 0.5 + 1.35 (-0.05) = -0.369621 - 0.0675 = -0.437121
    out = pid().compute(inp(EAST, 5.0, 0.3, 0.05, v_d=1.0))
    d = out.diagnostics
    assert d["v_perp"] == pytest.approx(-0.135)
    assert d["integral"] == 0.0 and d["e_dot"] == 0.0 and d["v_par"] == 1.0
    assert out.v_mps == pytest.approx(0.992003, abs=TOL)
    assert out.w_radps == pytest.approx(-0.437121, abs=TOL)


def test_pid_integral_and_derivative_inside_band():
    c = pid()
    assert PID().integral_band_m >= 0.015  # both calls below are inside the default band
    # Call 1: e = 0.015, dt 0.1: I = 0.0015; de = 0;
    # v_perp = -0.45*0.015 - 0.05*0.0015 = -0.00675 - 0.000075 = -0.006825
    # psi = psi_i = 0: v = 1.0, w = -0.006825 / 0.5 = -0.01365
    out = c.compute(inp(EAST, 5.0, 0.015, 0.0, v_d=1.0))
    assert out.diagnostics["integral"] == pytest.approx(0.0015)
    assert out.diagnostics["v_perp"] == pytest.approx(-0.006825)
    assert (out.v_mps, out.w_radps) == pytest.approx((1.0, -0.01365))
    # Call 2: e = 0.01: I = 0.0015 + 0.001 = 0.0025; de = (0.01 - 0.015)/0.1 = -0.05
    # v_perp = -0.0045 - 0.000125 + 0.01 = 0.005375; w = 0.01075
    out = c.compute(inp(EAST, 5.1, 0.01, 0.0, v_d=1.0))
    assert out.diagnostics["integral"] == pytest.approx(0.0025)
    assert out.diagnostics["e_dot"] == pytest.approx(-0.05)
    assert out.diagnostics["v_perp"] == pytest.approx(0.005375)
    assert out.w_radps == pytest.approx(0.01075)


def test_pid_north_segment_with_heading_error():
    # (0,0)->(0,20) heading north (psi_i = pi/2); robot (0.2, 5) is right of travel: e_y = -0.2.
    # psi = pi/2 + 0.1 -> e_psi = -0.1. v_perp = 0.45 * 0.2 = 0.09 (I = 0: outside a 0.1 m band).
    # (v_x, v_y) = (cos psi_i * 1 - sin psi_i * 0.09, sin psi_i * 1 + cos psi_i * 0.09) = (-0.09, 1.0)
    # cos psi = -sin 0.1 = -0.099833, sin psi = cos 0.1 = 0.995004
    # v = 0.008985 + 0.995004 = 1.003989
    # w = (0.09 * 0.995004 - 0.099833) / 0.5 - 1.35 * 0.1 = -0.020566 - 0.135 = -0.155566
    seg = Segment(0.0, 0.0, 0.0, 20.0)
    out = pid(integral_band_m=0.1).compute(inp(seg, 0.2, 5.0, PI / 2 + 0.1, v_d=1.0))
    assert out.diagnostics["v_perp"] == pytest.approx(0.09)
    assert out.v_mps == pytest.approx(1.003989, abs=TOL)
    assert out.w_radps == pytest.approx(-0.155566, abs=TOL)


def test_pid_lateral_and_angular_saturation():
    # e = -0.9: -K_p e = 0.405 -> v_perp 0.4; w = 0.4 / 0.5 = 0.8 -> 0.65; v = 1.0
    out = pid().compute(inp(EAST, 5.0, -0.9, 0.0, v_d=1.0))
    assert out.diagnostics["v_perp"] == pytest.approx(0.4)
    assert out.diagnostics["w_raw"] == pytest.approx(0.8)
    assert out.w_radps == pytest.approx(0.65) and out.v_mps == pytest.approx(1.0)


def test_pid_never_reverses():
    # Facing against the segment at (5, 0, pi): v_raw = 1.0 cos(pi) = -1.0 -> v = 0;
    # e_psi = wrap(-pi) = -pi -> w_raw = 1.35 (-pi) = -4.24 -> -0.65.
    out = pid().compute(inp(EAST, 5.0, 0.0, PI, v_d=1.0))
    assert out.diagnostics["v_raw"] == pytest.approx(-1.0)
    assert out.v_mps == 0.0 and out.w_radps == pytest.approx(-0.65)


def test_pid_integral_frozen_outside_band():
    c = pid()
    for k in range(20):
        out = c.compute(inp(EAST, 3.0 + 0.1 * k, 0.5, 0.0, v_d=1.0))
        assert out.diagnostics["integral"] == 0.0  # plain integral would be 0.05 * (k + 1)
        assert out.diagnostics["v_perp"] == pytest.approx(-0.225)  # -0.45 * 0.5, de = 0
    # The band edge is inclusive: band 0.25 (binary exact), e = 0.25 -> I = 0.025.
    out = pid(integral_band_m=0.25).compute(inp(EAST, 5.0, 0.25, 0.0, v_d=1.0))
    assert out.diagnostics["integral"] == pytest.approx(0.025)


def test_pid_integral_frozen_while_saturated_in_its_direction():
    # Band widened to 1 m; e = 0.9: u_prev = -0.405 is saturated negative and the increment
    # -K_i e dt < 0 would push it further -> no integration (plain: I = 0.09).
    c = pid(integral_band_m=1.0)
    out = c.compute(inp(EAST, 5.0, 0.9, 0.0, v_d=1.0))
    assert out.diagnostics["integral"] == 0.0 and not out.diagnostics["integrating"]


def test_pid_integral_clamp_and_unwind():
    c = pid()
    # dt 1000 s, e = 0.015 (inside band): u_prev = -0.00675 unsaturated -> I = 0 + 15 -> clamp
    # |K_i I| <= 0.4 -> I = 0.4 / 0.05 = 8.0; v_perp = sat(-0.00675 - 0.4) = -0.4.
    out = c.compute(inp(EAST, 5.0, 0.015, 0.0, v_d=1.0, dt=1000.0))
    assert out.diagnostics["integral"] == pytest.approx(8.0)
    assert out.diagnostics["v_perp"] == pytest.approx(-0.4)
    # Again: u_prev = -0.40675 saturated, push negative -> frozen at 8.
    out = c.compute(inp(EAST, 5.0, 0.015, 0.0, v_d=1.0, dt=1000.0))
    assert out.diagnostics["integral"] == pytest.approx(8.0) and not out.diagnostics["integrating"]
    # Other side, e = -0.015, dt 0.1: de = -0.3, u_prev = 0.00675 - 0.4 + 0.06 = -0.33325 (not
    # saturated) -> integrates back: I = 8 - 0.0015 = 7.9985.
    out = c.compute(inp(EAST, 5.1, -0.015, 0.0, v_d=1.0, dt=0.1))
    assert out.diagnostics["integral"] == pytest.approx(7.9985)


def test_pid_reset_and_bad_dt():
    c = pid()
    c.compute(inp(EAST, 5.0, 0.05, 0.0, v_d=1.0))
    c.reset()
    assert c.integral == 0.0
    # After reset: first call has de = 0 whatever the previous e was.
    out = c.compute(inp(EAST, 5.0, -0.08, 0.0, v_d=1.0))
    assert out.diagnostics["e_dot"] == 0.0
    # dt = 0 neither integrates nor differentiates.
    i_before = c.integral
    out = c.compute(inp(EAST, 5.0, 0.02, 0.0, v_d=1.0, dt=0.0))
    assert out.diagnostics["e_dot"] == 0.0 and c.integral == i_before
    assert pid().compute(inp(Segment(1, 1, 1, 1), 0.0, 0.0, 0.0, v_d=1.0)).v_mps == 0.0


# ---------------------------------------------------------------- hybrid, eq. (hybrid)


def hybrid():
    fake = FakeNMPC()
    h = HybridController(Hybrid(), nmpc=fake, pp=pp(), pid=pid())
    return h, fake


@pytest.mark.parametrize(
    "length_m, constituent",
    [
        (2.0, "nmpc"),
        (3.0, "nmpc"),
        (math.nextafter(3.0, 4.0), "pp"),
        (3.001, "pp"),
        (14.999, "pp"),
        (15.0, "pid"),
        (15.001, "pid"),
        (40.0, "pid"),
    ],
)
def test_hybrid_dispatch_and_unmodified_law(length_m, constituent):
    h, fake = hybrid()
    seg = Segment(0.0, 0.0, length_m, 0.0)
    i = inp(seg, 1.0, 0.05, 0.02, v_d=0.7)
    out = h.compute(i)
    assert out.diagnostics["constituent"] == constituent
    reference = {"nmpc": FakeNMPC(), "pp": pp(), "pid": pid()}[constituent].compute(i)
    assert (out.v_mps, out.w_radps) == (reference.v_mps, reference.w_radps)
    assert {k: v for k, v in out.diagnostics.items() if k != "constituent"} == reference.diagnostics
    assert fake.calls == (1 if constituent == "nmpc" else 0)


def test_hybrid_reset_resets_all():
    h, fake = hybrid()
    long_seg = Segment(0.0, 0.0, 20.0, 0.0)
    h.compute(inp(long_seg, 5.0, 0.01, 0.0, v_d=1.0))
    assert h.constituents["pid"].integral != 0.0
    h.reset()
    assert fake.resets == 1 and h.constituents["pid"].integral == 0.0


# ---------------------------------------------------------------- registry


def test_registry_builds_pp_pid_and_alignment():
    control = Control()
    for name, cls in (("pp", PurePursuitController), ("pid", PIDController)):
        c = make_controller(name, control)
        assert isinstance(c, cls) and c.name == name and isinstance(c, Controller)
        assert make_controller(name, control) is not c  # fresh memory per call
    a = make_alignment(Control(alignment=AlignmentTurn(min_rate_radps=0.2)))
    assert isinstance(a, AlignmentController)
    assert a.compute(inp(EAST, 0.0, 0.0, 0.15)).w_radps == pytest.approx(-0.2)


def test_registry_unknown_name_lists_known():
    with pytest.raises(ControllerError) as exc:
        make_controller("mpc_rollout", Control())
    msg = str(exc.value)
    assert "mpc_rollout" in msg and all(n in msg for n in CONTROLLER_NAMES)


def test_registry_nmpc_and_hybrid_with_stand_in(monkeypatch):
    module = types.ModuleType("nav.controllers.nmpc")
    module.NMPCController = FakeNMPC
    monkeypatch.setitem(sys.modules, "nav.controllers.nmpc", module)
    assert isinstance(make_controller("nmpc", Control()), FakeNMPC)
    h = make_controller("hybrid", Control())
    assert isinstance(h, HybridController)
    assert {k: type(v) for k, v in h.constituents.items()} == {
        "nmpc": FakeNMPC,
        "pp": PurePursuitController,
        "pid": PIDController,
    }


def test_registry_nmpc_unavailable(monkeypatch):
    monkeypatch.setitem(sys.modules, "nav.controllers.nmpc", None)  # import raises ImportError
    with pytest.raises(ControllerError, match="nmpc"):
        make_controller("hybrid", Control())


def test_registry_real_nmpc():
    from nav.controllers import nmpc  # finished: an import error must fail here, never skip

    c = make_controller("nmpc", Control())
    assert isinstance(c, nmpc.NMPCController) and c.name == "nmpc" and isinstance(c, Controller)


# ---------------------------------------------------------------- property test

coord = st.floats(min_value=-200.0, max_value=200.0, allow_nan=False)
offset = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False)
angle = st.floats(min_value=-20.0, max_value=20.0, allow_nan=False)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x0=coord,
    y0=coord,
    seg_len=st.floats(min_value=0.0, max_value=60.0, allow_nan=False),
    seg_dir=angle,
    poses=st.lists(st.tuples(st.floats(min_value=-0.5, max_value=1.5), offset, angle), min_size=1, max_size=6),
    v_ratio=st.floats(min_value=0.0, max_value=1.0),
    dt=st.floats(min_value=0.0, max_value=5.0, allow_nan=False),
)
def test_outputs_finite_and_bounded(x0, y0, seg_len, seg_dir, poses, v_ratio, dt):
    seg = Segment(x0, y0, x0 + seg_len * math.cos(seg_dir), y0 + seg_len * math.sin(seg_dir))
    w_max = COMMON.omega_max_radps
    v_d = v_ratio * COMMON.v_ref_mps
    cfg = PID()
    align = AlignmentController(AlignmentTurn(), COMMON)
    p, q, h = pp(), pid(), HybridController(Hybrid(), nmpc=FakeNMPC(), pp=pp(), pid=pid())
    ux, uy = math.cos(seg_dir), math.sin(seg_dir)
    for s, n, psi in poses:
        x = x0 + s * seg_len * ux - n * uy
        y = y0 + s * seg_len * uy + n * ux
        i = inp(seg, x, y, psi, v_d=v_d, dt=dt)
        for c in (align, p, q, h):
            out = c.compute(i)
            assert math.isfinite(out.v_mps) and math.isfinite(out.w_radps), c.name
            assert abs(out.w_radps) <= w_max, c.name
            assert out.v_mps >= 0.0, c.name
        assert align.compute(i).v_mps == 0.0
        assert abs(align.compute(i).w_radps) <= AlignmentTurn().max_rate_radps
        out = p.compute(i)
        assert out.v_mps in (v_d, 0.0)
        out = q.compute(i)
        if "v_perp" in out.diagnostics:
            assert abs(out.diagnostics["v_perp"]) <= cfg.v_perp_max_mps
            assert abs(cfg.ki * out.diagnostics["integral"]) <= cfg.v_perp_max_mps + 1e-12
            assert out.v_mps <= math.hypot(v_d, cfg.v_perp_max_mps) + 1e-12
