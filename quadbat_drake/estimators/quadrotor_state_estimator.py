"""The ground station's estimate of the quadrotor's state from mocap."""

import functools

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from quadbat_drake.angles import wrap_angle
from quadbat_drake.scenario import (
    EstimatorParams,
    MocapParams,
    QuadrotorParams,
)
from quadbat_drake.signals import (
    POSE_VALUES,
    QuadrotorPose,
    QuadrotorState,
    size,
)

_AXES = 6  # x, y, z, phi, theta, psi
_ANGLES = slice(3, 6)
_REINITIALISE_AFTER = 20  # consecutive rejected frames: the track is lost
# Covariance of an axis not yet measured ((m or rad), per s, per s^2).
_WIDE_PRIOR = np.diag([1.0, 4.0, 100.0])
# Discrete state layout: per axis [value, rate, acceleration] and its
# 3x3 covariance, twice: the estimate, then the same without the last
# frame each axis took, predicted alongside.
_TIME = 0  # s, capture time of the last processed frame (-1: none yet)
_MEANS = slice(1, 1 + 2 * 3 * _AXES)  # (2, _AXES, 3)
_MEAN = slice(_MEANS.start, _MEANS.start + 3 * _AXES)  # the estimate's
_COVARIANCES = slice(_MEANS.stop, _MEANS.stop + 2 * 9 * _AXES)
# Per axis, innovation^2 / its variance of the last frame taken.
_FIT = slice(_COVARIANCES.stop, _COVARIANCES.stop + _AXES)
_REJECTED = slice(_FIT.stop, _FIT.stop + _AXES)
_EACH_AXIS = np.arange(_AXES)
_SIZE = _REJECTED.stop


# The frame intervals take a dozen distinct values (the capture times'
# rounding), so the per-interval matrices are computed once each. They
# are shared: read-only.
@functools.lru_cache(maxsize=256)
def singer_transition(dt: float, tau: float) -> np.ndarray:
    """Singer model over dt (s): the acceleration decays with time constant
    tau (s), so a long gap in the frames does not extrapolate it for
    long."""
    decay = np.exp(-dt / tau)
    F = np.array([
        [1.0, dt, tau * tau * (decay - 1.0 + dt / tau)],
        [0.0, 1.0, tau * (1.0 - decay)],
        [0.0, 0.0, decay]])
    F.setflags(write=False)
    return F


@functools.lru_cache(maxsize=256)
def white_jerk_noise(dt: float) -> np.ndarray:
    """(3, 3): unit white-jerk noise integrated over dt (s)."""
    Q = np.array([
        [dt**5 / 20, dt**4 / 8, dt**3 / 6],
        [dt**4 / 8, dt**3 / 3, dt**2 / 2],
        [dt**3 / 6, dt**2 / 2, dt]])
    Q.setflags(write=False)
    return Q


