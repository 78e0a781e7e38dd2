"""The world's quadrotor as a rigid body: Drake's MultibodyPlant (Newton-
Euler about the centre of mass) with four Propellers, the rotors' mixer,
saturation, motor lag and thrust gains in front, and the gyroscopic
rotor torque and a constant wind force applied beside the propellers';
on the integrator's path all of it Drake's C++ systems.

Eq. 2 takes the Euler-angle rates for body rates and the torques about
the body origin for torques about the centre of mass; this plant does
neither, so it is the ground truth the Eq. 2 controller is flown against.
Its ports are the QuadrotorPlant's."""

import math

import numpy as np
from pydrake import symbolic
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import (
    ExternallyAppliedSpatialForce,
    ExternallyAppliedSpatialForceMultiplexer,
    MultibodyPlant,
    Propeller,
    PropellerInfo,
)
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
)
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    Multiplexer,
    SymbolicVectorSystem,
)

from quadbat_drake.plants.rotors import Mixer, RotorModel
from quadbat_drake.quadrotor_model import angular_velocity
from quadbat_drake.scenario import GRAVITY, QuadrotorParams, RacketParams
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_POSITION,
    QUADROTOR_VELOCITY,
    QuadrotorState,
    size,
)

# The MultibodyPlant's state of the one free body (QuaternionFloatingJoint):
# q = [qw, qx, qy, qz, x, y, z] (quaternion of R_WB, position of the body
# origin Bo in W), v = [w_WB_W, v_WBo_W] (rad/s, m/s; both in W).
PLANT_STATE_SIZE = 13


def rotor_positions(params: QuadrotorParams) -> list[list[float]]:
    """Rotor i's position (m, body frame, from the body origin) in the "+"
    layout of Eq. 1: 1 at +X, 2 at -Y, 3 at -X, 4 at +Y."""
    L = params.arm_length
    return [[L, 0.0, 0.0], [0.0, -L, 0.0], [-L, 0.0, 0.0], [0.0, L, 0.0]]


def rotor_moment_ratios(params: QuadrotorParams) -> list[float]:
    """Each rotor's reaction torque about body z per newton of thrust (m),
    with the signs of U4 = k (F1 - F2 + F3 - F4)."""
    k = params.yaw_moment_coefficient
    return [k, -k, k, -k]


def _euler_angles_and_rates(x):
    """(Z-Y-X Euler angles of R_WB, their rates) from the plant state `x`
    (a list; the quaternion need not be unit)."""
    w, a, b, c = x[0], x[1], x[2], x[3]
    s = 2.0 / (w * w + a * a + b * b + c * c)
    R00, R10 = 1.0 - s * (b * b + c * c), s * (a * b + w * c)
    R20, R21 = s * (a * c - w * b), s * (b * c + w * a)
    R22 = 1.0 - s * (a * a + b * b)
    phi = math.atan2(R21, R22)
    theta = math.atan2(-R20, math.sqrt(R00 * R00 + R10 * R10))
    psi = math.atan2(R10, R00)
    # w_W = [c_psi c_theta phi_dot - s_psi theta_dot,
    #        s_psi c_theta phi_dot + c_psi theta_dot,
    #        -s_theta phi_dot + psi_dot] (angular_velocity), inverted.
    wx, wy, wz = x[7], x[8], x[9]
    cp, sp = math.cos(psi), math.sin(psi)
    phi_dot = (cp * wx + sp * wy) / math.cos(theta)
    return ((phi, theta, psi),
            (phi_dot, cp * wy - sp * wx, wz + math.sin(theta) * phi_dot))


class BodyOriginState(LeafSystem):
    """The QuadrotorState of the body origin from the plant's state.

    .. pydrake_system::

        name: BodyOriginState
        input_ports:
        - plant_state
        output_ports:
        - state

    ``plant_state`` is the MultibodyPlant's state of the free body (see
    PLANT_STATE_SIZE); ``state`` the QuadrotorState layout (signals.py):
    the body origin's position and velocity (m, m/s, inertial frame), the
    Z-Y-X Euler angles of R_WB (rad; roll and yaw in (-pi, pi], pitch in
    [-pi/2, pi/2]) and their rates (rad/s; singular at pitch +-pi/2).
    """

    def __init__(self):
        super().__init__()
        self.plant_state_port = self.DeclareVectorInputPort(
            "plant_state", PLANT_STATE_SIZE)
        self.state_port = self.DeclareVectorOutputPort(
            "state", size(QuadrotorState), self._calc_state,
            prerequisites_of_calc={self.plant_state_port.ticket()})

    def _calc_state(self, context, output):
        x = self.plant_state_port.Eval(context).tolist()
        angles, rates = _euler_angles_and_rates(x)
        output.SetFromVector([*x[4:7], *angles, *x[10:13], *rates])


