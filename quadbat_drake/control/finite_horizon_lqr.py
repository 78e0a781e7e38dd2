"""Finite-horizon discrete LQR on the translational subspace (Eqs. 23-30).

Conventions (paper-notes items 1 to 3):
- w_perp = [x, x_dot, y, y_dot, z, z_dot] (m, m/s), error to the reference.
- v_hat = [U1 - m g (N), phi (rad), theta (rad)] (text under Eq. 22); the
  columns of B follow that order: x is driven by theta, y by -phi.
- `controller.lqr_model: hover`: A, B are the exact zero-order-hold
  discretisation of Eq. 3 (Eq. 25). `reference`: the translation of Eq. 2
  with v = [U1, phi, theta] and the exact thrust direction, linearised at
  the reference's thrust and attitude at every step and discretised with
  a zero-order hold (Eq. 12 along the reference); at hover both agree.
- K_k = (R + B_k' P_{k+1} B_k)^-1 B_k' P_{k+1} A_k and
  P_k = Q + A_k' P_{k+1} (A_k - B_k K_k), P_N = Qf: the usual index
  convention, the one Drake's FiniteHorizonLinearQuadraticRegulator uses
  (Eq. 28 writes P_k for P_{k+1}).
"""

import math

import numpy as np
import scipy.linalg
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
)
from pydrake.systems.framework import (
    BasicVector,
    DiscreteStateIndex,
    LeafSystem,
    LeafSystem_,
)
from pydrake.systems.primitives import LinearSystem
from pydrake.systems.scalar_conversion import TemplateSystem
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.planning.reference import Reference, hover_reference
from quadbat_drake.quadrotor_model import (
    body_rotation,
    hover_thrust,
    translational_acceleration,
    translational_input_jacobian,
)
from quadbat_drake.scenario import (
    GRAVITY,
    ControllerParams,
    QuadrotorParams,
    thrust_band,
)
from quadbat_drake.signals import (
    COMMAND_ATTITUDE,
    COMMAND_INPUTS,
    REFERENCE_W_PERP,
    Command,
    Disturbance,
    QuadrotorState,
    ReferenceState,
    size,
    zeros,
)

# w_perp's elements in the QuadrotorState layout.
_W_PERP = [QuadrotorState.get_fields().index(name)
           for name in ReferenceState.get_fields()[REFERENCE_W_PERP]]


def translational_model(dt: float, mass: float, nominal_input=None):
    """(A, B) over a sample time `dt` (s) for `mass` (kg), linearised at
    `nominal_input` = [U1 (N), phi, theta (rad)] (arrays (..., 3) give
    (..., 6, 6) and (..., 6, 3)); unset, hover: Eq. 25."""
    if nominal_input is None:
        nominal_input = [mass * GRAVITY, 0.0, 0.0]
    u = np.asarray(nominal_input, dtype=float)
    J = np.moveaxis(translational_input_jacobian(
        u[..., 0], u[..., 1], u[..., 2], mass), (0, 1), (-2, -1))
    A = np.broadcast_to(np.eye(6), u.shape[:-1] + (6, 6)).copy()
    A[..., [0, 2, 4], [1, 3, 5]] = dt
    B = np.zeros(u.shape[:-1] + (6, 3))
    B[..., [0, 2, 4], :] = dt**2 / 2 * J
    B[..., [1, 3, 5], :] = dt * J
    return A, B


def riccati_gains(A, B, Q, R, Qf, N):
    """Backward Riccati recursion of Eqs. 28-29 over N steps. A is (n, n)
    or, for a time-varying system, (N, n, n), the system at step k; B
    likewise (n, m) or (N, n, m).

    Returns K with shape (N, m, n), K[k] applied at step k, and the
    cost-to-go P with shape (N + 1, n, n), P[N] = Qf.
    """
    A = np.broadcast_to(A, (N,) + np.shape(A)[-2:])
    B = np.broadcast_to(B, (N,) + np.shape(B)[-2:])
    n, m = B.shape[1:]
    K = np.zeros((N, m, n))
    P = np.zeros((N + 1, n, n))
    P[N] = Qf
    for k in range(N - 1, -1, -1):
        BtP = B[k].T @ P[k + 1]
        K[k] = np.linalg.solve(R + BtP @ B[k], BtP @ A[k])
        P[k] = Q + A[k].T @ P[k + 1] @ (A[k] - B[k] @ K[k])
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


