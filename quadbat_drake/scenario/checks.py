"""validate: every field's range rule, and the checks across fields (the
rotors can lift and hold the quadrotor, delays are whole samples, the COR
falls to the rim, ...). Each raises a ScenarioError naming key and value."""

import dataclasses
import math

from quadbat_drake.scenario.control import ControllerParams
from quadbat_drake.scenario.kinds import kind_of
from quadbat_drake.scenario.rules import (
    MAX_DURATION, MAX_JUGGLING_DURATION, ScenarioError, shown)
from quadbat_drake.scenario.schema import Scenario, believed
from quadbat_drake.scenario.types import check_type, field_types
from quadbat_drake.scenario.world import (
    GRAVITY, QuadrotorParams, RacketParams, max_center_of_mass_offset,
    max_disturbance_force)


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
            f"there in hover), got {shown(q.center_of_mass_offset)}")
    most = max_disturbance_force(q)
    if math.hypot(*q.disturbance_force) > most * (1 + 1e-12):
        raise ScenarioError(
            f"quadrotor.disturbance_force: its magnitude must be at most "
            f"min(m g, 4 quadrotor.max_rotor_thrust - m g) = {most:.2f} N "
            f"(what the rotors can hover against in any direction), got "
            f"{shown(q.disturbance_force)}")


def _check_motor_lag(q: QuadrotorParams) -> None:
    """Both motor time constants zero (no lag) or both positive."""
    if (q.motor_time_constant_up == 0) != (q.motor_time_constant_down == 0):
        raise ScenarioError(
            "quadrotor.motor_time_constant_up/down: both zero (no lag) or "
            f"both positive, got {shown(q.motor_time_constant_up)} and "
            f"{shown(q.motor_time_constant_down)}")


def _check_rim(racket: RacketParams) -> None:
    """The COR falls from the centre to the rim."""
    if racket.rim_restitution > racket.restitution:
        raise ScenarioError(
            "racket.rim_restitution: must not exceed racket.restitution, "
            f"got {shown(racket.rim_restitution)}")


def _check_model_rim(scenario) -> None:
    """The model's COR falls from the centre to the rim too."""
    model = scenario.model.racket
    centre = (model.restitution if model.restitution is not None
              else scenario.racket.restitution)
    if model.rim_restitution is not None and model.rim_restitution > centre:
        raise ScenarioError(
            "model.racket.rim_restitution: must not exceed the model's "
            f"COR at the centre ({shown(centre)}), got "
            f"{shown(model.rim_restitution)}")


def _check_thrust(q: QuadrotorParams, controller: ControllerParams,
                  model_mass: float) -> None:
    """Four rotors lift the quadrotor (the world's and the model's), and
    the LQR's thrust band (controller.thrust_margin) contains the hover
    thrust the model believes."""
    weight = q.mass * GRAVITY
    if 4 * q.max_rotor_thrust <= weight:
        raise ScenarioError(
            f"quadrotor.max_rotor_thrust: four rotors must lift the "
            f"quadrotor (m g = {weight:.2f} N), got "
            f"{shown(q.max_rotor_thrust)}")
    if 4 * q.max_rotor_thrust <= model_mass * GRAVITY:
        raise ScenarioError(
            f"model.quadrotor.mass: four rotors of quadrotor."
            f"max_rotor_thrust ({shown(q.max_rotor_thrust)} N) must lift it, "
            f"got {shown(model_mass)}")
    weight = model_mass * GRAVITY
    margin = controller.thrust_margin
    limit = weight / (4 * q.max_rotor_thrust)
    if margin >= min(limit, 1 - limit):
        raise ScenarioError(
            f"controller.thrust_margin: the band [m, 1 - m] 4 "
            f"quadrotor.max_rotor_thrust must contain m g = {weight:.2f} N "
            f"(m below {min(limit, 1 - limit):.3f}), got {shown(margin)}")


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
                                f"({scenario.duration} s), got {shown(delay)}")
        rate = _lookup(scenario, period_path)
        samples = delay * rate
        if abs(samples - round(samples)) > 1e-6:
            raise ScenarioError(
                f"{path}: must be a whole number of 1/{period_path} = "
                f"{1 / rate:g} s samples, got {shown(delay)}")
    # Sampling alone delays by one sample (mocap: one frame; the radio
    # link: its own and the stabiliser's sample).
    rate = scenario.mocap.rate
    if scenario.mocap.latency * rate < 1 - 1e-6:
        raise ScenarioError(
            f"mocap.latency: must be at least one frame (1/mocap.rate = "
            f"{1 / rate:g} s), got {shown(scenario.mocap.latency)}")
    rate = scenario.controller.stabilizer_rate
    if 0 < scenario.link.delay * rate < 2 - 1e-6:
        raise ScenarioError(
            f"link.delay: must be 0 or at least two stabiliser samples "
            f"({2 / rate:g} s), got {shown(scenario.link.delay)}")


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
            raise ScenarioError(
                f"{path}: {requirement}, got {shown(value)}")