def _hover_thrusts(params: QuadrotorParams) -> list[float]:
    """The four actual thrusts (N) of a hover in the world of `params`."""
    model = RotorModel(params)
    return model.actual_thrusts(model.hover_thrusts)


def motors_world(params: QuadrotorParams) -> list[float]:
    """The world's values the motors read: the motor time constants up and
    down (s), the rotors' thrust gains and their actual thrusts at hover
    (N), from which the motors' state departs."""
    return [params.motor_time_constant_up, params.motor_time_constant_down,
            *params.rotor_thrust_gains, *_hover_thrusts(params)]


MOTORS_WORLD_SIZE = 10
MOTORS_HOVER = slice(6, 10)  # of motors_world: the thrusts at hover


def motors_law(params: QuadrotorParams) -> dict:
    """The motors and the rotors' gyroscopic torque as symbolic
    expressions (the keywords of Drake's SymbolicVectorSystem).

    Input: [commanded thrusts (4, N; the Mixer's), the body's quaternion
    (4; [qw, qx, qy, qz] of R_WB, not necessarily unit), its angular
    velocity (3, rad/s, inertial frame), motors_world
    (MOTORS_WORLD_SIZE)]. State, when the lag is on: each actual
    thrust's departure (N) from its hover value in motors_world, so that
    the default state hovers; the thrust follows its command with
    the time constant up when the command is above it, down when below
    (RotorModel.lag_rates; the gains commute with the linear lag).
    Without the lag the thrusts are the commanded ones. Output: [actual
    thrusts (4, N), the free body's generalized forces (6): the torque
    (N m), then the force (zero), inertial frame]. The torque is, when
    `gyroscopic`, the spinning rotors' -omega x h, h = -J_R Omega_R z_B
    their angular momentum (kg m^2/s) with the spins that the reaction
    torques imply (Motors), Omega_R the signed sum of the rotor speeds
    (RotorModel.signed_speed) and omega the body's true angular
    velocity."""
    commanded = symbolic.MakeVectorVariable(4, "commanded")
    qw, qx, qy, qz = quaternion = symbolic.MakeVectorVariable(4, "q")
    omega = symbolic.MakeVectorVariable(3, "omega")
    world = symbolic.MakeVectorVariable(MOTORS_WORLD_SIZE, "world")
    up, down, gains, hover = world[0], world[1], world[2:6], \
        world[MOTORS_HOVER]
    law = dict(input=[*commanded, *quaternion, *omega, *world])
    if RotorModel(params).has_lag:
        departure = symbolic.MakeVectorVariable(4, "departure")
        thrusts = [h + d for h, d in zip(hover, departure)]
        law.update(state=departure, dynamics=[
            symbolic.max(c - f, 0.0) / up + symbolic.min(c - f, 0.0) / down
            for c, f in zip(commanded, thrusts)])
    else:
        thrusts = list(commanded)
    torque = [0.0, 0.0, 0.0]
    if params.gyroscopic and params.rotor_inertia > 0:
        k = params.thrust_coefficient
        speed = [symbolic.if_then_else(f > 0, symbolic.sqrt(f / (g * k)),
                                       0.0)
                 for f, g in zip(thrusts, gains)]
        # J_R Omega_R / |q|^2, and z_B |q|^2 (R_WB's third column).
        h = params.rotor_inertia * (speed[0] - speed[1] + speed[2]
                                    - speed[3]) / (qw * qw + qx * qx
                                                   + qy * qy + qz * qz)
        zx, zy, zz = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), \
            qw * qw - qx * qx - qy * qy + qz * qz
        wx, wy, wz = omega
        # -omega x (-J_R Omega_R z_B) = J_R Omega_R (omega x z_B).
        torque = [h * (wy * zz - wz * zy), h * (wz * zx - wx * zz),
                  h * (wx * zy - wy * zx)]
    law["output"] = [*thrusts, *torque, 0.0, 0.0, 0.0]
    return law