@TemplateSystem.define("TranslationalDynamics_", T_list=[float, AutoDiffXd])
def TranslationalDynamics_(T):

    class Impl(LeafSystem_[T]):
        """The translational subspace as a discrete-time system, for
        Drake's LQR: w_perp[k+1] from w_perp[k] under v = [U1, phi, theta]
        held for `dt` s (Eq. 2 translation at yaw zero, exact for the
        held input).

        .. pydrake_system::

            name: TranslationalDynamics
            input_ports:
            - v
        """

        def _construct(self, dt=0.02, mass=1.0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.dt, self.mass = dt, mass
            self.DeclareVectorInputPort("v", 3)
            self.DeclareDiscreteState(6)
            self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.dt, other.mass, converter=converter)

        def _update(self, context, discrete_state):
            w = context.get_discrete_state_vector().CopyToVector()
            U1, phi, theta = self.get_input_port().Eval(context)
            trig = math if T is float else np
            a = translational_acceleration(U1, phi, theta, 0.0, self.mass,
                                           trig)
            dt = self.dt
            nxt = []
            for axis in range(3):
                p, v = w[2 * axis], w[2 * axis + 1]
                nxt += [p + v * dt + a[axis] * dt**2 / 2, v + a[axis] * dt]
            discrete_state.get_mutable_vector().SetFromVector(
                np.array(nxt))

    return Impl


TranslationalDynamics = TranslationalDynamics_[None]


def drake_reference_gains(reference: Reference, times, dt: float,
                          mass: float, Q, R, Qf) -> np.ndarray:
    """Gains (N, 3, 6) along `reference` at `times` (N, dt apart) from
    Drake's discrete FiniteHorizonLinearQuadraticRegulator, linearising
    TranslationalDynamics about the reference (options.x0, options.u0)."""
    times = np.asarray(times, dtype=float)
    grid = np.append(times, times[-1] + dt)
    states = np.array([reference.output_vector(t)[REFERENCE_W_PERP]
                       for t in grid]).T
    inputs = reference.nominal_inputs(grid).T
    system = TranslationalDynamics(dt, mass)
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, inputs[:, 0])
    # Drake's discrete LQR wants its horizon on the system's sample grid
    # (offset 0); the system is time-invariant, so a local time from 0 is
    # exact.
    local = dt * np.arange(len(grid))
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.Qf = Qf
    options.x0 = PiecewisePolynomial.FirstOrderHold(local, states)
    options.u0 = PiecewisePolynomial.FirstOrderHold(local, inputs)
    result = FiniteHorizonLinearQuadraticRegulator(
        system, context, 0.0, local[-1], Q, R, options)
    return np.array([result.K.value(t) for t in local[:-1]])


