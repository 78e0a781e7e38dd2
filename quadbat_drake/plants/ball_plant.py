"""The free-flying ball (Eq. 31) and its impact with the racket."""

import math

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    ContinuousStateIndex,
    DiscreteStateIndex,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from quadbat_drake.plants.racket import Racket
from quadbat_drake.scenario import GRAVITY, BallParams, RacketParams

# Layout of the `impact` output (and of the discrete state behind it).
IMPACT_COUNT = 0  # number of impacts so far
IMPACT_TIME = 1  # s, time of the last impact
IMPACT_POINT = slice(2, 5)  # m, contact point in the racket frame
IMPACT_VELOCITY_BEFORE = slice(5, 8)  # m/s, ball velocity (inertial)
IMPACT_VELOCITY_AFTER = slice(8, 11)  # m/s, ball velocity (inertial)
IMPACT_RESTITUTION = 11  # COR applied
IMPACT_SIZE = 12

# The impact witnesses' gate: they are active while the ball could reach
# the racket within WITNESS_STEPS of the longest integrator step, closing
# at its relative speed plus CLOSING_ACCELERATION (gravity and the
# quadrotor's own acceleration), with WITNESS_MARGIN to spare.
WITNESS_STEPS = 5
CLOSING_ACCELERATION = 40.0  # m/s^2
WITNESS_MARGIN = 0.1  # m


def drag_constant(params: BallParams) -> float:
    """k (1/m) of Eq. 31 with a = -k |v| v: C_d rho S / (2 m_b)."""
    area = np.pi * params.radius ** 2
    return 0.5 * params.drag_coefficient * params.air_density * area \
        / params.mass


def ball_acceleration(velocity, params: BallParams) -> np.ndarray:
    """Eq. 31: gravity plus quadratic drag (m/s^2, inertial frame)."""
    vx, vy, vz = velocity
    k = drag_constant(params)
    if params.drag_law == "elementwise":
        return np.array([-k * abs(vx) * vx, -k * abs(vy) * vy,
                         -k * abs(vz) * vz - GRAVITY])
    ks = k * math.sqrt(vx * vx + vy * vy + vz * vz)
    return np.array([-ks * vx, -ks * vy, -ks * vz - GRAVITY])


def ball_accelerations(velocities, params: BallParams) -> np.ndarray:
    """ball_acceleration for an array of velocities (..., 3)."""
    v = np.asarray(velocities, dtype=float)
    k = drag_constant(params)
    if params.drag_law == "elementwise":
        drag = -k * np.abs(v) * v
    else:
        drag = -k * np.linalg.norm(v, axis=-1, keepdims=True) * v
    return drag - np.array([0.0, 0.0, GRAVITY])


def drag_jacobian(velocity, params: BallParams) -> np.ndarray:
    """d(ball_acceleration)/d(velocity) (1/s, 3x3)."""
    v = np.asarray(velocity, dtype=float)
    k = drag_constant(params)
    if params.drag_law == "elementwise":
        return np.diag(-2.0 * k * np.abs(v))
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if speed == 0:
        return np.zeros((3, 3))
    jacobian = np.multiply.outer(v, v * (-k / speed))
    jacobian.flat[::4] -= k * speed
    return jacobian


