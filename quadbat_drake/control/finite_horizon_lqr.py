"""Finite-horizon discrete LQR on the translational subspace (Eqs. 23-30).

Conventions (paper-notes items 1 to 3):
- w_perp = [x, x_dot, y, y_dot, z, z_dot] (m, m/s), error to the reference.
- v_hat = [U1 - m g (N), phi (rad), theta (rad)] (text under Eq. 22); the
  columns of B follow that order: x is driven by theta, y by -phi.
- A, B are the exact zero-order-hold discretisation of Eq. 3 (Eq. 25).
- K_k = (R + B' P_{k+1} B)^-1 B' P_{k+1} A and
  P_k = Q + A' P_{k+1} (A - B K_k), P_N = Qf: the usual index convention,
  the one Drake's FiniteHorizonLinearQuadraticRegulator uses (Eq. 28 writes
  P_k for P_{k+1}).
"""

import numpy as np
import scipy.linalg
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
)
from pydrake.systems.framework import (
    BasicVector,
    DiscreteStateIndex,
    LeafSystem,
)
from pydrake.systems.primitives import LinearSystem

from quadbat_drake.scenario import GRAVITY, ControllerParams, QuadrotorParams


def translational_model(dt: float, mass: float):
    """(A, B) of Eq. 25 for a sample time `dt` (s) and `mass` (kg)."""
    A = np.eye(6)
    A[0, 1] = A[2, 3] = A[4, 5] = dt
    B = np.zeros((6, 3))
    B[0, 2], B[1, 2] = GRAVITY * dt**2 / 2, GRAVITY * dt
    B[2, 1], B[3, 1] = -GRAVITY * dt**2 / 2, -GRAVITY * dt
    B[4, 0], B[5, 0] = dt**2 / (2 * mass), dt / mass
    return A, B


def riccati_gains(A, B, Q, R, Qf, N):
    """Backward Riccati recursion of Eqs. 28-29 over N steps.

    Returns K with shape (N, m, n), K[k] applied at step k, and the
    cost-to-go P with shape (N + 1, n, n), P[N] = Qf.
    """
    n, m = B.shape
    K = np.zeros((N, m, n))
    P = np.zeros((N + 1, n, n))
    P[N] = Qf
    for k in range(N - 1, -1, -1):
        BtP = B.T @ P[k + 1]
        K[k] = np.linalg.solve(R + BtP @ B, BtP @ A)
        P[k] = Q + A.T @ P[k + 1] @ (A - B @ K[k])
        P[k] = 0.5 * (P[k] + P[k].T)
    return K, P


def drake_gains(A, B, Q, R, Qf, N, dt):
    """The same gain sequence K (N, m, n) from Drake's
    FiniteHorizonLinearQuadraticRegulator on the discrete LinearSystem."""
    n, m = B.shape
    system = LinearSystem(A, B, np.eye(n), np.zeros((n, m)), dt)
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, np.zeros(m))
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.Qf = Qf
    result = FiniteHorizonLinearQuadraticRegulator(
        system, context, 0.0, N * dt, Q, R, options)
    return np.array([result.K.value(k * dt) for k in range(N)])


def infinite_horizon_gain(A, B, Q, R) -> np.ndarray:
    """The stationary gain from scipy's discrete algebraic Riccati solver."""
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


class FiniteHorizonLqr(LeafSystem):
    """Eq. 27/30: translational LQR at the link rate.

    .. pydrake_system::

        name: FiniteHorizonLqr
        input_ports:
        - quadrotor_state
        - reference
        - feedforward
        - time_to_go
        output_ports:
        - command

    Every 1/rate s it forms delta w_perp = w_perp - w_perp_d from
    ``quadrotor_state`` (12) and ``reference`` (8: [x, x_dot, y, y_dot, z,
    z_dot, phi, theta]; only the first six are used) and holds
    ``command`` = [U1 (N), phi_d, theta_d (rad)] = ``feedforward`` - K
    delta w_perp (Eq. 30), where ``feedforward`` is the reference's
    [U1, phi, theta]. K is the finite-horizon gain for the whole number of
    steps left to the batting time (``time_to_go``, s); when that is not
    positive (hover, return) the stationary gain is used. The thrust is
    limited to [0, 4 max_rotor_thrust] and phi_d, theta_d each to
    +-max_tilt; a command that is not finite is dropped and the previous
    one held.
    """

    def __init__(self, quadrotor: QuadrotorParams,
                 controller: ControllerParams, *, rate: float,
                 max_horizon: float):
        super().__init__()
        self._dt = 1.0 / rate
        self._hover_thrust = quadrotor.mass * GRAVITY
        self._max_thrust = 4 * quadrotor.max_rotor_thrust
        self._max_tilt = controller.max_tilt
        A, B = translational_model(self._dt, quadrotor.mass)
        Q = np.diag(controller.q_diagonal)
        R = np.diag(controller.r_diagonal)
        Qf = controller.terminal_weight * Q
        self._num_steps = int(np.ceil(max_horizon / self._dt))
        if controller.lqr_solver == "drake":
            self.gains = drake_gains(A, B, Q, R, Qf, self._num_steps,
                                     self._dt)
        else:
            self.gains, _ = riccati_gains(A, B, Q, R, Qf, self._num_steps)
        self.stationary_gain = infinite_horizon_gain(A, B, Q, R)
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", 12)
        self.reference_port = self.DeclareVectorInputPort("reference", 8)
        self.feedforward_port = self.DeclareVectorInputPort("feedforward", 3)
        self.time_to_go_port = self.DeclareVectorInputPort("time_to_go", 1)
        index = self.DeclareDiscreteState(
            BasicVector([self._hover_thrust, 0.0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.command_port = self.DeclareStateOutputPort(
            "command", DiscreteStateIndex(index))

    def gain(self, time_to_go: float) -> np.ndarray:
        """K for `time_to_go` s left to the batting time."""
        if not time_to_go > 0:
            return self.stationary_gain
        # At least one step left: a time_to_go within rounding of 0 would
        # otherwise index one past the last gain.
        steps = max(int(np.ceil(time_to_go / self._dt - 1e-9)), 1)
        return self.gains[max(self._num_steps - steps, 0)]

    def compute_command(self, quadrotor_state, reference, feedforward,
                        time_to_go):
        """[U1, phi_d, theta_d] for the given inputs (Eq. 30)."""
        q = np.asarray(quadrotor_state)
        w_perp = q[[0, 6, 1, 7, 2, 8]]
        error = w_perp - np.asarray(reference)[:6]
        delta_v = -self.gain(time_to_go) @ error
        command = np.asarray(feedforward) + delta_v
        thrust = np.clip(command[0], 0.0, self._max_thrust)
        tilt = np.clip(command[1:], -self._max_tilt, self._max_tilt)
        return np.array([thrust, *tilt])

    def _update(self, context, discrete_state):
        command = self.compute_command(
            self.quadrotor_state_port.Eval(context),
            self.reference_port.Eval(context),
            self.feedforward_port.Eval(context),
            self.time_to_go_port.Eval(context)[0])
        # Last line of defence: a non-finite input never reaches the rotors;
        # the previous command is held instead.
        if np.all(np.isfinite(command)):
            discrete_state.set_value(command)
