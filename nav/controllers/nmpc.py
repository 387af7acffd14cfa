"""Finite-horizon NMPC (paper Sec. "Finite-Horizon Nonlinear Model Predictive Control").

Each cycle solves min_U J(U) of eq. (nmpc-cost) over eq. (nmpc-dynamics) (N = 8, dt_p = 0.25 s)
subject to the bounds v_min <= v_j <= v_ref, |w_j| <= w_max, with SLSQP (Kraft 1988, through
scipy; at most ``max_iter`` = 40 iterations, tolerance 1e-3) and the exact gradient of
:mod:`nav.controllers.nmpc_cost`. Only the first command is applied.

Warm start: the previous plan shifted one step with its last command duplicated; after
:meth:`NMPCController.reset` (every segment start) the cold start [clip(v_d), 0] * N.

Outcome and fallback (the reference replays a stale plan on every SLSQP "failure", including the
40-iteration limit, notes §7.8 #14; here a plan is kept on its merits):

* The solver returns the lowest-cost point it evaluated. Every point it evaluates is inside the
  bounds (clipped against SLSQP's last-ULP overshoot), so every one is a feasible plan; J of the returned plan is
  never above J of the warm start.
* ``converged`` and ``max_iter`` are normal outcomes: the plan is applied (``fallback`` None).
* ``deadline`` (solve time over ``deadline_ms``, checked after every evaluation), ``linesearch``
  and ``qp_failure`` stop the solve early: the best plan is applied if it is strictly cheaper than
  the warm start (``fallback = "best_iterate"``); otherwise the warm start itself, i.e. the
  shifted previous plan (``"shifted_plan"``); with no previous plan (cold start), zero
  (``"zero"``, and the next cycle starts cold).
* An invalid or non-finite state, a non-finite reference or cost gives zero
  (``status = "invalid"``, ``fallback = "zero"``), and the next cycle starts cold.

Diagnostics every cycle: ``status``, ``iterations``, ``solve_ms``, ``fallback``, ``cost``
(J of the plan whose first command is applied; None for zero), ``evaluations``.

Speed (measured with ``rownav bench nmpc``): through ``scipy.optimize.minimize`` an analytic-
gradient solve spends about two thirds of its time in scipy's Python wrappers, so this module
drives scipy's SLSQP kernel (``scipy.optimize._slsqplib.slsqp``, the reverse-communication routine
``_minimize_slsqp`` loops over) directly: bounds only (m = 0), the same state, workspace sizes and
protocol. The cost keeps its forward pass and the adjoint sweep runs only when the kernel asks for
a gradient (the line search asks for more costs than gradients). If the private kernel is missing
(another scipy), the same problem goes through the public ``minimize`` (a test keeps the two
paths equal).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from nav.config import NMPC, CommonControl
from nav.controllers.base import ControlInput
from nav.controllers.nmpc_cost import Problem, make_lazy, make_problem
from nav.types import ControlOutput

try:  # scipy 1.16+: the C port of Kraft's routine, driven by reverse communication
    from scipy.optimize._slsqplib import slsqp as _slsqp_kernel
except ImportError:  # pragma: no cover - other scipy versions take the public path
    _slsqp_kernel = None

Clock = Callable[[], float]

# scipy's exit modes of Kraft's routine -> our status names
_STATUS = {0: "converged", 8: "linesearch", 9: "max_iter"}
_NORMAL = ("converged", "max_iter")


class _DeadlineHit(Exception):
    """Raised inside the objective to stop the public-path solver at the deadline."""


@dataclass(frozen=True, slots=True)
class Solution:
    """Lowest-cost plan the solver evaluated, with how the solve ended."""

    u: list[float]  # flat [v0, w0, ...]
    cost: float
    status: str  # converged | max_iter | deadline | linesearch | qp_failure | invalid
    iterations: int
    evaluations: int
    start_cost: float  # J of the (clipped) start; cost < start_cost iff the solve improved on it
    start: list[float]
    message: str = ""


class _Best:
    """Counts evaluations, keeps the lowest-cost evaluated point, and knows the deadline."""

    __slots__ = ("cost", "grad", "u", "f", "f0", "nfev", "clock", "t_stop", "last_u", "nit")

    def __init__(self, problem: Problem, clock: Clock, t_stop: float):
        self.cost, self.grad = make_lazy(problem)
        self.clock, self.t_stop = clock, t_stop
        self.u: list[float] = []
        self.f = math.inf
        self.f0 = math.nan  # cost at the first evaluated point (the start)
        self.nfev = 0
        self.nit = 0
        self.last_u: list[float] | None = None

    def __call__(self, u: list[float]) -> float:
        f = self.cost(u)
        if not self.nfev:
            self.f0 = f
        self.nfev += 1
        self.last_u = u
        if f < self.f:  # NaN never wins
            self.f, self.u = f, u
        return f

    def late(self) -> bool:
        return self.clock() > self.t_stop


def _clip(x: np.ndarray, xl: np.ndarray, xu: np.ndarray, tmp: np.ndarray) -> list[float]:
    # SLSQP may step outside the bounds by an ULP (scipy gh-11403); evaluate the clipped point
    return np.minimum(np.maximum(x, xl, out=tmp), xu, out=tmp).tolist()


def _solve_kernel(best: _Best, u0: list[float], lo: list[float], hi: list[float], max_iter: int, tol: float):
    """The loop of scipy's ``_minimize_slsqp`` for bounds only (m = meq = 0), minus its wrappers:
    the same state, workspace sizes and reverse-communication protocol (mode 1: cost wanted at x,
    mode -1: gradient wanted at x, anything else: done)."""
    n = len(u0)
    state = {
        "acc": tol, "alpha": 0.0, "f0": 0.0, "gs": 0.0, "h1": 0.0, "h2": 0.0, "h3": 0.0,
        "h4": 0.0, "t": 0.0, "t0": 0.0, "tol": 10.0 * tol, "exact": 0, "inconsistent": 0,
        "reset": 0, "iter": 0, "itermax": int(max_iter), "line": 0, "m": 0, "meq": 0,
        "mode": 0, "n": n,
    }  # fmt: skip
    indices = np.zeros(2 * n + 2, dtype=np.int32)
    # scipy's worst-case workspace with m = meq = 0, plus its top-up for no inequality constraints
    buffer = np.zeros(n * (n + 1) // 2 + 8 * n * n + 35 * n + 28 + 2 * n * (n + 1))
    mult = np.zeros(2 * n + 2)
    c_mat = np.zeros((1, n), order="F")
    d_vec = np.zeros(1)
    x = np.array(u0, dtype=float)
    xl = np.array(lo, dtype=float)
    xu = np.array(hi, dtype=float)
    tmp = np.empty(n)
    fx = best(_clip(x, xl, xu, tmp))
    if not math.isfinite(fx):
        return "invalid", 0, "non-finite cost"
    if best.late():  # already over budget (e.g. descheduled): keep the start
        return "deadline", 0, ""
    g = np.array(best.grad())
    while True:
        _slsqp_kernel(state, fx, g, c_mat, d_vec, x, mult, xl, xu, buffer, indices)
        mode = state["mode"]
        best.nit = state["iter"]
        if mode == 1:
            fx = best(_clip(x, xl, xu, tmp))
            if not math.isfinite(fx):
                return "invalid", best.nit, "non-finite cost"
        elif mode == -1:  # at the accepted point, normally the one just evaluated
            xc = _clip(x, xl, xu, tmp)
            if xc != best.last_u:
                best(xc)
            g = np.array(best.grad())
        else:
            status = _STATUS.get(mode, "qp_failure")
            return status, best.nit, "" if mode in _STATUS else f"SLSQP exit mode {mode}"
        if best.late():
            return "deadline", best.nit, ""


def _solve_public(best: _Best, u0: list[float], lo: list[float], hi: list[float], max_iter: int, tol: float):
    """The same solve through the public ``scipy.optimize.minimize`` (portable, slower)."""
    from scipy.optimize import minimize

    xl, xu, tmp = np.array(lo), np.array(hi), np.empty(len(lo))

    def fun(x: np.ndarray):
        f = best(_clip(x, xl, xu, tmp))
        if best.late():
            raise _DeadlineHit
        return f, np.array(best.grad())

    def count(intermediate_result) -> None:
        best.nit += 1

    try:
        res = minimize(fun, np.array(u0), jac=True, method="SLSQP", bounds=list(zip(lo, hi)),
                       callback=count, options={"maxiter": max_iter, "ftol": tol})  # fmt: skip
    except _DeadlineHit:
        return "deadline", best.nit, ""
    if not math.isfinite(res.fun):
        return "invalid", int(res.nit), "non-finite cost"
    status = _STATUS.get(int(res.status), "qp_failure")
    return status, int(res.nit), "" if int(res.status) in _STATUS else str(res.message)


def bounds(nmpc: NMPC, common: CommonControl) -> tuple[list[float], list[float]]:
    """Per-variable bounds of the flat U: v in [v_min, v_ref], w in [-w_max, w_max]."""
    n = nmpc.horizon
    return [nmpc.v_min_mps, -common.omega_max_radps] * n, [common.v_ref_mps, common.omega_max_radps] * n


def cold_start(nmpc: NMPC, common: CommonControl, v_d_mps: float) -> list[float]:
    """[clip(v_d, v_min, v_ref), 0] * N."""
    v0 = min(max(v_d_mps, nmpc.v_min_mps), common.v_ref_mps)
    return [v0, 0.0] * nmpc.horizon


def shift(u: Sequence[float]) -> list[float]:
    """Shift one step earlier and duplicate the last command: [u1, ..., u_{N-1}, u_{N-1}]."""
    return list(u[2:]) + list(u[-2:])


def solve(
    problem: Problem,
    u0: Sequence[float],
    common: CommonControl,
    clock: Clock = time.perf_counter,
    deadline_s: float = math.inf,
    use_kernel: bool = True,
) -> Solution:
    """Solve one NMPC problem from the start ``u0`` (clipped to the bounds)."""
    nmpc = problem.params
    lo, hi = bounds(nmpc, common)
    start = [min(max(float(a), l), h) for a, l, h in zip(u0, lo, hi)]
    best = _Best(problem, clock, clock() + deadline_s)
    if use_kernel and _slsqp_kernel is not None:
        status, nit, msg = _solve_kernel(best, start, lo, hi, nmpc.max_iter, nmpc.tol)
    else:
        status, nit, msg = _solve_public(best, start, lo, hi, nmpc.max_iter, nmpc.tol)
    if not best.u:  # nothing finite was evaluated
        return Solution(start, math.nan, "invalid", max(nit, 0), best.nfev, math.nan, start, msg or "non-finite cost")
    return Solution(list(best.u), best.f, status, max(nit, 0), best.nfev, best.f0, start, msg)


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


class NMPCController:
    """Eqs. (nmpc-dynamics), (nmpc-cost) solved by SLSQP each control cycle; see module docstring."""

    name = "nmpc"

    def __init__(self, nmpc: NMPC, common: CommonControl, clock: Clock = time.perf_counter):
        self.nmpc = nmpc
        self.common = common
        self._clock = clock
        self._plan: list[float] | None = None  # the plan whose first command was applied last

    def reset(self) -> None:
        self._plan = None

    @property
    def plan(self) -> list[float] | None:
        """The last applied plan (flat), or None after reset / a zero fallback."""
        return None if self._plan is None else list(self._plan)

    def warm_start(self, v_d_mps: float) -> list[float]:
        """The start of the next solve: the shifted previous plan, or the cold start."""
        if self._plan is None or len(self._plan) != 2 * self.nmpc.horizon:
            return cold_start(self.nmpc, self.common, v_d_mps)
        return shift(self._plan)

    def compute(self, inp: ControlInput) -> ControlOutput:
        t0 = self._clock()
        st = inp.state
        v_prev, w_prev = inp.last_cmd
        if not st.valid or not _finite(st.x_m, st.y_m, st.psi_rad, inp.v_d_mps, v_prev, w_prev):
            self._plan = None
            return self._out(0.0, 0.0, "invalid", 0, t0, "zero", None, 0)
        had_plan = self._plan is not None
        u0 = self.warm_start(inp.v_d_mps)
        problem = make_problem(self.nmpc, (st.x_m, st.y_m, st.psi_rad), inp.segment, inp.v_d_mps, (v_prev, w_prev))
        sol = solve(problem, u0, self.common, self._clock, self.nmpc.deadline_ms / 1000.0)
        fallback = None
        plan: list[float] | None = sol.u
        cost: float | None = sol.cost
        if sol.status == "invalid":
            plan, cost, fallback = None, None, "zero"
        elif sol.status not in _NORMAL:
            if sol.cost < sol.start_cost:  # strictly cheaper than the warm start
                fallback = "best_iterate"
            elif had_plan:
                fallback, plan, cost = "shifted_plan", sol.start, sol.start_cost
            else:
                plan, cost, fallback = None, None, "zero"
        self._plan = plan
        if plan is None:
            return self._out(0.0, 0.0, sol.status, sol.iterations, t0, fallback, None, sol.evaluations)
        return self._out(plan[0], plan[1], sol.status, sol.iterations, t0, fallback, cost, sol.evaluations)

    def _out(self, v, w, status, nit, t0, fallback, cost, nfev) -> ControlOutput:
        diag = {
            "status": status,
            "iterations": nit,
            "solve_ms": (self._clock() - t0) * 1000.0,
            "fallback": fallback,
            "cost": cost,
            "evaluations": nfev,
        }
        return ControlOutput(float(v), float(w), diag)
