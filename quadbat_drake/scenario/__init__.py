"""Scenario configuration: one dataclass per component, loaded from YAML.

Defaults reproduce the experiment of Section 5.3 of the paper with
Hummingbird-class parameters. Every length is in m, time in s, mass in kg,
angle in rad; the inertial frame has z up.

A Scenario is settled when it is built: the controller values it leaves
unset are derived then (ControllerParams.settled; each kind's section,
the paper's presets among them, is in its module under control/). Each
field's range check sits in its metadata (rules.checked);
checks.validate walks them.

- rules.py: ScenarioError and the range rules;
- world.py: the quadrotor, ball and racket, the model's beliefs, the draw;
- sensing.py: radio link, motion capture, the ground station's filters
  and its COR estimator;
- kinds.py: the controller kinds, each its section's dataclass;
- control.py: Smith predictor, what every controller's section holds
  and the settling of its unset values, the batting planner's tuning;
- schema.py: the Scenario, its task and simulation sections, its views;
- checks.py: validate, the checks across fields;
- loading.py: YAML to a validated Scenario.
"""

from quadbat_drake.scenario.checks import validate
from quadbat_drake.scenario.control import (
    ControllerParams, PlannerParams, SmithParams, motor_lag, thrust_band)
from quadbat_drake.scenario.kinds import (
    controller_kinds, controller_type, register_controller)
from quadbat_drake.scenario.loading import (
    DEFAULT_SCENARIO_PATH, load_scenario, load_task_scenario,
    scenario_from_yaml, variants)
from quadbat_drake.scenario.rules import (
    MAX_DURATION, MAX_JUGGLING_DURATION, MAX_MOCAP_RATE, MAX_RATE,
    ScenarioError)
from quadbat_drake.scenario.schema import (
    BattingParams, JugglingParams, PassingParams, Scenario,
    SimulationParams, believed, model_values, scenario_to_dict,
    with_controller, with_model_pinned, with_perfect_sensing, with_sections)
from quadbat_drake.scenario.sensing import (
    EstimatorParams, LinkParams, MocapFaults, MocapParams,
    RestitutionEstimatorParams)
from quadbat_drake.scenario.world import (
    GRAVITY, BallParams, ModelBallParams, ModelParams, ModelQuadrotorParams,
    ModelRacketParams, QuadrotorParams, RacketParams, UncertaintyParams,
    max_center_of_mass_offset, max_disturbance_force)

__all__ = [
    "DEFAULT_SCENARIO_PATH", "GRAVITY", "MAX_DURATION",
    "MAX_JUGGLING_DURATION", "MAX_MOCAP_RATE", "MAX_RATE",
    "BallParams", "BattingParams", "ControllerParams", "EstimatorParams",
    "JugglingParams", "LinkParams", "MocapFaults",
    "MocapParams", "ModelBallParams", "ModelParams", "ModelQuadrotorParams",
    "ModelRacketParams", "PassingParams", "PlannerParams", "QuadrotorParams",
    "RacketParams",
    "RestitutionEstimatorParams", "Scenario", "ScenarioError",
    "SimulationParams", "SmithParams", "UncertaintyParams",
    "believed", "controller_kinds", "controller_type", "load_scenario",
    "load_task_scenario",
    "max_center_of_mass_offset", "max_disturbance_force", "model_values",
    "motor_lag", "register_controller",
    "scenario_from_yaml", "scenario_to_dict", "thrust_band", "validate",
    "variants", "with_controller", "with_model_pinned",
    "with_perfect_sensing", "with_sections",
]
