"""Scenario loading: the shipped paper scenario, partial files (the model:
and uncertainty: sections included), the scenario as the controller
believes it (`believed`), and one-line ScenarioError messages that name
the key path and the offending value."""

import dataclasses

import numpy as np
import pytest
import yaml
from helpers import flatten
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from quadbat_drake.plants.ball_model import predict_plane_crossing
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    GRAVITY,
    ModelParams,
    Scenario,
    ScenarioError,
    believed,
    load_scenario,
    scenario_from_yaml,
    scenario_to_dict,
)


def _get(scenario, path):
    value = scenario
    for part in path.split("."):
        value = getattr(value, part)
    return value


def _set(scenario, path, value):
    *parents, leaf = path.split(".")
    target = scenario
    for part in parents:
        target = getattr(target, part)
    setattr(target, leaf, value)


def _defaults_with(changes: dict) -> Scenario:
    """The defaults with `changes` (key path -> value) made, as a new
    Scenario: the values it derives follow them (the quadrotor's mass sets
    controller.max_tilt)."""
    scenario = Scenario()
    for path, value in changes.items():
        _set(scenario, path, value)
    return dataclasses.replace(scenario)


# --- The shipped scenario --------------------------------------------------

# The keys paper_experiment.yaml spells out, with the values of Section 5.
CONTRACT = {
    "seed": 0,
    "duration": 4.0,
    "quadrotor.initial_position": [0.0, 0.0, 0.4],
    "quadrotor.home_position": [0.0, 0.0, 0.4],
    "quadrotor.mass": 0.68,
    "ball.initial_position": [-1.5, -1.5, 1.0],
    "ball.initial_velocity": [1.5038, 1.7869, 5.5368],
    "ball.radius": 0.010,
    "racket.radius": 0.065,
    "racket.restitution": 0.7,
    "batting.height": 0.6,
    "batting.target": [0.0, 0.0, 0.6],
    "link.delay": 0.03,
    "mocap.position_noise": 0.0005,
    "controller.smith_predictor": True,
}


@pytest.mark.parametrize("path, value", CONTRACT.items(), ids=CONTRACT)
def test_shipped_file_and_defaults_agree_on_contract_keys(path, value):
    """The YAML file and the dataclass defaults give the paper's values."""
    assert _get(load_scenario(), path) == value
    assert _get(Scenario(), path) == value


def test_default_load_equals_dataclass_defaults():
    """Loading with no path reads the shipped file, and that file changes
    no default."""
    assert load_scenario() == Scenario()
    assert load_scenario(DEFAULT_SCENARIO_PATH) == Scenario()


def _tilt_limit(quadrotor, margin):
    """acos(m g / (4 (1 - margin) max_rotor_thrust)), rad."""
    return np.arccos(quadrotor.mass * GRAVITY
                     / (4 * (1 - margin) * quadrotor.max_rotor_thrust))


def test_a_scenario_is_settled_when_built():
    """Scenario() and a loaded file hold the default preset's gains, the
    motors' mean time constant as the lead and the thrust band's tilt
    limit; a copy with another quadrotor,
    preset or feedforward derives those afresh, and keeps a value set."""
    for scenario in (Scenario(), scenario_from_yaml("")):
        c = scenario.controller
        assert (c.attitude_kp, c.r_diagonal, c.lqr_model, c.feedforward,
                c.feedforward_lead) == (20.0, [0.01, 30.0, 30.0],
                                        "reference", "flatness", pytest.approx(0.01875))
        assert c.max_tilt == pytest.approx(
            _tilt_limit(scenario.quadrotor, 0.05), rel=1e-15)
    base = Scenario()
    heavy = dataclasses.replace(
        base, quadrotor=dataclasses.replace(base.quadrotor, mass=1.2))
    assert heavy.controller.max_tilt == pytest.approx(
        _tilt_limit(heavy.quadrotor, 0.05), rel=1e-15)
    assert heavy.controller.max_tilt < base.controller.max_tilt - 0.1

    def controller(**changes):
        return dataclasses.replace(base, controller=dataclasses.replace(
            base.controller, **changes)).controller

    paper = controller(preset="paper")
    assert (paper.attitude_kp, paper.r_diagonal, paper.lqr_model,
            paper.feedforward) == (10.0, [1.0, 1.0, 1.0], "hover", "lead")
    assert controller(feedforward="lead").feedforward_lead == 1 / 20.0
    slow = dataclasses.replace(base, quadrotor=dataclasses.replace(
        base.quadrotor, motor_time_constant_down=0.045))
    assert slow.controller.feedforward_lead == pytest.approx(0.02875)
    kept = controller(preset="paper", attitude_kd=30.0, max_tilt=0.3)
    assert (kept.attitude_kp, kept.attitude_kd, kept.max_tilt) == (
        10.0, 30.0, 0.3)