class StatelessSymbolicSystem(LeafSystem):
    """The output of a SymbolicVectorSystem law that has no state,
    evaluated in Python: in drake 1.51 a SymbolicVectorSystem without
    state stops any diagram's derivative evaluation (its
    DoCalcTimeDerivatives demands dynamics). One vector input, one
    vector output, as SymbolicVectorSystem's."""

    def __init__(self, input, output):
        super().__init__()
        self._variables, self._output = list(input), np.array(output)
        self.DeclareVectorInputPort("u0", len(self._variables))
        self.DeclareVectorOutputPort("y0", len(output), self._calc_output)

    def _calc_output(self, context, output):
        u = self.get_input_port().Eval(context)
        output.SetFromVector(symbolic.Evaluate(
            self._output, dict(zip(self._variables, u))).ravel())


class Motors(Diagram):
    """The rotors' motors and their gyroscopic torque (motors_law).

    .. pydrake_system::

        name: Motors
        input_ports:
        - commanded_thrusts
        - plant_state
        output_ports:
        - rotor_thrusts
        - generalized_forces

    ``commanded_thrusts`` are the Mixer's (N); ``plant_state`` the
    MultibodyPlant's (PLANT_STATE_SIZE); ``rotor_thrusts`` the actual
    thrusts (N); ``generalized_forces`` the free body's (torque, N m,
    then force, N, inertial frame). Inside: the "law", Drake's
    SymbolicVectorSystem (C++ on the integrator's path) when the lag is
    on, fed with the inputs (the plant state's quaternion and angular
    velocity, picked by a Demultiplexer) and the "world" (motors_world,
    a ConstantVectorSource, so a parameter in the Context; set_world).

    The gyroscopic torque's sign follows the reaction torques, not the
    paper's spin directions. Rotor i spins at s_i Omega_i z_B relative to
    the body (s_i = +-1); the air's drag torque on it, -s_i k F_i z_B,
    opposes its spin and reaches the body through the motor. The
    propellers apply k F_i z_B for rotors 1 and 3, -k F_i z_B for 2 and 4
    (U4 = k (F1 - F2 + F3 - F4) of Eq. 1), so s = (-1, +1, -1, +1):
    rotors 1 and 3 (X_B axis) spin clockwise seen from above, 2 and 4
    counterclockwise, the opposite of the paper's text. The rotors'
    angular momentum is then h = J_R sum_i s_i Omega_i z_B =
    -J_R Omega_R z_B. Euler's equation for body and rotors about the
    centre of mass, d/dt (I omega + h) = tau (thrust moments and the
    drag torques, inertial frame), with Omega_R constant (the spin-up
    torque J_R dOmega_i/dt is left out, as in Eq. 2) gives
    I domega/dt + omega x I omega = tau - omega x h: the body feels
    -omega x h = +omega x (J_R Omega_R z_B), the paper's term with its
    sign flipped (QuadrotorPlant keeps the paper's). It is small either
    way: Omega_R is zero at equal speeds.
    """

    def __init__(self, params: QuadrotorParams):
        super().__init__()
        law = motors_law(params)
        self.has_lag = "state" in law
        builder = DiagramBuilder()
        self.law = builder.AddNamedSystem(
            "law", SymbolicVectorSystem(**law) if self.has_lag
            else StatelessSymbolicSystem(law["input"], law["output"]))
        self.world = builder.AddNamedSystem(
            "world", ConstantVectorSource(motors_world(params)))
        # The plant state's [quaternion, position, angular velocity,
        # velocity].
        plant_state = builder.AddNamedSystem(
            "plant_state", Demultiplexer([4, 3, 3, 3]))
        builder.ExportInput(plant_state.get_input_port(), "plant_state")
        inputs = builder.AddNamedSystem("inputs", Multiplexer(
            [4, 4, 3, MOTORS_WORLD_SIZE]))
        builder.ExportInput(inputs.get_input_port(0), "commanded_thrusts")
        builder.Connect(plant_state.get_output_port(0),
                        inputs.get_input_port(1))
        builder.Connect(plant_state.get_output_port(2),
                        inputs.get_input_port(2))
        builder.Connect(self.world.get_output_port(),
                        inputs.get_input_port(3))
        builder.Connect(inputs.get_output_port(), self.law.get_input_port())
        outputs = builder.AddNamedSystem("outputs", Demultiplexer([4, 6]))
        builder.Connect(self.law.get_output_port(), outputs.get_input_port())
        builder.ExportOutput(outputs.get_output_port(0), "rotor_thrusts")
        builder.ExportOutput(outputs.get_output_port(1),
                             "generalized_forces")
        builder.BuildInto(self)

    def set_world(self, context, params: QuadrotorParams) -> None:
        """The motors and gains of `params` in this diagram's `context`,
        the thrusts at its hover."""
        if RotorModel(params).has_lag != self.has_lag:
            raise ValueError("quadrotor.motor_time_constant_up: the motor "
                             "lag cannot be switched in a built diagram")
        self.world.get_mutable_source_value(self.GetMutableSubsystemContext(
            self.world, context)).SetFromVector(motors_world(params))
        if self.has_lag:
            self.GetMutableSubsystemContext(self.law, context) \
                .SetContinuousState(np.zeros(4))

    def set_rotor_thrusts(self, context, thrusts) -> None:
        """The actual thrusts (N) of the motors in `context`."""
        hover = self.world.get_source_value(self.GetSubsystemContext(
            self.world, context)).value()[MOTORS_HOVER]
        self.GetMutableSubsystemContext(self.law, context) \
            .SetContinuousState(np.subtract(thrusts, hover))