class FiniteHorizonLqr(LeafSystem):
    """Eq. 27/30: translational LQR at the link rate.

    .. pydrake_system::

        name: FiniteHorizonLqr
        input_ports:
        - quadrotor_state
        - reference
        - feedforward
        - time_to_go
        - trajectory
        - disturbance (optional)
        output_ports:
        - command

    Every 1/rate s it forms delta w_perp = w_perp - w_perp_d from
    ``quadrotor_state`` (QuadrotorState) and ``reference`` (the
    ReferenceState layout of signals.py: [x, x_dot, y, y_dot, z, z_dot,
    phi, theta]; only w_perp, the first six, is used) and holds
    ``command`` = ``feedforward`` + [-K delta w_perp, 0, 0, 0, 0] (Eq. 30;
    both the Command layout): [U1 (N), phi_d, theta_d (rad)] corrected,
    then the reference's Euler-angle rates and accelerations for the
    stabiliser; when ``disturbance`` (the Smith predictor's, the
    Disturbance layout) is connected, the command cancels it. K is the
    finite-horizon gain for the whole number of steps left to the batting
    time
    (``time_to_go``, s); for `lqr_model` "reference" it is linearised
    along ``trajectory`` (the planner's Reference) from the reference
    time of the state it acts on (`preview` s ahead of now, as the
    planner's) to the batting time. When ``time_to_go`` is not positive
    (hover, return) the stationary hover gain is used. The thrust is kept
    in the band of controller.thrust_margin and phi_d, theta_d each within
    +-max_tilt; a command that is not finite is dropped and the previous
    one held.
    """

    def __init__(self, quadrotor: QuadrotorParams,
                 controller: ControllerParams, *, rate: float,
                 max_horizon: float, preview: float = 0.0):
        super().__init__()
        self._dt = 1.0 / rate
        self._preview = preview
        self._mass = quadrotor.mass
        self._model = controller.lqr_model
        self._solver = controller.lqr_solver
        self._thrust_band = thrust_band(controller, quadrotor)
        self._max_tilt = controller.max_tilt
        A, B = translational_model(self._dt, quadrotor.mass)
        self._Q = np.diag(controller.q_diagonal)
        self._R = np.diag(controller.r_diagonal)
        self._Qf = controller.terminal_weight * self._Q
        self._tangential_weight = controller.tangential_velocity_weight
        self._num_steps = int(np.ceil(max_horizon / self._dt))
        if self._model == "hover":
            if self._solver == "drake":
                self.gains = drake_gains(A, B, self._Q, self._R, self._Qf,
                                         self._num_steps, self._dt)
            else:
                self.gains, _ = riccati_gains(A, B, self._Q, self._R,
                                              self._Qf, self._num_steps)
        self.stationary_gain = infinite_horizon_gain(A, B, self._Q, self._R)
        # The reference model's gains to the batting time along the last
        # trajectory, (trajectory, end (s), K (N, 3, 6)): a later tick on
        # the same trajectory and end takes its gain from there (the same
        # recursion on the same grid) instead of solving it again. A memo
        # of a pure function, not state: it holds the trajectory it was
        # computed for and is used only for that very object.
        self._plan_gains = None
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", size(QuadrotorState))
        self.reference_port = self.DeclareVectorInputPort(
            "reference", size(ReferenceState))
        self.feedforward_port = self.DeclareVectorInputPort(
            "feedforward", size(Command))
        self.time_to_go_port = self.DeclareVectorInputPort("time_to_go", 1)
        self.trajectory_port = self.DeclareAbstractInputPort(
            "trajectory", AbstractValue.Make(hover_reference(
                quadrotor.initial_position, 0.0, quadrotor.mass)))
        self.disturbance_port = self.DeclareVectorInputPort(
            "disturbance", size(Disturbance))
        initial = zeros(Command)
        initial.U1 = hover_thrust(quadrotor)
        index = self.DeclareDiscreteState(BasicVector(initial[:]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.command_port = self.DeclareStateOutputPort(
            "command", DiscreteStateIndex(index))

    @staticmethod
    def steps_left(time_to_go: float, dt: float) -> int:
        """Whole steps left to the batting time (at least one: a
        time_to_go within rounding of 0 would otherwise index one past
        the last gain)."""
        return max(int(np.ceil(time_to_go / dt - 1e-9)), 1)

    def gain(self, time_to_go: float, trajectory: Reference | None = None,
             now: float = 0.0) -> np.ndarray:
        """K for `time_to_go` s left to the batting time; for the
        reference model, along `trajectory` from its time `now` (s)."""
        if not time_to_go > 0:
            return self.stationary_gain
        steps = self.steps_left(time_to_go, self._dt)
        if self._model == "hover":
            return self.gains[max(self._num_steps - steps, 0)]
        end = now + steps * self._dt
        plan = self._plan_gains
        if (plan is not None and plan[0] is trajectory
                and abs(plan[1] - end) < 0.5 * self._dt
                and steps <= len(plan[2])):
            return plan[2][len(plan[2]) - steps]
        times = now + self._dt * np.arange(steps)
        inputs = trajectory.nominal_inputs(np.append(times, end))
        Qf = self.terminal_cost(inputs[-1])
        if self._solver == "drake":
            K = drake_reference_gains(trajectory, times, self._dt,
                                      self._mass, self._Q, self._R, Qf)
        else:
            A, B = translational_model(self._dt, self._mass, inputs[:-1])
            K, _ = riccati_gains(A, B, self._Q, self._R, Qf, steps)
        self._plan_gains = (trajectory, end, K)
        return K[0]

    def terminal_cost(self, nominal_input) -> np.ndarray:
        """Qf of the reference model at the batting time: terminal_weight
        Q, its velocity block turned into the racket's frame and its
        tangential part scaled by tangential_velocity_weight (the
        frictionless impact only sees the velocity along the racket
        normal, body z at the reference's attitude `nominal_input` =
        [U1, phi, theta])."""
        b3 = body_rotation(nominal_input[1], nominal_input[2])[:, 2]
        Qf = self._Qf.copy()
        speed = np.sqrt(np.diag(Qf)[[1, 3, 5]])
        along = np.outer(b3, b3)
        projection = along + self._tangential_weight * (np.eye(3) - along)
        Qf[np.ix_([1, 3, 5], [1, 3, 5])] = (speed[:, None] * projection
                                            * speed[None, :])
        return Qf

    def compute_command(self, quadrotor_state, reference, feedforward,
                        time_to_go, trajectory=None, now=0.0,
                        disturbance=None):
        """The command (Command layout) for the given inputs (Eq. 30);
        `now` is the reference time of `quadrotor_state`. A
        `disturbance` (Disturbance layout) is cancelled: the part of its
        horizontal acceleration that the `trajectory` was not planned
        for (Reference.disturbance) through Eq. 2's input Jacobian at the
        corrected command's [U1, phi, theta], its thrust error by scaling
        the thrust."""
        q = np.asarray(quadrotor_state)
        error = q[_W_PERP] - np.asarray(reference)[REFERENCE_W_PERP]
        command = Command(np.array(feedforward, dtype=float))
        command[COMMAND_INPUTS] -= self.gain(time_to_go, trajectory,
                                             now) @ error
        if disturbance is not None and np.any(disturbance):
            d = Disturbance(np.array(disturbance, dtype=float))
            if trajectory is not None:
                d.ax -= trajectory.disturbance[0]
                d.ay -= trajectory.disturbance[1]
            command[COMMAND_INPUTS] -= np.linalg.solve(
                translational_input_jacobian(*command[COMMAND_INPUTS],
                                             self._mass), [d.ax, d.ay, 0.0])
            command.U1 /= 1.0 + d.thrust_error
        command.U1 = np.clip(command.U1, *self._thrust_band)
        command[COMMAND_ATTITUDE] = np.clip(command[COMMAND_ATTITUDE],
                                            -self._max_tilt, self._max_tilt)
        return command[:]

    def _update(self, context, discrete_state):
        time_to_go = self.time_to_go_port.Eval(context)[0]
        command = self.compute_command(
            self.quadrotor_state_port.Eval(context),
            self.reference_port.Eval(context),
            self.feedforward_port.Eval(context), time_to_go,
            self.trajectory_port.Eval(context),
            context.get_time() + self._preview,
            self.disturbance_port.Eval(context)
            if self.disturbance_port.HasValue(context) else None)
        # Last line of defence: a non-finite input never reaches the rotors;
        # the previous command is held instead.
        if np.all(np.isfinite(command)):
            discrete_state.set_value(command)
