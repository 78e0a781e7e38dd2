"""The world's sections: the quadrotor, ball and racket as they are (the
truth), what the controller believes of them (model.*), and how a world
is drawn around the nominal values (uncertainty.*). Lengths in m, mass in
kg, time in s; the inertial frame has z up."""

import typing
from dataclasses import dataclass, field

from quadbat_drake.scenario.rules import (
    COR, NON_NEGATIVE, POSITIVE, POSITIVE_VECTOR3, TRIANGLE, VECTOR3, checked,
    one_of, optional)


GRAVITY = 9.81  # m/s^2, the value pydrake.examples.QuadrotorPlant uses.


@dataclass
class QuadrotorParams:
    """Rigid body, rotors and motors. Hummingbird values from the RotorS
    `hummingbird.xacro` model (Furrer et al., "RotorS -- A Modular Gazebo
    MAV Simulator Framework", 2016)."""
    initial_position: list[float] = checked(
        lambda: [0.0, 0.0, 0.4], VECTOR3)  # m, hovering at t = 0
    home_position: list[float] = checked(
        lambda: [0.0, 0.0, 0.4], VECTOR3)  # m, return point
    mass: float = checked(0.68, POSITIVE)  # kg (RotorS)
    # m, rotor to centre of mass (RotorS)
    arm_length: float = checked(0.17, POSITIVE)
    inertia: list[float] = checked(
        lambda: [0.007, 0.007, 0.012], VECTOR3,
        (lambda v: min(v) > 0, "must be positive"),
        TRIANGLE)  # kg m^2, Ixx Iyy Izz
    # kg m^2, J_R: 9 g blade, 0.2 m span
    rotor_inertia: float = checked(3.0e-5, NON_NEGATIVE)
    # N/(rad/s)^2 (RotorS)
    thrust_coefficient: float = checked(8.54858e-06, POSITIVE)
    # m, rotor torque per thrust
    yaw_moment_coefficient: float = checked(0.016, POSITIVE)
    # N, 838 rad/s max speed (RotorS)
    max_rotor_thrust: float = checked(6.0, POSITIVE)
    # s, 0 disables lag (RotorS)
    motor_time_constant_up: float = checked(0.0125, NON_NEGATIVE)
    # s, 0 disables lag (RotorS)
    motor_time_constant_down: float = checked(0.025, NON_NEGATIVE)
    gyroscopic: bool = True  # include the J_R Omega_R term of Eq. 2
    # "torque_priority": a saturating command keeps its roll and pitch
    # torques and gives up collective thrust, then yaw; "clip": each rotor
    # thrust clipped alone (Eq. 1 inverted).
    mixer: str = checked("torque_priority",
                         one_of("torque_priority", "clip"))
    # The world's equations of motion: "rigid_body" (Drake's
    # MultibodyPlant, Newton-Euler) or "paper" (Eq. 2, the controller's
    # model: Euler-angle accelerations = torque / inertia).
    dynamics: str = checked("rigid_body", one_of("rigid_body", "paper"))
    # Each rotor's thrust over the one its command asks for (its thrust
    # coefficient over the nominal one): rotor-to-rotor mismatch.
    rotor_thrust_gains: list[float] = checked(
        lambda: [1.0, 1.0, 1.0, 1.0],
        (lambda v: len(v) == 4 and min(v) > 0,
         "must be 4 positive numbers"))
    # m, body frame: the centre of mass from the body origin (the point
    # the mocap tracks, the rotors' arms cross and the racket sits above).
    # Its norm at most arm_length / 2: an offset of half an arm along one
    # leaves the far rotor idle in a hover that holds yaw (T1 - T3 =
    # m g d / L with T1 + T3 = m g / 2), a longer one needs it to pull
    # down (_check_loads).
    center_of_mass_offset: list[float] = checked(lambda: [0.0, 0.0, 0.0],
                                                 VECTOR3)
    # N, inertial frame: a constant force on the centre of mass (wind).
    # Its magnitude at most min(m g, 4 max_rotor_thrust - m g), the
    # largest force the rotors can hold the quadrotor still against
    # whatever its direction: the thrust that does, m g z - F, then points
    # up and is at most m g + |F| (_check_loads).
    disturbance_force: list[float] = checked(lambda: [0.0, 0.0, 0.0],
                                             VECTOR3)


def max_center_of_mass_offset(q: QuadrotorParams) -> float:
    """The largest norm (m) of quadrotor.center_of_mass_offset."""
    return q.arm_length / 2


def max_disturbance_force(q: QuadrotorParams) -> float:
    """The largest magnitude (N) of quadrotor.disturbance_force (none, 0,
    for rotors that cannot lift the quadrotor)."""
    weight = q.mass * GRAVITY
    return max(min(weight, 4 * q.max_rotor_thrust - weight), 0.0)