def wind_world(params: QuadrotorParams) -> list[float]:
    """The world's values the Wind reads: the wind (N, inertial frame) and
    the centre-of-mass offset (m, body frame), where it acts."""
    return [*params.disturbance_force, *params.center_of_mass_offset]


class Wind(LeafSystem):
    """The constant wind force at the centre of mass.

    .. pydrake_system::

        name: Wind
        output_ports:
        - spatial_forces

    ``spatial_forces``: one ExternallyAppliedSpatialForce on `body_index`,
    the wind (N, inertial frame) at the centre of mass. Numeric
    parameter: wind_world (set_world). The output depends on the
    parameter alone, so Drake computes it once per world and the
    integrator's stages read the cached value.
    """

    def __init__(self, params: QuadrotorParams, body_index):
        super().__init__()
        self._body_index = body_index
        self._world_index = self.DeclareNumericParameter(
            BasicVector(wind_world(params)))
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces,
            prerequisites_of_calc={self.all_parameters_ticket()})

    def set_world(self, context, params: QuadrotorParams) -> None:
        """The wind and centre of mass of `params` in `context`."""
        context.get_mutable_numeric_parameter(self._world_index) \
            .SetFromVector(wind_world(params))

    def _calc_spatial_forces(self, context, output):
        world = context.get_numeric_parameter(self._world_index).value()
        wind = ExternallyAppliedSpatialForce()
        wind.body_index = self._body_index
        wind.p_BoBq_B = world[3:6]
        wind.F_Bq_W = SpatialForce([0.0, 0.0, 0.0], world[0:3])
        output.set_value([wind])