def test_shipped_throw_reaches_the_paper_batting_point():
    """With drag, the shipped throw descends through z = 0.6 at the
    paper's batting point (0.20, 0.52), t_r = 1.18 s after the throw. The
    velocity was rounded to 0.1 mm/s, which moves the crossing by well
    under 1 mm and 1 ms; 1 cm and 5 ms are the paper's precision."""
    s = load_scenario()
    crossing = predict_plane_crossing(
        s.ball.initial_position, s.ball.initial_velocity, s.batting.height,
        s.ball)
    assert crossing is not None
    assert crossing.time == pytest.approx(1.18, abs=0.005)
    np.testing.assert_allclose(crossing.position[:2], [0.20, 0.52], atol=0.01)
    assert crossing.position[2] == pytest.approx(0.6, abs=1e-9)
    assert crossing.velocity[2] < 0


# --- Rejected input --------------------------------------------------------

BAD = [
    # (YAML text, key path the message must name, value it must show)
    ("speed: 3.0", "speed", "unknown key"),
    ("quadrotor: {masss: 0.5}", "quadrotor.masss", "unknown key"),
    ("ball: {drag: {law: norm}}", "ball.drag", "unknown key"),
    ("quadrotor: {mass: heavy}", "quadrotor.mass", "'heavy'"),
    ("ball: {initial_velocity: 5.0}", "ball.initial_velocity", "5.0"),
    ("duration: true", "duration", "True"),
    ("seed: 1.5", "seed", "1.5"),
    ("controller: {smith_predictor: 1}", "controller.smith_predictor", "1"),
    ("ball: {drag_law: 2}", "ball.drag_law", "2"),
    ("quadrotor: 3.0", "quadrotor", "3.0"),
    ("ball: {radius: .nan}", "ball.radius", "nan"),
    ("link: {delay: .inf}", "link.delay", "inf"),
    ("batting: {target: [0.0, -.inf, 0.6]}", "batting.target[1]", "-inf"),
    ("batting: {aim_tolerance: -0.15}", "batting.aim_tolerance", "-0.15"),
    ("quadrotor: {mass: 0.0}", "quadrotor.mass", "0.0"),
    ("quadrotor: {mass: -0.68}", "quadrotor.mass", "-0.68"),
    ("ball: {mass: -0.0046}", "ball.mass", "-0.0046"),
    ("ball: {radius: 0.0}", "ball.radius", "0.0"),
    ("racket: {radius: -0.065}", "racket.radius", "-0.065"),
    ("duration: 0.0", "duration", "0.0"),
    ("link: {rate: 0.0}", "link.rate", "0.0"),
    ("mocap: {rate: -200.0}", "mocap.rate", "-200.0"),
    ("racket: {restitution: 0.0}", "racket.restitution", "0.0"),
    ("racket: {restitution: 1.5}", "racket.restitution", "1.5"),
    ("link: {delay: -0.03}", "link.delay", "-0.03"),
    ("quadrotor: {initial_position: [0.0, 0.4]}",
     "quadrotor.initial_position", "[0.0, 0.4]"),
    ("ball: {initial_velocity: [1.0, 2.0, 3.0, 4.0]}",
     "ball.initial_velocity", "[1.0, 2.0, 3.0, 4.0]"),
    ("racket: {rim_restitution: 0.8}", "racket.rim_restitution", "0.8"),
    ("quadrotor: {motor_time_constant_up: 0.0}",
     "quadrotor.motor_time_constant_up", "0.0 and 0.025"),
    ("quadrotor: {motor_time_constant_down: 0.0}",
     "quadrotor.motor_time_constant_up/down", "0.0125 and 0.0"),
    ("quadrotor: {mass: [0.5}", "<string>", "invalid YAML at line 1"),
    # The world-only quadrotor fields and the observer's time constants.
    ("quadrotor: {dynamics: newton}", "quadrotor.dynamics", "'newton'"),
    ("quadrotor: {rotor_thrust_gains: [1.0, 1.0, 1.0]}",
     "quadrotor.rotor_thrust_gains", "[1.0, 1.0, 1.0]"),
    ("quadrotor: {rotor_thrust_gains: [1.0, 0.0, 1.0, 1.0]}",
     "quadrotor.rotor_thrust_gains", "[1.0, 0.0, 1.0, 1.0]"),
    ("quadrotor: {disturbance_force: [0.1, 0.0]}",
     "quadrotor.disturbance_force", "[0.1, 0.0]"),
    ("quadrotor: {dynamics: paper, center_of_mass_offset: [0.0, 0.001, 0.0]}",
     "quadrotor.center_of_mass_offset", "[0.0, 0.001, 0.0]"),
    ("smith: {mass: 0.7}", "smith.mass", "unknown key"),
    ("smith: {disturbance_time_constant: [3.0, -3.0, 0.3]}",
     "smith.disturbance_time_constant", "[3.0, -3.0, 0.3]"),
    ("smith: {disturbance_time_constant: [3.0, 0.3]}",
     "smith.disturbance_time_constant", "[3.0, 0.3]"),
    ("estimator: {drag_coefficient_std: -0.3}",
     "estimator.drag_coefficient_std", "-0.3"),
    # uncertainty: relative standard deviations, finite and non-negative.
    ("uncertainty: {quadrotor_mass: -0.1}", "uncertainty.quadrotor_mass",
     "-0.1"),
    ("uncertainty: {scale: -1.0}", "uncertainty.scale", "-1.0"),
    ("uncertainty: {ball_drag_coefficient: .nan}",
     "uncertainty.ball_drag_coefficient", "nan"),
    ("uncertainty: {wind_force: .inf}", "uncertainty.wind_force", "inf"),
    ("uncertainty: {restitution: -.inf}", "uncertainty.restitution", "-inf"),
    ("uncertainty: {mass: 0.02}", "uncertainty.mass", "unknown key"),
    # model: what the controller believes; unset (null) or valid.
    ("model: {quadrotor: {mass: 0}}", "model.quadrotor.mass", "0.0"),
    ("model: {quadrotor: {mass: -0.68}}", "model.quadrotor.mass", "-0.68"),
    ("model: {quadrotor: {mass: .nan}}", "model.quadrotor.mass", "nan"),
    ("model: {quadrotor: {inertia: [0.007, 0.0, 0.012]}}",
     "model.quadrotor.inertia", "[0.007, 0.0, 0.012]"),
    ("model: {quadrotor: {inertia: [0.007, -0.007, 0.012]}}",
     "model.quadrotor.inertia", "[0.007, -0.007, 0.012]"),
    ("model: {quadrotor: {inertia: [0.007, 0.012]}}",
     "model.quadrotor.inertia", "[0.007, 0.012]"),
    ("model: {ball: {mass: 0.0}}", "model.ball.mass", "0.0"),
    ("model: {ball: {drag_coefficient: -0.47}}",
     "model.ball.drag_coefficient", "-0.47"),
    ("model: {racket: {restitution: 0}}", "model.racket.restitution", "0.0"),
    ("model: {racket: {restitution: 1.5}}", "model.racket.restitution",
     "1.5"),
    ("model: {quadrotor: {masss: 0.7}}", "model.quadrotor.masss",
     "unknown key"),
    ("model: {quadrotor: 0.7}", "model.quadrotor", "0.7"),
    # planner: the batting planner's tuning.
    ("planner: {replan_period: -0.1}", "planner.replan_period", "-0.1"),
    ("planner: {min_segment_one: 0}", "planner.min_segment_one", "0.0"),
    ("planner: {extension: -0.1}", "planner.extension", "-0.1"),
    ("planner: {return_effort: 1.5}", "planner.return_effort", "1.5"),
    ("planner: {effort_tolerance: -0.15}", "planner.effort_tolerance",
     "-0.15"),
    ("planner: {segment_two_thrusts: [0.5, -1.0]}",
     "planner.segment_two_thrusts", "[0.5, -1.0]"),
    ("planner: {cruise_factors: []}", "planner.cruise_factors", "[]"),
    ("planner: {push_durations: [0.1, 0.05]}", "planner.push_durations",
     "[0.1, 0.05]"),
    ("planner: {ramp_durations: [0.0, 0.1]}", "planner.ramp_durations",
     "[0.0, 0.1]"),
    ("planner: {return_stretches: 2.0}", "planner.return_stretches", "2.0"),
    ("planner: {replan_periodd: 0.1}", "planner.replan_periodd",
     "unknown key"),
    # restitution_estimator: the COR estimator's windows and checks.
    ("restitution_estimator: {normal: body}", "restitution_estimator.normal",
     "'body'"),
    ("restitution_estimator: {smoothing_window: 0.0}",
     "restitution_estimator.smoothing_window", "0.0"),
    ("restitution_estimator: {smoothing_degree: 0}",
     "restitution_estimator.smoothing_degree", "0"),
    ("restitution_estimator: {smoothing_degree: 2.5}",
     "restitution_estimator.smoothing_degree", "2.5"),
    ("restitution_estimator: {max_wait: -0.25}",
     "restitution_estimator.max_wait", "-0.25"),
    ("restitution_estimator: {max_normal_angle: 2.0}",
     "restitution_estimator.max_normal_angle", "2.0"),
    ("restitution_estimator: {filtered_velocity_std: -0.03}",
     "restitution_estimator.filtered_velocity_std", "-0.03"),
    ("restitution_estimator: {max_bats: 0}",
     "restitution_estimator.max_bats", "0"),
]


