"""The simulated chassis (SIM.md "Plant"): latency, lags, limits, slip, drift, disturbance, states."""

import math

import numpy as np
import pytest

from nav.config import SimPlant
from nav.sim.plant import AUTO_ACTIVE, AUTO_READY, MANUAL_READY, Plant

QUIET = dict(heading_disturbance_sd_degps=0.0)


def plant(seed=0, **kw):
    return Plant(SimPlant(**kw), np.random.default_rng(seed))


def hold(p, v, w, until_s, every_s=0.1):
    """Re-send (v, w) every ``every_s`` (the chassis times out otherwise) and run to ``until_s``."""
    while p.t_s < until_s - 1e-9:
        p.command(v, w, p.t_s)
        p.run(min(p.steps_until(p.t_s + every_s), p.steps_until(until_s)))


def test_latency_then_first_order_lag_without_accel_limit():
    p = plant(accel_max_mps2=100.0, **QUIET)
    p.command(1.0, 0.0, 0.0)
    p.run(p.steps_until(0.035))
    assert p.v_mps == 0.0 and p.state == MANUAL_READY  # nothing before the 40 ms latency
    hold(p, 1.0, 0.0, 0.04 + 0.20)  # one tau_v after the command takes effect
    assert p.state == AUTO_ACTIVE
    # exact discretisation: v(t) = 1 - exp(-(t - 0.04) / 0.2) at grid times
    assert p.v_mps == pytest.approx(1.0 - math.exp(-1.0), abs=1e-9)
    hold(p, 1.0, 0.0, 0.04 + 0.60)
    assert p.v_mps == pytest.approx(1.0 - math.exp(-3.0), abs=1e-9)


def test_yaw_rate_lag_is_tau_w():
    p = plant(alpha_max_radps2=100.0, **QUIET)
    hold(p, 0.0, 0.5, 0.04 + 0.12)
    assert p.w_radps == pytest.approx(0.5 * (1.0 - math.exp(-1.0)), abs=1e-9)


def test_acceleration_limit_ramps_speed():
    p = plant(**QUIET)
    hold(p, 1.0, 0.0, 0.04 + 0.5)
    # lag would want 5 m/s^2 at the start; the 1 m/s^2 limit holds until v ~ 0.8: v = 1.0 * 0.5 s
    assert p.v_mps == pytest.approx(0.5, abs=1e-9)
    assert p.a_mps2 == pytest.approx(1.0)


def test_yaw_slip_and_outward_lateral_drift():
    p = plant(**QUIET)
    hold(p, 1.0, 0.5, 10.0)
    assert p.w_radps == pytest.approx(0.5, abs=1e-6)  # the wheels do what was asked
    assert p.yaw_rate_radps == pytest.approx((1 - 0.08) * 0.5, abs=1e-6)  # the chassis turns 8 % less
    # one step's displacement in the body frame: forward v h, sideways -0.02 v omega h (outward = right)
    x0, y0, psi0 = p.x_m, p.y_m, p.psi_rad
    p.run(1)
    h = p.dt_s
    pm = psi0 + 0.5 * p.yaw_rate_radps * h
    dx, dy = p.x_m - x0, p.y_m - y0
    forward = dx * math.cos(pm) + dy * math.sin(pm)
    left = -dx * math.sin(pm) + dy * math.cos(pm)
    assert forward / h == pytest.approx(1.0, abs=1e-6)
    assert left / h == pytest.approx(-0.02 * 1.0 * 0.46, abs=1e-6)


def test_chassis_clamps():
    p = plant(**QUIET)
    hold(p, 5.0, -4.0, 6.0)
    assert p.v_mps == pytest.approx(2.0, abs=1e-6) and p.w_radps == pytest.approx(-1.5, abs=1e-6)


def test_state_machine_and_timeout():
    p = plant(**QUIET)
    assert p.state == MANUAL_READY
    hold(p, 0.5, 0.0, 2.0)
    assert p.state == AUTO_ACTIVE and p.v_mps > 0.49
    # the last command (sent at t = 1.9) applies at 1.94; with the 0.3 s timeout the chassis
    # leaves AUTO_ACTIVE after 2.24
    p.run(p.steps_until(2.2))
    assert p.state == AUTO_ACTIVE
    p.run(p.steps_until(2.3))
    assert p.state == AUTO_READY
    p.run(p.steps_until(6.0))
    assert p.v_mps == pytest.approx(0.0, abs=1e-6)  # stopped itself
    hold(p, 0.5, 0.0, 7.0)
    assert p.state == AUTO_ACTIVE


def test_auto_not_enabled_ignores_commands():
    p = plant(auto_enabled=False, **QUIET)
    hold(p, 1.0, 0.3, 3.0)
    assert p.state == MANUAL_READY and p.v_mps == 0.0 and p.x_m == 0.0


def test_non_finite_commands_are_ignored():
    p = plant(**QUIET)
    hold(p, 1.0, 0.0, 2.0)
    p.command(float("nan"), 0.0, p.t_s)
    p.run(20)
    assert math.isfinite(p.x_m) and p.v_mps > 0.9


def test_heading_disturbance_statistics():
    """Gauss-Markov: stationary sd 0.2 deg/s, correlation exp(-dt/5 s)."""
    p = plant(seed=3)
    n = 100_000  # 500 s at 200 Hz: 100 correlation times
    d = np.empty(n)
    for i in range(n):
        p.run(1)
        d[i] = p.d_radps
    assert np.degrees(d.std()) == pytest.approx(0.2, rel=0.25)
    lag = int(5.0 / p.dt_s)
    rho = np.corrcoef(d[:-lag], d[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.15)
    # standing still with zero commands the yaw drifts only by the disturbance
    assert p.x_m == 0.0 and p.y_m == 0.0


def test_determinism_per_seed_and_independence_of_slicing():
    def run(seed, chunk_s):
        p = plant(seed=seed)
        t = 0.0
        while t < 20.0 - 1e-9:
            p.command(1.0, 0.3 * math.sin(t), t)
            t = round(t + 0.1, 10)
            while p.t_s < t - 1e-9:  # advance in odd-sized slices
                p.run(max(1, min(p.steps_until(p.t_s + chunk_s), p.steps_until(t))))
        return p.x_m, p.y_m, p.psi_rad

    a = run(7, 0.1)
    assert run(7, 0.1) == a
    assert run(7, 0.037) == a  # the same grid, whatever the slices
    assert run(8, 0.1) != a


def test_set_pose_puts_the_robot_at_rest():
    p = plant()
    hold(p, 1.0, 0.2, 3.0)
    p.command(1.0, 0.0, p.t_s)
    p.set_pose(5.0, -2.0, 4.0)
    assert (p.x_m, p.y_m) == (5.0, -2.0) and p.psi_rad == pytest.approx(4.0 - 2 * math.pi)
    assert p.v_mps == 0.0 and p.w_radps == 0.0
    p.run(10)
    assert p.v_mps == 0.0  # the pending command was dropped


def test_pose_interpolation_within_the_last_step():
    p = plant(**QUIET)
    hold(p, 1.0, 0.0, 5.0)
    x1 = p.x_m
    assert p.pose_at(p.t_s)[0] == x1
    half = p.pose_at(p.t_s - 0.5 * p.dt_s)[0]
    assert half == pytest.approx(0.5 * (p.prev_x_m + x1))
