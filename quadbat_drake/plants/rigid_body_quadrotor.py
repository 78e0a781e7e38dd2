"""The world's quadrotor as a rigid body: Drake's MultibodyPlant (Newton-
Euler about the centre of mass) with four Propellers, the rotors' mixer,
saturation, motor lag and thrust gains in front, and the gyroscopic
rotor torque and a constant wind force applied beside the propellers'.

Eq. 2 takes the Euler-angle rates for body rates and the torques about
the body origin for torques about the centre of mass; this plant does
neither, so it is the ground truth the Eq. 2 controller is flown against.
Its ports are the QuadrotorPlant's."""

import math

import numpy as np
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

from quadbat_drake.plants.rotors import (
    RotorModel,
    RotorModels,
    Rotors,
    rotor_world,
)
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


def _body_z(x):
    """Body z in the inertial frame (R_WB's third column) from the plant
    state `x` (a list; the quaternion need not be unit)."""
    w, a, b, c = x[0], x[1], x[2], x[3]
    s = 2.0 / (w * w + a * a + b * b + c * c)
    return s * (a * c + w * b), s * (b * c - w * a), 1.0 - s * (a * a + b * b)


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


def body_forces_world(params: QuadrotorParams) -> list[float]:
    """BodyForces' numeric parameter: the rotor_world of `params`, the
    wind (N, inertial frame) and the centre-of-mass offset (m, body
    frame), where the wind acts."""
    return [*rotor_world(params), *params.disturbance_force,
            *params.center_of_mass_offset]