@pytest.mark.parametrize("text, path, value", BAD,
                         ids=[f"{p}={v}" for _, p, v in BAD])
def test_bad_input_names_key_and_value(text, path, value):
    """Each bad input raises one ScenarioError, on one line, that starts
    with the key path and shows the offending value."""
    with pytest.raises(ScenarioError) as info:
        scenario_from_yaml(text)
    message = str(info.value)
    assert message.startswith(path + ":") or message.startswith(path + "/")
    assert value in message
    assert "\n" not in message


def test_missing_file_is_a_scenario_error(tmp_path):
    """A path that does not exist names the path, on one line."""
    missing = tmp_path / "no_such_scenario.yaml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(missing)
    message = str(info.value)
    assert message.startswith(str(missing))
    assert "cannot read" in message
    assert "\n" not in message


def test_invalid_yaml_from_file_names_file_and_line(tmp_path):
    """A file that is not YAML names the file and the line of the error."""
    path = tmp_path / "broken.yaml"
    path.write_text("seed: 0\nquadrotor:\n  mass: [0.5\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: invalid YAML at line")


# A key given twice (PyYAML and Drake would keep the last): the key path
# and both lines.
DUPLICATES = {
    "top level": ("ball:\n  radius: 0.01\nseed: 1\nball:\n  mass: 0.004\n",
                  "ball: duplicate key (lines 1 and 4)"),
    "nested": ("seed: 0\nball:\n  radius: 0.01\n  mass: 0.004\n"
               "  radius: 0.02\n",
               "ball.radius: duplicate key (lines 3 and 5)"),
    "two levels down": (
        "model:\n  ball: {mass: 0.005}\n  quadrotor:\n    mass: 0.7\n"
        "    mass: 0.8\n",
        "model.quadrotor.mass: duplicate key (lines 4 and 5)"),
    "flow mapping": ("duration: 2\nracket: {radius: 0.06, radius: 0.07}\n",
                     "racket.radius: duplicate key (lines 2 and 2)"),
    "drake struct": (
        "simulation:\n  simulator:\n    accuracy: 0.001\n"
        "    max_step_size: 0.001\n    accuracy: 0.01\n",
        "simulation.simulator.accuracy: duplicate key (lines 3 and 5)"),
    "in a list": ("batting:\n  target: [{x: 1, x: 2}]\n",
                  "batting.target[0].x: duplicate key (lines 2 and 2)"),
    "the same value": ("seed: 3\nseed: 3\n",
                       "seed: duplicate key (lines 1 and 2)"),
}


