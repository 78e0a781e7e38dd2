"""The Scenario: one batting or juggling experiment, its task and
simulation sections beside the world's, the sensing and the controller's;
and the views of it (what the controller believes, as plain data)."""

import copy
import copyreg
import dataclasses
import typing
from dataclasses import dataclass, field

from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from quadbat_drake.scenario.control import (
    ControllerParams, PlannerParams, SmithParams)
from quadbat_drake.scenario.kinds import controller_type
from quadbat_drake.scenario.rules import (
    NON_NEGATIVE, POSITIVE, RATE, VECTOR3, checked, duration_range, optional)
from quadbat_drake.scenario.sensing import (
    EstimatorParams, LinkParams, MocapParams, RestitutionEstimatorParams)
from quadbat_drake.scenario.world import (
    BallParams, ModelParams, QuadrotorParams, RacketParams, UncertaintyParams)


@dataclass
class BattingParams:
    """The batting task."""
    height: float = 0.6  # m, z of the batting plane
    target: list[float] = checked(
        lambda: [0.0, 0.0, 0.6], VECTOR3)  # m, batted ball's goal
    # s, batting point to target, for planner.kind: fixed.
    flight_time: float = checked(0.8, POSITIVE)
    # s, the flight times planner.kind: optimal chooses among.
    flight_time_range: list[float] = checked(
        lambda: [0.5, 1.1], duration_range(10))
    # m above the batting plane; when set, it replaces the flight time.
    apex_height: typing.Optional[float] = checked(None,
                                                  optional(POSITIVE))
    # m, on every aiming-error component: a success's largest (the
    # paper's 0.15 m)
    aim_tolerance: float = checked(0.15, POSITIVE)


@dataclass
class JugglingParams:
    """Batting the same ball again and again (scripts/juggle.py): each bat
    sends it up to apex_height above the batting plane and back down
    through the plane at batting_point, until `bats` bats or a miss."""
    enabled: bool = False
    # m above the batting plane (batting.height), the apex of each bat
    apex_height: float = checked(1.0, POSITIVE)
    # m, x and y on the batting plane where each bat is to send the ball
    batting_point: list[float] = checked(
        lambda: [0.0, 0.0], (lambda v: len(v) == 2, "expected 2 numbers"))
    bats: int = checked(200, (lambda v: v >= 1, "must be at least 1"))
    # s, a run with no bat this long after the previous one (or the throw)
    # has missed
    max_bat_interval: float = checked(3.0, POSITIVE)
    # Learning from bat to bat (off: each bat knows only its own flight):
    # the COR measured on the bats so far, the drag coefficient carried
    # from one flight to the next, and the aim corrected by aim_gain times
    # each bat's observed apex and landing errors.
    learning: bool = True
    aim_gain: float = checked(
        0.3, (lambda v: 0 < v < 1, "must be in (0, 1)"))
    # m, the largest aim correction (horizontal, and of the apex)
    max_aim_correction: float = checked(0.3, POSITIVE)


@dataclass
class PassingParams:
    """Two quadrotors passing one ball (quadbat_drake/passing.py): vehicle
    a flies from the quadrotor section's positions, vehicle b from the
    same positions `separation` m further along +x, each with a world of
    its own drawn around the same model. Each bats the ball to the
    other's batting point, juggling-style (juggling.enabled: each
    vehicle's planner is the juggling one, its apex juggling.apex_height),
    until `passes` passes or a drop."""
    enabled: bool = False
    separation: float = checked(2.0, POSITIVE)  # m, b's home from a's
    # m, each vehicle's batting point beyond its home, away from the
    # other: the receiver moves away from the passer to meet the ball,
    # against the pull of its racket's tilt towards it
    batting_offset: float = checked(0.0, NON_NEGATIVE)
    # m, the least distance between the vehicles' centres of mass at any
    # time: a run that comes closer ends with a failure
    min_separation: float = checked(1.0, POSITIVE)
    # m, kept beyond min_separation between each vehicle's plans and the
    # other's (planning/clearance.py): room for both tracking errors
    tracking_margin: float = checked(0.1, NON_NEGATIVE)
    # The separation guard (planning/clearance.py, TrackedPlan): each
    # planner extrapolates both vehicles' measured tracking errors
    # guard_horizon s ahead along their plans, and where they would come
    # within min_separation + guard_margin (m), flies the return home
    # that keeps them farther apart
    guard: bool = True
    guard_horizon: float = checked(0.4, POSITIVE)  # s
    guard_margin: float = checked(0.0, NON_NEGATIVE)  # m
    passes: int = checked(50, (lambda v: v >= 1, "must be at least 1"))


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
    # s: below 10 us a run of minutes takes hours (each step calls the
    # Python systems)
    "max_step_size": (lambda v: v >= 1e-5, "must be at least 1e-05 s"),
    "accuracy": (lambda v: 0 < v < 1, "must be in (0, 1)"),
    "start_time": (lambda v: v == 0,
                   "must be 0 (a run starts with the hover before the throw)"),
    "target_realtime_rate": NON_NEGATIVE,
}


