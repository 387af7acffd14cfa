"""NMPC: eq. (nmpc-cost) and its gradient, the SLSQP solve, warm start, deadline fallback."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from nav.config import NMPC, CommonControl
from nav.controllers.base import ControlInput, Controller
from nav.controllers.nmpc import NMPCController, bounds, cold_start, shift, solve
from nav.controllers.nmpc_cost import make_cost, make_cost_grad, make_problem, objective, rollout
from nav.path import Segment, segment_errors
from nav.types import State

PRM = NMPC()
COMMON = CommonControl()
SEG = Segment(0.0, 0.0, 50.0, 0.0)


def _inp(x, y, psi, seg=SEG, v_d=1.0, last=(1.0, 0.0), valid=True):
    return ControlInput(State(x, y, psi, 0.0, valid=valid), seg, segment_errors(seg, x, y, psi), v_d, 0.1, last)


# ---------------------------------------------------------------- the objective by hand


def test_cost_by_hand_one_step_with_first_increment():
    """N = 1, segment (0,0)->(10,0), q0 = (0, 0.5, 0), U = [(1.0, 0.2)], prev (0.5, -0.1), v_d 0.8."""
    prm = NMPC(horizon=1)
    seg = Segment(0.0, 0.0, 10.0, 0.0)
    # q1 = (0 + 0.25*1*cos 0, 0.5 + 0.25*1*sin 0, 0 + 0.25*0.2) = (0.25, 0.5, 0.05)
    # e_y = 0.5, e_psi = 0 - 0.05 = -0.05, dbar_g^2 = (9.75^2 + 0.5^2)/10^2 = 0.953125, s = 0.025
    stage = 8 * 0.25 + 4 * 0.0025 + 2 * 0.953125  # 3.91625
    inputs = 0.8 * 0.2**2 + 0.4 * 0.2**2  # 0.048
    increments = 0.5 * (1.0 - 0.5) ** 2 + 1.2 * (0.2 - -0.1) ** 2  # 0.125 + 0.108, against prev
    progress = -1.0 * 0.025
    terminal = 12 * 0.25 + 8 * 0.0025 + 6 * 0.953125  # 8.73875
    expected = stage + inputs + increments + progress + terminal  # 12.911
    assert expected == pytest.approx(12.911, abs=1e-12)
    got = objective(prm, (0.0, 0.5, 0.0), seg, 0.8, (0.5, -0.1), [[1.0, 0.2]])
    assert got == pytest.approx(expected, abs=1e-12)
    # with prev equal to the first command the j = 0 increment vanishes
    got_same = objective(prm, (0.0, 0.5, 0.0), seg, 0.8, (1.0, 0.2), [[1.0, 0.2]])
    assert got_same == pytest.approx(expected - 0.233, abs=1e-12)


def test_cost_by_hand_two_steps():
    """N = 2 adds the j = 1 increment and propagates the heading through the first step."""
    prm = NMPC(horizon=2)
    seg = Segment(0.0, 0.0, 10.0, 0.0)
    dt = 0.25
    # step 0 as above: q1 = (0.25, 0.5, 0.05); step 1 with (0.5, 0.0) from psi_1 = 0.05
    x2, y2, psi2 = 0.25 + dt * 0.5 * math.cos(0.05), 0.5 + dt * 0.5 * math.sin(0.05), 0.05
    g1 = (9.75**2 + 0.5**2) / 100.0
    g2 = ((10.0 - x2) ** 2 + y2**2) / 100.0
    j0 = 8 * 0.25 + 4 * 0.05**2 + 2 * g1 + 0.8 * 0.2**2 + 0.4 * 0.2**2 + 0.5 * 0.5**2 + 1.2 * 0.3**2 - 0.025
    j1 = 8 * y2**2 + 4 * psi2**2 + 2 * g2 + 0.8 * 0.3**2 + 0.0 + 0.5 * 0.5**2 + 1.2 * 0.2**2 - x2 / 10.0
    term = 12 * y2**2 + 8 * psi2**2 + 6 * g2
    got = objective(prm, (0.0, 0.5, 0.0), seg, 0.8, (0.5, -0.1), [[1.0, 0.2], [0.5, 0.0]])
    assert got == pytest.approx(j0 + j1 + term, abs=1e-12)


def test_progress_clipped_and_heading_wrapped():
    prm = NMPC(horizon=1, q_y=0, q_psi=1, q_g=0, q_y_f=0, q_psi_f=0, q_g_f=0, r_v=0, r_omega=0, r_dv=0, r_domega=0)
    seg = Segment(0.0, 0.0, 1.0, 0.0)
    # past the end: s = 3 -> clipped to 1; psi = pi - 0.01 turning +0.2 rad/s*0.25 s wraps to
    # -pi + 0.04, so e_psi = wrap(0 - (-pi + 0.04)) = wrap(pi - 0.04) = pi - 0.04
    j = objective(prm, (3.0, 0.0, math.pi - 0.01), seg, 0.0, (0.0, 0.0), [[0.0, 0.2]])
    assert j == pytest.approx((math.pi - 0.04) ** 2 - 1.0, abs=1e-12)
    # behind the start: s < 0 -> 0, no reward
    j = objective(prm, (-2.0, 0.0, 0.0), seg, 0.0, (0.0, 0.0), [[0.0, 0.0]])
    assert j == pytest.approx(0.0, abs=1e-15)


def test_cost_only_equals_cost_with_gradient_and_degenerate_segment():
    for seg in (Segment(1.0, 2.0, 4.0, 6.0), Segment(1.0, 2.0, 1.0, 2.0)):
        p = make_problem(PRM, (0.3, 1.1, 0.7), seg, 0.6, (0.2, 0.1))
        u = [0.3 + 0.05 * j if j % 2 == 0 else 0.1 - 0.03 * j for j in range(16)]
        assert make_cost(p)(u) == pytest.approx(make_cost_grad(p)(u)[0], abs=1e-12)
    # zero-length segment: e_y = e_psi = 0 and progress = 1 (as nav.path.segment_errors)
    p = make_problem(NMPC(horizon=1), (0.0, 0.0, 0.0), Segment(0.0, 0.0, 0.0, 0.0), 0.0, (0.0, 0.0))
    dbar2 = 0.25**2  # one step of 0.25 m from the point, scale max(L, 1 m) = 1
    assert make_cost(p)([1.0, 0.0]) == pytest.approx(2 * dbar2 + 0.8 + 0.5 - 1.0 + 6 * dbar2, abs=1e-12)


# ---------------------------------------------------------------- gradient


def _near_kink(p, u) -> bool:
    """Within reach of a central-difference step of a clip or wrap boundary."""
    seg = p.segment
    for x, y, psi in rollout(p, u)[1:]:
        e = segment_errors(seg, x, y, psi)
        if abs(e.s) < 1e-4 or abs(e.s - 1.0) < 1e-4 or abs(abs(e.e_psi_rad) - math.pi) < 1e-4:
            return True
    return False


coord = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    seg=st.tuples(coord, coord, coord, coord).filter(lambda s: math.hypot(s[2] - s[0], s[3] - s[1]) > 0.05),
    state=st.tuples(coord, coord, st.floats(-math.pi, math.pi)),
    v_d=st.floats(0.0, 1.0),
    prev=st.tuples(st.floats(0.0, 1.0), st.floats(-0.65, 0.65)),
    u=st.lists(st.floats(-1.0, 1.5), min_size=16, max_size=16),
)
def test_gradient_matches_central_differences(seg, state, v_d, prev, u):
    p = make_problem(PRM, state, Segment(*seg), v_d, prev)
    assume(not _near_kink(p, u))
    f = make_cost_grad(p)
    cost = make_cost(p)
    j0, g = f(u)
    assert j0 == pytest.approx(cost(u), rel=1e-12, abs=1e-12)
    h = 1e-6
    for i in range(16):
        up, um = list(u), list(u)
        up[i] += h
        um[i] -= h
        fd = (cost(up) - cost(um)) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-5, abs=1e-5 * (1.0 + abs(j0))), i


# ---------------------------------------------------------------- solve


def test_on_the_line_heading_along_it_optimum_is_straight_at_full_speed():
    # symmetric about the line (w -> -w maps the cost onto itself) so the optimum has w = 0; v_d =
    # v_ref and progress/goal terms that fall with v put v on its upper bound v_ref
    p = make_problem(PRM, (10.0, 0.0, 0.0), SEG, COMMON.v_ref_mps, (COMMON.v_ref_mps, 0.0))
    sol = solve(p, [0.5, 0.3] * PRM.horizon, COMMON)
    assert sol.status == "converged"
    assert all(v == pytest.approx(COMMON.v_ref_mps, abs=1e-9) for v in sol.u[0::2])
    assert all(abs(w) < 0.02 for w in sol.u[1::2])
    # from the cold start the answer is exact: the gradient in w is zero by symmetry
    sol = solve(p, cold_start(PRM, COMMON, 1.0), COMMON)
    assert sol.u == pytest.approx([1.0, 0.0] * PRM.horizon, abs=1e-12)


def test_mirror_image_gives_mirrored_command_and_turns_toward_the_line():
    left = NMPCController(PRM, COMMON).compute(_inp(10.0, 0.3, 0.0))
    right = NMPCController(PRM, COMMON).compute(_inp(10.0, -0.3, 0.0))
    assert left.w_radps < -0.1  # left of the line (e_y > 0): turn right (clockwise)
    assert right.w_radps == pytest.approx(-left.w_radps, abs=1e-9)
    assert right.v_mps == pytest.approx(left.v_mps, abs=1e-9)


def test_kernel_path_equals_public_minimize_path():
    seg = Segment(3.0, -2.0, 13.0, 5.0)
    for state in ((3.5, -1.0, 0.2), (8.0, 1.4, 1.2), (12.0, 4.0, 0.4)):
        p = make_problem(PRM, state, seg, 0.7, (0.4, -0.3))
        a = solve(p, cold_start(PRM, COMMON, 0.7), COMMON, use_kernel=True)
        b = solve(p, cold_start(PRM, COMMON, 0.7), COMMON, use_kernel=False)
        assert a.status == b.status and a.iterations == b.iterations
        assert a.cost == pytest.approx(b.cost, abs=1e-9)
        assert a.u == pytest.approx(b.u, abs=1e-7)


def test_bounds_respected_and_diagnostics_reported():
    ctl = NMPCController(PRM, COMMON)
    assert isinstance(ctl, Controller) and ctl.name == "nmpc"
    lo, hi = bounds(PRM, COMMON)
    seg = Segment(0.0, 0.0, 2.0, 2.0)
    for x, y, psi, v_d, last in ((0.0, 0.5, -0.8, 0.5, (0.0, 0.65)), (1.8, 1.5, 1.5, 0.2, (1.0, -0.65))):
        out = ctl.compute(_inp(x, y, psi, seg, v_d, last))
        d = out.diagnostics
        assert set(d) >= {"status", "iterations", "solve_ms", "fallback", "cost"}
        assert isinstance(d["status"], str) and d["status"] in ("converged", "max_iter")
        assert isinstance(d["iterations"], int) and d["iterations"] >= 1
        assert d["solve_ms"] >= 0.0 and d["fallback"] is None and math.isfinite(d["cost"])
        assert all(lo_i <= a <= hi_i for a, lo_i, hi_i in zip(ctl.plan, lo, hi))
        assert (out.v_mps, out.w_radps) == (ctl.plan[0], ctl.plan[1])
        assert d["cost"] == pytest.approx(objective(PRM, (x, y, psi), seg, v_d, last, ctl.plan), abs=1e-12)


def test_warm_start_is_shifted_plan_and_reset_gives_cold_start():
    assert shift([1, 2, 3, 4, 5, 6]) == [3, 4, 5, 6, 5, 6]
    ctl = NMPCController(PRM, COMMON)
    assert ctl.warm_start(1.7) == [COMMON.v_ref_mps, 0.0] * PRM.horizon  # clip(v_d) to v_ref
    assert ctl.warm_start(-1.0) == [PRM.v_min_mps, 0.0] * PRM.horizon
    ctl.compute(_inp(5.0, 0.2, 0.1, v_d=0.8))
    plan = ctl.plan
    assert ctl.warm_start(0.8) == plan[2:] + plan[-2:]
    ctl.reset()
    assert ctl.plan is None and ctl.warm_start(0.8) == [0.8, 0.0] * PRM.horizon


def test_invalid_state_gives_zero():
    ctl = NMPCController(PRM, COMMON)
    for inp in (_inp(5.0, 0.2, 0.1, valid=False), _inp(5.0, float("nan"), 0.1)):
        out = ctl.compute(inp)
        assert (out.v_mps, out.w_radps) == (0.0, 0.0)
        assert out.diagnostics["status"] == "invalid" and out.diagnostics["fallback"] == "zero"
        assert ctl.plan is None


# ---------------------------------------------------------------- deadline fallback


class FakeClock:
    """Returns 0 s until ``jump_after`` calls have been made, then 100 s (far past any budget)."""

    def __init__(self):
        self.calls = 0
        self.jump_after: float = math.inf

    def __call__(self) -> float:
        self.calls += 1
        return 100.0 if self.calls > self.jump_after else 0.0

    def arm(self, jump_after: int) -> None:
        self.calls, self.jump_after = 0, jump_after

    def disarm(self) -> None:
        self.jump_after = math.inf


def test_deadline_on_cold_start_without_improvement_gives_zero():
    clock = FakeClock()
    ctl = NMPCController(PRM, COMMON, clock=clock)
    clock.arm(2)  # compute's start, solve's budget; the check after the first evaluation is late
    out = ctl.compute(_inp(10.0, 0.3, 0.0))
    assert (out.v_mps, out.w_radps) == (0.0, 0.0)
    assert out.diagnostics["status"] == "deadline" and out.diagnostics["fallback"] == "zero"
    assert out.diagnostics["cost"] is None and ctl.plan is None
    assert out.diagnostics["solve_ms"] == pytest.approx(100e3)
    clock.disarm()
    out = ctl.compute(_inp(10.0, 0.3, 0.0))  # next cycle: cold start, normal solve
    assert out.diagnostics["status"] == "converged" and out.diagnostics["fallback"] is None


def test_deadline_on_warm_start_without_improvement_replays_shifted_plan():
    clock = FakeClock()
    ctl = NMPCController(PRM, COMMON, clock=clock)
    ctl.compute(_inp(10.0, 0.3, 0.0))
    plan = ctl.plan
    clock.arm(2)
    out = ctl.compute(_inp(10.2, 0.28, -0.05, last=(plan[0], plan[1])))
    shifted = shift(plan)
    assert out.diagnostics["status"] == "deadline" and out.diagnostics["fallback"] == "shifted_plan"
    assert (out.v_mps, out.w_radps) == (shifted[0], shifted[1])
    assert ctl.plan == shifted  # the next shift advances the replayed plan by one more step


def test_deadline_after_progress_uses_best_iterate():
    clock = FakeClock()
    ctl = NMPCController(PRM, COMMON, clock=clock)
    inp = _inp(10.0, 0.6, 0.5, v_d=0.9, last=(0.9, 0.0))  # far from optimal for the cold start
    start = cold_start(PRM, COMMON, 0.9)
    j_start = objective(PRM, (10.0, 0.6, 0.5), SEG, 0.9, (0.9, 0.0), start)
    clock.arm(8)  # a few evaluations, then over budget
    out = ctl.compute(inp)
    d = out.diagnostics
    assert d["status"] == "deadline" and d["fallback"] == "best_iterate"
    assert d["cost"] < j_start
    assert d["cost"] == pytest.approx(objective(PRM, (10.0, 0.6, 0.5), SEG, 0.9, (0.9, 0.0), ctl.plan), abs=1e-12)
    assert (out.v_mps, out.w_radps) == (ctl.plan[0], ctl.plan[1])


def test_iteration_limit_is_a_normal_outcome_not_a_stale_replay():
    # departure #14: the reference replays the old plan when SLSQP stops at its iteration limit
    prm = NMPC(max_iter=2)
    ctl = NMPCController(prm, COMMON)
    inp = _inp(10.0, 0.6, 0.5, v_d=0.9, last=(0.9, 0.0))
    out = ctl.compute(inp)
    d = out.diagnostics
    assert d["status"] == "max_iter" and d["fallback"] is None and d["iterations"] == 2
    j_start = objective(prm, (10.0, 0.6, 0.5), SEG, 0.9, (0.9, 0.0), cold_start(prm, COMMON, 0.9))
    assert d["cost"] < j_start