@pytest.mark.parametrize("case", DUPLICATES)
def test_duplicate_key_names_its_path_and_lines(case):
    text, message = DUPLICATES[case]
    with pytest.raises(ScenarioError) as info:
        scenario_from_yaml(text)
    assert str(info.value) == message


def test_merge_key_may_be_overridden():
    """A `<<` merge key's values are overridden by the mapping's own keys
    (YAML's merge), which is no duplicate."""
    loaded = scenario_from_yaml(
        "quadrotor: &world {mass: 0.7}\n"
        "model:\n  quadrotor:\n    <<: *world\n    mass: 0.8\n")
    assert (loaded.quadrotor.mass, loaded.model.quadrotor.mass) == (0.7, 0.8)


# (text, None when it loads, else the exact message). The bounds: the
# centre-of-mass offset's norm at most quadrotor.arm_length / 2 (0.085 m
# by default), the disturbance force's magnitude at most min(m g, 4
# max_rotor_thrust - m g): m g = 6.67 N for the default 0.68 kg, the spare
# thrust 24 - 19.62 = 4.38 N for a 2 kg quadrotor.
LOADS = [
    ("quadrotor: {center_of_mass_offset: [0.085, 0.0, 0.0]}", None),
    ("quadrotor: {center_of_mass_offset: [0.0, 0.0, -0.085]}", None),
    ("quadrotor: {arm_length: 0.3, center_of_mass_offset: [0.1, 0.1, 0.0]}",
     None),
    ("quadrotor: {center_of_mass_offset: [0.0, 0.0851, 0.0]}",
     "quadrotor.center_of_mass_offset: its norm must be at most "
     "quadrotor.arm_length / 2 = 0.085 m (the far rotor idles there in "
     "hover), got [0.0, 0.0851, 0.0]"),
    ("quadrotor: {center_of_mass_offset: [0.05, 0.05, 0.05]}",
     "quadrotor.center_of_mass_offset: its norm must be at most "
     "quadrotor.arm_length / 2 = 0.085 m (the far rotor idles there in "
     "hover), got [0.05, 0.05, 0.05]"),
    ("quadrotor: {disturbance_force: [0.0, 0.0, 6.67]}", None),
    ("quadrotor: {disturbance_force: [0.0, 0.0, -6.68]}",
     "quadrotor.disturbance_force: its magnitude must be at most "
     "min(m g, 4 quadrotor.max_rotor_thrust - m g) = 6.67 N (what the "
     "rotors can hover against in any direction), got [0.0, 0.0, -6.68]"),
    ("quadrotor: {disturbance_force: [4.0, 4.0, 4.0]}",
     "quadrotor.disturbance_force: its magnitude must be at most "
     "min(m g, 4 quadrotor.max_rotor_thrust - m g) = 6.67 N (what the "
     "rotors can hover against in any direction), got [4.0, 4.0, 4.0]"),
    ("quadrotor: {mass: 2.0, disturbance_force: [4.3, 0.0, 0.0]}", None),
    ("quadrotor: {mass: 2.0, disturbance_force: [0.0, 4.4, 0.0]}",
     "quadrotor.disturbance_force: its magnitude must be at most "
     "min(m g, 4 quadrotor.max_rotor_thrust - m g) = 4.38 N (what the "
     "rotors can hover against in any direction), got [0.0, 4.4, 0.0]"),
    # The deviations are not bounded (world.py clips the draws).
    ("uncertainty: {center_of_mass_offset: 1.0, wind_force: 100}", None),
]


