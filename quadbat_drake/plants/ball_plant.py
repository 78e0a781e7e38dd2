"""The free-flying ball (Eq. 31) and its impact with the racket."""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    ContinuousStateIndex,
    DiscreteStateIndex,
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from quadbat_drake.plants.ball_model import (
    acceleration_components,
    drag_constant,
)
from quadbat_drake.plants.racket import Racket
from quadbat_drake.scenario import (
    MAX_DURATION,
    MAX_JUGGLING_DURATION,
    BallParams,
    RacketParams,
)
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    IMPACT_POINT,
    IMPACT_VELOCITY_AFTER,
    IMPACT_VELOCITY_BEFORE,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    Impact,
    QuadrotorState,
    size,
)

# The impact witnesses' gate: they are active while the ball could reach
# the racket within WITNESS_STEPS of the longest integrator step, closing
# at its relative speed plus CLOSING_ACCELERATION (gravity and the
# quadrotor's own acceleration), with WITNESS_MARGIN to spare.
WITNESS_STEPS = 5
CLOSING_ACCELERATION = 40.0  # m/s^2
WITNESS_MARGIN = 0.1  # m
# s, the release event's period: longer than any run and its hover
RELEASE_PERIOD = 2 * (MAX_DURATION + MAX_JUGGLING_DURATION)


def ball_world(ball: BallParams, rackets) -> list[float]:
    """BallPlant's world parameter: the drag constant k (1/m, Eq. 31) of
    `ball`, then the COR at the centre and at the rim of each of
    `rackets` (a RacketParams or a sequence of them)."""
    return [drag_constant(ball), *(cor for racket in _listed(rackets)
                                   for cor in (racket.restitution,
                                               racket.rim_restitution))]


def _listed(rackets) -> list[RacketParams]:
    return [rackets] if isinstance(rackets, RacketParams) else list(rackets)


