"""The sections of what measures the world and carries commands: the radio
link, the motion capture and its faults, the ground station's filters."""

from dataclasses import dataclass, field

from quadbat_drake.scenario.rules import (
    MAX_MOCAP_RATE, NON_NEGATIVE, POSITIVE, PROBABILITY, RATE, checked)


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
