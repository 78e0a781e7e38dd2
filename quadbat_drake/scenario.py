"""Scenario configuration: one dataclass per component, loaded from YAML.

Defaults reproduce the experiment of Section 5.3 of the paper with
Hummingbird-class parameters. Every length is in m, time in s, mass in kg,
angle in rad; the inertial frame has z up.

A Scenario is settled when it is built: the controller values it leaves
unset are derived then (see ControllerParams). Each field's range check
sits in its metadata (`_checked`); `validate` walks them.
"""

import copy
import copyreg
import dataclasses
import math
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

GRAVITY = 9.81  # m/s^2, the value pydrake.examples.QuadrotorPlant uses.

DEFAULT_SCENARIO_PATH = (
    Path(__file__).resolve().parent / "scenarios" / "paper_experiment.yaml")


class ScenarioError(ValueError):
    """A scenario file or value that cannot be used; the message names the
    key path and the offending value."""


# Range rules: (predicate, what the value must be), kept in the metadata
# of the field they check (see _checked).
MAX_DURATION = 600.0  # s, a batting run lasts seconds
MAX_JUGGLING_DURATION = 86400.0  # s, a day: juggling takes about 1 s a bat
MAX_RATE = 10000.0  # Hz, for any sampled component
MAX_MOCAP_RATE = 1000.0  # Hz (its noise is drawn up front for the run)
_POSITIVE = (lambda v: v > 0, "must be positive")
_NON_NEGATIVE = (lambda v: v >= 0, "must be non-negative")
_RATE = (lambda v: 1 <= v <= MAX_RATE, f"must be in [1, {MAX_RATE:g}] Hz")
_PROBABILITY = (lambda v: 0 <= v <= 1, "must be in [0, 1]")
_COR = (lambda v: 0 < v <= 1, "must be in (0, 1]")
_VECTOR3 = (lambda v: len(v) == 3, "expected 3 numbers")


# Principal moments of inertia of a rigid body: each at most the sum of
# the other two (to rounding: a clipped draw meets it with equality).
_TRIANGLE = (lambda v: 2 * max(v) <= sum(v) * (1 + 1e-12),
             "must each be at most the sum of the other two")


def _optional(rule):
    """`rule`, or unset (None)."""
    ok, requirement = rule
    return (lambda v: v is None or ok(v), requirement)


def _one_of(*choices):
    """One of `choices`."""
    return (lambda v: v in choices,
            "must be " + " or ".join(map(repr, choices)))


def _duration_range(longest: float):
    """[shortest, longest] s, within (0, longest]."""
    return (lambda v: len(v) == 2 and 0 < v[0] <= v[1] <= longest,
            f"must be [shortest, longest] with 0 < shortest <= longest <= "
            f"{longest:g} s")


def _controller_kinds() -> tuple[str, ...]:
    """The controller.kind values registered (control/controllers.py,
    which imports this module)."""
    from quadbat_drake.control.controllers import controller_kinds
    return controller_kinds()


def _checked(default, *rules):
    """A dataclass field with `default` (a factory when callable) whose
    value must pass each rule, in order."""
    if callable(default):
        return field(default_factory=default, metadata={"rules": rules})
    return field(default=default, metadata={"rules": rules})


@dataclass
class QuadrotorParams:
    """Rigid body, rotors and motors. Hummingbird values from the RotorS
    `hummingbird.xacro` model (Furrer et al., "RotorS -- A Modular Gazebo
    MAV Simulator Framework", 2016)."""
    initial_position: list[float] = _checked(
        lambda: [0.0, 0.0, 0.4], _VECTOR3)  # m, hovering at t = 0
    home_position: list[float] = _checked(
        lambda: [0.0, 0.0, 0.4], _VECTOR3)  # m, return point
    mass: float = _checked(0.68, _POSITIVE)  # kg (RotorS)
    # m, rotor to centre of mass (RotorS)
    arm_length: float = _checked(0.17, _POSITIVE)
    inertia: list[float] = _checked(
        lambda: [0.007, 0.007, 0.012], _VECTOR3,
        (lambda v: min(v) > 0, "must be positive"),
        _TRIANGLE)  # kg m^2, Ixx Iyy Izz
    # kg m^2, J_R: 9 g blade, 0.2 m span
    rotor_inertia: float = _checked(3.0e-5, _NON_NEGATIVE)
    # N/(rad/s)^2 (RotorS)
    thrust_coefficient: float = _checked(8.54858e-06, _POSITIVE)
    # m, rotor torque per thrust
    yaw_moment_coefficient: float = _checked(0.016, _POSITIVE)
    # N, 838 rad/s max speed (RotorS)
    max_rotor_thrust: float = _checked(6.0, _POSITIVE)
    # s, 0 disables lag (RotorS)
    motor_time_constant_up: float = _checked(0.0125, _NON_NEGATIVE)
    # s, 0 disables lag (RotorS)
    motor_time_constant_down: float = _checked(0.025, _NON_NEGATIVE)
    gyroscopic: bool = True  # include the J_R Omega_R term of Eq. 2
    # "torque_priority": a saturating command keeps its roll and pitch
    # torques and gives up collective thrust, then yaw; "clip": each rotor
    # thrust clipped alone (Eq. 1 inverted).
    mixer: str = _checked("torque_priority",
                          _one_of("torque_priority", "clip"))
    # The world's equations of motion: "rigid_body" (Drake's
    # MultibodyPlant, Newton-Euler) or "paper" (Eq. 2, the controller's
    # model: Euler-angle accelerations = torque / inertia).
    dynamics: str = _checked("rigid_body", _one_of("rigid_body", "paper"))
    # Each rotor's thrust over the one its command asks for (its thrust
    # coefficient over the nominal one): rotor-to-rotor mismatch.
    rotor_thrust_gains: list[float] = _checked(
        lambda: [1.0, 1.0, 1.0, 1.0],
        (lambda v: len(v) == 4 and min(v) > 0,
         "must be 4 positive numbers"))
    # m, body frame: the centre of mass from the body origin (the point
    # the mocap tracks, the rotors' arms cross and the racket sits above).
    # Its norm at most arm_length / 2: an offset of half an arm along one
    # leaves the far rotor idle in a hover that holds yaw (T1 - T3 =
    # m g d / L with T1 + T3 = m g / 2), a longer one needs it to pull
    # down (_check_loads).
    center_of_mass_offset: list[float] = _checked(lambda: [0.0, 0.0, 0.0],
                                                  _VECTOR3)
    # N, inertial frame: a constant force on the centre of mass (wind).
    # Its magnitude at most min(m g, 4 max_rotor_thrust - m g), the
    # largest force the rotors can hold the quadrotor still against
    # whatever its direction: the thrust that does, m g z - F, then points
    # up and is at most m g + |F| (_check_loads).
    disturbance_force: list[float] = _checked(lambda: [0.0, 0.0, 0.0],
                                              _VECTOR3)


