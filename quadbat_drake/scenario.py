"""Scenario configuration: one dataclass per component, loaded from YAML.

Defaults reproduce the experiment of Section 5.3 of the paper with
Hummingbird-class parameters. Every length is in m, time in s, mass in kg,
angle in rad; the inertial frame has z up.
"""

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


@dataclass
class QuadrotorParams:
    """Rigid body, rotors and motors. Hummingbird values from the RotorS
    `hummingbird.xacro` model (Furrer et al., "RotorS -- A Modular Gazebo
    MAV Simulator Framework", 2016)."""
    initial_position: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.4])  # m, hovering at t = 0
    home_position: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.4])  # m, return point
    mass: float = 0.68  # kg (RotorS)
    arm_length: float = 0.17  # m, rotor to centre of mass (RotorS)
    inertia: list[float] = field(
        default_factory=lambda: [0.007, 0.007, 0.012])  # kg m^2, Ixx Iyy Izz
    rotor_inertia: float = 3.0e-5  # kg m^2, J_R: 9 g blade, 0.2 m span
    thrust_coefficient: float = 8.54858e-06  # N/(rad/s)^2 (RotorS)
    yaw_moment_coefficient: float = 0.016  # m, rotor torque per thrust
    max_rotor_thrust: float = 6.0  # N, 838 rad/s max speed (RotorS)
    motor_time_constant_up: float = 0.0125  # s, 0 disables lag (RotorS)
    motor_time_constant_down: float = 0.025  # s, 0 disables lag (RotorS)
    gyroscopic: bool = True  # include the J_R Omega_R term of Eq. 2
    # "torque_priority": a saturating command keeps its roll and pitch
    # torques and gives up collective thrust, then yaw; "clip": each rotor
    # thrust clipped alone (Eq. 1 inverted).
    mixer: str = "torque_priority"


@dataclass
class BallParams:
    """The 20 mm bouncing ball of Section 5.1 and its drag (Eq. 31)."""
    initial_position: list[float] = field(
        default_factory=lambda: [-1.5, -1.5, 1.0])  # m, at the throw
    # m/s at the throw; see scenarios/paper_experiment.yaml for its origin.
    initial_velocity: list[float] = field(
        default_factory=lambda: [1.5038, 1.7869, 5.5368])
    radius: float = 0.010  # m
    mass: float = 0.0046  # kg, solid rubber sphere, 1.1 g/cm^3
    drag_coefficient: float = 0.47  # smooth sphere, subcritical Reynolds
    air_density: float = 1.225  # kg/m^3, sea level
    # "norm": a = -k |v| v (drag antiparallel to v); "elementwise": Eq. 31
    # as printed, a_i = -k |v_i| v_i.
    drag_law: str = "norm"


@dataclass
class RacketParams:
    """Racket disc on top of the quadrotor (Section 5.1, Fig. 6)."""
    radius: float = 0.065  # m
    restitution: float = 0.7  # COR at the racket's centre
    rim_restitution: float = 0.5  # COR at the rim, read off Fig. 6
    offset: float = 0.05  # m, racket face centre above the CoM on body z


@dataclass
class BattingParams:
    """The batting task."""
    height: float = 0.6  # m, z of the batting plane
    target: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.6])  # m, batted ball's goal
    # s, batting point to target, for controller.planner: fixed.
    flight_time: float = 0.8
    # s, the flight times controller.planner: optimal chooses among.
    flight_time_range: list[float] = field(
        default_factory=lambda: [0.5, 1.1])
    # m above the batting plane; when set, it replaces the flight time.
    apex_height: typing.Optional[float] = None


@dataclass
class LinkParams:
    """Radio link ground station -> quadrotor (XBee, Section 5.1)."""
    rate: float = 50.0  # Hz
    # s, command transport delay: 0 (then the stabiliser's 2 ms sampling)
    # or whole stabiliser samples from two up.
    delay: float = 0.03


@dataclass
class MocapFaults:
    """Injected sensor faults, for stress tests (all off by default)."""
    nan_probability: float = 0.0  # per frame: NaN in the pose and the ball
    inf_probability: float = 0.0  # per frame: +inf likewise
    outlier_probability: float = 0.0  # per frame: the ball point jumps
    outlier_distance: float = 0.3  # m, size of such a jump
    blackout_start: float = 0.0  # s, start of a burst of empty frames
    blackout_duration: float = 0.0  # s, 0: no burst