@pytest.mark.parametrize("text, message", LOADS,
                         ids=[text for text, _ in LOADS])
def test_loads_within_their_bounds(text, message):
    if message is None:
        scenario_from_yaml(text)
        return
    with pytest.raises(ScenarioError) as info:
        scenario_from_yaml(text)
    assert str(info.value) == message


# --- Accepted input --------------------------------------------------------

@pytest.mark.parametrize("text, changes", [
    ("", {}),
    ("# only a comment\n", {}),
    ("quadrotor: {mass: 0.5}", {"quadrotor.mass": 0.5}),
    ("duration: 2", {"duration": 2.0}),
    ("quadrotor:\n  gyroscopic: false\nlink:\n  delay: 0.0\n",
     {"quadrotor.gyroscopic": False, "link.delay": 0.0}),
    ("quadrotor: {motor_time_constant_up: 0.0, motor_time_constant_down: 0}",
     {"quadrotor.motor_time_constant_up": 0.0,
      "quadrotor.motor_time_constant_down": 0.0}),
    ("simulation: {simulator: {accuracy: 1e-7}}",
     {"simulation.simulator.accuracy": 1e-7,
      "simulation.simulator.max_step_size": 0.002}),
    ("simulation: {simulator: {use_error_control: true}}",
     {"simulation.simulator.use_error_control": True,
      "simulation.simulator.integration_scheme": "runge_kutta3"}),
    ("ball: {initial_velocity: [1, 2, 3.5e0]}",
     {"ball.initial_velocity": [1.0, 2.0, 3.5]}),
    ("batting: {apex_height: null}", {"batting.apex_height": None}),
    ("batting: {apex_height: 0.3}", {"batting.apex_height": 0.3}),
    ("batting: {apex_height: 1}", {"batting.apex_height": 1.0}),
    ("controller: {q_diagonal: [50, 1, 50, 1, 100, 1]}",
     {"controller.q_diagonal": [50.0, 1.0, 50.0, 1.0, 100.0, 1.0]}),
    # The model and uncertainty sections, and the world-only fields.
    ("model: {quadrotor: {mass: 0.75}}", {"model.quadrotor.mass": 0.75}),
    ("model:\n  quadrotor: {inertia: [0.008, 0.008, 0.013]}\n"
     "  ball: {drag_coefficient: 0.5, mass: 0.005}\n"
     "  racket: {restitution: 1}\n",
     {"model.quadrotor.inertia": [0.008, 0.008, 0.013],
      "model.ball.drag_coefficient": 0.5, "model.ball.mass": 0.005,
      "model.racket.restitution": 1.0}),
    ("model: {quadrotor: {mass: null}, ball: {drag_coefficient: 0}}",
     {"model.ball.drag_coefficient": 0.0}),
    ("uncertainty: {scale: 0}", {"uncertainty.scale": 0.0}),
    ("uncertainty: {scale: 2, quadrotor_mass: 0.05, wind_force: 0}",
     {"uncertainty.scale": 2.0, "uncertainty.quadrotor_mass": 0.05,
      "uncertainty.wind_force": 0.0}),
    ("quadrotor: {dynamics: paper}", {"quadrotor.dynamics": "paper"}),
    ("quadrotor: {center_of_mass_offset: [0.001, 0, -0.002]}",
     {"quadrotor.center_of_mass_offset": [0.001, 0.0, -0.002]}),
    ("quadrotor: {rotor_thrust_gains: [1.05, 0.95, 1, 1],"
     " disturbance_force: [0.05, -0.02, 0]}",
     {"quadrotor.rotor_thrust_gains": [1.05, 0.95, 1.0, 1.0],
      "quadrotor.disturbance_force": [0.05, -0.02, 0.0]}),
    ("smith: {disturbance_time_constant: [1, 2, 0]}",
     {"smith.disturbance_time_constant": [1.0, 2.0, 0.0]}),
    ("estimator: {drag_coefficient_std: 0}",
     {"estimator.drag_coefficient_std": 0.0}),
    ("planner: {replan_period: 0.2, push_durations: [0, 0.1]}",
     {"planner.replan_period": 0.2, "planner.push_durations": [0.0, 0.1]}),
    ("restitution_estimator: {normal: ball, smoothing_degree: 2}",
     {"restitution_estimator.normal": "ball",
      "restitution_estimator.smoothing_degree": 2}),
], ids=lambda x: x if isinstance(x, str) else None)
def test_partial_file_keeps_other_defaults(text, changes):
    """A valid partial file sets exactly the keys it names; every other key,
    including the siblings inside the same section, keeps its default.
    Numbers come back as floats (1e-7 without a dot included, as Drake's
    own YAML reader takes it)."""
    loaded = scenario_from_yaml(text)
    assert loaded == _defaults_with(changes)
    for path, value in changes.items():
        assert type(_get(loaded, path)) is type(value)