def max_center_of_mass_offset(q: QuadrotorParams) -> float:
    """The largest norm (m) of quadrotor.center_of_mass_offset."""
    return q.arm_length / 2


def max_disturbance_force(q: QuadrotorParams) -> float:
    """The largest magnitude (N) of quadrotor.disturbance_force (none, 0,
    for rotors that cannot lift the quadrotor)."""
    weight = q.mass * GRAVITY
    return max(min(weight, 4 * q.max_rotor_thrust - weight), 0.0)


def _check_loads(q: QuadrotorParams) -> None:
    """The rotors can hover the quadrotor with its centre-of-mass offset
    and against its disturbance force (the bounds in their comments;
    to rounding: a clipped draw meets them with equality); after
    _check_thrust."""
    most = max_center_of_mass_offset(q)
    if math.hypot(*q.center_of_mass_offset) > most * (1 + 1e-12):
        raise ScenarioError(
            f"quadrotor.center_of_mass_offset: its norm must be at most "
            f"quadrotor.arm_length / 2 = {most:g} m (the far rotor idles "
            f"there in hover), got {q.center_of_mass_offset!r}")
    most = max_disturbance_force(q)
    if math.hypot(*q.disturbance_force) > most * (1 + 1e-12):
        raise ScenarioError(
            f"quadrotor.disturbance_force: its magnitude must be at most "
            f"min(m g, 4 quadrotor.max_rotor_thrust - m g) = {most:.2f} N "
            f"(what the rotors can hover against in any direction), got "
            f"{q.disturbance_force!r}")


def _check_motor_lag(q: QuadrotorParams) -> None:
    """Both motor time constants zero (no lag) or both positive."""
    if (q.motor_time_constant_up == 0) != (q.motor_time_constant_down == 0):
        raise ScenarioError(
            "quadrotor.motor_time_constant_up/down: both zero (no lag) or "
            f"both positive, got {q.motor_time_constant_up!r} and "
            f"{q.motor_time_constant_down!r}")


@dataclass
class BallParams:
    """The 20 mm bouncing ball of Section 5.1 and its drag (Eq. 31)."""
    initial_position: list[float] = _checked(
        lambda: [-1.5, -1.5, 1.0], _VECTOR3)  # m, at the throw
    # m/s at the throw; see scenarios/paper_experiment.yaml for its origin.
    initial_velocity: list[float] = _checked(
        lambda: [1.5038, 1.7869, 5.5368], _VECTOR3)
    # s from the start of the run to the throw: until then the ball is
    # held at rest at initial_position and the quadrotor hovers at home
    # with every estimator and observer running, as on real hardware
    # before a throw; 0: the run starts at the throw. Every time in
    # metrics.json and every figure counts from the release.
    release_time: float = _checked(2.0, _NON_NEGATIVE)
    radius: float = _checked(0.010, _POSITIVE)  # m
    # kg, solid rubber sphere, 1.1 g/cm^3
    mass: float = _checked(0.0046, _POSITIVE)
    # smooth sphere, subcritical Reynolds
    drag_coefficient: float = _checked(0.47, _NON_NEGATIVE)
    air_density: float = _checked(1.225, _NON_NEGATIVE)  # kg/m^3, sea level
    # "norm": a = -k |v| v (drag antiparallel to v); "elementwise": Eq. 31
    # as printed, a_i = -k |v_i| v_i.
    drag_law: str = _checked("norm", _one_of("norm", "elementwise"))


@dataclass
class RacketParams:
    """Racket disc on top of the quadrotor (Section 5.1, Fig. 6)."""
    radius: float = _checked(0.065, _POSITIVE)  # m
    restitution: float = _checked(0.7, _COR)  # COR at the racket's centre
    # COR at the rim, read off Fig. 6
    rim_restitution: float = _checked(0.5, _COR)
    # m, racket face centre above the CoM on body z
    offset: float = _checked(0.05, _NON_NEGATIVE)


def _check_rim(racket: RacketParams) -> None:
    """The COR falls from the centre to the rim."""
    if racket.rim_restitution > racket.restitution:
        raise ScenarioError(
            "racket.rim_restitution: must not exceed racket.restitution, "
            f"got {racket.rim_restitution!r}")


def _check_model_rim(scenario) -> None:
    """The model's COR falls from the centre to the rim too."""
    model = scenario.model.racket
    centre = (model.restitution if model.restitution is not None
              else scenario.racket.restitution)
    if model.rim_restitution is not None and model.rim_restitution > centre:
        raise ScenarioError(
            "model.racket.rim_restitution: must not exceed the model's "
            f"COR at the centre ({centre!r}), got {model.rim_restitution!r}")


@dataclass
class BattingParams:
    """The batting task."""
    height: float = 0.6  # m, z of the batting plane
    target: list[float] = _checked(
        lambda: [0.0, 0.0, 0.6], _VECTOR3)  # m, batted ball's goal
    # s, batting point to target, for controller.planner: fixed.
    flight_time: float = _checked(0.8, _POSITIVE)
    # s, the flight times controller.planner: optimal chooses among.
    flight_time_range: list[float] = _checked(
        lambda: [0.5, 1.1], _duration_range(10))
    # m above the batting plane; when set, it replaces the flight time.
    apex_height: typing.Optional[float] = _checked(None,
                                                   _optional(_POSITIVE))


