"""Algorithm 1: tracking free-flying balls in unlabelled mocap points,
identifying each ball's drag coefficient, and predicting where and when
the tracked ball crosses the batting plane."""

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from scipy.spatial.distance import cdist

from quadbat_drake.plants.ball_model import (
    drag_coefficient_jacobian,
    drag_components,
    drag_constant,
    drag_jacobian_rows,
    predict_plane_crossing,
    with_drag_coefficient,
)
from quadbat_drake.scenario import (
    GRAVITY,
    BallParams,
    EstimatorParams,
    MocapParams,
)
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    ESTIMATE_STATE,
    ESTIMATE_STD,
    PREDICTION_POSITION,
    PREDICTION_VELOCITY,
    BallEstimate,
    Prediction,
    size,
    zeros,
)

# A Trajectory's mean: [p, v] (the BallState layout), then the drag
# coefficient C_d (Eq. 31) identified along with them.
DRAG_COEFFICIENT = 6
TRAJECTORY_SIZE = 7

_I3 = np.eye(3)
# White-acceleration process noise over dt: q [[dt^3/3 I, dt^2/2 I],
# [dt^2/2 I, dt I]] on [p, v], from these constant masks; none on C_d.
_POSITION_BLOCK, _CROSS_BLOCKS, _VELOCITY_BLOCK = (
    np.pad(np.kron(mask, _I3), (0, 1)) for mask in (
        [[1.0, 0.0], [0.0, 0.0]], [[0.0, 1.0], [1.0, 0.0]],
        [[0.0, 0.0], [0.0, 1.0]]))
# m: a confirmed trajectory this far from where it started is a ball in
# flight even while slower than min_ball_speed (through its apex); a
# static marker's jitter, a few noise sigmas, never takes it there.
FLOWN_DISTANCE = 0.05
# With learn_drag, the variance a carried C_d gains from one flight to the
# next, relative to the model's C_d squared: a little room to adapt.
DRAG_DRIFT = 0.02
# Gauss-Legendre nodes and weights on [0, 1], for the crossing's
# sensitivity to C_d (5 nodes: within 0.1% of 16 on the paper's throw).
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(5)
_NODES, _WEIGHTS = 0.5 * (_NODES + 1.0), 0.5 * _WEIGHTS


# The frame intervals take a few distinct values, so Q is computed once
# for each; shared, read-only.
@functools.lru_cache(maxsize=256)
def white_acceleration_noise(dt: float) -> np.ndarray:
    """(7, 7): unit white-acceleration noise on [p, v] over dt (s)."""
    Q = (dt**3 / 3 * _POSITION_BLOCK + dt**2 / 2 * _CROSS_BLOCKS
         + dt * _VELOCITY_BLOCK)
    Q.setflags(write=False)
    return Q


@dataclass(frozen=True)
class Trajectory:
    """One tracked point (Algorithm 1's T_l) with its EKF on Eq. 31."""
    label: int
    time: float  # s, capture time of the last update
    mean: np.ndarray  # [p, v, C_d]: BallState, then DRAG_COEFFICIENT
    covariance: np.ndarray  # 7x7
    samples: int  # k of Algorithm 1
    missing: int  # MissingCount
    origin: np.ndarray  # m, the point it started from


@dataclass(frozen=True)
class TrackerState:
    """Everything Algorithm 1 carries from one frame to the next."""
    time: float  # s, capture time of the last frame processed (-1: none)
    previous_points: np.ndarray  # P_{i-1}, (K, 3)
    trajectories: tuple  # of Trajectory
    next_label: int = 0
    # (mean, variance) of the C_d a new trajectory starts from (learn_drag)
    drag_prior: tuple | None = None

    def __deepcopy__(self, memo):
        return self  # immutable: the Context's copies can share it


