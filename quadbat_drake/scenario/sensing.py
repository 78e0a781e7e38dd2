"""The sections of what measures the world and carries commands: the radio
link, the motion capture and its faults, the ground station's filters and
its COR estimator."""

import math
import typing
from dataclasses import dataclass, field

from quadbat_drake.scenario.rules import (
    MAX_MOCAP_RATE, NON_NEGATIVE, POSITIVE, PROBABILITY, RATE, checked,
    one_of, optional)


@dataclass
class LinkParams:
    """Radio link ground station -> quadrotor (XBee, Section 5.1)."""
    rate: float = checked(50.0, RATE)  # Hz
    # s, command transport delay: 0 (then the stabiliser's 2 ms sampling)
    # or whole stabiliser samples from two up.
    delay: float = checked(0.03, NON_NEGATIVE)


@dataclass
class MocapFaults:
    """Injected sensor faults, for stress tests (all off by default)."""
    # per frame: NaN in the pose and the ball
    nan_probability: float = checked(0.0, PROBABILITY)
    # per frame: +inf likewise
    inf_probability: float = checked(0.0, PROBABILITY)
    # per frame: the ball point jumps
    outlier_probability: float = checked(0.0, PROBABILITY)
    # m, size of such a jump
    outlier_distance: float = checked(0.3, NON_NEGATIVE)
    # s, start of a burst of empty frames
    blackout_start: float = checked(0.0, NON_NEGATIVE)
    blackout_duration: float = checked(0.0, NON_NEGATIVE)  # s, 0: no burst


@dataclass
class MocapParams:
    """Vicon motion capture (Section 5.1). Vicon's static error is
    sub-millimetre and its dynamic error under 2 mm (paper-notes)."""
    enabled: bool = True  # false: the true state is fed back
    rate: float = checked(200.0, (lambda v: 1 <= v <= MAX_MOCAP_RATE,
                                  f"must be in [1, {MAX_MOCAP_RATE:g}] Hz"))
    # m, standard deviation
    position_noise: float = checked(0.0005, NON_NEGATIVE)
    # m, standard deviation of the ball's position (one marker, where the
    # quadrotor's pose is fitted to several); unset: position_noise
    ball_position_noise: typing.Optional[float] = checked(
        None, optional(NON_NEGATIVE))
    # rad, standard deviation
    attitude_noise: float = checked(0.002, NON_NEGATIVE)
    # s, whole frames, at least one
    latency: float = checked(0.005, NON_NEGATIVE)
    # per frame, quadrotor and ball each
    dropout_probability: float = checked(
        0.02, (lambda v: 0 <= v < 1, "must be in [0, 1)"))
    # stray points that never move
    static_markers: int = checked(
        3, (lambda v: 0 <= v <= 1000, "must be in [0, 1000]"))
    # mean count of transient points
    reflections_per_frame: float = checked(
        0.3, (lambda v: 0 <= v <= 100, "must be in [0, 100]"))
    # m, strays lie within +-spread in x, y
    stray_spread: float = checked(1.5, NON_NEGATIVE)
    faults: MocapFaults = field(default_factory=MocapFaults)

    def ball_noise(self) -> float:
        """m, the standard deviation of the ball's measured position."""
        if self.ball_position_noise is None:
            return self.position_noise
        return self.ball_position_noise


@dataclass
class EstimatorParams:
    """Ground-station Kalman filters (quadrotor state, ball tracker)."""
    # Spectral densities of the jerk noise of the quadrotor's filters:
    # (m/s^3)^2 s and (rad/s^3)^2 s.
    position_process_noise: float = checked(100.0, POSITIVE)
    attitude_process_noise: float = checked(100000.0, POSITIVE)
    # s, correlation time of the quadrotor's acceleration (Singer model):
    # through a gap in the frames the estimate stops trusting it.
    acceleration_time_constant: float = checked(0.2, POSITIVE)
    # (m/s^2)^2 s, unmodelled ball forces
    ball_process_noise: float = checked(1e-4, POSITIVE)
    # The ball tracker's prior on the drag coefficient it identifies: the
    # model's value, with this standard deviation relative to it.
    drag_coefficient_std: float = checked(0.3, NON_NEGATIVE)
    # innovations beyond this are outliers
    gate_sigmas: float = checked(5.0, POSITIVE)
    # m/s, slower points are not free-flying
    min_ball_speed: float = checked(0.5, NON_NEGATIVE)
    max_ball_speed: float = checked(15.0, POSITIVE)  # m/s
    max_missed_frames: int = checked(5, NON_NEGATIVE)  # Algorithm 1, line 14
    # samples before a trajectory is predicted
    confirm_samples: int = checked(
        10, (lambda v: v >= 2, "must be at least 2"))