@dataclass
class BallParams:
    """The 20 mm bouncing ball of Section 5.1 and its drag (Eq. 31)."""
    initial_position: list[float] = checked(
        lambda: [-1.5, -1.5, 1.0], VECTOR3)  # m, at the throw
    # m/s at the throw; see scenarios/paper_experiment.yaml for its origin.
    initial_velocity: list[float] = checked(
        lambda: [1.5038, 1.7869, 5.5368], VECTOR3)
    # s from the start of the run to the throw: until then the ball is
    # held at rest at initial_position and the quadrotor hovers at home
    # with every estimator and observer running, as on real hardware
    # before a throw; 0: the run starts at the throw. Every time in
    # metrics.json and every figure counts from the release.
    release_time: float = checked(2.0, NON_NEGATIVE)
    radius: float = checked(0.010, POSITIVE)  # m
    # kg, solid rubber sphere, 1.1 g/cm^3
    mass: float = checked(0.0046, POSITIVE)
    # smooth sphere, subcritical Reynolds
    drag_coefficient: float = checked(0.47, NON_NEGATIVE)
    air_density: float = checked(1.225, NON_NEGATIVE)  # kg/m^3, sea level
    # "norm": a = -k |v| v (drag antiparallel to v); "elementwise": Eq. 31
    # as printed, a_i = -k |v_i| v_i.
    drag_law: str = checked("norm", one_of("norm", "elementwise"))


@dataclass
class RacketParams:
    """Racket disc on top of the quadrotor (Section 5.1, Fig. 6)."""
    radius: float = checked(0.065, POSITIVE)  # m
    restitution: float = checked(0.7, COR)  # COR at the racket's centre
    # COR at the rim, read off Fig. 6
    rim_restitution: float = checked(0.5, COR)
    # m, racket face centre above the CoM on body z
    offset: float = checked(0.05, NON_NEGATIVE)


@dataclass
class ModelQuadrotorParams:
    """The quadrotor as the controller believes it; unset: the world's
    nominal value (quadrotor.*)."""
    mass: typing.Optional[float] = checked(None, optional(POSITIVE))  # kg
    # kg m^2, Ixx Iyy Izz
    inertia: typing.Optional[list[float]] = checked(
        None, optional(POSITIVE_VECTOR3), optional(TRIANGLE))
    # s, the motors' lag as the controller believes it: the feed-forward's
    # lead (controller.feedforward_lead) is derived from these
    motor_time_constant_up: typing.Optional[float] = checked(
        None, optional(NON_NEGATIVE))
    motor_time_constant_down: typing.Optional[float] = checked(
        None, optional(NON_NEGATIVE))


@dataclass
class ModelBallParams:
    """The ball as the ground station believes it; unset: ball.*."""
    drag_coefficient: typing.Optional[float] = checked(
        None, optional(NON_NEGATIVE))
    mass: typing.Optional[float] = checked(None, optional(POSITIVE))  # kg


@dataclass
class ModelRacketParams:
    """The racket as the planner believes it; unset: racket.*."""
    restitution: typing.Optional[float] = checked(None, optional(COR))
    rim_restitution: typing.Optional[float] = checked(None,
                                                      optional(COR))


@dataclass
class ModelParams:
    """What the ground station and the on-board controller believe, beside
    the world (the quadrotor, ball and racket sections are the world's
    truth). Each value left unset is the world's nominal one."""
    quadrotor: ModelQuadrotorParams = field(
        default_factory=ModelQuadrotorParams)
    ball: ModelBallParams = field(default_factory=ModelBallParams)
    racket: ModelRacketParams = field(default_factory=ModelRacketParams)


@dataclass
class UncertaintyParams:
    """Standard deviations with which the world is drawn around its
    nominal values from the seed (quadbat_drake/world.py), relative to the
    nominal value unless a unit is given; each is multiplied by `scale`.

    Defaults, for a vehicle trimmed in hover before the experiment (a run
    starts at the throw, so the trims are not flown): the mass weighed
    (2 %, battery and wiring), the inertia from a CAD model or a pendulum
    test (10 %), the motor time constants from a step test (20 %), what
    the trims leave of the rotor-to-rotor thrust mismatch (2 %, against
    about 5 % for untrimmed propellers of one batch) and of the centre of
    mass placement (2 mm); a still lab (0.02 N of draught); the ball's
    mass weighed (2 %); its drag coefficient from the smooth-sphere
    textbook value (15 %: rubber balls span about 0.4 to 0.55); the COR
    at the racket's centre from a drop test of the racket (2 %; the paper
    measured it, Fig. 6). scripts/sensitivity.py measures what larger
    errors do.

    At the defaults a draw comes nowhere near the bounds of
    quadrotor.center_of_mass_offset and quadrotor.disturbance_force (42
    and 330 standard deviations away); world.py clips larger draws to
    them."""
    # multiplies every deviation; 0 switches the draw off
    scale: float = checked(1.0, NON_NEGATIVE)
    quadrotor_mass: float = checked(0.02, NON_NEGATIVE)
    quadrotor_inertia: float = checked(0.10, NON_NEGATIVE)  # each axis
    rotor_thrust: float = checked(0.02, NON_NEGATIVE)  # each rotor
    motor_time_constant: float = checked(0.20, NON_NEGATIVE)
    # m, each body axis (rigid_body dynamics only: Eq. 2 has no offset)
    center_of_mass_offset: float = checked(0.002, NON_NEGATIVE)
    ball_drag_coefficient: float = checked(0.15, NON_NEGATIVE)
    ball_mass: float = checked(0.02, NON_NEGATIVE)
    restitution: float = checked(0.02, NON_NEGATIVE)  # the rim's alike
    # N, each horizontal axis of a constant force on the quadrotor
    wind_force: float = checked(0.02, NON_NEGATIVE)