def crossing_prediction(mean, covariance, time: float, height: float,
                        ball: BallParams) -> np.ndarray:
    """The `prediction` vector for a ball state at `time` s: Eq. 31
    propagated to the batting plane z = height (m), and the uncertainty of
    the crossing from a linearisation.

    `mean` is [p, v] with a 6x6 `covariance`, flown with `ball`'s drag
    coefficient, or a Trajectory's [p, v, C_d] with its 7x7 covariance,
    flown with C_d (with_drag_coefficient). The sensitivities to [p, v]
    are the drag-free ones; the one to C_d is the displacement its drag
    makes by the crossing, the integral over s of (tc - s) d(a)/d(C_d)
    (Gauss-Legendre, the velocity interpolated linearly from the start
    to the crossing; drag's damping of that displacement is left out, as
    for [p, v]), and the crossing time's shift from its z part. On the
    paper's throw at 0.3 s these are within 4% (horizontal) and 10%
    (time) of finite differences of predict_plane_crossing."""
    prediction = zeros(Prediction)
    identified = len(mean) > DRAG_COEFFICIENT
    if identified:
        ball = with_drag_coefficient(ball, mean[DRAG_COEFFICIENT])
    crossing = predict_plane_crossing(mean[BALL_POSITION],
                                      mean[BALL_VELOCITY], height, ball)
    if crossing is None:
        return prediction[:]
    tc, vz = crossing.time, crossing.velocity[2]
    # d(tc)/d[z0, vz0] from z0 + vz0 t - g t^2 / 2 = height.
    dt_dz, dt_dvz = -1.0 / vz, -tc / vz
    J = np.zeros((3, len(mean)))  # rows: x_c, y_c, t_c
    if identified:
        # d(p(tc))/d(C_d) at the undisturbed crossing time, then the shift
        # of the crossing time that the change of z makes.
        v0 = mean[BALL_VELOCITY]
        velocities = v0 + np.multiply.outer(_NODES, crossing.velocity - v0)
        dp = (tc * tc) * (_WEIGHTS * (1.0 - _NODES)) @ \
            drag_coefficient_jacobian(velocities, ball)
        J[:2, DRAG_COEFFICIENT] = dp[:2] + crossing.velocity[:2] * (
            dt_dz * dp[2])
        J[2, DRAG_COEFFICIENT] = dt_dz * dp[2]
    for row, axis in ((0, 0), (1, 1)):
        J[row, axis] = 1.0
        J[row, 3 + axis] = tc
        J[row, 2] = crossing.velocity[axis] * dt_dz
        J[row, 5] = crossing.velocity[axis] * dt_dvz
    J[2, 2], J[2, 5] = dt_dz, dt_dvz
    sigma = J @ covariance @ J.T
    prediction.valid = 1.0
    prediction.time = time + tc
    prediction[PREDICTION_POSITION] = crossing.position
    prediction[PREDICTION_VELOCITY] = crossing.velocity
    prediction.position_std = np.sqrt(sigma[0, 0] + sigma[1, 1])
    prediction.time_std = np.sqrt(sigma[2, 2])
    return prediction[:]