@dataclass(eq=False)
class SimulationParams:
    """Integrator and logging."""
    # Drake's SimulatorConfig of the run.
    simulator: SimulatorConfig = field(
        default_factory=_fixed_step_rk3,
        metadata={"struct_rules": _SIMULATOR_RULES})
    log_rate: float = checked(100.0, RATE)  # Hz, sampling of log.npz
    # Hz, sampling of the tracker's `prediction` (each sample propagates
    # the ball to the batting plane, so it is logged sparsely).
    prediction_log_rate: float = checked(10.0, RATE)
    # s of wall time a run may take before it is stopped with a failure
    # that says so. Unset: 60 s and 50 s per simulated second (a run at
    # the default settings flies faster than real time).
    max_wall_time: typing.Optional[float] = checked(None, optional(POSITIVE))

    def __eq__(self, other):
        # Field by field: a SimulatorConfig compares by identity.
        return (type(other) is SimulationParams
                and scenario_to_dict(self) == scenario_to_dict(other))


DEFAULT_KIND = "subspace_lqr"  # the controller.kind of a section without one


@dataclass
class Scenario:
    """One batting experiment, settled when built: its controller holds
    every preset-derived value (for its quadrotor)."""
    # every noise source derives from it
    seed: int = checked(0, (lambda v: 0 <= v < 2**32, "must be in [0, 2^32)"))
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
    passing: PassingParams = field(default_factory=PassingParams)
    link: LinkParams = field(default_factory=LinkParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    restitution_estimator: RestitutionEstimatorParams = field(
        default_factory=RestitutionEstimatorParams)
    smith: SmithParams = field(default_factory=SmithParams)
    # the control strategy: its kind's section (kinds.py)
    controller: ControllerParams = field(
        default_factory=lambda: controller_type(DEFAULT_KIND)())
    planner: PlannerParams = field(default_factory=PlannerParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)
    model: ModelParams = field(default_factory=ModelParams)
    uncertainty: UncertaintyParams = field(default_factory=UncertaintyParams)

    def __post_init__(self):
        self.controller = self.controller.settled(believed(self).quadrotor)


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


def with_sections(scenario: Scenario, **sections: dict) -> Scenario:
    """`scenario` with fields of its sections replaced, a new Scenario
    (settled): with_sections(s, planner=dict(kind="fixed"))."""
    return dataclasses.replace(scenario, **{
        name: dataclasses.replace(getattr(scenario, name), **fields)
        for name, fields in sections.items()})


def with_controller(scenario: Scenario, kind: str, **values) -> Scenario:
    """`scenario` flown by controller.kind `kind` (a new Scenario,
    settled): a section of that kind with `values`, and with the values of
    the fields every kind has (ControllerParams') that `scenario` sets
    rather than derives."""
    controller = scenario.controller
    derived = controller.derived or {}
    kept = {f.name: getattr(controller, f.name)
            for f in dataclasses.fields(ControllerParams)
            if f.name != "kind" and (f.name not in derived or getattr(
                controller, f.name) != derived[f.name])}
    return dataclasses.replace(
        scenario, controller=controller_type(kind)(**{**kept, **values}))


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