def test_the_planner_and_cor_estimator_sections_round_trip():
    """A scenario whose planner and restitution_estimator sections are not
    the defaults, written out as plain data (scenario_to_dict, as
    metrics.json holds it) and read back, is the same scenario."""
    scenario = load_scenario(overrides=(
        "planner.replan_period=0.06", "planner.cruise_factors=[0.0, 1.0]",
        "planner.return_checks=[1.0]", "restitution_estimator.normal=ball",
        "restitution_estimator.smoothing_degree=2"))
    assert scenario.planner.cruise_factors == [0.0, 1.0]
    assert scenario.restitution_estimator.normal == "ball"
    text = yaml.safe_dump(scenario_to_dict(scenario))
    assert scenario_from_yaml(text) == scenario
    assert scenario_from_yaml(text) != load_scenario()


def test_partial_files_do_not_share_state():
    """Defaults are fresh per load: editing one scenario's lists does not
    leak into the next."""
    first = scenario_from_yaml("")
    first.quadrotor.initial_position[2] = 9.0
    assert scenario_from_yaml("").quadrotor.initial_position == [0.0, 0.0, 0.4]


# --- The model: what the controller believes --------------------------------

def _differences(a, b) -> set:
    """The key paths at which two scenarios (or sections) differ."""
    fa, fb = flatten(scenario_to_dict(a)), flatten(scenario_to_dict(b))
    assert fa.keys() == fb.keys()
    return {path for path in fa if fa[path] != fb[path]}