class BodyForces(LeafSystem):
    """The forces on the body beside the propellers': the spinning rotors'
    gyroscopic torque, -omega x (J_R Omega_R z_B), with Omega_R the signed
    sum of the rotor speeds (RotorModel.signed_speed), the term of Eq. 2
    for the rigid body's true angular velocity omega (when `gyroscopic`);
    and the constant wind at the centre of mass.

    .. pydrake_system::

        name: BodyForces
        input_ports:
        - rotor_thrusts
        - plant_state
        output_ports:
        - spatial_forces

    ``rotor_thrusts`` are the actual thrusts (N); ``plant_state`` the
    MultibodyPlant's (PLANT_STATE_SIZE); ``spatial_forces`` the
    ExternallyAppliedSpatialForces on `body_index`: the gyroscopic torque
    (N m, inertial frame), then the wind (N, inertial frame) at the centre
    of mass. Numeric parameter: body_forces_world (set_world).

    The torque's sign is QuadrotorPlant's: the rotors' angular momentum is
    J_R Omega_R z_B, rotors 1 and 3 spinning about +z_B (the paper's
    counterclockwise X-axis rotors). Eq. 1's U4 = k (F1 - F2 + F3 - F4)
    has their drag torques turn the body about +z_B as well, which a
    rotor spinning about +z_B would not do: the paper's spin directions
    and its U4 disagree, and with U4 taken as right the term's sign would
    flip. It is small either way (Omega_R is zero at equal speeds).
    """

    def __init__(self, params: QuadrotorParams, body_index):
        super().__init__()
        self._rotors = RotorModels(params, memoize=False)
        self._rotor_inertia = (params.rotor_inertia if params.gyroscopic
                               else 0.0)
        self._body_index = body_index
        # The output's template for the torque: each calc writes it, and
        # set_value copies it into the output (no state is kept here).
        self._gyroscopic = ExternallyAppliedSpatialForce()
        self._gyroscopic.body_index = body_index
        self._worlds = {}  # parameter -> (RotorModel, wind force)
        self._world_index = self.DeclareNumericParameter(
            BasicVector(body_forces_world(params)))
        self.rotor_thrusts_port = self.DeclareVectorInputPort(
            "rotor_thrusts", 4)
        self.plant_state_port = self.DeclareVectorInputPort(
            "plant_state", PLANT_STATE_SIZE)
        self.spatial_forces_port = self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces,
            prerequisites_of_calc={self.all_input_ports_ticket(),
                                   self.all_parameters_ticket()})

    def set_world(self, context, params: QuadrotorParams) -> None:
        """The rotors, wind and centre of mass of `params` in `context`."""
        context.get_mutable_numeric_parameter(self._world_index) \
            .SetFromVector(body_forces_world(params))

    def _world(self, context):
        """(RotorModel, wind ExternallyAppliedSpatialForce) of the world in
        `context`, made once per world (a SpatialForce costs about 7 us,
        and the wind is constant)."""
        key = tuple(context.get_numeric_parameter(self._world_index)
                    .value().tolist())
        world = self._worlds.get(key)
        if world is None:
            if len(self._worlds) >= RotorModels.MAX_MODELS:
                self._worlds.clear()
            wind = ExternallyAppliedSpatialForce()
            wind.body_index = self._body_index
            wind.p_BoBq_B = key[9:12]
            wind.F_Bq_W = SpatialForce([0.0, 0.0, 0.0], key[6:9])
            world = self._worlds[key] = (self._rotors(key[:6]), wind)
        return world

    def torque(self, rotors: RotorModel, rotor_thrusts,
               plant_state) -> list[float]:
        """The gyroscopic torque (N m, inertial frame) of `rotors`."""
        if self._rotor_inertia == 0:
            return [0.0, 0.0, 0.0]
        x = plant_state
        zx, zy, zz = _body_z(x)
        h = self._rotor_inertia * rotors.signed_speed(rotor_thrusts)
        wx, wy, wz = x[7], x[8], x[9]
        return [h * (wz * zy - wy * zz), h * (wx * zz - wz * zx),
                h * (wy * zx - wx * zy)]

    def _calc_spatial_forces(self, context, output):
        rotors, wind = self._world(context)
        self._gyroscopic.F_Bq_W = SpatialForce(np.array([
            *self.torque(rotors,
                         self.rotor_thrusts_port.Eval(context).tolist(),
                         self.plant_state_port.Eval(context).tolist()),
            0.0, 0.0, 0.0]))
        output.set_value([self._gyroscopic, wind])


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

    Inside: Rotors (mixer, saturation, motor lag, gains) drive four
    Propellers (thrust along body z at rotor_positions, reaction torque
    rotor_moment_ratios times the thrust) on the body "body" of
    `plant`, a continuous MultibodyPlant under gravity GRAVITY along -z:
    mass `mass`, rotational inertia diag(`inertia`) about the centre of
    mass, which sits at `center_of_mass_offset` (body frame) from the body
    origin. BodyForces (the gyroscopic torque, when `gyroscopic`, and the
    constant `disturbance_force`, inertial frame, at the centre of mass)
    join the propellers' forces. With `racket` the body carries a frame
    "racket" `racket.offset` m above its origin along body z (the racket
    face's centre, as the Racket places it).

    Continuous state: the plant's [q, v] (PLANT_STATE_SIZE), then the four
    lagged rotor thrusts (N) when the lag is on. The default context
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

        rotors = builder.AddNamedSystem("rotors", Rotors(params))
        propellers = builder.AddNamedSystem("propellers", Propeller([
            PropellerInfo(body.index(), RigidTransform(p), 1.0, moment)
            for p, moment in zip(rotor_positions(params),
                                 rotor_moment_ratios(params))]))
        builder.Connect(rotors.GetOutputPort("rotor_thrusts"),
                        propellers.get_command_input_port())
        builder.Connect(plant.get_body_poses_output_port(),
                        propellers.get_body_poses_input_port())
        body_forces = builder.AddNamedSystem(
            "body_forces", BodyForces(params, body.index()))
        builder.Connect(rotors.GetOutputPort("rotor_thrusts"),
                        body_forces.GetInputPort("rotor_thrusts"))
        builder.Connect(plant.get_state_output_port(),
                        body_forces.GetInputPort("plant_state"))
        multiplexer = builder.AddNamedSystem(
            "applied_forces", ExternallyAppliedSpatialForceMultiplexer(2))
        builder.Connect(propellers.get_spatial_forces_output_port(),
                        multiplexer.get_input_port(0))
        builder.Connect(body_forces.GetOutputPort("spatial_forces"),
                        multiplexer.get_input_port(1))
        builder.Connect(multiplexer.get_output_port(),
                        plant.get_applied_spatial_force_input_port())
        self.rotors, self.body_forces = rotors, body_forces

        state = builder.AddNamedSystem("body_origin_state", BodyOriginState())
        builder.Connect(plant.get_state_output_port(),
                        state.GetInputPort("plant_state"))
        builder.ExportInput(rotors.GetInputPort("control"), "control")
        builder.ExportOutput(state.GetOutputPort("state"), "state")
        builder.ExportOutput(rotors.GetOutputPort("rotor_thrusts"),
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
        self.rotors.set_world(
            self.GetMutableSubsystemContext(self.rotors, context), params)
        self.body_forces.set_world(
            self.GetMutableSubsystemContext(self.body_forces, context),
            params)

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
