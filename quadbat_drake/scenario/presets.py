"""The controller presets and the settling of a controller's unset values
(from its preset, its gains and the quadrotor's thrust band)."""

import copy
import dataclasses
import math

from quadbat_drake.scenario.control import ControllerParams
from quadbat_drake.scenario.world import GRAVITY, QuadrotorParams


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


def thrust_band(params: ControllerParams,
                quadrotor: QuadrotorParams) -> tuple[float, float]:
    """(lowest, highest) collective thrust (N) that leaves every rotor
    thrust_margin of its range for the torques."""
    top = 4 * quadrotor.max_rotor_thrust
    return params.thrust_margin * top, (1 - params.thrust_margin) * top


def motor_lag(quadrotor: QuadrotorParams) -> float:
    """s, the lag of a roll or pitch torque: two rotors speed up and two
    slow down, so the mean of the motors' two time constants."""
    return 0.5 * (quadrotor.motor_time_constant_up
                  + quadrotor.motor_time_constant_down)


def settled(controller: ControllerParams,
            quadrotor: QuadrotorParams) -> ControllerParams:
    """A copy of `controller` with every unset value derived: from its
    preset, the lead from the attitude gain or the motors, and the tilt
    limit from the thrust band. The values an earlier settling derived
    (controller.derived) and that the copy still holds are derived again:
    the preset, the gain or the quadrotor may have changed since."""
    values = {f.name: getattr(controller, f.name)
              for f in dataclasses.fields(controller)}
    for name, value in (controller.derived or {}).items():
        if values[name] == value:
            values[name] = None
    derived = {name: value for name, value in PRESETS[values["preset"]].items()
               if values[name] is None}
    values.update(copy.deepcopy(derived))  # a scenario's lists are its own
    if values["feedforward_lead"] is None:
        values["feedforward_lead"] = derived["feedforward_lead"] = (
            1.0 / values["attitude_kp"] if values["feedforward"] == "lead"
            else motor_lag(quadrotor))
    if values["max_tilt"] is None:
        values["max_tilt"] = derived["max_tilt"] = math.acos(min(
            1.0, quadrotor.mass * GRAVITY
            / thrust_band(controller, quadrotor)[1]))
    return ControllerParams(**values, derived=derived)
