"""The NMPC objective J(U) of eq. (nmpc-cost) over the forward-Euler model of eq. (nmpc-dynamics),
with its exact gradient.

Decision vector (flat, as SLSQP sees it): ``u = [v_0, w_0, v_1, w_1, ..., v_{N-1}, w_{N-1}]``.

Prediction (eq. nmpc-dynamics), j = 0..N-1::

    x_{j+1} = x_j + dt_p v_j cos psi_j,  y_{j+1} = y_j + dt_p v_j sin psi_j,
    psi_{j+1} = wrap(psi_j + dt_p w_j)

Objective (eq. nmpc-cost), errors recomputed at every predicted state against the active segment
exactly as :func:`nav.path.segment_errors` defines them::

    J = sum_{j=0}^{N-1} [ q_y e_y,j+1^2 + q_psi e_psi,j+1^2 + q_g dbar_g,j+1^2
                          + r_v (v_j - v_d)^2 + r_w w_j^2
                          + r_dv (v_j - v_{j-1})^2 + r_dw (w_j - w_{j-1})^2 - q_s s_{j+1} ]
        + q_y,f e_y,N^2 + q_psi,f e_psi,N^2 + q_g,f dbar_g,N^2

with ``(v_{-1}, w_{-1})`` the last applied command (a fixed boundary value, not a decision
variable; the reference code drops this j = 0 term, notes §7.8 #13), ``dbar_g`` the Euclidean
distance to the segment endpoint divided by max(L, 1 m) and ``s`` the projection coordinate
clipped to [0, 1].

The gradient is the adjoint (reverse-mode) derivative of the same computation, exact almost
everywhere: wrap has derivative 1, the clip has derivative 1 strictly inside (0, 1) and 0 outside
(one-sided 0 on the boundary), e_psi = wrap(psi_i - psi) has derivative -1. One call returns the
cost and the gradient together; plain Python floats because for N = 8 they beat numpy's per-call
overhead by a wide margin (measured: ``rownav bench nmpc``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

from nav.config import NMPC
from nav.path import Segment

_TWO_PI = 2.0 * math.pi
_PI = math.pi
_DEGENERATE_M2 = 1e-18  # same threshold as nav.path.segment_errors

CostGrad = Callable[[Sequence[float]], "tuple[float, list[float]]"]


@dataclass(frozen=True, slots=True)
class Problem:
    """One NMPC problem: everything J(U) depends on except U itself."""

    x_m: float
    y_m: float
    psi_rad: float
    segment: Segment
    v_d_mps: float
    v_prev_mps: float  # (v_-1, w_-1): the last applied command
    w_prev_radps: float
    params: NMPC


def make_problem(
    params: NMPC,
    state_xy_psi: Sequence[float],
    segment: Segment,
    v_d_mps: float,
    prev_cmd: Sequence[float],
) -> Problem:
    x, y, psi = (float(a) for a in state_xy_psi)
    return Problem(x, y, psi, segment, float(v_d_mps), float(prev_cmd[0]), float(prev_cmd[1]), params)


def flatten(u: Sequence) -> list[float]:
    """``[[v0, w0], ...]`` or ``[v0, w0, ...]`` -> flat list of floats."""
    out: list[float] = []
    for item in u:
        if isinstance(item, (int, float)):
            out.append(float(item))
        else:
            out.extend(float(a) for a in item)
    return out


def _constants(p: Problem) -> tuple:
    """Everything the objective needs besides U, as plain floats (bound as closure locals)."""
    prm = p.params
    seg = p.segment
    sx0, sy0, sx1, sy1 = seg.x0_m, seg.y0_m, seg.x1_m, seg.y1_m
    dx, dy = sx1 - sx0, sy1 - sy0
    dd = dx * dx + dy * dy
    length = math.sqrt(dd)
    if dd <= _DEGENERATE_M2:
        # segment_errors: e_y = e_psi = 0 and progress = 1 for a zero-length segment
        a_ey = b_ey = sdx = sdy = psi_seg = psi_on = 0.0
        s_off = 1.0
    else:
        a_ey, b_ey = dx / length, dy / length  # e_y = a (y - y0) - b (x - x0)
        sdx, sdy = dx / dd, dy / dd  # s = sdx (x - x0) + sdy (y - y0)
        s_off, psi_seg, psi_on = 0.0, math.atan2(dy, dx), 1.0
    inv_sc2 = 1.0 / max(length, 1.0) ** 2  # dbar_g^2 = |p - p_end|^2 / max(L, 1 m)^2
    stage = (prm.q_y, prm.q_psi * psi_on, prm.q_g)
    final = (prm.q_y + prm.q_y_f, (prm.q_psi + prm.q_psi_f) * psi_on, prm.q_g + prm.q_g_f)
    return (
        int(prm.horizon), float(prm.dt_pred_s), sx0, sy0, sx1, sy1, a_ey, b_ey, sdx, sdy, s_off,
        psi_seg, inv_sc2, stage, final, prm.q_s, prm.r_v, prm.r_omega, prm.r_dv, prm.r_domega,
        p.x_m, p.y_m, p.psi_rad, p.v_d_mps, p.v_prev_mps, p.w_prev_radps,
    )  # fmt: skip


def _forward_pass(k: tuple, kept: list | None) -> Callable[[Sequence[float]], float]:
    """``cost(u) -> J``: one pass of eq. (nmpc-dynamics) scoring eq. (nmpc-cost) over the constants
    ``k`` of :func:`_constants`. With a ``kept`` list, each pass leaves ``kept[:] = [u, steps]``,
    per step j the quantities of q_{j+1} the adjoint sweep needs: (cos psi_j, sin psi_j, e_y,
    e_psi, gx, gy, s). The one pass serves both the solver's cost and the plain objective."""
    (n_h, dt, sx0, sy0, sx1, sy1, a_ey, b_ey, sdx, sdy, s_off, psi_seg, inv_sc2, stage, final,
     q_s, r_v, r_w, r_dv, r_dw, x_init, y_init, psi_init, v_d, v_m1, w_m1) = k  # fmt: skip
    weights = (stage,) * (n_h - 1) + (final,)  # state weights on q_{j+1}; terminal ones on q_N
    cos, sin = math.cos, math.sin

    def cost(u: Sequence[float]) -> float:
        steps: list | None = [] if kept is not None else None
        x, y, psi = x_init, y_init, psi_init
        vp, wp = v_m1, w_m1
        J = 0.0
        for (wy, wpsi, wg), v, w in zip(weights, u[0::2], u[1::2]):
            # input terms; the j = 0 increments are against the last applied command
            e_v = v - v_d
            inc_v = v - vp
            inc_w = w - wp
            J += r_v * e_v * e_v + r_w * w * w + r_dv * inc_v * inc_v + r_dw * inc_w * inc_w
            vp, wp = v, w
            # eq. nmpc-dynamics
            c = cos(psi)
            s = sin(psi)
            x += dt * v * c
            y += dt * v * s
            psi = (psi + dt * w + _PI) % _TWO_PI - _PI
            # state terms on q_{j+1}
            rx = x - sx0
            ry = y - sy0
            e_y = a_ey * ry - b_ey * rx
            e_psi = (psi_seg - psi + _PI) % _TWO_PI - _PI
            gx = x - sx1
            gy = y - sy1
            s_proj = sdx * rx + sdy * ry + s_off
            J += wy * e_y * e_y + wpsi * e_psi * e_psi + wg * (gx * gx + gy * gy) * inv_sc2
            J -= q_s * (0.0 if s_proj <= 0.0 else 1.0 if s_proj >= 1.0 else s_proj)
            if steps is not None:
                steps.append((c, s, e_y, e_psi, gx, gy, s_proj))
        if kept is not None:
            kept[0] = u
            kept[1] = steps
        return J

    return cost