@dataclass
class MocapParams:
    """Vicon motion capture (Section 5.1). Vicon's static error is
    sub-millimetre and its dynamic error under 2 mm (paper-notes)."""
    enabled: bool = True  # false: the true state is fed back
    rate: float = 200.0  # Hz
    position_noise: float = 0.0005  # m, standard deviation
    attitude_noise: float = 0.002  # rad, standard deviation
    latency: float = 0.005  # s, whole frames, at least one
    dropout_probability: float = 0.02  # per frame, quadrotor and ball each
    static_markers: int = 3  # stray points that never move
    reflections_per_frame: float = 0.3  # mean count of transient points
    stray_spread: float = 1.5  # m, strays lie within +-spread in x, y
    faults: MocapFaults = field(default_factory=MocapFaults)


@dataclass
class EstimatorParams:
    """Ground-station Kalman filters (quadrotor state, ball tracker)."""
    # Spectral densities of the jerk noise of the quadrotor's filters:
    # (m/s^3)^2 s and (rad/s^3)^2 s.
    position_process_noise: float = 100.0
    attitude_process_noise: float = 100000.0
    # s, correlation time of the quadrotor's acceleration (Singer model):
    # through a gap in the frames the estimate stops trusting it.
    acceleration_time_constant: float = 0.2
    ball_process_noise: float = 1e-4  # (m/s^2)^2 s, unmodelled ball forces
    gate_sigmas: float = 5.0  # innovations beyond this are outliers
    min_ball_speed: float = 0.5  # m/s, slower points are not free-flying
    max_ball_speed: float = 15.0  # m/s
    max_missed_frames: int = 5  # Algorithm 1, line 14
    confirm_samples: int = 10  # samples before a trajectory is predicted


@dataclass
class SmithParams:
    """The Smith predictor's nominal model (Section 4.3, Fig. 3); unset
    values are the plant's."""
    delay: typing.Optional[float] = None  # s, estimated delay
    mass: typing.Optional[float] = None  # kg, nominal mass
    filter_time_constant: float = 0.04  # s, low-pass F on the mismatch


@dataclass
class ControllerParams:
    """Stabiliser, LQR and reference; unset gains come from `preset`."""
    smith_predictor: bool = True
    preset: str = "default"  # "default" (stable) or "paper" (Section 5.2)
    stabilizer_rate: float = 500.0  # Hz, on-board attitude loop
    attitude_kp: typing.Optional[float] = None  # 1/s, Eq. 21 outer gain
    attitude_kd: typing.Optional[float] = None  # 1/s, Eq. 21 inner gain
    yaw_kp: typing.Optional[float] = None  # 1/s
    yaw_kd: typing.Optional[float] = None  # 1/s
    # Diagonals of Q over [x, x_dot, y, y_dot, z, z_dot] and of R over
    # v_hat = [U1 - m g (N), phi (rad), theta (rad)].
    q_diagonal: typing.Optional[list[float]] = None
    r_diagonal: typing.Optional[list[float]] = None
    terminal_weight: typing.Optional[float] = None  # Qf = this * Q
    # lqr_model reference: Qf's weight on the racket's velocity across its
    # normal at the bat, relative to the weight along it (the frictionless
    # impact does not see it).
    tangential_velocity_weight: float = 0.01
    # The LQR's model of the translational subspace: "hover" (Eq. 25) or
    # "reference" (Eq. 2 linearised along the reference at every step).
    lqr_model: typing.Optional[str] = None
    # What the stabiliser gets besides the attitude set-point: "flatness"
    # (the reference's Euler-angle rates and accelerations) or "lead" (the
    # set-point and thrust taken feedforward_lead s ahead, nothing more).
    feedforward: typing.Optional[str] = None
    # s, for feedforward: lead. Unset: 1/attitude_kp, the low-frequency
    # lag of the cascaded PD of Eq. 21 (phi/phi_d ~ 1/(1 + s/kp)).
    feedforward_lead: typing.Optional[float] = None
    lqr_solver: str = "riccati"  # "riccati" or "drake"
    reference: str = "consistent"  # "consistent" or "paper" (Eq. 19)
    # "optimal": the batted flight time, the segment-two length and the
    # start of segment one are chosen per throw for the least peak effort;
    # "fixed": batting.flight_time and segment_two_duration (shortened
    # when time is short), segment one starting at once.
    planner: str = "optimal"
    segment_two_duration: float = 0.35  # s, T - t1, for planner: fixed
    segment_two_range: list[float] = field(
        default_factory=lambda: [0.1, 0.5])  # s, for planner: optimal
    return_duration: float = 1.2  # s, batting point to home
    # Fraction of max_rotor_thrust kept free at each end of every rotor's
    # range for the attitude torques: the reference must fit inside, and
    # the LQR's thrust command is limited to the band it leaves.
    thrust_margin: float = 0.05
    # rad, the largest roll or pitch of the reference and of the LQR's
    # command. Unset: the tilt at which the thrust band's top just holds
    # the altitude, acos(m g / (4 (1 - thrust_margin) max_rotor_thrust)).
    max_tilt: typing.Optional[float] = None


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