class RigidBodyQuadrotor(Diagram):
    """The quadrotor as one rigid body in Drake's MultibodyPlant.

    .. pydrake_system::

        name: RigidBodyQuadrotor
        input_ports:
        - control
        output_ports:
        - state
        - rotor_thrusts

    The QuadrotorPlant's ports: ``control`` is [U1 (N), U2, U3, U4 (N m)]
    of Eq. 1; ``state`` the QuadrotorState of the body origin (the point
    the mocap tracks, where the arms cross; BodyOriginState);
    ``rotor_thrusts`` the four actual thrusts (N).

    Inside: the "mixer" (Mixer: Eq. 1, saturation, gains) commands the
    "motors" (Motors: the lag, and the gyroscopic torque, when
    `gyroscopic`, as the plant's generalized forces), whose thrusts drive
    four "propellers" (thrust along body z at rotor_positions, reaction
    torque rotor_moment_ratios times the thrust) on the body "body" of
    `plant`, a continuous MultibodyPlant under gravity GRAVITY along -z:
    mass `mass`, rotational inertia diag(`inertia`) about the centre of
    mass, which sits at `center_of_mass_offset` (body frame) from the
    body origin; the
    "wind" (Wind: the constant `disturbance_force`, inertial frame, at
    the centre of mass) joins the propellers' forces. The mixer and the
    wind are Python, called once per new control and once per world; the
    integrator's path is Drake's C++. With `racket` the body carries a
    frame "racket" `racket.offset` m above its origin along body z (the
    racket face's centre, as the Racket places it).

    Continuous state: the plant's [q, v] (PLANT_STATE_SIZE), then, when
    the lag is on, the four actual rotor thrusts' departures (N) from
    those of the world's hover (Motors). The default context
    hovers at `initial_position`, level, with the rotors at hover thrust.
    The values a world draws are parameters in the Context (set_world):
    one diagram flies any world of its structure.
    Float only (no AutoDiff): it is the world, not a model to linearise.
    """

    def __init__(self, params: QuadrotorParams,
                 racket: RacketParams | None = None):
        super().__init__()
        self.params = params
        builder = DiagramBuilder()
        plant = builder.AddNamedSystem("plant", MultibodyPlant(0.0))
        plant.mutable_gravity_field().set_gravity_vector(
            [0.0, 0.0, -GRAVITY])
        body = plant.AddRigidBody(
            "body", SpatialInertia.MakeFromCentralInertia(
                params.mass, params.center_of_mass_offset,
                RotationalInertia(*params.inertia)))
        if racket is not None:
            plant.AddFrame(FixedOffsetFrame(
                "racket", body.body_frame(),
                RigidTransform([0.0, 0.0, racket.offset])))
        plant.SetDefaultFloatingBaseBodyPose(
            body, RigidTransform(params.initial_position))
        plant.Finalize()
        self.plant, self.body = plant, body

        mixer = builder.AddNamedSystem("mixer", Mixer(params))
        motors = builder.AddNamedSystem("motors", Motors(params))
        builder.Connect(mixer.GetOutputPort("commanded_thrusts"),
                        motors.GetInputPort("commanded_thrusts"))
        builder.Connect(plant.get_state_output_port(),
                        motors.GetInputPort("plant_state"))
        builder.Connect(motors.GetOutputPort("generalized_forces"),
                        plant.get_applied_generalized_force_input_port())
        propellers = builder.AddNamedSystem("propellers", Propeller([
            PropellerInfo(body.index(), RigidTransform(p), 1.0, moment)
            for p, moment in zip(rotor_positions(params),
                                 rotor_moment_ratios(params))]))
        builder.Connect(motors.GetOutputPort("rotor_thrusts"),
                        propellers.get_command_input_port())
        builder.Connect(plant.get_body_poses_output_port(),
                        propellers.get_body_poses_input_port())
        wind = builder.AddNamedSystem("wind", Wind(params, body.index()))
        forces = builder.AddNamedSystem(
            "applied_forces", ExternallyAppliedSpatialForceMultiplexer(2))
        builder.Connect(propellers.get_spatial_forces_output_port(),
                        forces.get_input_port(0))
        builder.Connect(wind.GetOutputPort("spatial_forces"),
                        forces.get_input_port(1))
        builder.Connect(forces.get_output_port(),
                        plant.get_applied_spatial_force_input_port())
        self.mixer, self.motors, self.wind = mixer, motors, wind

        state = builder.AddNamedSystem("body_origin_state", BodyOriginState())
        builder.Connect(plant.get_state_output_port(),
                        state.GetInputPort("plant_state"))
        builder.ExportInput(mixer.GetInputPort("control"), "control")
        builder.ExportOutput(state.GetOutputPort("state"), "state")
        builder.ExportOutput(motors.GetOutputPort("rotor_thrusts"),
                             "rotor_thrusts")
        builder.BuildInto(self)

    def set_world(self, context, params: QuadrotorParams) -> None:
        """The drawn values of `params` in this diagram's `context`: the
        body's mass, inertia and centre of mass, the rotors' gains and
        time constants (their thrusts at its hover) and the wind."""
        self.body.SetSpatialInertiaInBodyFrame(
            self.GetMutableSubsystemContext(self.plant, context),
            SpatialInertia.MakeFromCentralInertia(
                params.mass, params.center_of_mass_offset,
                RotationalInertia(*params.inertia)))
        self.mixer.set_world(
            self.GetMutableSubsystemContext(self.mixer, context), params)
        self.motors.set_world(
            self.GetMutableSubsystemContext(self.motors, context), params)
        self.wind.set_world(
            self.GetMutableSubsystemContext(self.wind, context), params)

    def set_initial_state(self, context, state) -> None:
        """Sets the QuadrotorState `state` of the body origin in this
        diagram's `context`; the rotor thrusts keep theirs."""
        s = np.asarray(state, dtype=float)
        plant_context = self.GetMutableSubsystemContext(self.plant, context)
        self.plant.SetFloatingBaseBodyPoseInWorldFrame(
            plant_context, self.body, RigidTransform(
                RollPitchYaw(s[QUADROTOR_ATTITUDE]), s[QUADROTOR_POSITION]))
        self.plant.SetFreeBodySpatialVelocity(
            plant_context, self.body, SpatialVelocity(
                angular_velocity(s), s[QUADROTOR_VELOCITY]))
