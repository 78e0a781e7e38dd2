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
from quadbat_drake.signals import (
    BALL_POSITION,
    POSE_VALUES,
    QUADROTOR_POSE,
    BallState,
    QuadrotorPose,
    QuadrotorState,
    size,
    zeros,
)

_STRAY_HEIGHT = (0.0, 2.5)  # m, z range of stray points
_QUADROTOR_STREAM, _BALL_STREAM, _STRAY_STREAM, _FAULT_STREAM = 0, 1, 2, 3
# the pose streams of a second vehicle and on: _VEHICLE_STREAM + its index
# (beyond the world's draw, world.WORLD_STREAM)
_VEHICLE_STREAM = 10
NOISE_BLOCK = 200  # frames whose random numbers are drawn together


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


class _NoiseBlock:
    """Every random number of frames [block, block + 1) * NOISE_BLOCK,
    drawn from generators seeded with (seed, stream, block): frame k's
    noise is row k % NOISE_BLOCK. A frame's noise depends on the seed and
    the frame number alone, not on the run's duration. Each of `vehicles`
    vehicles' poses has its own stream (the first _QUADROTOR_STREAM)."""

    def __init__(self, params: MocapParams, seed: int, block: int,
                 vehicles: int = 1):
        frames = NOISE_BLOCK
        self.pose_dropout, self.pose_noise = [], []
        for i in range(vehicles):
            rng = np.random.default_rng([
                seed, _VEHICLE_STREAM + i if i else _QUADROTOR_STREAM, block])
            self.pose_dropout.append(rng.random(frames))
            self.pose_noise.append(np.concatenate([
                rng.normal(0.0, params.position_noise, (frames, 3)),
                rng.normal(0.0, params.attitude_noise, (frames, 3))], axis=1))
        rng = np.random.default_rng([seed, _BALL_STREAM, block])
        self.ball_dropout = rng.random(frames)
        self.ball_noise = rng.normal(0.0, params.ball_noise(), (frames, 3))
        counts = rng.poisson(params.reflections_per_frame, frames)
        self.reflection_start = np.concatenate([[0], np.cumsum(counts)])
        self.reflections = _stray_points(rng, params, int(counts.sum()))
        # Sorting uniform keys gives each frame's random point order.
        self.order_keys = rng.random(
            (frames, params.static_markers + int(counts.max(initial=0)) + 1))
        rng = np.random.default_rng([seed, _FAULT_STREAM, block])
        self.fault = rng.random((frames, 3))  # NaN, inf, outlier draws
        direction = rng.normal(size=(frames, 3))
        self.outlier_direction = direction / np.linalg.norm(
            direction, axis=1, keepdims=True)


def static_markers(params: MocapParams, seed: int) -> np.ndarray:
    """The static markers' positions (static_markers, 3) m for `seed`."""
    rng = np.random.default_rng([seed, _STRAY_STREAM])
    return _stray_points(rng, params, params.static_markers)