def check_ranges(section, prefix: str = "") -> None:
    """Checks every field of the dataclass `section`, and of the sections
    within, against its type (types.check_type: a scenario built in code
    as one read from YAML) and the rules in its metadata."""
    hints = field_types(type(section))
    for f in dataclasses.fields(section):
        value, path = getattr(section, f.name), prefix + f.name
        check_type(value, hints[f.name], path, _check_section)
        _check_rules(value, path, f.metadata.get("rules", ()))
        for name, rule in f.metadata.get("struct_rules", {}).items():
            _check_rules(getattr(value, name), f"{path}.{name}", [rule])


def _check_section(value, tp, path: str) -> None:
    """check_ranges of a section (check_type's struct); a pydrake struct
    (SimulatorConfig) holds its types itself."""
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, tp):
            raise ScenarioError(f"{path}: expected a {tp.__name__}, got "
                                f"{shown(value)}")
        check_ranges(value, path + ".")


def _check_center_of_mass(q: QuadrotorParams) -> None:
    """Eq. 2 has no centre-of-mass offset."""
    if q.dynamics == "paper" and any(q.center_of_mass_offset):
        raise ScenarioError(
            "quadrotor.center_of_mass_offset: needs quadrotor.dynamics: "
            f"rigid_body (Eq. 2 has none), got "
            f"{shown(q.center_of_mass_offset)}")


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
            f"{MAX_JUGGLING_DURATION:g} s), got {shown(juggling.bats)}")
    if not 0 < scenario.duration <= longest:
        raise ScenarioError(f"duration: must be in (0, {longest:g}] s, got "
                            f"{shown(scenario.duration)}")
    if scenario.ball.release_time > MAX_DURATION:
        raise ScenarioError(f"ball.release_time: must be at most "
                            f"{MAX_DURATION:g} s, got "
                            f"{shown(scenario.ball.release_time)}")


def _check_passing(scenario: Scenario) -> None:
    """Passing needs the juggling planner, and vehicles that start
    farther apart than they may ever come."""
    passing = scenario.passing
    if not passing.enabled:
        return
    if not scenario.juggling.enabled:
        raise ScenarioError("passing.enabled: needs juggling.enabled: true "
                            "(each vehicle bats with the juggling planner)")
    if passing.min_separation >= passing.separation:
        raise ScenarioError(
            f"passing.min_separation: must be below passing.separation "
            f"({shown(passing.separation)} m), got "
            f"{shown(passing.min_separation)}")


def _check_tick_offset(scenario: Scenario) -> None:
    """The planner runs within each link tick."""
    period = 1.0 / scenario.link.rate
    if scenario.planner.tick_offset >= period:
        raise ScenarioError(
            f"planner.tick_offset: must be below the link's period "
            f"(1 / link.rate = {shown(period)} s), got "
            f"{shown(scenario.planner.tick_offset)}")


def validate(scenario: Scenario) -> Scenario:
    """Checks value ranges; raises ScenarioError naming key and value."""
    check_ranges(scenario)
    _check_duration(scenario)
    _check_passing(scenario)
    _check_tick_offset(scenario)
    _check_motor_lag(scenario.quadrotor)
    _check_center_of_mass(scenario.quadrotor)
    _check_thrust(scenario.quadrotor, scenario.controller,
                  believed(scenario).quadrotor.mass)
    _check_loads(scenario.quadrotor)
    _check_delays(scenario)
    _check_rim(scenario.racket)
    _check_model_rim(scenario)
    _check_kind(scenario.controller)
    scenario.controller.check(scenario)
    return scenario


def _check_kind(controller: ControllerParams) -> None:
    """The section is the dataclass its kind names."""
    own = kind_of(type(controller))
    if controller.kind != own:
        raise ScenarioError(
            f"controller.kind: {shown(controller.kind)} is not the kind of "
            f"its section, a {type(controller).__name__} ({shown(own)}); "
            "schema.with_controller makes a section of another kind")
