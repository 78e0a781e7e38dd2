"""Gain presets: the paper's Section 5.2 numbers and a stable default."""

import dataclasses
import math

from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import ControllerParams, QuadrotorParams

# Each preset fills the values a scenario leaves unset (None).
PRESETS = {
    # Section 5.2 as printed: Eq. 33, Eq. 34, Eq. 29's P_N = Q, Eq. 25's
    # hover model, Eq. 21 with the attitude set-point alone. The yaw hold
    # is not in the paper; it uses the attitude gains.
    "paper": dict(attitude_kp=10.0, attitude_kd=12.0, yaw_kp=10.0,
                  yaw_kd=12.0, q_diagonal=[50.0, 1.0, 50.0, 1.0, 10.0, 1.0],
                  r_diagonal=[1.0, 1.0, 1.0], terminal_weight=1.0,
                  lqr_model="hover", feedforward="lead",
                  feedforward_lead=0.0),
    # Faster attitude loop (paper-notes item 6), a lighter thrust weight
    # (item 7), heavier attitude weights (the attitude at the bat decides
    # the aim: fewer attitude corrections), Q and P_N = Q as in the paper;
    # the LQR linearised along the reference and the reference's attitude
    # rates and accelerations fed forward (the ablation in the README).
    "default": dict(attitude_kp=20.0, attitude_kd=40.0, yaw_kp=5.0,
                    yaw_kd=10.0, q_diagonal=[50.0, 1.0, 50.0, 1.0, 10.0, 1.0],
                    r_diagonal=[0.01, 30.0, 30.0], terminal_weight=1.0,
                    lqr_model="reference", feedforward="flatness"),
}


def resolve_gains(params: ControllerParams,
                  quadrotor: QuadrotorParams) -> ControllerParams:
    """A copy of `params` with every unset value taken from its preset,
    the lead from the attitude gain and the tilt limit from the thrust
    band."""
    preset = PRESETS[params.preset]
    unset = {key: value for key, value in preset.items()
             if getattr(params, key) is None}
    resolved = dataclasses.replace(params, **unset)
    if resolved.feedforward_lead is None:
        resolved.feedforward_lead = (1.0 / resolved.attitude_kp
                                     if resolved.feedforward == "lead"
                                     else 0.0)
    if resolved.max_tilt is None:
        resolved.max_tilt = math.acos(min(1.0, hover_thrust(quadrotor) / (
            thrust_band(resolved, quadrotor)[1])))
    return resolved


def thrust_band(params: ControllerParams,
                quadrotor: QuadrotorParams) -> tuple[float, float]:
    """(lowest, highest) collective thrust (N) that leaves every rotor
    thrust_margin of its range for the torques."""
    top = 4 * quadrotor.max_rotor_thrust
    return params.thrust_margin * top, (1 - params.thrust_margin) * top