class QuadrotorStateEstimator(LeafSystem):
    """Kalman filter per pose axis (Singer acceleration model), on mocap
    frames.

    .. pydrake_system::

        name: QuadrotorStateEstimator
        input_ports:
        - quadrotor_pose
        output_ports:
        - estimated_state
        - measurement_time

    At each mocap frame it takes ``quadrotor_pose`` (the QuadrotorPose
    layout of signals.py, after the mocap latency) and updates six
    independent filters (x, y, z, phi, theta, psi) with state [value,
    rate, acceleration]; the acceleration is a first-order Gauss-Markov
    process (time constant acceleration_time_constant) driven by jerk
    noise (position/attitude_process_noise); angles are kept in [-pi, pi).
    Frames marked invalid, non-finite values, and innovations beyond
    gate_sigmas standard deviations are not used (the filter predicts
    through them). Each axis also keeps its estimate without the last
    frame it took: a frame rejected that this one fits within the gate,
    and better than that frame fitted it, shows that frame to have been
    the outlier (one let in by a gate that a gap had widened, whose rate
    kick then rejected every true frame), so the axis rolls it back and
    takes the new one. After 20 rejected frames in a row an axis restarts
    from the measurement. ``estimated_state`` (the QuadrotorState layout:
    pose, then rates) is the estimate predicted from the last frame's
    capture time to the current time, which also makes up for the mocap
    latency. Before the first frame it is the quadrotor at rest at its
    initial position. ``measurement_time`` is the capture time (s) of the
    last frame used (-1 before the first): how long the estimate has been
    dead-reckoned.
    """

    def __init__(self, quadrotor: QuadrotorParams, mocap: MocapParams,
                 estimator: EstimatorParams):
        super().__init__()
        self._measurement_variance = np.array(
            [mocap.position_noise**2] * 3 + [mocap.attitude_noise**2] * 3)
        # Keep the filter well posed for noise-free measurements.
        self._measurement_variance = np.maximum(self._measurement_variance,
                                                1e-12)
        self._jerk_density = np.array(
            [estimator.position_process_noise] * 3
            + [estimator.attitude_process_noise] * 3)
        self._gate = estimator.gate_sigmas
        self._tau = estimator.acceleration_time_constant
        initial = np.zeros(_SIZE)
        initial[_TIME] = -1.0
        means = np.zeros((2, _AXES, 3))
        means[:, :3, 0] = quadrotor.initial_position
        initial[_MEANS] = means.ravel()
        self._index = self.DeclareDiscreteState(BasicVector(initial))
        self.quadrotor_pose_port = self.DeclareVectorInputPort(
            "quadrotor_pose", size(QuadrotorPose))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / mocap.rate, 0.0,
                                                self._update)
        self.estimated_state_port = self.DeclareVectorOutputPort(
            "estimated_state", size(QuadrotorState), self._calc_estimate,
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()})
        self.measurement_time_port = self.DeclareVectorOutputPort(
            "measurement_time", 1, self._calc_measurement_time,
            prerequisites_of_calc={self.xd_ticket()})

    def _process_noise(self, dt: float) -> np.ndarray:
        """(6, 3, 3): white-jerk noise integrated over dt."""
        return self._jerk_density[:, None, None] * white_jerk_noise(dt)

    def _innovation(self, mean, cov, z, usable):
        """(innovation, its variance) of frame values z per axis, for
        means (..., _AXES, 3) and covariances (..., _AXES, 3, 3)."""
        innovation = np.where(usable, z, 0.0) - mean[..., 0]
        innovation[..., _ANGLES] = wrap_angle(innovation[..., _ANGLES])
        return innovation, cov[..., 0, 0] + self._measurement_variance

    def filter_step(self, x: np.ndarray, pose) -> np.ndarray:
        """The discrete state after processing one `pose` frame."""
        x = x.copy()
        frame = QuadrotorPose(np.asarray(pose))
        t, last = frame.time, x[_TIME]
        if frame.valid != 1.0 or not t > last:
            return x
        z = frame[POSE_VALUES]
        usable = np.isfinite(z)
        means = x[_MEANS].reshape(2, _AXES, 3)
        covs = x[_COVARIANCES].reshape(2, _AXES, 3, 3)
        if last < 0:  # first frame: start from it where it is usable
            # Unusable axes keep the wide prior (they were not measured).
            covs = np.repeat(_WIDE_PRIOR[None, None], 2 * _AXES,
                             axis=0).reshape(2, _AXES, 3, 3)
            means = means.copy()
            innovation, S = self._innovation(means[0], covs[0], z, usable)
            fit = innovation**2 / S
            self._restart(means[0], covs[0], z, usable)
            rejected = np.zeros(_AXES)
        else:
            # Both estimates predicted at once, then the innovations.
            F = singer_transition(t - last, self._tau)
            means = means @ F.T
            covs = F @ covs @ F.T + self._process_noise(t - last)
            innovations, variances = self._innovation(means, covs, z,
                                                      usable)
            fits = innovations**2 / variances
            gate = self._gate**2
            accept = usable & (fits[0] <= gate)
            # A frame rejected here that the estimate without the last
            # frame taken fits better than that frame fitted: that frame
            # was the outlier (one accepted while a gap had widened the
            # gate), so the axis rolls it back and takes this one.
            roll_back = usable & ~accept & (fits[1] <= gate) \
                & (fits[1] < x[_FIT])
            prior = roll_back.astype(np.intp), _EACH_AXIS
            prior_mean, prior_cov = means[prior], covs[prior]
            innovation, S = innovations[prior], variances[prior]
            taken = accept | roll_back
            # The gain of the rejected axes is zero: they only predict.
            gain = prior_cov[:, :, 0] * (taken / S)[:, None]
            means[0] = prior_mean + gain * innovation[:, None]
            covs[0] = prior_cov - gain[:, :, None] * prior_cov[:, None, 0, :]
            rejected = np.where(taken, 0.0, x[_REJECTED] + usable)
            lost = rejected >= _REINITIALISE_AFTER
            if lost.any():
                self._restart(means[0], covs[0], z, lost)
                rejected[lost] = 0.0
                taken |= lost
            means[1][taken] = prior_mean[taken]
            covs[1][taken] = prior_cov[taken]
            fit = np.where(taken, fits[prior], x[_FIT])
        means[:, _ANGLES, 0] = wrap_angle(means[:, _ANGLES, 0])
        x[_TIME] = t
        x[_MEANS] = means.ravel()
        x[_COVARIANCES] = covs.ravel()
        x[_FIT] = fit
        x[_REJECTED] = rejected
        return x

    def _restart(self, mean, cov, z, axes):
        """Restarts `axes` (bool, (6,)) of mean and cov in place at the
        measurement z, at rest."""
        mean[axes] = 0.0
        mean[axes, 0] = z[axes]
        cov[axes] = _WIDE_PRIOR
        cov[axes, 0, 0] = self._measurement_variance[axes]

    def _update(self, context, discrete_state):
        discrete_state.set_value(self.filter_step(
            context.get_discrete_state(self._index).CopyToVector(),
            self.quadrotor_pose_port.Eval(context)))

    def estimate(self, x: np.ndarray, t: float) -> np.ndarray:
        """The 12-state estimate at time t from discrete state x."""
        mean = x[_MEAN].reshape(_AXES, 3)
        dt = max(t - x[_TIME], 0.0) if x[_TIME] >= 0 else 0.0
        predicted = mean @ singer_transition(dt, self._tau).T
        pose = predicted[:, 0]
        pose[_ANGLES] = wrap_angle(pose[_ANGLES])
        return np.concatenate([pose, predicted[:, 1]])

    def _calc_measurement_time(self, context, output):
        output.SetFromVector(
            [context.get_discrete_state(self._index).GetAtIndex(_TIME)])

    def _calc_estimate(self, context, output):
        output.SetFromVector(self.estimate(
            context.get_discrete_state(self._index).CopyToVector(),
            context.get_time()))
