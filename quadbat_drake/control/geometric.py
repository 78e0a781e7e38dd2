"""The geometric control strategy (controller.kind: geometric), the
baseline the paper's is compared with: on the ground station the
batting planner's logic with a least-snap (or least-jerk) motion
primitive to the bat (planning/motion_primitives.py; the return home is
the batting planner's), the Smith predictor and Lee et al.'s
position loop; on board Lee et al.'s attitude loop on SO(3)
(control/geometric_controller.py).

It sees what the paper's strategy sees: the estimator's state and the
ball tracker's prediction. The same Command (thrust, attitude set-point
at yaw zero, the reference's Euler-angle rates and accelerations)
crosses the link at link.rate, and the same Smith predictor makes up
for its delay: its model of the attitude loop is the PD law with the
geometric attitude gains (k_R / J = kd kp, k_Omega / J = kd), which is
Lee's loop about small angles. It bats single throws and passes
(passing.enabled), each bat a primitive; it does not juggle alone.
Its section, GeometricParams, holds the two loops' gains and the
primitive."""

import functools
from dataclasses import dataclass

from quadbat_drake.control.attitude_stabilizer import AttitudeGains
from quadbat_drake.control.controllers import Estimates
from quadbat_drake.control.geometric_controller import (
    GeometricAttitudeController,
    GeometricPositionController,
)
from quadbat_drake.control.smith_predictor import (
    add_smith_predictor,
    smith_preview,
)
from quadbat_drake.planning.batting_planner import add_batting_planner
from quadbat_drake.planning.juggling_learner import add_juggling_learner
from quadbat_drake.planning.motion_primitives import plan_primitive
from quadbat_drake.scenario import (
    ControllerParams, Scenario, ScenarioError, thrust_band)
from quadbat_drake.scenario.kinds import register_controller
from quadbat_drake.scenario.rules import (
    NON_NEGATIVE, POSITIVE, checked, one_of)

# The Smith predictor's model of the yaw hold (1/s): the paper's default
# stabiliser's yaw gains, not Lee's loop's (attitude_gain / rate_gain and
# rate_gain on yaw too). Lee's would move the aim by 0.1 to 0.3 mm
# (development seeds 0 to 5 of the paper's throw); the published
# geometric figures were flown with these.
_SMITH_YAW_KP, _SMITH_YAW_KD = 5.0, 10.0


@register_controller("geometric")
@dataclass
class GeometricParams(ControllerParams):
    """The geometric controller's gains (control/geometric_controller.py:
    Lee, Leok and McClamroch 2010), per unit mass and inertia. The
    defaults were chosen on the development throws (monte_carlo.py --seed
    1, 40 cases): the snap primitive and a 0.2 s terminal window; the
    position gains matter little there (docs/controllers.md)."""
    # 1/s^2, k_x / m: the position loop's stiffness
    position_gain: float = checked(16.0, POSITIVE)
    # 1/s, k_v / m
    velocity_gain: float = checked(8.0, POSITIVE)
    # 1/s^2, k_R / J: the paper's default stabiliser's kd kp (40 x 20)
    # about small angles, which the Smith predictor models
    attitude_gain: float = checked(800.0, POSITIVE)
    # 1/s, k_Omega / J: the paper's default stabiliser's kd
    rate_gain: float = checked(40.0, POSITIVE)
    # s before the bat from which the position loop corrects only along
    # the racket normal (0: never), so the racket's attitude at the bat
    # is the reference's
    terminal_window: float = checked(0.2, NON_NEGATIVE)
    # The motion primitive's cost (planning/motion_primitives.py):
    # "jerk" (Mueller et al. 2015) or "snap" (the racket stops turning at
    # the bat)
    primitive: str = checked("snap", one_of("jerk", "snap"))

    def set_point_lag(self) -> float:
        """rate_gain / attitude_gain: the attitude loop about small angles
        is a cascaded PD with kp = attitude_gain / rate_gain."""
        return self.rate_gain / self.attitude_gain

    def check(self, scenario: Scenario) -> None:
        if scenario.juggling.enabled and not scenario.passing.enabled:
            raise ScenarioError("controller.kind: 'geometric' passes but "
                                "does not juggle alone: its bats are motion "
                                "primitives, not juggling strokes "
                                "(juggling.enabled without passing.enabled)")

    def add_ground(self, builder, scenario: Scenario,
                   estimates: Estimates) -> dict:
        """The planner (motion primitives), the Smith predictor (if
        smith_predictor) and the position loop; returns their exported
        output ports."""
        preview = smith_preview(scenario)
        planner = add_batting_planner(
            builder, scenario, estimates, preview=preview,
            plan=functools.partial(plan_primitive, primitive=self.primitive))
        position = builder.AddNamedSystem(
            "position_controller", GeometricPositionController(
                scenario.quadrotor, position_gain=self.position_gain,
                velocity_gain=self.velocity_gain,
                terminal_window=self.terminal_window,
                thrust_band=thrust_band(self, scenario.quadrotor),
                max_tilt=self.max_tilt, rate=scenario.link.rate))
        for port in ("reference", "feedforward", "trajectory", "time_to_go"):
            builder.Connect(planner.GetOutputPort(port),
                            position.GetInputPort(port))
        exported = dict(desired_state=planner.GetOutputPort("desired_state"),
                        feedforward=planner.GetOutputPort("feedforward"),
                        command=position.GetOutputPort("command"))
        if scenario.juggling.enabled:
            exported["aim"] = add_juggling_learner(builder, scenario,
                                                   estimates, planner)
        if not self.smith_predictor:
            builder.Connect(estimates.quadrotor_state,
                            position.GetInputPort("quadrotor_state"))
            return exported
        # The predictor's model of the attitude loop: Lee's about small
        # angles.
        kp = self.attitude_gain / self.rate_gain
        exported.update(add_smith_predictor(
            builder, scenario, estimates,
            command=position.GetOutputPort("command"),
            reference=planner.GetOutputPort("reference"),
            attitude=AttitudeGains(
                kp=(kp, kp, _SMITH_YAW_KP),
                kd=(self.rate_gain, self.rate_gain, _SMITH_YAW_KD)),
            state_to=[position.GetInputPort("quadrotor_state")],
            disturbance_to=[position.GetInputPort("disturbance"),
                            planner.GetInputPort("disturbance")]))
        return exported

    def add_on_board(self, builder, scenario: Scenario):
        """The attitude loop; returns its (command, quadrotor_state) input
        ports and its control output port."""
        controller = builder.AddNamedSystem(
            "attitude_controller", GeometricAttitudeController(
                scenario.quadrotor, attitude_gain=self.attitude_gain,
                rate_gain=self.rate_gain, rate=self.stabilizer_rate))
        return (controller.GetInputPort("command"),
                controller.GetInputPort("quadrotor_state"),
                controller.GetOutputPort("control"))
