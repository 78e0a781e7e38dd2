"""A bat's impact reconstructed from what the ground station saw around
it (the RestitutionEstimator's steps 1 and 2): when the ball's flight
before it and its flight after it meet, and the quadrotor's state at that
time, smoothed or interpolated from its estimated history."""

from dataclasses import dataclass

import numpy as np

from quadbat_drake.angles import wrap_angle
from quadbat_drake.plants.ball_model import propagate
from quadbat_drake.scenario import GRAVITY, BallParams
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    QUADROTOR_POSE,
    QUADROTOR_RATES,
    QuadrotorState,
    size,
)

_GRAVITY = np.array([0.0, 0.0, -GRAVITY])
_IMPACT_ITERATIONS = 3  # Newton steps on the trajectories' closest point
_MIN_JUMP = 1e-3  # m/s, smaller velocity changes are no impact


@dataclass(frozen=True)
class BallSample:
    """One valid ball estimate."""
    time: float  # s
    position: np.ndarray  # m
    velocity: np.ndarray  # m/s
    velocity_std: np.ndarray  # m/s, each axis
    drag_coefficient: float  # C_d of Eq. 31, as the tracker has it
    drag_coefficient_std: float


def closest_approach_time(incoming: BallSample, outgoing: BallSample,
                          ball: BallParams) -> tuple:
    """Where the incoming ball's flight, propagated forward, and the
    outgoing one's, propagated backward, come closest: (time (s), the
    incoming (position, velocity) then, the outgoing's then), or None when
    the two flights have the same velocity (the same flight or parallel
    ones: no impact between them).

    Under gravity alone the gap between the two flights is linear in
    time (the t^2 terms cancel), so its least-squares zero is closed
    form; Newton steps with drag (Eq. 31) refine it."""
    t = drag_free_meeting_time(incoming, outgoing)
    if t is None:
        return None
    for _ in range(_IMPACT_ITERATIONS):
        before = _fly(incoming, t, ball)
        after = _fly(outgoing, t, ball)
        gap = before[0] - after[0]
        jump = before[1] - after[1]
        if not jump @ jump > _MIN_JUMP**2:
            return None
        t = t - (gap @ jump) / (jump @ jump)
    return t, _fly(incoming, t, ball), _fly(outgoing, t, ball)


def drag_free_meeting_time(incoming: BallSample,
                           outgoing: BallSample) -> float | None:
    """The time (s) at which the drag-free flights of the two samples pass
    closest, or None when they have the same velocity."""
    # The velocity change between the flights, the same at all times.
    jump = ((incoming.velocity - _GRAVITY * incoming.time)
            - (outgoing.velocity - _GRAVITY * outgoing.time))
    if not jump @ jump > _MIN_JUMP**2:
        return None
    gap = _drag_free_origin(incoming) - _drag_free_origin(outgoing)
    return float(-(gap @ jump) / (jump @ jump))


def _drag_free_origin(sample: BallSample) -> np.ndarray:
    """The position (m) of the drag-free flight through `sample` at time
    0: gap(t) = origin_in - origin_out + t jump, the t^2 terms cancel."""
    return (sample.position - sample.velocity * sample.time
            + 0.5 * _GRAVITY * sample.time**2)


def _fly(sample: BallSample, time: float, ball: BallParams):
    """(position, velocity) of `sample`'s flight at `time` (s), forward or
    backward, with `ball`'s drag coefficient."""
    return propagate(sample.position, sample.velocity, time - sample.time,
                     ball)


def smoothed_quadrotor_state(times, states, time: float, window: float,
                             degree: int):
    """The quadrotor state at `time` from the estimated states at `times`
    within `window` s of it: a least-squares polynomial of `degree` in
    time through each pose coordinate (angles unwrapped about the nearest
    sample), its value the pose and its slope the rates; None when fewer
    than degree + 2 samples lie in the window or none on one side."""
    near = np.abs(times - time) <= window
    tau = (times[near] - time) / window
    if tau.size < degree + 2 or tau.min() > 0 or tau.max() < 0:
        return None
    pose = states[near][:, QUADROTOR_POSE].copy()
    reference = pose[np.argmin(np.abs(tau)), 3:]
    pose[:, 3:] = reference + wrap_angle(pose[:, 3:] - reference)
    basis = np.vander(tau, degree + 1, increasing=True)
    coefficients = np.linalg.lstsq(basis, pose, rcond=None)[0]
    state = np.zeros(size(QuadrotorState))
    state[QUADROTOR_POSE] = coefficients[0]
    state[QUADROTOR_ATTITUDE] = wrap_angle(state[QUADROTOR_ATTITUDE])
    state[QUADROTOR_RATES] = coefficients[1] / window
    return state


def interpolated_quadrotor_state(times, states, time: float):
    """The estimated state linearly interpolated to `time` (angles along
    the shorter way), or None outside `times`."""
    if times.size == 0 or not times[0] <= time <= times[-1]:
        return None
    k = min(int(np.searchsorted(times, time, side="right")), times.size - 1)
    if k == 0 or times[k] == times[k - 1]:
        return states[k].copy()
    s = (time - times[k - 1]) / (times[k] - times[k - 1])
    a, b = states[k - 1], states[k]
    difference = b - a
    difference[QUADROTOR_ATTITUDE] = wrap_angle(difference[QUADROTOR_ATTITUDE])
    state = a + s * difference
    state[QUADROTOR_ATTITUDE] = wrap_angle(state[QUADROTOR_ATTITUDE])
    return state
