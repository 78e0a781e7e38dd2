"""The paper's control strategy (controller.kind: subspace_lqr): on the
ground station the batting planner (with the juggling learner aiming it
when juggling), the Smith predictor (if controller.smith_predictor) and
the finite-horizon LQR of the translational subspace; on board the PD
attitude stabiliser of Eq. 21. The link carries the LQR's Command at
link.rate; the Smith predictor makes up for its delay
(smith_predictor.smith_delay). Its section, SubspaceLqrParams, holds the
stabiliser's gains and the LQR's weights and model; the values a
scenario leaves unset come from its preset (PRESETS)."""

import typing
from dataclasses import dataclass

from quadbat_drake.control.attitude_stabilizer import (
    AttitudeGains,
    PdAttitudeStabilizer,
)
from quadbat_drake.control.controllers import Estimates
from quadbat_drake.control.finite_horizon_lqr import FiniteHorizonLqr
from quadbat_drake.control.smith_predictor import (
    add_smith_predictor,
    smith_preview,
)
from quadbat_drake.planning.batting_planner import add_batting_planner
from quadbat_drake.planning.juggling_learner import add_juggling_learner
from quadbat_drake.scenario import ControllerParams, Scenario
from quadbat_drake.scenario.kinds import register_controller
from quadbat_drake.scenario.rules import (
    NON_NEGATIVE, POSITIVE, PROBABILITY, checked, one_of, optional)

# Each preset fills the values a scenario leaves unset (None).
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
    # rates and accelerations fed forward (the ablation in docs/results.md).
    "default": dict(attitude_kp=20.0, attitude_kd=40.0, attitude_ki=2.0,
                    yaw_kp=5.0,
                    yaw_kd=10.0, q_diagonal=[50.0, 1.0, 50.0, 1.0, 10.0, 1.0],
                    r_diagonal=[0.01, 30.0, 30.0], terminal_weight=1.0,
                    lqr_model="reference", feedforward="flatness"),
}


@register_controller("subspace_lqr")
@dataclass
class SubspaceLqrParams(ControllerParams):
    """The paper's strategy: the stabiliser's gains, the LQR's weights and
    model. A value left unset (None) is its preset's."""
    # "default" (stable) or "paper" (Section 5.2)
    preset: str = checked("default", one_of(*PRESETS))
    # 1/s, Eq. 21 outer gain
    attitude_kp: typing.Optional[float] = checked(None,
                                                  optional(POSITIVE))
    # 1/s, Eq. 21 inner gain
    attitude_kd: typing.Optional[float] = checked(None,
                                                  optional(POSITIVE))
    # 1/s, the stabiliser's integral of the attitude error against torque
    # biases (0: Eq. 21 alone)
    attitude_ki: typing.Optional[float] = checked(None,
                                                  optional(NON_NEGATIVE))
    yaw_kp: typing.Optional[float] = checked(None, optional(POSITIVE))
    yaw_kd: typing.Optional[float] = checked(None, optional(POSITIVE))
    # Diagonals of Q over [x, x_dot, y, y_dot, z, z_dot] and of R over
    # v_hat = [U1 - m g (N), phi (rad), theta (rad)].
    q_diagonal: typing.Optional[list[float]] = checked(None, optional((
        lambda v: len(v) == 6 and min(v) >= 0,
        "must be 6 non-negative numbers")))
    r_diagonal: typing.Optional[list[float]] = checked(None, optional((
        lambda v: len(v) == 3 and min(v) > 0, "must be 3 positive numbers")))
    # Qf = this * Q
    terminal_weight: typing.Optional[float] = checked(
        None, optional(NON_NEGATIVE))
    # lqr_model reference: Qf's weight on the racket's velocity across its
    # normal at the bat, relative to the weight along it (the frictionless
    # impact does not see it).
    tangential_velocity_weight: float = checked(0.01, PROBABILITY)
    # The LQR's model of the translational subspace: "hover" (Eq. 25) or
    # "reference" (Eq. 2 linearised along the reference at every step).
    lqr_model: typing.Optional[str] = checked(
        None, optional(one_of("hover", "reference")))
    # "riccati" or "drake"
    lqr_solver: str = checked("riccati", one_of("riccati", "drake"))

    def defaults(self, values: dict) -> dict:
        return PRESETS[values["preset"]]

    def set_point_lag(self) -> float:
        """1/attitude_kp: the cascaded PD of Eq. 21 lags its set-point as
        phi/phi_d ~ 1/(1 + s/kp)."""
        return 1.0 / self.attitude_kp

    def attitude_gains(self) -> AttitudeGains:
        """The stabiliser's gains over [phi, theta, psi]."""
        return AttitudeGains(
            kp=(self.attitude_kp, self.attitude_kp, self.yaw_kp),
            kd=(self.attitude_kd, self.attitude_kd, self.yaw_kd),
            ki=self.attitude_ki)

    def add_ground(self, builder, scenario: Scenario,
                   estimates: Estimates) -> dict:
        """The planner, the learner (juggling), the Smith predictor (if
        enabled) and the LQR; returns their exported output ports."""
        preview = smith_preview(scenario)
        planner = add_batting_planner(builder, scenario, estimates,
                                      preview=preview)
        exported = {name: planner.GetOutputPort(name)
                    for name in ("desired_state", "feedforward")}
        if scenario.juggling.enabled:
            exported["aim"] = add_juggling_learner(builder, scenario,
                                                   estimates, planner)

        # A juggling bat is planned at most max_bat_interval s ahead.
        horizon = (scenario.juggling.max_bat_interval
                   if scenario.juggling.enabled else scenario.duration)
        lqr = builder.AddNamedSystem("lqr", FiniteHorizonLqr(
            scenario.quadrotor, self, rate=scenario.link.rate,
            max_horizon=min(horizon, scenario.duration), preview=preview))
        for port in ("reference", "feedforward", "time_to_go",
                     "trajectory"):
            builder.Connect(planner.GetOutputPort(port),
                            lqr.GetInputPort(port))
        exported["command"] = lqr.GetOutputPort("command")
        if not self.smith_predictor:
            builder.Connect(estimates.quadrotor_state,
                            lqr.GetInputPort("quadrotor_state"))
            return exported
        exported.update(add_smith_predictor(
            builder, scenario, estimates,
            command=lqr.GetOutputPort("command"),
            reference=planner.GetOutputPort("reference"),
            attitude=self.attitude_gains(),
            state_to=[lqr.GetInputPort("quadrotor_state")],
            disturbance_to=[lqr.GetInputPort("disturbance"),
                            planner.GetInputPort("disturbance")]))
        return exported

    def add_on_board(self, builder, scenario: Scenario):
        """The PD attitude stabiliser; returns its (command,
        quadrotor_state) input ports and its control output port."""
        stabilizer = builder.AddNamedSystem(
            "stabilizer", PdAttitudeStabilizer(
                scenario.quadrotor, self.attitude_gains(),
                rate=self.stabilizer_rate))
        return (stabilizer.GetInputPort("command"),
                stabilizer.GetInputPort("quadrotor_state"),
                stabilizer.GetOutputPort("control"))
