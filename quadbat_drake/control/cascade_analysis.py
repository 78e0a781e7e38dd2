"""Linear stability analysis of the cascade: on-board PD attitude loop
(sampled at the stabiliser rate, with motor lag) under the translational
LQR (sampled at the link rate), linearised at hover.

Per horizontal axis the continuous state is [position, velocity, angle,
angle rate, torque]; the torque follows the sampled PD command through the
motor lag (the rotor lag seen as a torque lag; without lag the torque is
not a state); the LQR's attitude
set-point is held for one link period. The closed loop over one link
period is a linear map whose spectral radius decides stability (< 1).
Left out: the one stabiliser sample (2 ms) by which the simulated
stabiliser sees a new LQR command late when both sample at the same
instant (it moves the radius by under 0.004 for both presets), the radio
delay, and the larger finite-horizon gains near the batting time.
"""

import numpy as np
import scipy.linalg

from quadbat_drake.control.finite_horizon_lqr import (
    infinite_horizon_gain,
    translational_model,
)
from quadbat_drake.scenario import GRAVITY, Scenario


def axis_closed_loop(scenario: Scenario, *, axis: str = "x",
                     motor_time_constant: float | None = None) -> np.ndarray:
    """The closed-loop map over one link period of the `axis` loop ("x":
    pitch drives x, "y": roll drives y, "z": thrust drives z), with the
    stationary LQR gain. `motor_time_constant` defaults to the slower
    (down) one; 0 removes the lag."""
    q, c = scenario.quadrotor, scenario.controller
    tau = (q.motor_time_constant_down if motor_time_constant is None
           else motor_time_constant)
    dt = 1.0 / scenario.link.rate
    h = 1.0 / c.stabilizer_rate
    A, B = translational_model(dt, q.mass)
    if axis == "z":
        return _altitude_closed_loop(scenario, A, B, tau, dt)
    rows, column, sign, inertia = {
        "x": ([0, 1], 2, 1.0, q.inertia[1]),
        "y": ([2, 3], 1, -1.0, q.inertia[0]),
    }[axis]
    Q = np.diag(np.asarray(c.q_diagonal)[rows])
    R = np.array([[c.r_diagonal[column]]])
    K = infinite_horizon_gain(A[np.ix_(rows, rows)], B[rows][:, [column]],
                              Q, R)

    # Continuous [p, v, angle, rate(, torque)], input = torque command.
    n = 5 if tau > 0 else 4
    Ac = np.zeros((n, n))
    Bc = np.zeros((n, 1))
    Ac[0, 1] = 1.0
    Ac[1, 2] = sign * GRAVITY
    Ac[2, 3] = 1.0
    if tau > 0:
        Ac[3, 4] = 1.0 / inertia
        Ac[4, 4] = -1.0 / tau
        Bc[4, 0] = 1.0 / tau
    else:
        Bc[3, 0] = 1.0 / inertia
    block = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, n + 1))]])
                              * h)
    Ad, Bd = block[:n, :n], block[:n, n:]
    kp, kd = c.attitude_kp, c.attitude_kd
    # Sampled PD: command = I kd (kp (setpoint - angle) - rate).
    feedback = np.zeros((1, n))
    feedback[0, 2:4] = -inertia * kd * kp, -inertia * kd
    setpoint_gain = np.array([[inertia * kd * kp]])
    # Augment with the held set-point; one stabiliser sample:
    step = np.block([[Ad + Bd @ feedback, Bd @ setpoint_gain],
                     [np.zeros((1, n)), np.eye(1)]])
    period = np.linalg.matrix_power(step, int(round(dt / h)))
    # The LQR sets the held set-point from [position, velocity] (v_hat's
    # angle column; y is driven by -phi, which `sign` absorbs in B).
    sample = np.eye(n + 1)
    sample[n] = 0.0
    sample[n, :2] = -K.ravel()
    return period @ sample


def _altitude_closed_loop(scenario, A, B, tau, dt) -> np.ndarray:
    """[z, z_dot, thrust]: the thrust command is held for one link period
    and reaches the rotors through the motor lag."""
    c = scenario.controller
    K = infinite_horizon_gain(A[4:, 4:], B[4:, :1],
                              np.diag(c.q_diagonal[4:]),
                              np.array([[c.r_diagonal[0]]]))
    Ac = np.zeros((3, 3))
    Bc = np.zeros((3, 1))
    Ac[0, 1] = 1.0
    Ac[1, 2] = 1.0 / scenario.quadrotor.mass
    if tau > 0:
        Ac[2, 2] = -1.0 / tau
        Bc[2, 0] = 1.0 / tau
    else:
        Ac = Ac[:2, :2]
        Bc = np.array([[0.0], [1.0 / scenario.quadrotor.mass]])
    n = Ac.shape[0]
    block = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, n + 1))]])
                              * dt)
    Ad, Bd = block[:n, :n], block[:n, n:]
    gain = np.zeros((1, n))
    gain[0, :2] = K.ravel()
    return Ad - Bd @ gain


def spectral_radius(scenario: Scenario, **kwargs) -> float:
    """Largest eigenvalue magnitude of axis_closed_loop."""
    return float(max(abs(np.linalg.eigvals(
        axis_closed_loop(scenario, **kwargs)))))