class BallPlant(LeafSystem):
    """Ball in flight (Eq. 31) that bounces off the quadrotors' rackets.

    .. pydrake_system::

        name: BallPlant
        input_ports:
        - quadrotor_state
        output_ports:
        - state
        - impact

    `racket` is one RacketParams, or one per vehicle of `vehicles` (their
    names, default the one "quadrotor"): the input ``<vehicle>_state``
    is that vehicle's QuadrotorState, the pose of its racket. Each racket
    has its own witnesses, gate and COR.

    Continuous state: the BallState layout (signals.py). The impact is a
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
    contact point (m), the ball velocity before and after (m/s), the COR
    and the index of the racket (its vehicle's in `vehicles`) of the last
    impact (the Impact layout, signals.py).

    Until ``ball.release_time`` s the ball is held at rest (zero
    derivatives; a discrete flag, not the time, decides, so no integrator
    stage straddles the release); an unrestricted update at that instant
    gives it the throw's velocity (set_initial_state).

    Numeric parameters: the throw's velocity, and the values a world draws
    (ball_world: the drag constant of `ball`, the COR at each racket's
    centre and rim), which set_world sets.
    """

    def __init__(self, ball: BallParams, racket, *, max_step: float = 0.1,
                 vehicles=("quadrotor",)):
        super().__init__()
        rackets = _listed(racket)
        if len(rackets) != len(vehicles):
            raise ValueError(f"{len(rackets)} rackets for the "
                             f"{len(vehicles)} vehicles {list(vehicles)}")
        self._horizon = WITNESS_STEPS * max_step
        # m, per racket: how far it can reach within the horizon
        self._reach = [0.5 * CLOSING_ACCELERATION * self._horizon**2
                       + WITNESS_MARGIN + r.offset + r.radius + ball.radius
                       for r in rackets]
        self.ball = ball
        self.rackets = [Racket(r) for r in rackets]
        self._elementwise = ball.drag_law == "elementwise"
        self._release_time = ball.release_time
        held = ball.release_time > 0
        self.DeclareContinuousState(BasicVector([
            *ball.initial_position,
            *(np.zeros(3) if held else ball.initial_velocity)]), 3, 3, 0)
        self._impact_index = self.DeclareDiscreteState(size(Impact))
        # 1 once the ball flies; the throw's velocity (m/s) as a parameter
        self._released_index = self.DeclareDiscreteState(
            BasicVector([0.0 if held else 1.0]))
        self._throw_index = self.DeclareNumericParameter(
            BasicVector(ball.initial_velocity))
        self._world_index = self.DeclareNumericParameter(
            BasicVector(ball_world(ball, racket)))
        if held:
            # One release: the event recurs only after the longest run.
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                RELEASE_PERIOD, ball.release_time, self._release)
        self.vehicle_state_ports = [
            self.DeclareVectorInputPort(f"{name}_state",
                                        size(QuadrotorState))
            for name in vehicles]
        self.state_port = self.DeclareStateOutputPort(
            "state", ContinuousStateIndex(0))
        self.impact_port = self.DeclareStateOutputPort(
            "impact", DiscreteStateIndex(self._impact_index))
        # Per racket, [contact, plane]. Drake only sees sign changes
        # between step ends, and a step can carry the ball into the disc's
        # cylinder and out again; the gap alone keeps its sign change (a
        # miss off the disc is filtered in _on_impact).
        self._witnesses = [self._racket_witnesses(i, name)
                           for i, name in enumerate(vehicles)]

    def _racket_witnesses(self, i: int, vehicle: str) -> list:
        """The contact and the plane witnesses of racket `i`."""
        event = UnrestrictedUpdateEvent(
            lambda context, event, state: self._on_impact(i, context, state))
        return [self.MakeWitnessFunction(
            f"ball reaches {vehicle}'s racket",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            lambda context: self._contact_witness(i, context), event),
            self.MakeWitnessFunction(
            f"ball reaches {vehicle}'s racket plane",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            lambda context: self._gap_and_radial(i, context)[0], event)]

    def set_world(self, context, ball: BallParams, racket) -> None:
        """The ball's drag and the rackets' COR (`racket`: one
        RacketParams or one per vehicle) of a world in `context`."""
        context.get_mutable_numeric_parameter(self._world_index) \
            .SetFromVector(ball_world(ball, racket))

    def set_initial_state(self, context, position, velocity) -> None:
        """Sets the ball's position (m) and the throw's velocity (m/s):
        held at rest there until the release, if it is still to come."""
        context.get_mutable_numeric_parameter(self._throw_index) \
            .SetFromVector(velocity)
        held = context.get_discrete_state(self._released_index)[0] == 0.0
        context.SetContinuousState(np.concatenate(
            [position, np.zeros(3) if held else velocity]))

    def _release(self, context, state):
        if context.get_discrete_state(self._released_index)[0] == 1.0:
            return EventStatus.DidNothing()
        x = context.get_continuous_state_vector().CopyToVector()
        x[BALL_VELOCITY] = context.get_numeric_parameter(
            self._throw_index).value()
        state.get_mutable_continuous_state().get_mutable_vector() \
            .SetFromVector(x)
        state.get_mutable_discrete_state(self._released_index) \
            .SetFromVector([1.0])
        return EventStatus.Succeeded()

    def DoGetWitnessFunctions(self, context):
        # The witnesses cost a racket pose at every step end, and the ball
        # is far from a racket most of the flight.
        x = context.get_continuous_state_vector().CopyToVector()
        near = []
        for port, reach, witnesses in zip(self.vehicle_state_ports,
                                          self._reach, self._witnesses):
            q = port.Eval(context)
            if (np.linalg.norm(x[BALL_POSITION] - q[QUADROTOR_POSITION])
                    <= np.linalg.norm(x[BALL_VELOCITY]
                                      - q[QUADROTOR_VELOCITY])
                    * self._horizon + reach):
                near += witnesses
        return near

    def DoCalcTimeDerivatives(self, context, derivatives):
        if context.get_discrete_state(self._released_index)[0] == 0.0:
            derivatives.get_mutable_vector().SetZero()
            return
        _, _, _, vx, vy, vz = \
            context.get_continuous_state_vector().CopyToVector().tolist()
        a = acceleration_components(
            vx, vy, vz, context.get_numeric_parameter(self._world_index)[0],
            self._elementwise)
        derivatives.SetFromVector([vx, vy, vz, *a])

    def _geometry(self, i: int, context):
        """Ball state, racket `i`'s vehicle state, centre, R_WB, normal gap
        (m), radial distance of the ball centre from its axis (m)."""
        x = context.get_continuous_state_vector().CopyToVector()
        q = self.vehicle_state_ports[i].Eval(context)
        centre, R = self.rackets[i].frame(q)
        offset = x[BALL_POSITION] - centre
        normal = R[:, 2]
        height = offset @ normal
        radial = np.linalg.norm(offset - height * normal)
        return x, q, centre, R, height - self.ball.radius, radial

    def _gap_and_radial(self, i: int, context):
        """The normal gap and radial distance of _geometry, in plain float
        arithmetic (the witnesses are evaluated at every step)."""
        x = context.get_continuous_state_vector().CopyToVector().tolist()
        q = self.vehicle_state_ports[i].Eval(context).tolist()
        cf, sf = math.cos(q[3]), math.sin(q[3])
        ct, st = math.cos(q[4]), math.sin(q[4])
        cp, sp = math.cos(q[5]), math.sin(q[5])
        nx, ny, nz = cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf
        offset = self.rackets[i].params.offset
        dx = x[0] - q[0] - offset * nx
        dy = x[1] - q[1] - offset * ny
        dz = x[2] - q[2] - offset * nz
        height = dx * nx + dy * ny + dz * nz
        radial = math.sqrt(max(dx * dx + dy * dy + dz * dz - height * height,
                               0.0))
        return height - self.ball.radius, radial

    def _contact_witness(self, i: int, context):
        gap, radial = self._gap_and_radial(i, context)
        return max(gap, radial - self.rackets[i].params.radius)

    def _on_impact(self, i: int, context, state):
        x, q, centre, R, gap, radial = self._geometry(i, context)
        racket = self.rackets[i]
        normal = R[:, 2]
        p, v = x[BALL_POSITION], x[BALL_VELOCITY]
        contact = p - self.ball.radius * normal
        relative = v - racket.point_velocity(q, contact)
        approach = relative @ normal
        # The witness also fires when the centre slides over the rim while
        # the ball is already below the plane, and the plane witness when
        # the ball passes the plane off the disc; only an approaching ball
        # whose surface is at the plane over the disc is an impact.
        if (approach >= 0 or gap < -self.ball.radius
                or radial > racket.params.radius):
            return
        centre_cor, rim_cor = context.get_numeric_parameter(
            self._world_index).value()[1 + 2 * i:3 + 2 * i].tolist()
        cor = Racket(dataclasses.replace(
            racket.params, restitution=centre_cor,
            rim_restitution=rim_cor)).restitution(radial)
        v_after = v - (1.0 + cor) * approach * normal
        state.get_mutable_continuous_state().get_mutable_vector() \
            .SetFromVector(np.concatenate([p, v_after]))
        impact = state.get_mutable_discrete_state(self._impact_index)
        # From the context, not `state`: both witnesses may fire at once,
        # and each handler must then write the same single impact.
        record = Impact(context.get_discrete_state(
            self._impact_index).CopyToVector())
        record.count += 1
        record.time = context.get_time()
        record[IMPACT_POINT] = R.T @ (contact - centre)
        record[IMPACT_VELOCITY_BEFORE] = v
        record[IMPACT_VELOCITY_AFTER] = v_after
        record.restitution = cor
        record.racket = i
        impact.SetFromVector(record[:])
