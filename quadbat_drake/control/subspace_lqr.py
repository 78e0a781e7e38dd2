"""The paper's control strategy (controller.kind: subspace_lqr): on the
ground station the batting planner (with the juggling learner aiming it
when juggling), the Smith predictor (if controller.smith_predictor) and
the finite-horizon LQR of the translational subspace; on board the PD
attitude stabiliser of Eq. 21. The link carries the LQR's Command at
link.rate; the Smith predictor makes up for its delay
(smith_predictor.smith_delay)."""

from quadbat_drake.control.attitude_stabilizer import PdAttitudeStabilizer
from quadbat_drake.control.controllers import Controller, Estimates
from quadbat_drake.control.finite_horizon_lqr import FiniteHorizonLqr
from quadbat_drake.control.smith_predictor import (
    add_smith_predictor,
    smith_preview,
)
from quadbat_drake.planning.batting_planner import add_batting_planner
from quadbat_drake.planning.juggling_learner import JugglingLearner
from quadbat_drake.scenario import Scenario


def _add_learner(builder, scenario, estimates: Estimates, planner):
    """Juggling: the learner that aims the planner's next bat."""
    learner = builder.AddNamedSystem("learner", JugglingLearner(scenario))
    builder.Connect(estimates.ball_estimate,
                    learner.GetInputPort("ball_estimate"))
    builder.Connect(estimates.prediction, learner.GetInputPort("prediction"))
    builder.Connect(estimates.restitution,
                    learner.GetInputPort("restitution"))
    builder.Connect(learner.GetOutputPort("aim"),
                    planner.GetInputPort("aim"))
    return learner.GetOutputPort("aim")


def add_ground(builder, scenario: Scenario, estimates: Estimates) -> dict:
    """The planner, the learner (juggling), the Smith predictor (if
    enabled) and the LQR; returns their exported output ports (the
    module controllers' interface)."""
    preview = smith_preview(scenario)
    planner = add_batting_planner(builder, scenario, estimates,
                                  preview=preview)
    exported = {name: planner.GetOutputPort(name)
                for name in ("desired_state", "feedforward")}
    if scenario.juggling.enabled:
        exported["aim"] = _add_learner(builder, scenario, estimates, planner)

    # A juggling bat is planned at most max_bat_interval s ahead.
    horizon = (scenario.juggling.max_bat_interval
               if scenario.juggling.enabled else scenario.duration)
    lqr = builder.AddNamedSystem("lqr", FiniteHorizonLqr(
        scenario.quadrotor, scenario.controller, rate=scenario.link.rate,
        max_horizon=min(horizon, scenario.duration), preview=preview))
    for port in ("reference", "feedforward", "time_to_go", "trajectory"):
        builder.Connect(planner.GetOutputPort(port), lqr.GetInputPort(port))
    exported["command"] = lqr.GetOutputPort("command")
    if not scenario.controller.smith_predictor:
        builder.Connect(estimates.quadrotor_state,
                        lqr.GetInputPort("quadrotor_state"))
        return exported
    exported.update(add_smith_predictor(
        builder, scenario, estimates, command=lqr.GetOutputPort("command"),
        reference=planner.GetOutputPort("reference"),
        state_to=[lqr.GetInputPort("quadrotor_state")],
        disturbance_to=[lqr.GetInputPort("disturbance"),
                        planner.GetInputPort("disturbance")]))
    return exported


def add_on_board(builder, scenario: Scenario):
    """The PD attitude stabiliser; returns its (command, quadrotor_state)
    input ports and its control output port."""
    stabilizer = builder.AddNamedSystem("stabilizer", PdAttitudeStabilizer(
        scenario.quadrotor, scenario.controller))
    return (stabilizer.GetInputPort("command"),
            stabilizer.GetInputPort("quadrotor_state"),
            stabilizer.GetOutputPort("control"))


CONTROLLER = Controller(add_ground=add_ground, add_on_board=add_on_board)
