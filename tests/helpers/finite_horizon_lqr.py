"""Shared by the finite-horizon LQR's tests (test_finite_horizon_lqr_*.py):
the default scenario's quadrotor and gains, a batting plan of the shipped
throw, Eq. 25 and Eq. 2 written out by hand, Drake's time-varying LQR
along a plan, and a FiniteHorizonLqr with the quadrotor states and
references it is fed."""

import dataclasses
import functools

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RollPitchYaw_
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
)
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.control.finite_horizon_lqr import FiniteHorizonLqr
from quadbat_drake.estimators.ball_tracker import crossing_prediction
from quadbat_drake.planning.batting_plan import plan_batting
from quadbat_drake.planning.batting_planner import crossing_from_prediction
from quadbat_drake.scenario import GRAVITY, Scenario
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_EULER_RATES,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    REFERENCE_W_PERP,
    QuadrotorState,
    size,
)


DT = 0.02  # s, the 50 Hz link
MASS = 0.68  # kg
RATE = 50.0  # Hz
HORIZON = 1.0  # s -> 50 steps
SCENARIO = Scenario()
QUAD = SCENARIO.quadrotor
GAINS = SCENARIO.controller  # the default preset: lqr_model "reference"
HOVER_GAINS = dataclasses.replace(GAINS, lqr_model="hover")  # Eq. 25
HOVER = QUAD.mass * GRAVITY


@functools.cache
def _batting_plan():
    """The default scenario's throw, planned from rest at the initial
    position at t = 0: (batting time T (s), the Reference). Its nominal
    attitude is far from level and its thrust far from m g (measured: roll
    up to 0.33 rad, thrust 5.9 to 8.2 N), so linearising along it is not
    linearising at hover."""
    throw = np.concatenate([SCENARIO.ball.initial_position,
                            SCENARIO.ball.initial_velocity])
    crossing = crossing_from_prediction(crossing_prediction(
        throw, np.zeros((6, 6)), 0.0, SCENARIO.batting.height, SCENARIO.ball))
    start = np.zeros((5, 3))
    start[0] = QUAD.initial_position
    terminal, reference, _ = plan_batting(SCENARIO, time=0.0, start=start,
                                          crossing=crossing)
    return terminal.time, reference


def _eq25_by_hand(dt, m):
    """Eq. 25 with the columns in the order [U1 - m g, phi, theta]."""
    g = GRAVITY
    A = np.array([[1, dt, 0, 0, 0, 0],
                  [0, 1, 0, 0, 0, 0],
                  [0, 0, 1, dt, 0, 0],
                  [0, 0, 0, 1, 0, 0],
                  [0, 0, 0, 0, 1, dt],
                  [0, 0, 0, 0, 0, 1]], dtype=float)
    B = np.array([[0, 0, g * dt**2 / 2],
                  [0, 0, g * dt],
                  [0, -g * dt**2 / 2, 0],
                  [0, -g * dt, 0],
                  [dt**2 / (2 * m), 0, 0],
                  [dt / m, 0, 0]])
    return A, B


def _rel_error(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def _eq2_acceleration(v, mass):
    """Eq. 2's translation written out independently: U1 / m along the
    body z axis of Drake's RollPitchYaw(phi, theta, 0), minus gravity."""
    U1, phi, theta = v
    body_z = RollPitchYaw_[type(U1)](phi, theta, 0.0 * phi) \
        .ToRotationMatrix().matrix()[:, 2]
    return U1 / mass * body_z - np.array([0.0, 0.0, GRAVITY])


# Nominal [U1 (N), phi, theta (rad)] away from hover: the first is about
# the batting plan's most tilted instant, the others are steeper still.
TILTED = [[7.5, 0.35, -0.15], [5.2, -0.3, 0.4], [9.0, 0.8, -0.6]]


@TemplateSystem.define("Eq2Translation_", T_list=[float, AutoDiffXd])
def Eq2Translation_(T):

    class Impl(LeafSystem_[T]):
        """w_perp[k+1] under v = [U1, phi, theta] held over dt, written
        here independently of the module (Drake's RollPitchYaw for the
        thrust direction), convertible to AutoDiffXd so that Drake's LQR
        can linearise it."""

        def _construct(self, dt=DT, mass=MASS, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.dt, self.mass = dt, mass
            self.DeclareVectorInputPort("v", 3)
            self.DeclareDiscreteState(6)
            self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.dt, other.mass, converter=converter)

        def _update(self, context, discrete_state):
            w = context.get_discrete_state_vector().CopyToVector()
            a = _eq2_acceleration(self.get_input_port().Eval(context),
                                  self.mass)
            p, v = w[[0, 2, 4]], w[[1, 3, 5]]
            nxt = np.ravel(np.column_stack(
                [p + v * self.dt + a * self.dt**2 / 2, v + a * self.dt]))
            discrete_state.get_mutable_vector().SetFromVector(nxt)

    return Impl


def _drake_along(reference, times, Q, R, Qf, dt=DT, mass=MASS):
    """Drake's discrete FiniteHorizonLinearQuadraticRegulator on
    Eq2Translation_ with the time-varying nominal trajectories options.x0
    (the reference's w_perp) and options.u0 (its nominal [U1, phi,
    theta]) at `times` and one step beyond, built here; returns K (N, m,
    n) and the cost-to-go S (N, n, n) at `times`. Drake wants the horizon
    to start on the system's sample grid (offset 0), so the nominal
    trajectories are laid on the grid from 0 (the system is time
    invariant)."""
    grid = np.append(times, times[-1] + dt)
    local = dt * np.arange(len(grid))
    system = Eq2Translation_[None](dt, mass)
    context = system.CreateDefaultContext()
    inputs = reference.nominal_inputs(grid).T
    system.get_input_port().FixValue(context, inputs[:, 0])
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.Qf = Qf
    options.x0 = PiecewisePolynomial.FirstOrderHold(local, np.array(
        [reference.output_vector(t)[REFERENCE_W_PERP] for t in grid]).T)
    options.u0 = PiecewisePolynomial.FirstOrderHold(local, inputs)
    result = FiniteHorizonLinearQuadraticRegulator(
        system, context, local[0], local[-1], Q, R, options)
    return (np.array([result.K.value(t) for t in local[:-1]]),
            np.array([result.S.value(t) for t in local[:-1]]))


def _lqr(controller=GAINS, rate=RATE, preview=0.0):
    return FiniteHorizonLqr(QUAD, controller, rate=rate,
                            max_horizon=HORIZON, preview=preview)


def _quad_state(position=(0.2, -0.1, 0.5), velocity=(0.3, 0.1, -0.2)):
    state = np.zeros(size(QuadrotorState))
    state[QUADROTOR_POSITION], state[QUADROTOR_VELOCITY] = position, velocity
    # Attitude and rates are not w_perp: the LQR must ignore them.
    state[QUADROTOR_ATTITUDE] = (0.05, -0.04, 0.02)
    state[QUADROTOR_EULER_RATES] = (0.3, 0.2, -0.1)
    return state


def _reference_for(state, phi=0.23, theta=0.17):
    """The reference (ReferenceState) that the quadrotor state tracks
    exactly. Its attitude entries are deliberately unlike the feed-forward
    attitude used in the tests (FEEDFORWARD): the LQR must not read
    them."""
    q = QuadrotorState(state)
    return np.array([q.x, q.x_dot, q.y, q.y_dot, q.z, q.z_dot, phi, theta])


# A feed-forward (the Command layout) at hover thrust.
FEEDFORWARD = np.array([HOVER, 0.1, -0.05, 0.4, -0.3, 6.0, -4.0])
