"""The motion-capture system: noisy, sampled, sometimes blind, and seeing
more points than the ball."""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    DiscreteStateIndex,
    LeafSystem,
)

from quadbat_drake.scenario import MocapParams

# Layout of the `quadrotor_pose` output.
POSE_VALID = 0  # 1 when the quadrotor was seen in this frame, else 0
POSE_TIME = 1  # s, capture time of the frame
POSE = slice(2, 8)  # [x, y, z (m), phi, theta, psi (rad)]
POSE_SIZE = 8

_STRAY_HEIGHT = (0.0, 2.5)  # m, z range of stray points
_QUADROTOR_STREAM, _BALL_STREAM, _STRAY_STREAM, _FAULT_STREAM = 0, 1, 2, 3


@dataclass(frozen=True)
class PointFrame:
    """One frame of unlabelled points: the ball's marker, if it was seen,
    among static markers and reflections, in random order."""
    capture_time: float  # s
    points: np.ndarray  # (K, 3) m, inertial frame

    def __deepcopy__(self, memo):
        return self  # immutable: the Context's copies can share it


def _stray_points(rng, params: MocapParams, count: int) -> np.ndarray:
    spread = params.stray_spread
    low = np.array([-spread, -spread, _STRAY_HEIGHT[0]])
    high = np.array([spread, spread, _STRAY_HEIGHT[1]])
    return rng.uniform(low, high, size=(count, 3))


class _NoiseTables:
    """Every random number of frames 0..frames-1, drawn up front from
    generators seeded with (seed, stream): frame k's noise is row k."""

    def __init__(self, params: MocapParams, seed: int, frames: int):
        rng = np.random.default_rng([seed, _QUADROTOR_STREAM])
        self.pose_dropout = rng.random(frames)
        self.pose_noise = np.concatenate([
            rng.normal(0.0, params.position_noise, (frames, 3)),
            rng.normal(0.0, params.attitude_noise, (frames, 3))], axis=1)
        rng = np.random.default_rng([seed, _BALL_STREAM])
        self.ball_dropout = rng.random(frames)
        self.ball_noise = rng.normal(0.0, params.position_noise, (frames, 3))
        counts = rng.poisson(params.reflections_per_frame, frames)
        self.reflection_start = np.concatenate([[0], np.cumsum(counts)])
        self.reflections = _stray_points(rng, params, int(counts.sum()))
        # Sorting uniform keys gives each frame's random point order.
        self.order_keys = rng.random(
            (frames, params.static_markers + int(counts.max(initial=0)) + 1))
        rng = np.random.default_rng([seed, _STRAY_STREAM])
        self.static_markers = _stray_points(rng, params,
                                            params.static_markers)
        rng = np.random.default_rng([seed, _FAULT_STREAM])
        self.fault = rng.random((frames, 3))  # NaN, inf, outlier draws
        direction = rng.normal(size=(frames, 3))
        self.outlier_direction = direction / np.linalg.norm(
            direction, axis=1, keepdims=True)
        self.frames = frames


class MocapSensor(LeafSystem):
    """Vicon-like capture of the quadrotor and the ball.

    .. pydrake_system::

        name: MocapSensor
        input_ports:
        - quadrotor_state
        - ball_state
        output_ports:
        - quadrotor_pose
        - points

    Every 1/rate s it captures a frame: ``quadrotor_pose`` is [valid,
    capture time (s), x, y, z (m), phi, theta, psi (rad)] with Gaussian
    noise (position_noise, attitude_noise), valid = 0 when the quadrotor
    was dropped from the frame (dropout_probability). ``points`` is a
    PointFrame: the ball's position with position_noise (unless dropped),
    the static markers, and a Poisson number of reflections anywhere in the
    scene, shuffled. MocapFaults can corrupt frames on purpose (NaN or inf
    in one pose value and the ball point, a jump of the ball point, a
    burst of empty frames). The random numbers of every frame up to
    `duration` s
    are drawn at construction from generators seeded with (seed, stream),
    so a run is a function of the seed and the Context alone. Latency is
    added downstream (DiscreteTimeDelay).
    """

    def __init__(self, params: MocapParams, seed: int, duration: float):
        super().__init__()
        self.params = params
        self._period = 1.0 / params.rate
        self._noise = _NoiseTables(
            params, seed, int(np.ceil(duration * params.rate)) + 2)
        self.static_markers = self._noise.static_markers
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", 12)
        self.ball_state_port = self.DeclareVectorInputPort("ball_state", 6)
        self._pose_index = self.DeclareDiscreteState(
            BasicVector(np.zeros(POSE_SIZE)))
        # Stamped before any capture, so the first real frame is newer.
        self._points_index = self.DeclareAbstractState(AbstractValue.Make(
            PointFrame(-1.0, np.zeros((0, 3)))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            self._period, 0.0, self._capture)
        self.quadrotor_pose_port = self.DeclareStateOutputPort(
            "quadrotor_pose", DiscreteStateIndex(self._pose_index))
        self.points_port = self.DeclareAbstractOutputPort(
            "points", lambda: AbstractValue.Make(
                PointFrame(0.0, np.zeros((0, 3)))),
            self._calc_points,
            prerequisites_of_calc={
                self.abstract_state_ticket(self._points_index)})

    def capture(self, t: float, quadrotor_state, ball_state):
        """(pose vector, PointFrame) of the frame captured at time t."""
        p, noise = self.params, self._noise
        frame = int(round(t / self._period))
        if not 0 <= frame < noise.frames:
            raise ValueError(f"mocap frame at t = {t} s is outside the "
                             "duration the sensor was built for")
        faults = p.faults
        pose = np.zeros(POSE_SIZE)
        pose[POSE_TIME] = t
        if faults.blackout_start <= t < (faults.blackout_start
                                         + faults.blackout_duration):
            return pose, PointFrame(t, np.zeros((0, 3)))
        nan, inf, outlier = noise.fault[frame] < [
            faults.nan_probability, faults.inf_probability,
            faults.outlier_probability]
        corrupt = np.nan if nan else np.inf if inf else None
        if noise.pose_dropout[frame] >= p.dropout_probability:
            pose[POSE_VALID] = 1.0
            pose[POSE] = np.asarray(quadrotor_state)[:6] \
                + noise.pose_noise[frame]
            if corrupt is not None:
                pose[POSE][frame % 6] = corrupt
        start, stop = noise.reflection_start[frame:frame + 2]
        points = [noise.static_markers, noise.reflections[start:stop]]
        if noise.ball_dropout[frame] >= p.dropout_probability:
            ball = np.asarray(ball_state)[:3] + noise.ball_noise[frame]
            if outlier:
                ball = ball + faults.outlier_distance \
                    * noise.outlier_direction[frame]
            if corrupt is not None:
                ball[frame % 3] = corrupt
            points.append(ball[None])
        points = np.concatenate(points)
        order = np.argsort(noise.order_keys[frame, :len(points)])
        return pose, PointFrame(t, points[order])

    def _capture(self, context, state):
        pose, points = self.capture(
            context.get_time(), self.quadrotor_state_port.Eval(context),
            self.ball_state_port.Eval(context))
        state.get_mutable_discrete_state(self._pose_index).SetFromVector(
            pose)
        state.get_mutable_abstract_state(self._points_index).set_value(
            points)

    def _calc_points(self, context, output):
        output.set_value(context.get_abstract_state(
            self._points_index).get_value())