# model.* key path -> a value unlike the world's nominal one.
MODEL_VALUES = {"model.quadrotor.mass": 0.75,
                "model.quadrotor.inertia": [0.008, 0.006, 0.011],
                "model.quadrotor.motor_time_constant_up": 0.015,
                "model.quadrotor.motor_time_constant_down": 0.035,
                "model.ball.drag_coefficient": 0.55,
                "model.ball.mass": 0.005,
                "model.racket.restitution": 0.8,
                "model.racket.rim_restitution": 0.45}


def test_model_values_cover_the_model_section():
    """MODEL_VALUES names every field of model: (a new one needs a
    case in the tests below), and each is unset by default."""
    paths = {f"model.{section}.{name}"
             for section, fields in scenario_to_dict(ModelParams()).items()
             for name in fields}
    assert paths == MODEL_VALUES.keys()
    assert all(_get(Scenario(), path) is None for path in paths)


def test_believed_without_a_model_is_the_scenario():
    """No model value set: the scenario believes its world's nominal
    values, the same sections (the draw of uncertainty: plays no part)."""
    scenario = Scenario()
    assert scenario.uncertainty.scale > 0
    b = believed(scenario)
    assert b == scenario
    for name in ("quadrotor", "ball", "racket", "mocap", "controller"):
        assert getattr(b, name) is getattr(scenario, name)


