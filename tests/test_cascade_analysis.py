"""cascade_analysis: spectral radius of the sampled PD attitude loop under
the stationary translational LQR, for the paper's Section 5.2 gains and the
default preset, with an independent step-by-step simulation of the same
linear cascade."""

import math

import numpy as np
import pytest
import scipy.linalg

from quadbat_drake.control.cascade_analysis import (
    axis_closed_loop,
    spectral_radius,
)
from quadbat_drake.control.subspace_lqr import SubspaceLqrParams
from quadbat_drake.scenario import GRAVITY, Scenario


def _scenario(preset, **gains):
    return Scenario(controller=SubspaceLqrParams(preset=preset, **gains))


PAPER = _scenario("paper")
DEFAULT = _scenario("default")
LAG = DEFAULT.quadrotor.motor_time_constant_down  # 25 ms, the slower one


def test_paper_gains_are_unstable_on_x():
    """Section 5.2 gains (kp 10, kd 12, Q diag(50, 1), R 1 on x) without
    motor lag: spectral radius about 1.045, as the independent check of
    paper-notes item 6 found (that was a rough model: 0.01). The motor lag
    only adds phase lag: still unstable."""
    assert (PAPER.controller.attitude_kp, PAPER.controller.attitude_kd) == \
        (10.0, 12.0)
    no_lag = spectral_radius(PAPER, axis="x", motor_time_constant=0.0)
    lag = spectral_radius(PAPER, axis="x", motor_time_constant=LAG)
    print(f"\npaper preset, x: {no_lag:.4f} without lag, {lag:.4f} with "
          f"{1e3 * LAG:g} ms lag")
    assert no_lag > 1.0
    assert no_lag == pytest.approx(1.045, abs=0.01)
    assert lag > 1.0
    # The default motor_time_constant is the slower (down) one.
    assert spectral_radius(PAPER, axis="x") == lag


def test_faster_attitude_loop_is_stable():
    """kp 30, kd 60 without lag, same Q and R: about 0.87 (paper-notes
    item 6; rough model, 0.02)."""
    scenario = _scenario("paper", attitude_kp=30.0, attitude_kd=60.0)
    rho = spectral_radius(scenario, axis="x", motor_time_constant=0.0)
    print(f"\nkp 30 kd 60, x, no lag: {rho:.4f}")
    assert rho == pytest.approx(0.87, abs=0.02)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("tau", [0.0, LAG])
def test_default_preset_is_stable(axis, tau):
    """The shipped default gains give a spectral radius below 1 on every
    axis, with and without the motor lag; the margin is kept at 5 %."""
    rho = spectral_radius(DEFAULT, axis=axis, motor_time_constant=tau)
    print(f"\ndefault preset, {axis}, tau {1e3 * tau:g} ms: {rho:.4f}")
    assert rho < 0.95


@pytest.mark.parametrize("tau", [0.0, LAG])
def test_x_and_y_agree_by_symmetry(tau):
    """Ixx = Iyy and equal weights: the roll/y loop (y driven by -g phi)
    has the same spectral radius as the pitch/x loop."""
    assert DEFAULT.quadrotor.inertia[0] == DEFAULT.quadrotor.inertia[1]
    for scenario in (PAPER, DEFAULT):
        x = spectral_radius(scenario, axis="x", motor_time_constant=tau)
        y = spectral_radius(scenario, axis="y", motor_time_constant=tau)
        assert y == pytest.approx(x, rel=1e-9)


def _rk4_step(f, x, u, dt):
    k1 = f(x, u)
    k2 = f([a + 0.5 * dt * b for a, b in zip(x, k1)], u)
    k3 = f([a + 0.5 * dt * b for a, b in zip(x, k2)], u)
    k4 = f([a + dt * b for a, b in zip(x, k3)], u)
    return [a + dt / 6 * (b + 2 * c + 2 * d + e)
            for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def _lqr_gain(b, q, r, dt):
    """Stationary gain of the 2-state ZOH model [p, v] driven by b."""
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([[b * dt**2 / 2], [b * dt]])
    Q, R = np.diag(q), np.array([[r]])
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A).ravel()


