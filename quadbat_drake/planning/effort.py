"""How much of the vehicle's range a reference uses: its effort.

At each instant the reference needs a collective thrust and roll and pitch
accelerations (differential flatness), hence four rotor thrusts (Eq. 1,
Eq. 20), and a tilt. The effort is the largest of
- each rotor's departure from hover thrust, as a fraction of the way to
  the edge of its band [thrust_margin, 1 - thrust_margin] max_rotor_thrust
  on that side, and
- the larger of |phi| and |theta| over controller.max_tilt.
0 is hover; above 1 the reference leaves the band (or the tilt limit),
and is infeasible.
"""

from dataclasses import dataclass

import numpy as np

from quadbat_drake.quadrotor_model import (
    flat_components,
    flat_outputs,
    hover_thrust,
    rotor_extremes,
    rotor_thrusts_for,
)
from quadbat_drake.scenario import ControllerParams, QuadrotorParams


@dataclass(frozen=True)
class EffortLimits:
    """The limits the effort measures against (from the scenario)."""
    quadrotor: QuadrotorParams
    max_tilt: float  # rad
    low: float  # N, lowest rotor thrust of the band
    high: float  # N, highest rotor thrust of the band

    @classmethod
    def of(cls, quadrotor: QuadrotorParams,
           controller: ControllerParams) -> "EffortLimits":
        top = quadrotor.max_rotor_thrust
        return cls(quadrotor, controller.max_tilt,
                   controller.thrust_margin * top,
                   (1 - controller.thrust_margin) * top)


def effort(thrust, attitude, angular_acceleration,
           limits: EffortLimits) -> tuple[np.ndarray, np.ndarray]:
    """(effort, rotor thrusts (N)) for arrays of thrust (...), attitude
    and angular acceleration (..., 2); shapes (...) and (..., 4)."""
    attitude = np.asarray(attitude)
    alpha = np.asarray(angular_acceleration)
    peak = _effort(thrust, attitude[..., 0], attitude[..., 1],
                   alpha[..., 0], alpha[..., 1], limits)
    return peak, rotor_thrusts_for(thrust, alpha, limits.quadrotor)


def _effort(thrust, phi, theta, phi_ddot, theta_ddot,
            limits: EffortLimits) -> np.ndarray:
    """The effort of arrays of thrust (N), roll and pitch (rad) and their
    accelerations (rad/s^2), all of one shape."""
    hover = hover_thrust(limits.quadrotor) / 4
    # Of the highest and the lowest rotor (the same numbers as each
    # rotor's, the departures being monotonic in the thrust).
    highest, lowest = rotor_extremes(thrust, phi_ddot, theta_ddot,
                                     limits.quadrotor)
    up = (highest - hover) / max(limits.high - hover, 1e-9)
    down = (hover - lowest) / max(hover - limits.low, 1e-9)
    tilt = np.maximum(np.abs(phi), np.abs(theta)) / limits.max_tilt
    return np.maximum(np.maximum(up, down), tilt)


def describe_excess(thrust, attitude, rotors, time: float,
                    limits: EffortLimits) -> str:
    """Why a reference sample is infeasible, in words."""
    tilt = float(np.abs(attitude).max())
    if tilt > limits.max_tilt:
        return (f"the reference needs {tilt:.2f} rad of tilt at "
                f"t = {time:.2f} s (limit controller.max_tilt = "
                f"{limits.max_tilt:.2f} rad)")
    return (f"the reference needs {float(thrust):.2f} N of thrust and rotor "
            f"thrusts from {float(np.min(rotors)):.2f} to "
            f"{float(np.max(rotors)):.2f} N at t = {time:.2f} s (band "
            f"{limits.low:.2f} to {limits.high:.2f} N, "
            f"controller.thrust_margin)")


def sampled_effort(d, mass: float, limits: EffortLimits, disturbance):
    """(effort, thrust (N), attitude (rad), rotor thrusts (N)) at each
    sample of a reference's derivatives `d` (..., DERIVATIVES, 3), flown
    by a vehicle of `mass` (kg) under `disturbance` (m/s^2)."""
    thrust, attitude, _, angular = flat_outputs(
        d[..., 2, :] - disturbance, d[..., 3, :], d[..., 4, :], mass)
    peak, rotors = effort(thrust, attitude, angular, limits)
    return peak, thrust, attitude, rotors


def sampled_peak(d, mass: float, limits: EffortLimits,
                 disturbance) -> np.ndarray:
    """sampled_effort's effort alone (the search's inner loop)."""
    thrust, phi, theta, _, _, phi_ddot, theta_ddot = flat_components(
        d[..., 2, :] - disturbance, d[..., 3, :], d[..., 4, :], mass)
    return _effort(thrust, phi, theta, phi_ddot, theta_ddot, limits)