@dataclass
class JugglingParams:
    """Batting the same ball again and again (scripts/juggle.py): each bat
    sends it up to apex_height above the batting plane and back down
    through the plane at batting_point, until `bats` bats or a miss."""
    enabled: bool = False
    # m above the batting plane (batting.height), the apex of each bat
    apex_height: float = _checked(1.0, _POSITIVE)
    # m, x and y on the batting plane where each bat is to send the ball
    batting_point: list[float] = _checked(
        lambda: [0.0, 0.0], (lambda v: len(v) == 2, "expected 2 numbers"))
    bats: int = _checked(200, (lambda v: v >= 1, "must be at least 1"))
    # s, a run with no bat this long after the previous one (or the throw)
    # has missed
    max_bat_interval: float = _checked(3.0, _POSITIVE)
    # Learning from bat to bat (off: each bat knows only its own flight):
    # the COR measured on the bats so far, the drag coefficient carried
    # from one flight to the next, and the aim corrected by aim_gain times
    # each bat's observed apex and landing errors.
    learning: bool = True
    aim_gain: float = _checked(
        0.3, (lambda v: 0 < v < 1, "must be in (0, 1)"))
    # m, the largest aim correction (horizontal, and of the apex)
    max_aim_correction: float = _checked(0.3, _POSITIVE)


@dataclass
class LinkParams:
    """Radio link ground station -> quadrotor (XBee, Section 5.1)."""
    rate: float = _checked(50.0, _RATE)  # Hz
    # s, command transport delay: 0 (then the stabiliser's 2 ms sampling)
    # or whole stabiliser samples from two up.
    delay: float = _checked(0.03, _NON_NEGATIVE)


@dataclass
class MocapFaults:
    """Injected sensor faults, for stress tests (all off by default)."""
    # per frame: NaN in the pose and the ball
    nan_probability: float = _checked(0.0, _PROBABILITY)
    # per frame: +inf likewise
    inf_probability: float = _checked(0.0, _PROBABILITY)
    # per frame: the ball point jumps
    outlier_probability: float = _checked(0.0, _PROBABILITY)
    # m, size of such a jump
    outlier_distance: float = _checked(0.3, _NON_NEGATIVE)
    # s, start of a burst of empty frames
    blackout_start: float = _checked(0.0, _NON_NEGATIVE)
    blackout_duration: float = _checked(0.0, _NON_NEGATIVE)  # s, 0: no burst


@dataclass
class MocapParams:
    """Vicon motion capture (Section 5.1). Vicon's static error is
    sub-millimetre and its dynamic error under 2 mm (paper-notes)."""
    enabled: bool = True  # false: the true state is fed back
    rate: float = _checked(200.0, (lambda v: 1 <= v <= MAX_MOCAP_RATE,
                                   f"must be in [1, {MAX_MOCAP_RATE:g}] Hz"))
    # m, standard deviation
    position_noise: float = _checked(0.0005, _NON_NEGATIVE)
    # rad, standard deviation
    attitude_noise: float = _checked(0.002, _NON_NEGATIVE)
    # s, whole frames, at least one
    latency: float = _checked(0.005, _NON_NEGATIVE)
    # per frame, quadrotor and ball each
    dropout_probability: float = _checked(
        0.02, (lambda v: 0 <= v < 1, "must be in [0, 1)"))
    # stray points that never move
    static_markers: int = _checked(
        3, (lambda v: 0 <= v <= 1000, "must be in [0, 1000]"))
    # mean count of transient points
    reflections_per_frame: float = _checked(
        0.3, (lambda v: 0 <= v <= 100, "must be in [0, 100]"))
    # m, strays lie within +-spread in x, y
    stray_spread: float = _checked(1.5, _NON_NEGATIVE)
    faults: MocapFaults = field(default_factory=MocapFaults)


@dataclass
class EstimatorParams:
    """Ground-station Kalman filters (quadrotor state, ball tracker)."""
    # Spectral densities of the jerk noise of the quadrotor's filters:
    # (m/s^3)^2 s and (rad/s^3)^2 s.
    position_process_noise: float = _checked(100.0, _POSITIVE)
    attitude_process_noise: float = _checked(100000.0, _POSITIVE)
    # s, correlation time of the quadrotor's acceleration (Singer model):
    # through a gap in the frames the estimate stops trusting it.
    acceleration_time_constant: float = _checked(0.2, _POSITIVE)
    # (m/s^2)^2 s, unmodelled ball forces
    ball_process_noise: float = _checked(1e-4, _POSITIVE)
    # The ball tracker's prior on the drag coefficient it identifies: the
    # model's value, with this standard deviation relative to it.
    drag_coefficient_std: float = _checked(0.3, _NON_NEGATIVE)
    # innovations beyond this are outliers
    gate_sigmas: float = _checked(5.0, _POSITIVE)
    # m/s, slower points are not free-flying
    min_ball_speed: float = _checked(0.5, _NON_NEGATIVE)
    max_ball_speed: float = _checked(15.0, _POSITIVE)  # m/s
    max_missed_frames: int = _checked(5, _NON_NEGATIVE)  # Algorithm 1, line 14
    # samples before a trajectory is predicted
    confirm_samples: int = _checked(
        10, (lambda v: v >= 2, "must be at least 2"))


@dataclass
class SmithParams:
    """The Smith predictor's nominal model (Section 4.3, Fig. 3), on the
    model's mass (model.quadrotor.mass); an unset delay is the link's."""
    # s, estimated delay
    delay: typing.Optional[float] = _checked(None, _optional(_NON_NEGATIVE))
    # s, low-pass F on the mismatch
    filter_time_constant: float = _checked(0.04, _NON_NEGATIVE)
    # s, per inertial axis x, y, z: time constants of the constant-
    # disturbance estimate (the velocity mismatch integrated into an
    # acceleration bias that the LQR cancels); 0: none on that axis.
    disturbance_time_constant: list[float] = _checked(
        lambda: [1.0, 1.0, 0.3],
        (lambda v: len(v) == 3 and min(v) >= 0,
         "must be 3 non-negative numbers"))
    # Per axis x, y, along the thrust: true, that estimate is made while
    # the planner's reference is at rest (the hover before the throw, home
    # after the return) and held while it moves; false, it is made
    # throughout. A wind is constant; the thrust error is not (the motor
    # lag's mean surplus grows with the maneuver's thrust changes).
    hold_disturbance_while_maneuvering: list[bool] = _checked(
        lambda: [True, True, False],
        (lambda v: len(v) == 3, "expected 3 booleans"))