@dataclass(eq=False)
class SimulationParams:
    """Integrator and logging."""
    # Drake's SimulatorConfig of the run.
    simulator: SimulatorConfig = field(default_factory=_fixed_step_rk3)
    log_rate: float = 100.0  # Hz, sampling of log.npz
    # Hz, sampling of the tracker's `prediction` (each sample propagates
    # the ball to the batting plane, so it is logged sparsely).
    prediction_log_rate: float = 10.0

    def __eq__(self, other):
        # Field by field: a SimulatorConfig compares by identity.
        return (type(other) is SimulationParams
                and scenario_to_dict(self) == scenario_to_dict(other))


@dataclass
class Scenario:
    """One batting experiment."""
    seed: int = 0  # every noise source derives from it
    duration: float = 3.5  # s of simulated time from the throw
    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    ball: BallParams = field(default_factory=BallParams)
    racket: RacketParams = field(default_factory=RacketParams)
    batting: BattingParams = field(default_factory=BattingParams)
    link: LinkParams = field(default_factory=LinkParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    smith: SmithParams = field(default_factory=SmithParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)


# Range rules: key path -> (predicate, what the value must be).
_POSITIVE = (lambda v: v > 0, "must be positive")
_NON_NEGATIVE = (lambda v: v >= 0, "must be non-negative")
MAX_DURATION = 600.0  # s, a batting run lasts seconds
MAX_RATE = 10000.0  # Hz, for any sampled component
MAX_MOCAP_RATE = 1000.0  # Hz (its noise is drawn up front for the run)
_RATE = (lambda v: 1 <= v <= MAX_RATE, f"must be in [1, {MAX_RATE:g}] Hz")
_RULES = {
    "duration": (lambda v: 0 < v <= MAX_DURATION,
                 f"must be in (0, {MAX_DURATION:g}] s"),
    "quadrotor.mass": _POSITIVE,
    "quadrotor.arm_length": _POSITIVE,
    "quadrotor.inertia": (lambda v: min(v) > 0, "must be positive"),
    "quadrotor.rotor_inertia": _NON_NEGATIVE,
    "quadrotor.thrust_coefficient": _POSITIVE,
    "quadrotor.yaw_moment_coefficient": _POSITIVE,
    "quadrotor.max_rotor_thrust": _POSITIVE,
    "quadrotor.motor_time_constant_up": _NON_NEGATIVE,
    "quadrotor.motor_time_constant_down": _NON_NEGATIVE,
    "ball.radius": _POSITIVE,
    "ball.mass": _POSITIVE,
    "ball.drag_coefficient": _NON_NEGATIVE,
    "ball.air_density": _NON_NEGATIVE,
    "ball.drag_law": (lambda v: v in ("norm", "elementwise"),
                      "must be 'norm' or 'elementwise'"),
    "quadrotor.mixer": (lambda v: v in ("torque_priority", "clip"),
                        "must be 'torque_priority' or 'clip'"),
    "racket.radius": _POSITIVE,
    "racket.restitution": (lambda v: 0 < v <= 1, "must be in (0, 1]"),
    "racket.rim_restitution": (lambda v: 0 < v <= 1, "must be in (0, 1]"),
    "racket.offset": _NON_NEGATIVE,
    "batting.flight_time": _POSITIVE,
    "batting.flight_time_range": (
        lambda v: len(v) == 2 and 0 < v[0] <= v[1] <= 10,
        "must be [shortest, longest] with 0 < shortest <= longest <= 10 s"),
    "batting.apex_height": (lambda v: v is None or v > 0,
                            "must be positive"),
    "link.rate": _RATE,
    "link.delay": _NON_NEGATIVE,
    "mocap.rate": (lambda v: 1 <= v <= MAX_MOCAP_RATE,
                   f"must be in [1, {MAX_MOCAP_RATE:g}] Hz"),
    "mocap.position_noise": _NON_NEGATIVE,
    "mocap.attitude_noise": _NON_NEGATIVE,
    "mocap.latency": _NON_NEGATIVE,
    "mocap.dropout_probability": (lambda v: 0 <= v < 1, "must be in [0, 1)"),
    "mocap.static_markers": (lambda v: 0 <= v <= 1000,
                             "must be in [0, 1000]"),
    "mocap.reflections_per_frame": (lambda v: 0 <= v <= 100,
                                    "must be in [0, 100]"),
    "mocap.stray_spread": _NON_NEGATIVE,
    "mocap.faults.nan_probability": (lambda v: 0 <= v <= 1,
                                     "must be in [0, 1]"),
    "mocap.faults.inf_probability": (lambda v: 0 <= v <= 1,
                                     "must be in [0, 1]"),
    "mocap.faults.outlier_probability": (lambda v: 0 <= v <= 1,
                                         "must be in [0, 1]"),
    "mocap.faults.outlier_distance": _NON_NEGATIVE,
    "mocap.faults.blackout_start": _NON_NEGATIVE,
    "mocap.faults.blackout_duration": _NON_NEGATIVE,
    "estimator.position_process_noise": _POSITIVE,
    "estimator.attitude_process_noise": _POSITIVE,
    "estimator.ball_process_noise": _POSITIVE,
    "estimator.acceleration_time_constant": _POSITIVE,
    "estimator.gate_sigmas": _POSITIVE,
    "estimator.min_ball_speed": _NON_NEGATIVE,
    "estimator.max_ball_speed": _POSITIVE,
    "estimator.max_missed_frames": _NON_NEGATIVE,
    "estimator.confirm_samples": (lambda v: v >= 2, "must be at least 2"),
    "smith.delay": (lambda v: v is None or v >= 0, "must be non-negative"),
    "smith.mass": (lambda v: v is None or v > 0, "must be positive"),
    "smith.filter_time_constant": _NON_NEGATIVE,
    "controller.preset": (lambda v: v in ("default", "paper"),
                          "must be 'default' or 'paper'"),
    "controller.stabilizer_rate": _RATE,
    "controller.attitude_kp": (lambda v: v is None or v > 0,
                               "must be positive"),
    "controller.attitude_kd": (lambda v: v is None or v > 0,
                               "must be positive"),
    "controller.yaw_kp": (lambda v: v is None or v > 0, "must be positive"),
    "controller.yaw_kd": (lambda v: v is None or v > 0, "must be positive"),
    "controller.q_diagonal": (
        lambda v: v is None or (len(v) == 6 and min(v) >= 0),
        "must be 6 non-negative numbers"),
    "controller.r_diagonal": (
        lambda v: v is None or (len(v) == 3 and min(v) > 0),
        "must be 3 positive numbers"),
    "controller.terminal_weight": (lambda v: v is None or v >= 0,
                                   "must be non-negative"),
    "controller.tangential_velocity_weight": (lambda v: 0 <= v <= 1,
                                              "must be in [0, 1]"),
    "controller.lqr_model": (lambda v: v in (None, "hover", "reference"),
                             "must be 'hover' or 'reference'"),
    "controller.feedforward": (lambda v: v in (None, "flatness", "lead"),
                               "must be 'flatness' or 'lead'"),
    "controller.planner": (lambda v: v in ("optimal", "fixed"),
                           "must be 'optimal' or 'fixed'"),
    "controller.segment_two_range": (
        lambda v: len(v) == 2 and 0 < v[0] <= v[1] <= 5,
        "must be [shortest, longest] with 0 < shortest <= longest <= 5 s"),
    "controller.thrust_margin": (lambda v: 0 <= v < 0.5,
                                 "must be in [0, 0.5)"),
    "controller.feedforward_lead": (lambda v: v is None or v >= 0,
                                    "must be non-negative"),
    "controller.lqr_solver": (lambda v: v in ("riccati", "drake"),
                              "must be 'riccati' or 'drake'"),
    "controller.reference": (lambda v: v in ("consistent", "paper"),
                             "must be 'consistent' or 'paper'"),
    "controller.segment_two_duration": _POSITIVE,
    "controller.return_duration": _POSITIVE,
    "controller.max_tilt": (lambda v: v is None or 0 < v < math.pi / 2,
                            "must be in (0, pi/2)"),
    "simulation.simulator.integration_scheme": (
        lambda v: v in GetIntegrationSchemes(),
        f"must be one of {', '.join(GetIntegrationSchemes())}"),
    "simulation.simulator.max_step_size": _POSITIVE,
    "simulation.simulator.accuracy": (lambda v: 0 < v < 1,
                                      "must be in (0, 1)"),
    "simulation.simulator.start_time": (lambda v: v == 0,
                                        "must be 0 (a run starts at the "
                                        "throw)"),
    "simulation.simulator.target_realtime_rate": _NON_NEGATIVE,
    "simulation.log_rate": _RATE,
    "simulation.prediction_log_rate": _RATE,
}
_VECTOR3 = ("quadrotor.initial_position", "quadrotor.home_position",
            "quadrotor.inertia", "ball.initial_position",
            "ball.initial_velocity", "batting.target")


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads exponent floats without a dot or an
    exponent sign (1e-6, 1.5e3) as numbers, as YAML 1.2 and Drake's
    yaml_load_typed do; PyYAML's YAML 1.1 rules read them as strings."""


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
        return typing.get_type_hints(cls)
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


def _lookup(scenario: Scenario, path: str):
    value = scenario
    for part in path.split("."):
        value = getattr(value, part)
    return value


def validate(scenario: Scenario) -> Scenario:
    """Checks value ranges; raises ScenarioError naming key and value."""
    for path in _VECTOR3:
        value = _lookup(scenario, path)
        if len(value) != 3:
            raise ScenarioError(f"{path}: expected 3 numbers, got {value!r}")
    for path, (ok, requirement) in _RULES.items():
        value = _lookup(scenario, path)
        if not ok(value):
            raise ScenarioError(f"{path}: {requirement}, got {value!r}")
    if not 0 <= scenario.seed < 2**32:
        raise ScenarioError(f"seed: must be in [0, 2^32), got {scenario.seed}")
    q = scenario.quadrotor
    if (q.motor_time_constant_up == 0) != (q.motor_time_constant_down == 0):
        raise ScenarioError(
            "quadrotor.motor_time_constant_up/down: both zero (no lag) or "
            f"both positive, got {q.motor_time_constant_up!r} and "
            f"{q.motor_time_constant_down!r}")
    _check_thrust(scenario)
    _check_delays(scenario)
    if scenario.racket.rim_restitution > scenario.racket.restitution:
        raise ScenarioError(
            "racket.rim_restitution: must not exceed racket.restitution, "
            f"got {scenario.racket.rim_restitution!r}")
    return scenario


def _check_thrust(scenario: Scenario) -> None:
    """Four rotors lift the quadrotor, and the LQR's thrust band
    (controller.thrust_margin) contains the hover thrust."""
    q = scenario.quadrotor
    weight = q.mass * GRAVITY
    if 4 * q.max_rotor_thrust <= weight:
        raise ScenarioError(
            f"quadrotor.max_rotor_thrust: four rotors must lift the "
            f"quadrotor (m g = {weight:.2f} N), got {q.max_rotor_thrust!r}")
    margin = scenario.controller.thrust_margin
    limit = weight / (4 * q.max_rotor_thrust)
    if margin >= min(limit, 1 - limit):
        raise ScenarioError(
            f"controller.thrust_margin: the band [m, 1 - m] 4 "
            f"quadrotor.max_rotor_thrust must contain m g = {weight:.2f} N "
            f"(m below {min(limit, 1 - limit):.3f}), got {margin!r}")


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


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Loads and validates a scenario YAML file (default: the paper's)."""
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


def scenario_from_yaml(text: str, *, source: str = "<string>") -> Scenario:
    """Parses and validates scenario YAML text."""
    try:
        raw = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ScenarioError(f"{source}: invalid YAML{where}") from None
    _check_raw({} if raw is None else raw, Scenario, "")
    try:
        # An empty or comment-only file means all defaults; Drake's loader
        # wants a mapping there.
        scenario = yaml_load_typed(schema=Scenario,
                                   data=text if raw is not None else "{}")
    except Exception as e:  # noqa: BLE001 -- the pre-check should catch all
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ScenarioError(f"{source}: {first}") from None
    return validate(scenario)


def with_perfect_sensing(scenario: Scenario) -> Scenario:
    """A copy of `scenario` with the true state fed back: no motion
    capture, no radio delay, no Smith predictor (as perfect_sensing.yaml)."""
    return dataclasses.replace(
        scenario,
        mocap=dataclasses.replace(scenario.mocap, enabled=False),
        link=dataclasses.replace(scenario.link, delay=0.0),
        controller=dataclasses.replace(scenario.controller,
                                       smith_predictor=False))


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