def make_lazy(p: Problem) -> tuple[Callable[[Sequence[float]], float], Callable[[], list[float]]]:
    """``(cost, grad)``: ``cost(u)`` is J and keeps the forward pass; ``grad()`` is dJ/du at the
    last ``u`` given to ``cost``, by one adjoint sweep over the kept pass. SLSQP's line search
    asks for many costs but fewer gradients, so the sweep is only paid when wanted."""
    k = _constants(p)
    (n_h, dt, sx0, sy0, sx1, sy1, a_ey, b_ey, sdx, sdy, s_off, psi_seg, inv_sc2, stage, final,
     q_s, r_v, r_w, r_dv, r_dw, x_init, y_init, psi_init, v_d, v_m1, w_m1) = k  # fmt: skip
    last = n_h - 1
    weights = (stage,) * last + (final,)
    kept: list = [None, None]  # u, the per-step records of its forward pass
    cost = _forward_pass(k, kept)

    def grad() -> list[float]:
        u, steps = kept
        if u is None:
            raise RuntimeError("grad() before cost(u)")
        g = [0.0] * (2 * n_h)
        lam_x = lam_y = lam_p = 0.0  # dJ/dq_{j+1}, everything downstream included
        v_next = w_next = 0.0
        for j in range(last, -1, -1):
            c, s, e_y, e_psi, gx, gy, s_proj = steps[j]
            wy, wpsi, wg = weights[j]
            lam_x += 2.0 * (wg * inv_sc2 * gx - wy * e_y * b_ey)
            lam_y += 2.0 * (wg * inv_sc2 * gy + wy * e_y * a_ey)
            lam_p -= 2.0 * wpsi * e_psi  # d e_psi / d psi = -1 (wrap: 1 a.e.)
            if 0.0 < s_proj < 1.0:  # the clip passes the gradient only strictly inside
                lam_x -= q_s * sdx
                lam_y -= q_s * sdy
            v = u[2 * j]
            w = u[2 * j + 1]
            vp, wp = (u[2 * j - 2], u[2 * j - 1]) if j else (v_m1, w_m1)
            gv = 2.0 * (r_v * (v - v_d) + r_dv * (v - vp)) + dt * (lam_x * c + lam_y * s)
            gw = 2.0 * (r_w * w + r_dw * (w - wp)) + dt * lam_p
            if j != last:  # the next increment (v_{j+1} - v_j) also depends on v_j
                gv -= 2.0 * r_dv * (v_next - v)
                gw -= 2.0 * r_dw * (w_next - w)
            g[2 * j] = gv
            g[2 * j + 1] = gw
            lam_p += dt * v * (lam_y * c - lam_x * s)  # through psi_j into x_{j+1}, y_{j+1}
            v_next, w_next = v, w
        return g

    return cost, grad