_POSITIVE_VECTOR3 = (lambda v: len(v) == 3 and min(v) > 0,
                     "must be 3 positive numbers")


@dataclass
class ModelQuadrotorParams:
    """The quadrotor as the controller believes it; unset: the world's
    nominal value (quadrotor.*)."""
    mass: typing.Optional[float] = _checked(None, _optional(_POSITIVE))  # kg
    # kg m^2, Ixx Iyy Izz
    inertia: typing.Optional[list[float]] = _checked(
        None, _optional(_POSITIVE_VECTOR3), _optional(_TRIANGLE))


@dataclass
class ModelBallParams:
    """The ball as the ground station believes it; unset: ball.*."""
    drag_coefficient: typing.Optional[float] = _checked(
        None, _optional(_NON_NEGATIVE))
    mass: typing.Optional[float] = _checked(None, _optional(_POSITIVE))  # kg


@dataclass
class ModelRacketParams:
    """The racket as the planner believes it; unset: racket.*."""
    restitution: typing.Optional[float] = _checked(None, _optional(_COR))
    rim_restitution: typing.Optional[float] = _checked(None,
                                                       _optional(_COR))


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
    scale: float = _checked(1.0, _NON_NEGATIVE)
    quadrotor_mass: float = _checked(0.02, _NON_NEGATIVE)
    quadrotor_inertia: float = _checked(0.10, _NON_NEGATIVE)  # each axis
    rotor_thrust: float = _checked(0.02, _NON_NEGATIVE)  # each rotor
    motor_time_constant: float = _checked(0.20, _NON_NEGATIVE)
    # m, each body axis (rigid_body dynamics only: Eq. 2 has no offset)
    center_of_mass_offset: float = _checked(0.002, _NON_NEGATIVE)
    ball_drag_coefficient: float = _checked(0.15, _NON_NEGATIVE)
    ball_mass: float = _checked(0.02, _NON_NEGATIVE)
    restitution: float = _checked(0.02, _NON_NEGATIVE)  # the rim's alike
    # N, each horizontal axis of a constant force on the quadrotor
    wind_force: float = _checked(0.02, _NON_NEGATIVE)


@dataclass
class ControllerParams:
    """Stabiliser, LQR and reference. A value left unset (None) is settled
    when its Scenario is built: taken from `preset`, or derived as its
    comment says (see _settled)."""
    # The control strategy (control/controllers.py): "subspace_lqr" (the
    # paper's), or another registered one.
    kind: str = _checked("subspace_lqr", (
        lambda v: v in _controller_kinds(),
        lambda: f"must be one of {', '.join(_controller_kinds())}"))
    smith_predictor: bool = True
    # "default" (stable) or "paper" (Section 5.2)
    preset: str = _checked("default", _one_of("default", "paper"))
    # Hz, on-board attitude loop
    stabilizer_rate: float = _checked(500.0, _RATE)
    # 1/s, Eq. 21 outer gain
    attitude_kp: typing.Optional[float] = _checked(None,
                                                   _optional(_POSITIVE))
    # 1/s, Eq. 21 inner gain
    attitude_kd: typing.Optional[float] = _checked(None,
                                                   _optional(_POSITIVE))
    # 1/s, the stabiliser's integral of the attitude error against torque
    # biases (0: Eq. 21 alone)
    attitude_ki: typing.Optional[float] = _checked(None,
                                                   _optional(_NON_NEGATIVE))
    yaw_kp: typing.Optional[float] = _checked(None, _optional(_POSITIVE))
    yaw_kd: typing.Optional[float] = _checked(None, _optional(_POSITIVE))
    # Diagonals of Q over [x, x_dot, y, y_dot, z, z_dot] and of R over
    # v_hat = [U1 - m g (N), phi (rad), theta (rad)].
    q_diagonal: typing.Optional[list[float]] = _checked(None, _optional((
        lambda v: len(v) == 6 and min(v) >= 0,
        "must be 6 non-negative numbers")))
    r_diagonal: typing.Optional[list[float]] = _checked(None, _optional((
        lambda v: len(v) == 3 and min(v) > 0, "must be 3 positive numbers")))
    # Qf = this * Q
    terminal_weight: typing.Optional[float] = _checked(
        None, _optional(_NON_NEGATIVE))
    # lqr_model reference: Qf's weight on the racket's velocity across its
    # normal at the bat, relative to the weight along it (the frictionless
    # impact does not see it).
    tangential_velocity_weight: float = _checked(0.01, _PROBABILITY)
    # The LQR's model of the translational subspace: "hover" (Eq. 25) or
    # "reference" (Eq. 2 linearised along the reference at every step).
    lqr_model: typing.Optional[str] = _checked(
        None, _optional(_one_of("hover", "reference")))
    # What the stabiliser gets besides the attitude set-point: "flatness"
    # (the reference's Euler-angle rates and accelerations) or "lead" (the
    # set-point and thrust taken feedforward_lead s ahead, nothing more).
    feedforward: typing.Optional[str] = _checked(
        None, _optional(_one_of("flatness", "lead")))
    # s, how far ahead of the reference the feedforward is taken. Unset:
    # for feedforward: lead, 1/attitude_kp, the low-frequency lag of the
    # cascaded PD of Eq. 21 (phi/phi_d ~ 1/(1 + s/kp)); for flatness, 0
    # (juggling.yaml sets the rotors' time constant).
    feedforward_lead: typing.Optional[float] = _checked(
        None, _optional(_NON_NEGATIVE))
    # "riccati" or "drake"
    lqr_solver: str = _checked("riccati", _one_of("riccati", "drake"))
    # "consistent" or "paper" (Eq. 19)
    reference: str = _checked("consistent", _one_of("consistent", "paper"))
    # "optimal": the batted flight time, the segment-two length and the
    # start of segment one are chosen per throw for the least peak effort;
    # "fixed": batting.flight_time and segment_two_duration (shortened
    # when time is short), segment one starting at once.
    planner: str = _checked("optimal", _one_of("optimal", "fixed"))
    # s, T - t1, for planner: fixed
    segment_two_duration: float = _checked(0.35, _POSITIVE)
    # s, for planner: optimal
    segment_two_range: list[float] = _checked(lambda: [0.1, 0.5],
                                              _duration_range(5))
    # s, batting point to home
    return_duration: float = _checked(1.2, _POSITIVE)
    # Fraction of max_rotor_thrust kept free at each end of every rotor's
    # range for the attitude torques: the reference must fit inside, and
    # the LQR's thrust command is limited to the band it leaves.
    thrust_margin: float = _checked(
        0.05, (lambda v: 0 <= v < 0.5, "must be in [0, 0.5)"))
    # rad, the largest roll or pitch of the reference and of the LQR's
    # command. Unset: the tilt at which the thrust band's top just holds
    # the altitude, acos(m g / (4 (1 - thrust_margin) max_rotor_thrust)).
    max_tilt: typing.Optional[float] = _checked(None, _optional((
        lambda v: 0 < v < math.pi / 2, "must be in (0, pi/2)")))
    # Not a setting: what _settled derived (name -> value), so that a copy
    # (dataclasses.replace) derives afresh each value it still holds; a
    # value equal to the derived one counts as derived.
    derived: dataclasses.InitVar[typing.Optional[dict]] = None

    def __post_init__(self, derived):
        self.derived = derived