class BallTracker(LeafSystem):
    """Algorithm 1 with an extended Kalman filter on Eq. 31 that identifies
    each ball's drag coefficient.

    .. pydrake_system::

        name: BallTracker
        input_ports:
        - points
        output_ports:
        - ball_estimate
        - prediction

    For each new frame of ``points`` (a PointFrame, after the mocap
    latency; non-finite points are dropped):

    1. every trajectory is predicted to the frame (EKF on [p, v, C_d],
       Eq. 31 with the trajectory's own drag coefficient C_d) and, most
       samples first, takes the nearest point inside its gate
       (gate_sigmas in the innovation's Mahalanobis distance); one that
       finds none counts a missed frame and is removed after more than
       max_missed_frames (lines 6-17);
    2. a remaining point that lies in the annulus Gamma of some point of
       the previous frame, between min_ball_speed and max_ball_speed times
       the frame interval away (S_{i-1} with P_i, lines 3-4), is
       free-flying: it starts a new trajectory, its velocity from that
       pair (line 5) and its C_d from the prior, unless a point of the
       previous frame lies inside the annulus's inner radius (it stayed:
       a static marker, even one with another marker in its annulus).
       Reflections rarely pair up and die unconfirmed.

    C_d is a state of the filter: its prior is the model's
    ``ball.drag_coefficient`` with standard deviation
    ``estimator.drag_coefficient_std`` times it (0: the model's drag is
    taken as known, and the filter is the 6-state one on [p, v]), and it
    has no random walk: C_d is a property of the ball, constant over a
    flight of about a second, and each new trajectory starts again from
    the prior, so there is nothing to forget. With `learn_drag` (juggling
    one ball), a new trajectory starts instead from the C_d of the chosen
    trajectory, or of the last one chosen, its variance grown by
    (DRAG_DRIFT times the model's C_d)^2: each flight refines the last
    one's estimate. The white acceleration noise
    (ball_process_noise) already stands for the forces Eq. 31 leaves out,
    and so bounds how much the positions say about C_d. The positions
    show only Eq. 31's k = C_d rho S / (2 m): the C_d identified is the
    one that gives the ball's k with ``ball``'s radius, mass and air
    density (a world ball 3% lighter shows as a C_d 3% higher).

    The chosen trajectory is the confirmed one (at least confirm_samples
    samples, moving at least min_ball_speed or FLOWN_DISTANCE from where
    it started: a ball keeps its trajectory through its apex) with the
    most samples.
    ``ball_estimate`` is its state now and its C_d, with their standard
    deviations (the BallEstimate layout, signals.py), and ``prediction``
    its batting time and point with their uncertainty (the Prediction
    layout, line 18), flown with that C_d; both are zero (invalid) while
    no trajectory is confirmed. The prediction is worked out when a
    consumer evaluates it, for the chosen trajectory only.
    """

    def __init__(self, ball: BallParams, batting_height: float,
                 mocap: MocapParams, estimator: EstimatorParams, *,
                 learn_drag: bool = False):
        super().__init__()
        self._params = estimator
        self._learn_drag = learn_drag
        self._drag_drift = ((DRAG_DRIFT * ball.drag_coefficient)**2
                            if estimator.drag_coefficient_std > 0 else 0.0)
        self._ball = ball
        # Eq. 31's drag is linear in C_d: the drag constant of C_d = 1,
        # scaled by each trajectory's C_d.
        self._unit_drag_constant = drag_constant(
            dataclasses.replace(ball, drag_coefficient=1.0))
        self._elementwise = ball.drag_law == "elementwise"
        self._drag_variance = (estimator.drag_coefficient_std
                               * ball.drag_coefficient)**2
        self._height = batting_height
        self._measurement_variance = max(mocap.ball_noise()**2, 1e-12)
        initial = TrackerState(-1.0, np.zeros((0, 3)), ())
        self._index = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.points_port = self.DeclareAbstractInputPort(
            "points", AbstractValue.Make(PointFrame(0.0, np.zeros((0, 3)))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / mocap.rate, 0.0, self._update)
        prerequisites = {self.abstract_state_ticket(self._index),
                         self.time_ticket()}
        self.ball_estimate_port = self.DeclareVectorOutputPort(
            "ball_estimate", size(BallEstimate), self._calc_estimate,
            prerequisites_of_calc=prerequisites)
        self.prediction_port = self.DeclareVectorOutputPort(
            "prediction", size(Prediction), self._calc_prediction,
            prerequisites_of_calc=prerequisites)

    def tracker_state(self, context) -> TrackerState:
        """The TrackerState held in `context`."""
        return context.get_abstract_state(self._index).get_value()

    # EKF on Eq. 31, state [p, v, C_d]: one midpoint step, a = C_d b(v) - g
    # z with b = d(a)/d(C_d), in plain floats (the matrices are 7x7).
    def _predict(self, mean, covariance, dt):
        px, py, pz, vx, vy, vz, c = mean.tolist()
        h = 0.5 * dt
        k, elementwise = self._unit_drag_constant, self._elementwise
        bx, by, bz = drag_components(vx, vy, vz, k, elementwise)
        mx = vx + h * (c * bx)
        my = vy + h * (c * by)
        mz = vz + h * (c * bz - GRAVITY)
        bx, by, bz = drag_components(mx, my, mz, k, elementwise)
        predicted = np.array([
            px + dt * mx, py + dt * my, pz + dt * mz,
            vx + dt * (c * bx), vy + dt * (c * by),
            vz + dt * (c * bz - GRAVITY), c])
        (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = \
            drag_jacobian_rows(mx, my, mz, k, elementwise)
        f, g = dt * c, 0.5 * dt * dt
        F = np.array([
            [1.0, 0.0, 0.0, dt, 0.0, 0.0, g * bx],
            [0.0, 1.0, 0.0, 0.0, dt, 0.0, g * by],
            [0.0, 0.0, 1.0, 0.0, 0.0, dt, g * bz],
            [0.0, 0.0, 0.0, 1.0 + f * j00, f * j01, f * j02, dt * bx],
            [0.0, 0.0, 0.0, f * j10, 1.0 + f * j11, f * j12, dt * by],
            [0.0, 0.0, 0.0, f * j20, f * j21, 1.0 + f * j22, dt * bz],
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])
        return predicted, F @ covariance @ F.T + (
            self._params.ball_process_noise * white_acceleration_noise(dt))

    def _innovation_inverse(self, covariance):
        """The inverse of the position innovation's covariance (3x3)."""
        return np.linalg.inv(covariance[:3, :3]
                             + self._measurement_variance * _I3)

    @staticmethod
    def _correct(mean, covariance, z, inverse):
        K = covariance[:, :3] @ inverse
        mean = mean + K @ (z - mean[BALL_POSITION])
        covariance = covariance - K @ covariance[:3, :]
        return mean, 0.5 * (covariance + covariance.T)

    def process_frame(self, state: TrackerState,
                      frame: PointFrame) -> TrackerState:
        """Algorithm 1 for one frame."""
        if not frame.capture_time > state.time:
            return state
        points = np.asarray(frame.points, dtype=float).reshape(-1, 3)
        points = points[np.isfinite(points).all(axis=1)]
        claimed = np.zeros(len(points), dtype=bool)
        kept = []
        for track in sorted(state.trajectories,
                            key=lambda tr: (-tr.samples, tr.label)):
            mean, cov = self._predict(track.mean, track.covariance,
                                      frame.capture_time - track.time)
            # Squared Mahalanobis distances of the points from the
            # prediction.
            inverse = self._innovation_inverse(cov)
            offsets = points - mean[BALL_POSITION]
            distances = ((offsets @ inverse) * offsets).sum(axis=1)
            distances[claimed] = np.inf
            best = int(np.argmin(distances)) if len(points) else -1
            if best >= 0 and distances[best] <= self._params.gate_sigmas**2:
                claimed[best] = True
                mean, cov = self._correct(mean, cov, points[best],
                                          inverse)
                kept.append(Trajectory(track.label, frame.capture_time,
                                       mean, cov, track.samples + 1, 0,
                                       track.origin))
            elif track.missing + 1 <= self._params.max_missed_frames:
                kept.append(dataclasses.replace(
                    track, missing=track.missing + 1))
        label = state.next_label
        prior = (self._ball.drag_coefficient, self._drag_variance)
        if self._learn_drag:
            chosen = self.chosen(TrackerState(state.time, points,
                                              tuple(kept)))
            prior = (state.drag_prior or prior) if chosen is None else (
                chosen.mean[DRAG_COEFFICIENT],
                chosen.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT]
                + self._drag_drift)
        if state.time >= 0 and len(state.previous_points):
            dt = frame.capture_time - state.time
            low = self._params.min_ball_speed * dt
            high = self._params.max_ball_speed * dt
            # Squared distances of the unclaimed points to every previous
            # point, in one call (hundreds of static markers cost little
            # more than three).
            free = np.nonzero(~claimed)[0]
            gaps = cdist(points[free], state.previous_points, "sqeuclidean")
            inside = (gaps >= low * low) & (gaps <= high * high)
            # A point that stayed (a previous point nearer than the
            # annulus) is a static marker, even when another marker lies
            # in its annulus.
            stayed = (gaps < low * low).any(axis=1)
            for row in np.nonzero(inside.any(axis=1) & ~stayed)[0]:
                i = free[row]
                origin = state.previous_points[
                    np.argmin(np.where(inside[row], gaps[row], np.inf))]
                velocity = (points[i] - origin) / dt
                # The pair's midpoint velocity, moved to this frame.
                velocity = velocity + 0.5 * dt * np.array(
                    [0.0, 0.0, -GRAVITY])
                variance = self._measurement_variance
                cov = np.diag([variance] * 3 + [2 * variance / dt**2
                                                + (GRAVITY * dt)**2] * 3
                              + [prior[1]])
                cov[:3, 3:6] = cov[3:6, :3] = np.eye(3) * variance / dt
                kept.append(Trajectory(label, frame.capture_time,
                                       np.concatenate([
                                           points[i], velocity,
                                           [prior[0]]]),
                                       cov, 2, 0, points[i]))
                label += 1
        return TrackerState(frame.capture_time, points, tuple(kept), label,
                            prior if self._learn_drag else None)

    def _update(self, context, state):
        current = self.tracker_state(context)
        updated = self.process_frame(current, self.points_port.Eval(context))
        if updated is not current:
            state.get_mutable_abstract_state(self._index).set_value(updated)

    def chosen(self, state: TrackerState) -> Trajectory | None:
        """The confirmed trajectory with the most samples, if any."""
        # A confirmed trajectory has enough samples and moves, or has
        # flown FLOWN_DISTANCE from where it started, as a ball through
        # its apex (a marker whose noise crossed the annulus stays put).
        def flying(tr):
            return (math.hypot(*tr.mean[BALL_VELOCITY].tolist())
                    >= self._params.min_ball_speed
                    or math.dist(tr.mean[BALL_POSITION].tolist(),
                                 tr.origin.tolist()) >= FLOWN_DISTANCE)
        confirmed = [tr for tr in state.trajectories
                     if tr.samples >= self._params.confirm_samples
                     and flying(tr)]
        if not confirmed:
            return None
        return min(confirmed, key=lambda tr: (-tr.samples, tr.label))

    def _now(self, context):
        track = self.chosen(self.tracker_state(context))
        if track is None:
            return None
        mean, cov = self._predict(track.mean, track.covariance,
                                  context.get_time() - track.time)
        return mean, cov

    def _calc_estimate(self, context, output):
        estimate = zeros(BallEstimate)
        now = self._now(context)
        if now is not None:
            mean, cov = now
            std = np.sqrt(np.diag(cov))
            estimate.valid = 1.0
            estimate[ESTIMATE_STATE] = mean[:DRAG_COEFFICIENT]
            estimate[ESTIMATE_STD] = std[:DRAG_COEFFICIENT]
            estimate.drag_coefficient = mean[DRAG_COEFFICIENT]
            estimate.drag_coefficient_std = std[DRAG_COEFFICIENT]
        output.SetFromVector(estimate[:])

    def _calc_prediction(self, context, output):
        now = self._now(context)
        if now is None:
            output.SetFromVector(np.zeros(size(Prediction)))
        else:
            output.SetFromVector(crossing_prediction(
                *now, context.get_time(), self._height, self._ball))