def _simulate_axis(scenario, axis, tau, periods, substeps=4):
    """The linear cascade flown step by step: continuous plant integrated
    with RK4 (`substeps` per stabiliser sample), the PD torque sampled and
    held at the stabiliser rate, the LQR set-point (or thrust) sampled and
    held for one link period. Returns the state norm at each link sample."""
    q, c = scenario.quadrotor, scenario.controller
    dt = 1.0 / scenario.link.rate
    h = 1.0 / c.stabilizer_rate
    samples = round(dt / h)
    if axis == "z":
        m = q.mass
        K = _lqr_gain(1.0 / m, c.q_diagonal[4:6], c.r_diagonal[0], dt)

        def f(x, u):  # [z, z_dot, thrust - m g]
            thrust = x[2] if tau > 0 else u
            return [x[1], thrust / m, (u - x[2]) / tau if tau > 0 else 0.0]

        x = [0.1, -0.2, 0.0]
        norms = []
        for _ in range(periods):
            norms.append(math.hypot(*x))
            u = -(K[0] * x[0] + K[1] * x[1])
            for _ in range(samples * substeps):
                x = _rk4_step(f, x, u, h / substeps)
        return np.array(norms)

    # Horizontal axis: x is driven by +g theta (R entry of theta), y by
    # -g phi (R entry of phi).
    sign, inertia, r = {
        "x": (1.0, q.inertia[1], c.r_diagonal[2]),
        "y": (-1.0, q.inertia[0], c.r_diagonal[1]),
    }[axis]
    rows = [0, 1] if axis == "x" else [2, 3]
    K = _lqr_gain(sign * GRAVITY, [c.q_diagonal[i] for i in rows], r,
                  dt)
    kp, kd = c.attitude_kp, c.attitude_kd

    def f(x, torque_command):  # [p, v, angle, rate, torque]
        torque = x[4] if tau > 0 else torque_command
        return [x[1], sign * GRAVITY * x[2], x[3], torque / inertia,
                (torque_command - x[4]) / tau if tau > 0 else 0.0]

    x = [0.1, -0.2, 0.05, 0.3, 0.0]
    norms = []
    for _ in range(periods):
        norms.append(math.sqrt(sum(v * v for v in x)))
        setpoint = -(K[0] * x[0] + K[1] * x[1])
        for _ in range(samples):
            command = inertia * kd * (kp * (setpoint - x[2]) - x[3])
            for _ in range(substeps):
                x = _rk4_step(f, x, command, h / substeps)
    return np.array(norms)


@pytest.mark.parametrize("preset, axis, tau", [
    ("paper", "x", 0.0),
    ("paper", "x", LAG),
    ("default", "x", LAG),
    ("default", "y", 0.0),
    ("default", "z", LAG),
])
def test_spectral_radius_matches_step_by_step_simulation(preset, axis, tau):
    """The per-period growth of the simulated state norm, measured over
    200 link periods after a 200-period transient (peaks over 20-period
    windows, to step over the oscillation of a complex eigenvalue pair),
    equals the spectral radius of the analysed map within 1 %."""
    scenario = PAPER if preset == "paper" else DEFAULT
    norms = _simulate_axis(scenario, axis, tau, periods=400)
    growth = (norms[380:400].max() / norms[180:200].max()) ** (1 / 200)
    rho = spectral_radius(scenario, axis=axis, motor_time_constant=tau)
    print(f"\n{preset} {axis} tau {1e3 * tau:g} ms: simulated growth "
          f"{growth:.4f}, spectral radius {rho:.4f}")
    assert growth == pytest.approx(rho, rel=0.01)


def test_map_matches_simulation_over_one_period():
    """Sharper than the growth rate: one link period of the simulation
    from each basis state reproduces the columns of axis_closed_loop (the
    held set-point is the map's last state, overwritten at the sample, so
    its column is zero). RK4 at 0.5 ms: 1e-8."""
    scenario, tau = DEFAULT, LAG
    c, q = scenario.controller, scenario.quadrotor
    dt, h = 1.0 / scenario.link.rate, 1.0 / c.stabilizer_rate
    K = _lqr_gain(GRAVITY, c.q_diagonal[0:2], c.r_diagonal[2], dt)
    inertia, kp, kd = q.inertia[1], c.attitude_kp, c.attitude_kd

    def f(x, u):
        return [x[1], GRAVITY * x[2], x[3], x[4] / inertia,
                (u - x[4]) / tau]

    M = axis_closed_loop(scenario, axis="x", motor_time_constant=tau)
    assert M.shape == (6, 6)
    for j in range(5):
        x = [0.0] * 5
        x[j] = 1.0
        setpoint = -(K[0] * x[0] + K[1] * x[1])
        for _ in range(round(dt / h)):
            u = inertia * kd * (kp * (setpoint - x[2]) - x[3])
            for _ in range(4):
                x = _rk4_step(f, x, u, h / 4)
        np.testing.assert_allclose(M[:5, j], x, rtol=1e-6, atol=1e-8)
        assert M[5, j] == pytest.approx(setpoint)
    np.testing.assert_allclose(M[:, 5], 0.0, atol=1e-12)