# Each preset fills the values a scenario leaves unset (None).
@dataclass
class GeometricParams:
    """The geometric controller's gains (controller.kind: geometric,
    control/geometric_controller.py: Lee, Leok and McClamroch 2010), per
    unit mass and inertia. The defaults were chosen on the development
    throws (monte_carlo.py --seed 1, 40 cases): the snap primitive and a
    0.2 s terminal window; the position gains matter little there
    (README, Controllers compared)."""
    # 1/s^2, k_x / m: the position loop's stiffness
    position_gain: float = _checked(16.0, _POSITIVE)
    # 1/s, k_v / m
    velocity_gain: float = _checked(8.0, _POSITIVE)
    # 1/s^2, k_R / J. Unset: controller.attitude_kd * attitude_kp, the
    # paper's stabiliser's about small angles, which the Smith predictor
    # models
    attitude_gain: typing.Optional[float] = _checked(
        None, _optional(_POSITIVE))
    # 1/s, k_Omega / J. Unset: controller.attitude_kd
    rate_gain: typing.Optional[float] = _checked(None, _optional(_POSITIVE))
    # s before the bat from which the position loop corrects only along
    # the racket normal (0: never), so the racket's attitude at the bat
    # is the reference's
    terminal_window: float = _checked(0.2, _NON_NEGATIVE)
    # The motion primitive's cost (planning/motion_primitives.py):
    # "jerk" (Mueller et al. 2015) or "snap" (the racket stops turning at
    # the bat)
    primitive: str = _checked("snap", _one_of("jerk", "snap"))


PRESETS = {
    # Section 5.2 as printed: Eq. 33, Eq. 34, Eq. 29's P_N = Q, Eq. 25's
    # hover model, Eq. 21 with the attitude set-point alone. The yaw hold
    # is not in the paper; it uses the attitude gains.
    "paper": dict(attitude_kp=10.0, attitude_kd=12.0, attitude_ki=0.0,
                  yaw_kp=10.0,
                  yaw_kd=12.0, q_diagonal=[50.0, 1.0, 50.0, 1.0, 10.0, 1.0],
                  r_diagonal=[1.0, 1.0, 1.0], terminal_weight=1.0,
                  lqr_model="hover", feedforward="lead",
                  feedforward_lead=0.0),
    # Faster attitude loop (paper-notes item 6), a lighter thrust weight
    # (item 7), heavier attitude weights (the attitude at the bat decides
    # the aim: fewer attitude corrections), Q and P_N = Q as in the paper;
    # the LQR linearised along the reference and the reference's attitude
    # rates and accelerations fed forward (the ablation in the README).
    "default": dict(attitude_kp=20.0, attitude_kd=40.0, attitude_ki=2.0,
                    yaw_kp=5.0,
                    yaw_kd=10.0, q_diagonal=[50.0, 1.0, 50.0, 1.0, 10.0, 1.0],
                    r_diagonal=[0.01, 30.0, 30.0], terminal_weight=1.0,
                    lqr_model="reference", feedforward="flatness"),
}


def thrust_band(params: ControllerParams,
                quadrotor: QuadrotorParams) -> tuple[float, float]:
    """(lowest, highest) collective thrust (N) that leaves every rotor
    thrust_margin of its range for the torques."""
    top = 4 * quadrotor.max_rotor_thrust
    return params.thrust_margin * top, (1 - params.thrust_margin) * top


def _settled(controller: ControllerParams,
             quadrotor: QuadrotorParams) -> ControllerParams:
    """A copy of `controller` with every unset value derived: from its
    preset, the lead from the attitude gain and the tilt limit from the
    thrust band. The values an earlier settling derived
    (controller.derived) and that the copy still holds are derived again:
    the preset, the gain or the quadrotor may have changed since."""
    values = {f.name: getattr(controller, f.name)
              for f in dataclasses.fields(controller)}
    for name, value in (controller.derived or {}).items():
        if values[name] == value:
            values[name] = None
    derived = {name: value for name, value in PRESETS[values["preset"]].items()
               if values[name] is None}
    values.update(copy.deepcopy(derived))  # a scenario's lists are its own
    if values["feedforward_lead"] is None:
        values["feedforward_lead"] = derived["feedforward_lead"] = (
            1.0 / values["attitude_kp"] if values["feedforward"] == "lead"
            else 0.0)
    if values["max_tilt"] is None:
        values["max_tilt"] = derived["max_tilt"] = math.acos(min(
            1.0, quadrotor.mass * GRAVITY
            / thrust_band(controller, quadrotor)[1]))
    return ControllerParams(**values, derived=derived)


