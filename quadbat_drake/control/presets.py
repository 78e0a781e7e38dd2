"""Gain presets: the paper's Section 5.2 numbers and a stable default."""

import dataclasses

from quadbat_drake.scenario import ControllerParams

# Each preset fills the gains a scenario leaves unset (None).
PRESETS = {
    # Eq. 33 and Eq. 34 as printed, with no feed-forward lead. The yaw
    # hold is not in the paper; it uses the attitude gains.
    "paper": dict(attitude_kp=10.0, attitude_kd=12.0, yaw_kp=10.0,
                  yaw_kd=12.0, q_diagonal=[50.0, 1.0, 50.0, 1.0, 10.0, 1.0],
                  r_diagonal=[1.0, 1.0, 1.0], feedforward_lead=0.0),
    # Faster attitude loop (paper-notes item 6), a lighter thrust weight
    # (item 7), heavier attitude weights (fewer attitude corrections near
    # the bat), Q as in the paper; the lead is 1/attitude_kp.
    "default": dict(attitude_kp=20.0, attitude_kd=40.0, yaw_kp=5.0,
                    yaw_kd=10.0, q_diagonal=[50.0, 1.0, 50.0, 1.0, 10.0, 1.0],
                    r_diagonal=[0.01, 10.0, 10.0]),
}


def resolve_gains(params: ControllerParams) -> ControllerParams:
    """A copy of `params` with every unset gain taken from its preset."""
    preset = PRESETS[params.preset]
    unset = {key: value for key, value in preset.items()
             if getattr(params, key) is None}
    resolved = dataclasses.replace(params, **unset)
    if resolved.feedforward_lead is None:
        resolved.feedforward_lead = 1.0 / resolved.attitude_kp
    return resolved
