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
Lee's loop about small angles. It bats single throws (no juggling)."""

import dataclasses

from quadbat_drake.control.controllers import Controller, Estimates
from quadbat_drake.control.geometric_controller import (
    GeometricAttitudeController,
    GeometricPositionController,
)
from quadbat_drake.control.smith_predictor import (
    add_smith_predictor,
    smith_preview,
)
from quadbat_drake.planning.batting_planner import add_batting_planner
from quadbat_drake.planning.motion_primitives import plan_primitive
from quadbat_drake.scenario import GeometricParams, Scenario


def geometric_gains(scenario: Scenario) -> GeometricParams:
    """scenario.geometric with its unset attitude gains settled (from
    controller.attitude_kp and attitude_kd)."""
    g, c = scenario.geometric, scenario.controller
    return dataclasses.replace(
        g, attitude_gain=(c.attitude_kd * c.attitude_kp
                          if g.attitude_gain is None else g.attitude_gain),
        rate_gain=c.attitude_kd if g.rate_gain is None else g.rate_gain)


def add_ground(builder, scenario: Scenario, estimates: Estimates) -> dict:
    """The planner (motion primitives), the Smith predictor (if
    controller.smith_predictor) and the position loop; returns their
    exported output ports (the module controllers' interface)."""
    preview = smith_preview(scenario)
    gains = geometric_gains(scenario)
    planner = add_batting_planner(builder, scenario, estimates,
                                  preview=preview, plan=plan_primitive)
    position = builder.AddNamedSystem(
        "position_controller", GeometricPositionController(
            scenario.quadrotor, scenario.controller, gains,
            rate=scenario.link.rate))
    for port in ("reference", "feedforward", "trajectory", "time_to_go"):
        builder.Connect(planner.GetOutputPort(port),
                        position.GetInputPort(port))
    exported = dict(desired_state=planner.GetOutputPort("desired_state"),
                    feedforward=planner.GetOutputPort("feedforward"),
                    command=position.GetOutputPort("command"))
    if not scenario.controller.smith_predictor:
        builder.Connect(estimates.quadrotor_state,
                        position.GetInputPort("quadrotor_state"))
        return exported
    # The predictor's model of the attitude loop: Lee's about small angles.
    model = dataclasses.replace(
        scenario.controller, attitude_kd=gains.rate_gain,
        attitude_kp=gains.attitude_gain / gains.rate_gain)
    exported.update(add_smith_predictor(
        builder, scenario, estimates,
        command=position.GetOutputPort("command"),
        reference=planner.GetOutputPort("reference"),
        controller=model,
        state_to=[position.GetInputPort("quadrotor_state")],
        disturbance_to=[position.GetInputPort("disturbance"),
                        planner.GetInputPort("disturbance")]))
    return exported


def add_on_board(builder, scenario: Scenario):
    """The attitude loop; returns its (command, quadrotor_state) input
    ports and its control output port."""
    controller = builder.AddNamedSystem(
        "attitude_controller", GeometricAttitudeController(
            scenario.quadrotor, geometric_gains(scenario),
            rate=scenario.controller.stabilizer_rate))
    return (controller.GetInputPort("command"),
            controller.GetInputPort("quadrotor_state"),
            controller.GetOutputPort("control"))


CONTROLLER = Controller(add_ground=add_ground, add_on_board=add_on_board)