def _check_thrust(q: QuadrotorParams, controller: ControllerParams,
                  model_mass: float) -> None:
    """Four rotors lift the quadrotor (the world's and the model's), and
    the LQR's thrust band (controller.thrust_margin) contains the hover
    thrust the model believes."""
    weight = q.mass * GRAVITY
    if 4 * q.max_rotor_thrust <= weight:
        raise ScenarioError(
            f"quadrotor.max_rotor_thrust: four rotors must lift the "
            f"quadrotor (m g = {weight:.2f} N), got {q.max_rotor_thrust!r}")
    if 4 * q.max_rotor_thrust <= model_mass * GRAVITY:
        raise ScenarioError(
            f"model.quadrotor.mass: four rotors of quadrotor."
            f"max_rotor_thrust ({q.max_rotor_thrust!r} N) must lift it, "
            f"got {model_mass!r}")
    weight = model_mass * GRAVITY
    margin = controller.thrust_margin
    limit = weight / (4 * q.max_rotor_thrust)
    if margin >= min(limit, 1 - limit):
        raise ScenarioError(
            f"controller.thrust_margin: the band [m, 1 - m] 4 "
            f"quadrotor.max_rotor_thrust must contain m g = {weight:.2f} N "
            f"(m below {min(limit, 1 - limit):.3f}), got {margin!r}")


def _fixed_step_rk3() -> SimulatorConfig:
    """RK3 at fixed 2 ms steps, the stabiliser's period: its updates hold
    the rotor commands constant over each step. The impact is isolated by
    its witness function to 0.01 accuracy max_step_size (2 ns)."""
    return SimulatorConfig(
        integration_scheme="runge_kutta3", max_step_size=0.002,
        accuracy=1e-4, use_error_control=False, target_realtime_rate=0.0,
        publish_every_time_step=False)


def _simulator_config(fields: dict) -> SimulatorConfig:
    return SimulatorConfig(**fields)


# A scenario pickles (to a campaign's workers, say); pydrake's
# SimulatorConfig does not, so it is pickled as its fields.
copyreg.pickle(SimulatorConfig, lambda config: (
    _simulator_config, (_plain(config),)))

# The range rules of Drake's SimulatorConfig fields (name -> rule).
_SIMULATOR_RULES = {
    "integration_scheme": (
        lambda v: v in GetIntegrationSchemes(),
        f"must be one of {', '.join(GetIntegrationSchemes())}"),
    "max_step_size": _POSITIVE,
    "accuracy": (lambda v: 0 < v < 1, "must be in (0, 1)"),
    "start_time": (lambda v: v == 0,
                   "must be 0 (a run starts with the hover before the throw)"),
    "target_realtime_rate": _NON_NEGATIVE,
}


@dataclass(eq=False)
class SimulationParams:
    """Integrator and logging."""
    # Drake's SimulatorConfig of the run.
    simulator: SimulatorConfig = field(
        default_factory=_fixed_step_rk3,
        metadata={"struct_rules": _SIMULATOR_RULES})
    log_rate: float = _checked(100.0, _RATE)  # Hz, sampling of log.npz
    # Hz, sampling of the tracker's `prediction` (each sample propagates
    # the ball to the batting plane, so it is logged sparsely).
    prediction_log_rate: float = _checked(10.0, _RATE)

    def __eq__(self, other):
        # Field by field: a SimulatorConfig compares by identity.
        return (type(other) is SimulationParams
                and scenario_to_dict(self) == scenario_to_dict(other))