@pytest.mark.parametrize("path", MODEL_VALUES)
def test_believed_replaces_exactly_the_value_set(path):
    """One model value set: believed() differs from the scenario in the
    world's key of that name alone (model.ball.mass -> ball.mass), with
    that value, and the scenario itself, its world included, is left as
    it was; the value is the believed scenario's own (a list is
    copied)."""
    scenario = _defaults_with({path: MODEL_VALUES[path]})
    before = scenario_to_dict(scenario)
    world_path = path.removeprefix("model.")
    b = believed(scenario)
    assert _differences(b, scenario) == {world_path}
    assert _get(b, world_path) == MODEL_VALUES[path]
    assert _get(scenario, world_path) == _get(Scenario(), world_path)
    assert scenario_to_dict(scenario) == before
    if isinstance(MODEL_VALUES[path], list):
        assert _get(b, world_path) is not _get(scenario, path)
        _get(b, world_path)[0] = 1.0
        assert _get(scenario, path) == MODEL_VALUES[path]


def test_believed_replaces_all_values_set_together():
    """Every model value set: the quadrotor, ball and racket sections
    differ in those keys alone and every other section is the world's
    own object; the controller is settled for the believed mass (its
    max_tilt from m_model g) and motors (its feedforward_lead the mean of
    the model's time constants), the world keeps its own mass."""
    scenario = _defaults_with(MODEL_VALUES)
    b = believed(scenario)
    assert _differences(b, scenario) == {
        path.removeprefix("model.") for path in MODEL_VALUES}
    for f in dataclasses.fields(Scenario):
        if f.name not in ("quadrotor", "ball", "racket"):
            assert getattr(b, f.name) is getattr(scenario, f.name), f.name
    assert scenario.quadrotor.mass == Scenario().quadrotor.mass
    assert scenario.controller.max_tilt == pytest.approx(
        _tilt_limit(b.quadrotor, 0.05), rel=1e-15)
    assert scenario.controller.max_tilt < Scenario().controller.max_tilt
    assert scenario.controller.feedforward_lead == pytest.approx(0.025)


# --- Property: positive quantities ----------------------------------------

POSITIVE_KEYS = ["quadrotor.mass", "ball.mass", "ball.radius", "racket.radius"]


def _yaml_for(path, value):
    section, key = path.split(".")
    return f"{section}:\n  {key}: {value!r}\n"


@pytest.mark.parametrize("path", POSITIVE_KEYS)
@seed(0)
@settings(max_examples=30, deadline=None, database=None)
@given(value=st.floats(min_value=0.0, exclude_min=True,
                       allow_nan=False, allow_infinity=False))
def test_any_positive_value_round_trips(path, value):
    """Any finite positive mass or radius written with repr() (which may
    read 5e-324 or 1e+300) loads back as exactly that float and changes
    nothing else; but a quadrotor too heavy for its rotors' thrust band is
    rejected, naming controller.thrust_margin or the rotor thrust."""
    if path == "quadrotor.mass":
        share = value * GRAVITY / (4 * Scenario().quadrotor.max_rotor_thrust)
        if share >= 1 or Scenario().controller.thrust_margin >= min(
                share, 1 - share):
            with pytest.raises(ScenarioError, match=(
                    r"^(quadrotor\.max_rotor_thrust: four rotors must lift"
                    r"|controller\.thrust_margin: the band)")):
                scenario_from_yaml(_yaml_for(path, value))
            return
    assert scenario_from_yaml(_yaml_for(path, value)) == _defaults_with(
        {path: value})


@pytest.mark.parametrize("path", POSITIVE_KEYS)
@seed(0)
@settings(max_examples=30, deadline=None, database=None)
@given(value=st.floats(max_value=0.0, allow_nan=False, allow_infinity=False))
def test_any_non_positive_value_is_rejected(path, value):
    """Any zero or negative mass or radius is rejected, naming the key and
    the value."""
    with pytest.raises(ScenarioError) as info:
        scenario_from_yaml(_yaml_for(path, value))
    assert str(info.value) == f"{path}: must be positive, got {value!r}"