@dataclass
class RestitutionEstimatorParams:
    """The COR estimator (estimators/restitution_estimator.py): when a bat
    is measured, what is not a bat, and the uncertainty of the racket's
    state (which the QuadrotorState input does not carry)."""
    # m, a rising ball farther than this from the racket centre when it
    # first shows is not a batted one (it is first confirmed some 60 ms,
    # 0.15-0.3 m, after the bat: the tracker re-acquires it)
    capture_distance: float = checked(0.5, POSITIVE)
    # m/s: the rising ball is measured once the largest of its velocity
    # standard deviations is below this (the tracker's reaches it about
    # 40 ms after confirming the ball) and the quadrotor's states reach
    # smoothing_window past the impact ...
    velocity_std_threshold: float = checked(0.005, POSITIVE)
    # s ... or this long after it first showed, whatever its uncertainty
    max_wait: float = checked(0.25, POSITIVE)
    # s, the descending ball must have been seen at most this long before
    # the rising one
    max_gap: float = checked(0.3, POSITIVE)
    # m, the two flights must pass this close at the impact time ...
    max_miss_distance: float = checked(0.02, POSITIVE)
    # m ... with the ball's surface this close to the racket plane, and
    # its centre at most this far beyond the racket's rim
    contact_tolerance: float = checked(0.03, POSITIVE)
    # m/s, slowest approach along the normal that is measured (the COR is
    # a ratio of the separation and approach speeds)
    min_approach_speed: float = checked(0.5, POSITIVE)
    # The COR before the first bat is the model's (racket.restitution)
    # with this standard deviation: half the fall from the centre's 0.7 to
    # the rim's 0.5 of Fig. 6.
    prior_std: float = checked(0.1, POSITIVE)
    # s, the quadrotor states kept: max_wait after the ball re-appears
    # (some 60 ms after the bat) and smoothing_window before the bat
    history_duration: float = checked(0.5, POSITIVE)
    # s, the racket's state at the impact is a least-squares polynomial
    # of smoothing_degree in time through the estimated pose within this
    # of the impact (cubic over +-0.12 s: the least error on the
    # paper_experiment runs; quadratic ones are biased by the jerk, and
    # wider windows by the attitude's changes)
    smoothing_window: float = checked(0.12, POSITIVE)
    smoothing_degree: int = checked(
        3, (lambda v: 1 <= v <= 5, "must be in [1, 5]"))
    # Standard deviations of the racket's velocity (m/s, each axis) and of
    # its normal's direction (rad, each tangent axis), smoothed and, where
    # the history cannot be smoothed, as the state estimator gives them.
    # Measured against the true state at the bats of 16 paper_experiment
    # runs (seeds 0-15, mocap at 200 Hz): the RMS errors of the racket's
    # normal velocity were 4.0 mm/s smoothed, 29 mm/s filtered, and of the
    # normal's direction 1.8 mrad and 4.9 mrad (two axes).
    smoothed_velocity_std: float = checked(0.005, NON_NEGATIVE)
    smoothed_normal_std: float = checked(0.0015, NON_NEGATIVE)
    filtered_velocity_std: float = checked(0.03, NON_NEGATIVE)
    filtered_normal_std: float = checked(0.004, NON_NEGATIVE)
    # The normal of the impact: "racket" (body z of the quadrotor's
    # estimated attitude) or "ball" (the direction of the ball's velocity
    # change, as Eq. 32 defines it: exact for the frictionless racket, and
    # known far better than the attitude).
    normal: str = checked("racket", one_of("racket", "ball"))
    # rad, largest angle between the racket normal and the ball's velocity
    # change that is a bat (a gross check: friction would tilt it)
    max_normal_angle: float = checked(
        0.3, (lambda v: 0 < v < math.pi / 2, "must be in (0, pi/2)"))
    # the latest bats kept in the state
    max_bats: int = checked(32, (lambda v: v >= 1, "must be at least 1"))
