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
# Discrete state layout.
_TIME = 0  # s, capture time of the last processed frame (-1: none yet)
_MEAN = slice(1, 1 + 3 * _AXES)  # per axis [value, rate, acceleration]
_COVARIANCE = slice(_MEAN.stop, _MEAN.stop + 9 * _AXES)  # per axis 3x3
# The same without the last frame each axis took, predicted alongside.
_ALTERNATIVE_MEAN = slice(_COVARIANCE.stop, _COVARIANCE.stop + 3 * _AXES)
_ALTERNATIVE_COVARIANCE = slice(_ALTERNATIVE_MEAN.stop,
                                _ALTERNATIVE_MEAN.stop + 9 * _AXES)
# Per axis, innovation^2 / its variance of the last frame taken.
_FIT = slice(_ALTERNATIVE_COVARIANCE.stop,
             _ALTERNATIVE_COVARIANCE.stop + _AXES)
_REJECTED = slice(_FIT.stop, _FIT.stop + _AXES)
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
        mean = np.zeros((_AXES, 3))
        mean[:3, 0] = quadrotor.initial_position
        initial[_MEAN] = mean.ravel()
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
        """(innovation, its variance) of frame values z per axis."""
        innovation = np.where(usable, z, 0.0) - mean[:, 0]
        innovation[_ANGLES] = wrap_angle(innovation[_ANGLES])
        return innovation, cov[:, 0, 0] + self._measurement_variance

    def filter_step(self, x: np.ndarray, pose) -> np.ndarray:
        """The discrete state after processing one `pose` frame."""
        x = x.copy()
        frame = QuadrotorPose(np.asarray(pose))
        t, last = frame.time, x[_TIME]
        if frame.valid != 1.0 or not t > last:
            return x
        z = frame[POSE_VALUES]
        usable = np.isfinite(z)
        mean = x[_MEAN].reshape(_AXES, 3)
        cov = x[_COVARIANCE].reshape(_AXES, 3, 3)
        if last < 0:  # first frame: start from it where it is usable
            # Unusable axes keep the wide prior (they were not measured).
            cov = np.repeat(_WIDE_PRIOR[None], _AXES, axis=0)
            innovation, S = self._innovation(mean, cov, z, usable)
            fit = innovation**2 / S
            alternative_mean, alternative_cov = mean.copy(), cov.copy()
            self._restart(mean, cov, z, usable)
            rejected = np.zeros(_AXES)
        else:
            F = singer_transition(t - last, self._tau)
            Q = self._process_noise(t - last)
            mean, cov = mean @ F.T, F @ cov @ F.T + Q
            alternative_mean = x[_ALTERNATIVE_MEAN].reshape(_AXES, 3) @ F.T
            alternative_cov = F @ x[_ALTERNATIVE_COVARIANCE].reshape(
                _AXES, 3, 3) @ F.T + Q
            innovation, S = self._innovation(mean, cov, z, usable)
            gate = self._gate**2
            accept = usable & (innovation**2 <= gate * S)
            # A frame rejected here that the estimate without the last
            # frame taken fits better than that frame fitted: that frame
            # was the outlier (one accepted while a gap had widened the
            # gate), so the axis rolls it back and takes this one.
            other, other_S = self._innovation(alternative_mean,
                                              alternative_cov, z, usable)
            other_fit = other**2 / other_S
            roll_back = usable & ~accept & (other_fit <= gate) \
                & (other_fit < x[_FIT])
            prior_mean = np.where(roll_back[:, None], alternative_mean, mean)
            prior_cov = np.where(roll_back[:, None, None], alternative_cov,
                                 cov)
            innovation = np.where(roll_back, other, innovation)
            S = np.where(roll_back, other_S, S)
            taken = accept | roll_back
            # The gain of the rejected axes is zero: they only predict.
            gain = prior_cov[:, :, 0] * (taken / S)[:, None]
            mean = prior_mean + gain * innovation[:, None]
            cov = prior_cov - gain[:, :, None] * prior_cov[:, None, 0, :]
            rejected = np.where(taken, 0.0, x[_REJECTED] + usable)
            lost = rejected >= _REINITIALISE_AFTER
            self._restart(mean, cov, z, lost)
            rejected[lost] = 0.0
            taken |= lost
            alternative_mean = np.where(taken[:, None], prior_mean,
                                        alternative_mean)
            alternative_cov = np.where(taken[:, None, None], prior_cov,
                                       alternative_cov)
            fit = np.where(taken, innovation**2 / S, x[_FIT])
        mean[_ANGLES, 0] = wrap_angle(mean[_ANGLES, 0])
        alternative_mean[_ANGLES, 0] = wrap_angle(alternative_mean[_ANGLES, 0])
        x[_TIME] = t
        x[_MEAN] = mean.ravel()
        x[_COVARIANCE] = cov.ravel()
        x[_ALTERNATIVE_MEAN] = alternative_mean.ravel()
        x[_ALTERNATIVE_COVARIANCE] = alternative_cov.ravel()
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