@dataclass
class Scenario:
    """One batting experiment, settled when built: its controller holds
    every preset-derived value (for its quadrotor)."""
    # every noise source derives from it
    seed: int = _checked(0, (lambda v: 0 <= v < 2**32, "must be in [0, 2^32)"))
    # s of simulated time from the release (ball.release_time; juggling:
    # the longest run); in (0, MAX_DURATION], or (0, MAX_JUGGLING_DURATION]
    # for juggling. 4 s: a bat up to 1.6 s after the throw (the envelope)
    # and the 2 s in which the return must bring the quadrotor home
    # (metrics.RETURN_LIMIT).
    duration: float = 4.0
    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    ball: BallParams = field(default_factory=BallParams)
    racket: RacketParams = field(default_factory=RacketParams)
    batting: BattingParams = field(default_factory=BattingParams)
    juggling: JugglingParams = field(default_factory=JugglingParams)
    link: LinkParams = field(default_factory=LinkParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    smith: SmithParams = field(default_factory=SmithParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    geometric: GeometricParams = field(default_factory=GeometricParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)
    model: ModelParams = field(default_factory=ModelParams)
    uncertainty: UncertaintyParams = field(default_factory=UncertaintyParams)

    def __post_init__(self):
        self.controller = _settled(self.controller,
                                   believed(self).quadrotor)


def believed(scenario: Scenario) -> Scenario:
    """`scenario` as the ground station and the on-board controller
    believe it: the quadrotor, ball and racket with the model's values
    (model.*) in place of the world's."""
    model = scenario.model

    def replaced(section, values):
        values = {name: copy.deepcopy(value)
                  for name, value in dataclasses.asdict(values).items()
                  if value is not None}
        return dataclasses.replace(section, **values) if values else section

    copied = copy.copy(scenario)
    copied.quadrotor = replaced(scenario.quadrotor, model.quadrotor)
    copied.ball = replaced(scenario.ball, model.ball)
    racket = replaced(scenario.racket, model.racket)
    # An unset rim COR is the world's, at most the model's centre's.
    copied.racket = (racket if racket.rim_restitution <= racket.restitution
                     else dataclasses.replace(
                         racket, rim_restitution=racket.restitution))
    return copied


def model_values(scenario: Scenario) -> dict:
    """What the ground station and the on-board controller believe of the
    world, key by key of the model section (for metrics.json's `model`,
    beside the drawn `world`): section -> name -> value."""
    beliefs = believed(scenario)
    return {section.name: {
        name: copy.deepcopy(getattr(getattr(beliefs, section.name), name))
        for name in (f.name for f in dataclasses.fields(section.type))}
        for section in dataclasses.fields(ModelParams)}


def with_model_pinned(scenario: Scenario) -> Scenario:
    """`scenario` with every model.* value set to what it believes now,
    so that a study which then moves a world value (quadrotor.mass, ...)
    flies a model that does not follow it (a new Scenario, settled)."""
    values = model_values(scenario)
    model = ModelParams(**{
        section.name: section.type(**values[section.name])
        for section in dataclasses.fields(ModelParams)})
    return dataclasses.replace(scenario, model=model)


def _check_delays(scenario: Scenario) -> None:
    """Delays shorter than the run and whole numbers of their sample
    periods (the delay lines hold whole samples)."""
    for path, period_path in (
            ("link.delay", "controller.stabilizer_rate"),
            ("mocap.latency", "mocap.rate"),
            ("smith.delay", "controller.stabilizer_rate")):
        delay = _lookup(scenario, path)
        if delay is None:
            continue
        if delay >= scenario.duration:
            raise ScenarioError(f"{path}: must be shorter than duration "
                                f"({scenario.duration} s), got {delay!r}")
        rate = _lookup(scenario, period_path)
        samples = delay * rate
        if abs(samples - round(samples)) > 1e-6:
            raise ScenarioError(
                f"{path}: must be a whole number of 1/{period_path} = "
                f"{1 / rate:g} s samples, got {delay!r}")
    # Sampling alone delays by one sample (mocap: one frame; the radio
    # link: its own and the stabiliser's sample).
    rate = scenario.mocap.rate
    if scenario.mocap.latency * rate < 1 - 1e-6:
        raise ScenarioError(
            f"mocap.latency: must be at least one frame (1/mocap.rate = "
            f"{1 / rate:g} s), got {scenario.mocap.latency!r}")
    rate = scenario.controller.stabilizer_rate
    if 0 < scenario.link.delay * rate < 2 - 1e-6:
        raise ScenarioError(
            f"link.delay: must be 0 or at least two stabiliser samples "
            f"({2 / rate:g} s), got {scenario.link.delay!r}")


def _lookup(scenario: Scenario, path: str):
    value = scenario
    for part in path.split("."):
        value = getattr(value, part)
    return value


def _check_rules(value, path: str, rules) -> None:
    """Raises ScenarioError for the first rule `value` (at `path`) fails."""
    for ok, requirement in rules:
        if not ok(value):
            if callable(requirement):  # known only when checked
                requirement = requirement()
            raise ScenarioError(f"{path}: {requirement}, got {value!r}")


def _check_ranges(section, prefix: str = "") -> None:
    """Checks every field of the dataclass `section`, and of the sections
    within, against the rules in its metadata."""
    for f in dataclasses.fields(section):
        value, path = getattr(section, f.name), prefix + f.name
        _check_rules(value, path, f.metadata.get("rules", ()))
        for name, rule in f.metadata.get("struct_rules", {}).items():
            _check_rules(getattr(value, name), f"{path}.{name}", [rule])
        if dataclasses.is_dataclass(value):
            _check_ranges(value, path + ".")


def _check_center_of_mass(q: QuadrotorParams) -> None:
    """Eq. 2 has no centre-of-mass offset."""
    if q.dynamics == "paper" and any(q.center_of_mass_offset):
        raise ScenarioError(
            "quadrotor.center_of_mass_offset: needs quadrotor.dynamics: "
            f"rigid_body (Eq. 2 has none), got {q.center_of_mass_offset!r}")


def _check_duration(scenario: Scenario) -> None:
    """A batting run lasts at most MAX_DURATION, a juggling one at most
    MAX_JUGGLING_DURATION."""
    juggling = scenario.juggling
    longest = MAX_JUGGLING_DURATION if juggling.enabled else MAX_DURATION
    if (juggling.enabled and (juggling.bats + 1) * juggling.max_bat_interval
            > MAX_JUGGLING_DURATION):
        most = int(MAX_JUGGLING_DURATION / juggling.max_bat_interval) - 1
        raise ScenarioError(
            f"juggling.bats: must be at most {most} (up to "
            f"juggling.max_bat_interval each, and the throw, in "
            f"{MAX_JUGGLING_DURATION:g} s), got {juggling.bats!r}")
    if not 0 < scenario.duration <= longest:
        raise ScenarioError(f"duration: must be in (0, {longest:g}] s, got "
                            f"{scenario.duration!r}")
    if scenario.ball.release_time > MAX_DURATION:
        raise ScenarioError(f"ball.release_time: must be at most "
                            f"{MAX_DURATION:g} s, got "
                            f"{scenario.ball.release_time!r}")


def validate(scenario: Scenario) -> Scenario:
    """Checks value ranges; raises ScenarioError naming key and value."""
    _check_ranges(scenario)
    _check_duration(scenario)
    _check_motor_lag(scenario.quadrotor)
    _check_center_of_mass(scenario.quadrotor)
    _check_thrust(scenario.quadrotor, scenario.controller,
                  believed(scenario).quadrotor.mass)
    _check_loads(scenario.quadrotor)
    _check_delays(scenario)
    _check_rim(scenario.racket)
    _check_model_rim(scenario)
    if scenario.controller.kind == "geometric" and scenario.juggling.enabled:
        raise ScenarioError("controller.kind: 'geometric' bats single "
                            "throws; it does not juggle (juggling.enabled)")
    return scenario


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads exponent floats without a dot or an
    exponent sign (1e-6, 1.5e3) as numbers, as YAML 1.2 and Drake's
    yaml_load_typed do; PyYAML's YAML 1.1 rules read them as strings.
    A key given twice in one mapping is a ScenarioError naming its path
    and both lines (PyYAML, and Drake, would keep the last)."""

    def __init__(self, stream):
        super().__init__(stream)
        self._paths = {}  # node -> key path of the mapping ("ball.")

    def _name(self, node, path: str) -> None:
        """Records the key path of the mappings in `node`, at `path`."""
        if isinstance(node, yaml.MappingNode):
            self._paths[node] = path + "."
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                self._name(item, f"{path}[{i}]")

    def construct_mapping(self, node, deep=False):
        # A parent mapping is constructed before its children, so each
        # names its own before they are.
        path = self._paths.get(node, "")
        lines = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # `<<`: its keys may be overridden
            key = self.construct_object(key_node)
            if not isinstance(key, typing.Hashable):
                break  # SafeLoader's error: invalid YAML
            line = key_node.start_mark.line + 1
            if key in lines:
                raise ScenarioError(f"{path}{key}: duplicate key (lines "
                                    f"{lines[key]} and {line})")
            lines[key] = line
            self._name(value_node, f"{path}{key}")
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def _is_struct(tp) -> bool:
    """A dataclass or a pydrake struct (SimulatorConfig)."""
    return dataclasses.is_dataclass(tp) or hasattr(tp, "__fields__")


def _field_types(cls) -> dict:
    """Field name -> type of a dataclass or a pydrake struct."""
    if dataclasses.is_dataclass(cls):
        hints = typing.get_type_hints(cls)
        return {f.name: hints[f.name] for f in dataclasses.fields(cls)}
    return {f.name: f.type for f in cls.__fields__}


def _check_raw(raw, cls, prefix: str) -> None:
    """Checks the raw YAML mapping against struct `cls`: unknown keys and
    wrong types, with the key path in the message."""
    if not isinstance(raw, dict):
        where = prefix.rstrip(".") or "scenario"
        raise ScenarioError(f"{where}: expected a mapping, got {raw!r}")
    hints = _field_types(cls)
    for key, value in raw.items():
        path = f"{prefix}{key}"
        if key not in hints:
            raise ScenarioError(
                f"{path}: unknown key (known keys: {', '.join(hints)})")
        _check_type(value, hints[key], path)


def _check_type(value, tp, path: str) -> None:
    origin = typing.get_origin(tp)
    if origin is typing.Union:  # Optional[X]
        if value is None:
            return
        (tp,) = [a for a in typing.get_args(tp) if a is not type(None)]
        origin = typing.get_origin(tp)
    if _is_struct(tp):
        _check_raw(value, tp, path + ".")
    elif origin is list:
        (item,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ScenarioError(f"{path}: expected a list, got {value!r}")
        for i, v in enumerate(value):
            _check_type(v, item, f"{path}[{i}]")
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{path}: expected a number, got {value!r}")
        try:
            finite = math.isfinite(value)
        except OverflowError:  # an integer beyond the float range
            finite = False
        if not finite:
            raise ScenarioError(f"{path}: must be finite, got {value!r}")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{path}: expected an integer, got {value!r}")
    elif tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(
                f"{path}: expected true or false, got {value!r}")
    elif tp is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{path}: expected a string, got {value!r}")
    else:
        raise AssertionError(f"unhandled scenario type {_type_name(tp)}")


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Loads and validates a scenario YAML file (default: the paper's);
    the Scenario is settled."""
    path = Path(path) if path is not None else DEFAULT_SCENARIO_PATH
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read scenario file "
                            f"({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: invalid YAML (not UTF-8 text at byte "
                            f"{e.start})") from None
    return scenario_from_yaml(text, source=str(path))


def load_task_scenario(path: str | Path, *, juggling: bool,
                       instead: str) -> Scenario:
    """load_scenario for a script of one task: a batting scenario
    (`juggling` false) or a juggling one. One of the other task is a
    ScenarioError naming juggling.enabled and `instead`, what to do with
    it."""
    scenario = load_scenario(path)
    enabled = scenario.juggling.enabled
    if enabled != juggling:
        raise ScenarioError(
            f"{path}: juggling.enabled is {str(enabled).lower()} (a "
            f"{'juggling' if enabled else 'batting'} scenario: {instead})")
    return scenario


def scenario_from_yaml(text: str, *, source: str = "<string>") -> Scenario:
    """Parses and validates scenario YAML text; the Scenario is settled."""
    try:
        raw = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ScenarioError(f"{source}: invalid YAML{where}") from None
    _check_raw({} if raw is None else raw, Scenario, "")
    # Drake merges the file into a copy of `defaults`, whose controller
    # holds no derived value: the file's values are its only settings.
    defaults = Scenario()
    defaults.controller = ControllerParams()
    try:
        # An empty or comment-only file means all defaults; Drake's loader
        # wants a mapping there.
        loaded = yaml_load_typed(schema=Scenario, defaults=defaults,
                                 data=text if raw is not None else "{}")
    except Exception as e:  # noqa: BLE001 -- the pre-check should catch all
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ScenarioError(f"{source}: {first}") from None
    # The settings checked, a new Scenario settles them.
    return dataclasses.replace(validate(loaded))


def with_perfect_sensing(scenario: Scenario) -> Scenario:
    """A copy of `scenario` with the true state fed back: no motion
    capture, no radio delay; the Smith predictor, at the stabiliser's own
    sampling, kept for its disturbance estimate (as perfect_sensing.yaml)."""
    return dataclasses.replace(
        scenario,
        mocap=dataclasses.replace(scenario.mocap, enabled=False),
        link=dataclasses.replace(scenario.link, delay=0.0),
        controller=dataclasses.replace(scenario.controller,
                                       smith_predictor=True))


def _plain(value):
    """A pydrake struct as a dict of its fields; other values as they
    are."""
    if hasattr(type(value), "__fields__"):
        return {f.name: getattr(value, f.name)
                for f in type(value).__fields__}
    return value


def scenario_to_dict(scenario) -> dict:
    """The scenario (or one of its sections) as plain data (for
    metrics.json and YAML dumps)."""
    return dataclasses.asdict(
        scenario, dict_factory=lambda items: {k: _plain(v) for k, v in items})