class BallPlant(LeafSystem):
    """Ball in flight (Eq. 31) that bounces off the quadrotor's racket.

    .. pydrake_system::

        name: BallPlant
        input_ports:
        - quadrotor_state
        output_ports:
        - state
        - impact

    Continuous state [p (m), v (m/s)] in the inertial frame. The impact is a
    witness function, max(gap, rho - R): the gap between the ball's surface
    and the racket plane, and the ball centre's distance rho from the racket
    axis beyond the racket radius R. It turns non-positive exactly when the
    ball's surface reaches the plane while its centre is over the disc. A
    second witness, the gap alone, catches a ball that enters and leaves
    the disc's cylinder within one integrator step; its crossings off the
    disc are ignored. The unrestricted update then reverses the relative
    normal velocity and scales it by the local COR; the tangential relative
    velocity is kept (frictionless contact). The racket velocity includes
    its rotation. The witnesses are active only while the ball could reach
    the racket within WITNESS_STEPS integrator steps of at most `max_step`
    s (the Simulator's maximum step size; Drake's default is 0.1 s).

    ``impact`` holds the impact count, the time (s), the racket-frame
    contact point (m), the ball velocity before and after (m/s) and the COR
    of the last impact (see the IMPACT_* indices).
    """

    def __init__(self, ball: BallParams, racket: RacketParams, *,
                 max_step: float = 0.1):
        super().__init__()
        horizon = WITNESS_STEPS * max_step
        self._gate = (horizon, 0.5 * CLOSING_ACCELERATION * horizon**2
                      + WITNESS_MARGIN + racket.offset + racket.radius
                      + ball.radius)
        self.ball = ball
        self.racket = Racket(racket)
        self._drag_constant = drag_constant(ball)
        self._elementwise = ball.drag_law == "elementwise"
        self.DeclareContinuousState(
            BasicVector([*ball.initial_position, *ball.initial_velocity]),
            3, 3, 0)
        self._impact_index = self.DeclareDiscreteState(IMPACT_SIZE)
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", 12)
        self.state_port = self.DeclareStateOutputPort(
            "state", ContinuousStateIndex(0))
        self.impact_port = self.DeclareStateOutputPort(
            "impact", DiscreteStateIndex(self._impact_index))
        self._witness = self.MakeWitnessFunction(
            "ball reaches racket",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            self._contact_witness, UnrestrictedUpdateEvent(self._on_impact))
        # Drake only sees sign changes between step ends, and a step can
        # carry the ball into the disc's cylinder and out again; the gap
        # alone keeps its sign change (a miss off the disc is filtered in
        # _on_impact).
        self._plane_witness = self.MakeWitnessFunction(
            "ball reaches racket plane",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            self._plane_witness_value,
            UnrestrictedUpdateEvent(self._on_impact))

    def set_initial_state(self, context, position, velocity) -> None:
        """Sets the ball's position (m) and velocity (m/s)."""
        context.SetContinuousState(np.concatenate([position, velocity]))

    def DoGetWitnessFunctions(self, context):
        # The witnesses cost a racket pose at every step end, and the ball
        # is far most of the flight.
        x = context.get_continuous_state_vector().CopyToVector()
        q = self.quadrotor_state_port.Eval(context)
        horizon, reach = self._gate
        if (np.linalg.norm(x[:3] - q[:3])
                > np.linalg.norm(x[3:] - q[6:9]) * horizon + reach):
            return []
        return [self._witness, self._plane_witness]

    def DoCalcTimeDerivatives(self, context, derivatives):
        _, _, _, vx, vy, vz = \
            context.get_continuous_state_vector().CopyToVector().tolist()
        k = self._drag_constant
        if self._elementwise:
            a = [-k * abs(vx) * vx, -k * abs(vy) * vy,
                 -k * abs(vz) * vz - GRAVITY]
        else:
            ks = k * math.sqrt(vx * vx + vy * vy + vz * vz)
            a = [-ks * vx, -ks * vy, -ks * vz - GRAVITY]
        derivatives.get_mutable_vector().SetFromVector([vx, vy, vz, *a])

    def _geometry(self, context):
        """Ball state, racket centre, R_WB, normal gap (m), radial distance
        of the ball centre from the racket axis (m)."""
        x = context.get_continuous_state_vector().CopyToVector()
        q = self.quadrotor_state_port.Eval(context)
        centre, R = self.racket.frame(q)
        offset = x[:3] - centre
        normal = R[:, 2]
        height = offset @ normal
        radial = np.linalg.norm(offset - height * normal)
        return x, q, centre, R, height - self.ball.radius, radial

    def _gap_and_radial(self, context):
        """The normal gap and radial distance of _geometry, in plain float
        arithmetic (the witnesses are evaluated at every step)."""
        x = context.get_continuous_state_vector().CopyToVector().tolist()
        q = self.quadrotor_state_port.Eval(context).tolist()
        cf, sf = math.cos(q[3]), math.sin(q[3])
        ct, st = math.cos(q[4]), math.sin(q[4])
        cp, sp = math.cos(q[5]), math.sin(q[5])
        nx, ny, nz = cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf
        offset = self.racket.params.offset
        dx = x[0] - q[0] - offset * nx
        dy = x[1] - q[1] - offset * ny
        dz = x[2] - q[2] - offset * nz
        height = dx * nx + dy * ny + dz * nz
        radial = math.sqrt(max(dx * dx + dy * dy + dz * dz - height * height,
                               0.0))
        return height - self.ball.radius, radial

    def _contact_witness(self, context):
        gap, radial = self._gap_and_radial(context)
        return max(gap, radial - self.racket.params.radius)

    def _plane_witness_value(self, context):
        return self._gap_and_radial(context)[0]

    def _on_impact(self, context, event, state):
        x, q, centre, R, gap, radial = self._geometry(context)
        normal = R[:, 2]
        contact = x[:3] - self.ball.radius * normal
        relative = x[3:] - self.racket.point_velocity(q, contact)
        approach = relative @ normal
        # The witness also fires when the centre slides over the rim while
        # the ball is already below the plane, and the plane witness when
        # the ball passes the plane off the disc; only an approaching ball
        # whose surface is at the plane over the disc is an impact.
        if (approach >= 0 or gap < -self.ball.radius
                or radial > self.racket.params.radius):
            return
        cor = self.racket.restitution(radial)
        v_after = x[3:] - (1.0 + cor) * approach * normal
        state.get_mutable_continuous_state().get_mutable_vector() \
            .SetFromVector(np.concatenate([x[:3], v_after]))
        impact = state.get_mutable_discrete_state(self._impact_index)
        # From the context, not `state`: both witnesses may fire at once,
        # and each handler must then write the same single impact.
        record = context.get_discrete_state(self._impact_index).CopyToVector()
        record[IMPACT_COUNT] += 1
        record[IMPACT_TIME] = context.get_time()
        record[IMPACT_POINT] = R.T @ (contact - centre)
        record[IMPACT_VELOCITY_BEFORE] = x[3:]
        record[IMPACT_VELOCITY_AFTER] = v_after
        record[IMPACT_RESTITUTION] = cor
        impact.SetFromVector(record)