def make_cost_grad(p: Problem) -> CostGrad:
    """``f(u) -> (J, dJ/du)`` for one problem."""
    cost, grad = make_lazy(p)

    def cost_grad(u: Sequence[float]) -> tuple[float, list[float]]:
        return cost(u), grad()

    return cost_grad


def rollout(p: Problem, u: Sequence[float]) -> list[tuple[float, float, float]]:
    """Predicted states q_0..q_N of eq. (nmpc-dynamics) for a flat ``u``."""
    dt = p.params.dt_pred_s
    x, y, psi = p.x_m, p.y_m, p.psi_rad
    out = [(x, y, psi)]
    for j in range(p.params.horizon):
        v, w = u[2 * j], u[2 * j + 1]
        x, y, psi = x + dt * v * math.cos(psi), y + dt * v * math.sin(psi), (psi + dt * w + _PI) % _TWO_PI - _PI
        out.append((x, y, psi))
    return out


def objective(
    params: NMPC,
    state_xy_psi: Sequence[float],
    segment: Segment,
    v_d_mps: float,
    prev_cmd: Sequence[float],
    u: Sequence,
) -> float:
    """J(U) of eq. (nmpc-cost); ``u`` as ``[[v, w], ...]`` or flat. The bench reports this."""
    p = make_problem(params, state_xy_psi, segment, v_d_mps, prev_cmd)
    flat = flatten(u)
    if len(flat) != 2 * params.horizon:
        raise ValueError(f"u has {len(flat) // 2} commands, the horizon is {params.horizon}")
    return make_cost_grad(p)(flat)[0]


def make_cost(p: Problem) -> Callable[[Sequence[float]], float]:
    """J(U) alone, keeping nothing: the plain objective, for finite differences and reports."""
    return _forward_pass(_constants(p), None)