class MocapSensor(LeafSystem):
    """Vicon-like capture of the quadrotors and the ball.

    .. pydrake_system::

        name: MocapSensor
        input_ports:
        - quadrotor_state
        - ball_state
        output_ports:
        - quadrotor_pose
        - points

    Every 1/rate s it captures a frame: ``quadrotor_pose`` (the
    QuadrotorPose layout, signals.py) is [valid, capture time (s), x, y, z
    (m), phi, theta, psi (rad)] with Gaussian noise (position_noise,
    attitude_noise), valid = 0 when the quadrotor was dropped from the
    frame (dropout_probability). ``points`` is a
    PointFrame: the ball's position with ball_noise() (unless dropped),
    the static markers, and a Poisson number of reflections anywhere in the
    scene, shuffled. MocapFaults can corrupt frames on purpose (NaN or inf
    in one pose value and the ball point, a jump of the ball point, a
    burst of empty frames). With several `vehicles` (their names; default
    the one "quadrotor"), each has its input ``<vehicle>_state`` and its
    output ``<vehicle>_pose``, with noise and dropouts of its own (the
    faults' draws alike). The seed is a numeric parameter (set_seed);
    each frame's random numbers come from generators seeded with (seed,
    stream, frame // NOISE_BLOCK), so a run is a function of the Context
    alone, whatever its duration. Latency is added downstream
    (DiscreteTimeDelay).
    """

    def __init__(self, params: MocapParams, seed: int = 0,
                 vehicles=("quadrotor",)):
        super().__init__()
        self.vehicles = tuple(vehicles)
        self.params = params
        self._period = 1.0 / params.rate
        self.default_seed = seed
        self._seed_index = self.DeclareNumericParameter(BasicVector([seed]))
        # A memo of the pure function (seed, block) -> _NoiseBlock, for the
        # seed of the latest run only.
        self._memo_seed, self._blocks, self._markers = None, {}, None
        self.vehicle_state_ports = [
            self.DeclareVectorInputPort(f"{name}_state",
                                        size(QuadrotorState))
            for name in self.vehicles]
        self.ball_state_port = self.DeclareVectorInputPort(
            "ball_state", size(BallState))
        self._pose_indices = [
            self.DeclareDiscreteState(BasicVector(np.zeros(
                size(QuadrotorPose)))) for _ in self.vehicles]
        # Stamped before any capture, so the first real frame is newer.
        self._points_index = self.DeclareAbstractState(AbstractValue.Make(
            PointFrame(-1.0, np.zeros((0, 3)))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            self._period, 0.0, self._capture)
        for name, index in zip(self.vehicles, self._pose_indices):
            self.DeclareStateOutputPort(f"{name}_pose",
                                        DiscreteStateIndex(index))
        self.points_port = self.DeclareAbstractOutputPort(
            "points", lambda: AbstractValue.Make(
                PointFrame(0.0, np.zeros((0, 3)))),
            self._calc_points,
            prerequisites_of_calc={
                self.abstract_state_ticket(self._points_index)})

    def set_seed(self, context, seed: int) -> None:
        """Sets the seed of every random number of the run."""
        context.get_mutable_numeric_parameter(self._seed_index).SetAtIndex(
            0, float(seed))

    def seed(self, context) -> int:
        """The seed held in `context`."""
        return int(context.get_numeric_parameter(self._seed_index)[0])

    def _noise(self, seed: int, frame: int):
        """(noise block of `frame`, row of `frame` in it, static
        markers)."""
        if seed != self._memo_seed:
            self._memo_seed, self._blocks = seed, {}
            self._markers = static_markers(self.params, seed)
        block, row = divmod(frame, NOISE_BLOCK)
        if block not in self._blocks:
            self._blocks[block] = _NoiseBlock(self.params, seed, block,
                                              len(self.vehicles))
        return self._blocks[block], row, self._markers

    def capture(self, t: float, quadrotor_state, ball_state,
                seed: int | None = None):
        """(pose vector, PointFrame) of the frame captured at time t with
        `seed` (default: the one the sensor was built with), of a sensor
        of one vehicle."""
        poses, points = self.capture_all(t, [quadrotor_state], ball_state,
                                         seed)
        return poses[0], points

    def capture_all(self, t: float, vehicle_states, ball_state,
                    seed: int | None = None):
        """([pose vector of each vehicle], PointFrame) of the frame
        captured at time t of the vehicles in `vehicle_states` (one
        QuadrotorState each, in the order of `vehicles`) and the ball,
        with `seed` (default: the one the sensor was built with)."""
        seed = self.default_seed if seed is None else seed
        p = self.params
        frame = int(round(t / self._period))
        if frame < 0:
            raise ValueError(f"mocap frame at t = {t} s is before the start")
        noise, row, markers = self._noise(seed, frame)
        faults = p.faults
        poses = [zeros(QuadrotorPose) for _ in vehicle_states]
        for pose in poses:
            pose.time = t
        if faults.blackout_start <= t < (faults.blackout_start
                                         + faults.blackout_duration):
            return [pose[:] for pose in poses], PointFrame(
                t, np.zeros((0, 3)))
        nan, inf, outlier = noise.fault[row] < [
            faults.nan_probability, faults.inf_probability,
            faults.outlier_probability]
        corrupt = np.nan if nan else np.inf if inf else None
        for i, (pose, state) in enumerate(zip(poses, vehicle_states)):
            if noise.pose_dropout[i][row] >= p.dropout_probability:
                pose.valid = 1.0
                pose[POSE_VALUES] = np.asarray(state)[QUADROTOR_POSE] \
                    + noise.pose_noise[i][row]
                if corrupt is not None:
                    pose[POSE_VALUES][frame % 6] = corrupt
        start, stop = noise.reflection_start[row:row + 2]
        points = [markers, noise.reflections[start:stop]]
        if noise.ball_dropout[row] >= p.dropout_probability:
            ball = np.asarray(ball_state)[BALL_POSITION] \
                + noise.ball_noise[row]
            if outlier:
                ball = ball + faults.outlier_distance \
                    * noise.outlier_direction[row]
            if corrupt is not None:
                ball[frame % 3] = corrupt
            points.append(ball[None])
        points = np.concatenate(points)
        order = np.argsort(noise.order_keys[row, :len(points)])
        return [pose[:] for pose in poses], PointFrame(t, points[order])

    def _capture(self, context, state):
        poses, points = self.capture_all(
            context.get_time(),
            [port.Eval(context) for port in self.vehicle_state_ports],
            self.ball_state_port.Eval(context), self.seed(context))
        for index, pose in zip(self._pose_indices, poses):
            state.get_mutable_discrete_state(index).SetFromVector(pose)
        state.get_mutable_abstract_state(self._points_index).set_value(
            points)

    def _calc_points(self, context, output):
        output.set_value(context.get_abstract_state(
            self._points_index).get_value())
