"""Online estimate of the racket's coefficient of restitution (COR) from
the batted ball: the identification of Section 5.2 (Fig. 6), one
measurement per bat."""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from quadbat_drake.estimators.impact_reconstruction import (
    BallSample,
    closest_approach_time,
    drag_free_meeting_time,
    interpolated_quadrotor_state,
    smoothed_quadrotor_state,
)
from quadbat_drake.plants.ball_model import drag_constant_per_coefficient
from quadbat_drake.plants.racket import Racket
from quadbat_drake.scenario import (
    BallParams,
    MocapParams,
    RacketParams,
    RestitutionEstimatorParams,
)
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    ESTIMATE_STATE,
    ESTIMATE_STD,
    BallEstimate,
    QuadrotorState,
    RestitutionEstimate,
    size,
)


@dataclass(frozen=True)
class Bat:
    """One measured bat."""
    time: float  # s, impact time
    restitution: float  # COR measured
    restitution_std: float
    radial_distance: float  # m, contact point from the racket centre
    approach_speed: float  # m/s, along the normal, relative to the racket
    normal: np.ndarray  # the racket normal used (inertial frame)


@dataclass(frozen=True)
class RestitutionState:
    """Everything the estimator carries from one update to the next."""
    incoming: BallSample | None = None  # latest descending ball
    outgoing: BallSample | None = None  # latest rising ball after it
    rising_since: float = -1.0  # s, when the rising ball first showed
    # The latest estimated quadrotor states (N, 12) and their times (N,).
    quadrotor_times: np.ndarray = field(
        default_factory=lambda: np.zeros(0))
    quadrotor_states: np.ndarray = field(
        default_factory=lambda: np.zeros((0, size(QuadrotorState))))
    bats: tuple = ()  # of Bat, the latest max_bats, oldest first
    count: int = 0  # bats measured
    weight_sum: float = 0.0  # sum over the bats of 1 / std^2
    weighted_sum: float = 0.0  # ... of COR / std^2

    def __deepcopy__(self, memo):
        return self  # immutable: the Context's copies can share it


class RestitutionEstimator(LeafSystem):
    """Measures the COR of each bat from the tracked ball before and after
    it and the estimated racket motion (Section 5.2, Fig. 6).

    .. pydrake_system::

        name: RestitutionEstimator
        input_ports:
        - ball_estimate
        - quadrotor_state
        output_ports:
        - restitution

    ``ball_estimate`` is the ball tracker's (the BallEstimate layout,
    signals.py) and ``quadrotor_state`` the ground station's estimated
    state (QuadrotorState); both are sampled once per mocap frame by an
    unrestricted update on the abstract RestitutionState. The names below
    are `params`' (the scenario's restitution_estimator section).

    The tracker loses the ball at the bat (the velocity jump leaves its
    gate) and confirms the batted ball as a new trajectory some 60 ms
    later. The estimator keeps the latest descending ball (vz < 0) and the
    last history_duration s of quadrotor states. When a rising ball shows
    within capture_distance of the racket after a descending one, it is
    followed until its velocity is known to velocity_std_threshold (or for
    max_wait s), and the bat is then measured:

    1. the impact time t_i is where the descending flight, propagated
       forward, and the rising one, propagated backward (Eq. 31 with the
       drag coefficient the tracker has identified, the better known of
       the two), pass closest; they must pass within max_miss_distance;
       Drag is not negligible here: the rising ball is measured some
       0.15 s after the bat, over which drag (0.4 m/s^2 at 4.5 m/s)
       changes its velocity by about 0.06 m/s; ignoring it biased the COR
       by -0.002 (one standard deviation) on paper_experiment runs;
    2. the racket's state at t_i is the estimated pose smoothed by a
       polynomial fit over +-smoothing_window s (the state estimator's
       velocity is seven times noisier than the fit's), or interpolated
       where the history cannot be smoothed; the ball's surface must then
       touch the racket (contact_tolerance);
    3. with n the racket normal (body z, or the ball's velocity change:
       normal) and v_r the velocity of the racket's material point
       at the contact (its rotation included, Racket.point_velocity),
       e = -((v_out - v_r).n) / ((v_in - v_r).n), measured only when the
       ball approached at min_approach_speed or faster and leaves;
    4. its variance is the first-order propagation of the ball
       velocities' variances along n, of the racket velocity's and
       normal's (the smoothed_ and filtered_ standard deviations) and of
       the drag coefficient's over the propagation times. The impact
       time's uncertainty is left out: a 1 mm position error moves t_i by
       about 0.1 ms, which changes both relative speeds by about 1 mm/s.

    ``restitution`` (the RestitutionEstimate layout of signals.py) holds
    the number of bats measured, the latest bat's COR, its standard
    deviation, impact time and radial distance of its contact, and the
    inverse-variance weighted mean over all bats (the COR varies over the
    racket, Fig. 6: the mean is that of the points hit). Before the first
    bat the COR is the model's (racket.restitution, at the centre) with
    standard deviation prior_std. The latest max_bats bats are kept in
    the state (`bats`), for a Fig. 6 of the run.
    """

    def __init__(self, racket: RacketParams, ball: BallParams,
                 mocap: MocapParams, params: RestitutionEstimatorParams):
        super().__init__()
        self._params = params
        self._racket = Racket(racket)
        self._ball = ball
        self._prior = (racket.restitution, self._params.prior_std)
        self._index = self.DeclareAbstractState(
            AbstractValue.Make(RestitutionState()))
        self.ball_estimate_port = self.DeclareVectorInputPort(
            "ball_estimate", size(BallEstimate))
        self.quadrotor_state_port = self.DeclareVectorInputPort(
            "quadrotor_state", size(QuadrotorState))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            1.0 / mocap.rate, 0.0, self._update)
        self.restitution_port = self.DeclareVectorOutputPort(
            "restitution", size(RestitutionEstimate), self._calc_output,
            prerequisites_of_calc={self.abstract_state_ticket(self._index)})

    def restitution_state(self, context) -> RestitutionState:
        """The RestitutionState held in `context`."""
        return context.get_abstract_state(self._index).get_value()

    def step(self, state: RestitutionState, time: float, ball_estimate,
             quadrotor_state) -> RestitutionState:
        """The state after sampling `ball_estimate` (BallEstimate layout)
        and `quadrotor_state` (QuadrotorState) at `time` s."""
        p = self._params
        state = self._record(state, time, quadrotor_state)
        sample = _ball_sample(time, ball_estimate)
        if state.outgoing is not None:  # a batted ball is being followed
            if sample is not None and sample.velocity[2] > 0:
                state = dataclasses.replace(state, outgoing=sample)
                if not self._ready(state, time):
                    return state
            elif sample is None and time - state.rising_since < p.max_wait:
                return state
            # Measured now: known well enough, waited long enough, or the
            # ball descends again (the kept rising sample is the last).
            state = self._measured(state)
        if sample is None:
            return state
        if sample.velocity[2] < 0:
            return dataclasses.replace(state, incoming=sample)
        if (sample.velocity[2] > 0 and state.incoming is not None
                and time - state.incoming.time <= p.max_gap
                and self._near_racket(state, sample)):
            state = dataclasses.replace(state, outgoing=sample,
                                        rising_since=time)
            if self._ready(state, time):
                state = self._measured(state)
        return state

    def measure(self, state: RestitutionState) -> Bat | None:
        """The bat between state.incoming and state.outgoing, or None when
        they are not one (see the class docstring)."""
        p = self._params
        incoming, outgoing = state.incoming, state.outgoing
        if incoming is None or outgoing is None:
            return None
        # The same ball: the better identified drag coefficient for both.
        drag, drag_std = min(
            ((s.drag_coefficient, s.drag_coefficient_std)
             for s in (incoming, outgoing)), key=lambda c: c[1])
        ball = dataclasses.replace(self._ball, drag_coefficient=drag)
        closest = closest_approach_time(incoming, outgoing, ball)
        if closest is None:
            return None
        t, (p_in, v_in), (p_out, v_out) = closest
        if (not np.isfinite(t) or not incoming.time - p.max_gap <= t
                <= outgoing.time
                or np.linalg.norm(p_in - p_out) > p.max_miss_distance):
            return None
        q = smoothed_quadrotor_state(state.quadrotor_times,
                                     state.quadrotor_states, t,
                                     p.smoothing_window, p.smoothing_degree)
        velocity_std, normal_std = p.smoothed_velocity_std, \
            p.smoothed_normal_std
        if q is None:
            q = interpolated_quadrotor_state(state.quadrotor_times,
                                             state.quadrotor_states, t)
            velocity_std, normal_std = p.filtered_velocity_std, \
                p.filtered_normal_std
        if q is None:
            return None
        centre, R = self._racket.frame(q)
        n = R[:, 2]
        # The frictionless racket changes the ball's velocity along n.
        jump = v_out - v_in
        if not (jump @ n > math.cos(p.max_normal_angle)
                * np.linalg.norm(jump)):
            return None
        if p.normal == "ball":
            n = jump / np.linalg.norm(jump)
            normal_std = float(np.sqrt(
                (incoming.velocity_std**2 + outgoing.velocity_std**2).max()
                / (jump @ jump)))
        position = 0.5 * (p_in + p_out)
        contact = position - self._ball.radius * n
        height = (contact - centre) @ n
        radial = float(np.linalg.norm(contact - centre - height * n))
        if (abs(height) > p.contact_tolerance
                or radial > self._racket.params.radius + p.contact_tolerance):
            return None
        racket_velocity = self._racket.point_velocity(q, contact)
        u_in, u_out = v_in - racket_velocity, v_out - racket_velocity
        approach, separation = u_in @ n, u_out @ n
        if not (approach <= -p.min_approach_speed and separation > 0):
            return None
        e = -separation / approach
        # First order: de = -(dA + e dB) / B with A = u_out.n, B = u_in.n;
        # the racket's velocity enters both, the normal both through the
        # tangential velocities, the drag coefficient both through the
        # propagation times.
        tangential = (u_out + e * u_in) - ((u_out + e * u_in) @ n) * n
        drag_term = (self._drag_sensitivity(v_out, n, t - outgoing.time)
                     + e * self._drag_sensitivity(v_in, n, t - incoming.time))
        variance = (
            (n**2) @ outgoing.velocity_std**2
            + e**2 * (n**2) @ incoming.velocity_std**2
            + (1.0 + e)**2 * velocity_std**2
            + normal_std**2 * (tangential @ tangential)
            + (drag_std * drag_term)**2
        ) / approach**2
        if not (np.isfinite(e) and np.isfinite(variance)):
            return None
        return Bat(float(t), float(e), float(np.sqrt(variance)), radial,
                   float(-approach), n)

    def _drag_sensitivity(self, velocity, n, duration) -> float:
        """d(v.n)/d(C_d) (m/s per unit C_d) of a flight's velocity
        propagated over `duration` s from `velocity` (the norm drag law,
        to first order in the duration)."""
        unit = drag_constant_per_coefficient(self._ball)
        return -unit * np.linalg.norm(velocity) * (velocity @ n) * duration

    def output(self, state: RestitutionState) -> np.ndarray:
        """The `restitution` vector (RestitutionEstimate) of `state`."""
        estimate = RestitutionEstimate(np.zeros(size(RestitutionEstimate)))
        estimate.count = state.count
        if state.count == 0:
            estimate.restitution, estimate.restitution_std = self._prior
            estimate.mean_restitution, estimate.mean_restitution_std = \
                self._prior
            estimate.time = -1.0
            return estimate[:]
        latest = state.bats[-1]
        estimate.restitution = latest.restitution
        estimate.restitution_std = latest.restitution_std
        estimate.time = latest.time
        estimate.radial_distance = latest.radial_distance
        estimate.mean_restitution = state.weighted_sum / state.weight_sum
        estimate.mean_restitution_std = 1.0 / np.sqrt(state.weight_sum)
        return estimate[:]

    def _record(self, state, time, quadrotor_state):
        """`state` with `quadrotor_state` appended to the history (when
        finite and newer) and the history trimmed."""
        q = np.asarray(quadrotor_state, dtype=float)
        times, states = state.quadrotor_times, state.quadrotor_states
        if not (math.isfinite(time) and (times.size == 0 or time > times[-1])
                and np.isfinite(q).all()):
            return state
        # The times increase: the history kept is a tail.
        first = np.searchsorted(times,
                                time - self._params.history_duration)
        return dataclasses.replace(
            state, quadrotor_times=np.append(times[first:], time),
            quadrotor_states=np.vstack([states[first:], q]))

    def _ready(self, state, time) -> bool:
        """Whether the followed rising ball is measured at `time`: its
        velocity is known to velocity_std_threshold and the history holds
        the racket's states to smoothing_window after the (drag-free)
        impact time, or it was first seen max_wait s ago."""
        p = self._params
        if time - state.rising_since >= p.max_wait:
            return True
        if state.outgoing.velocity_std.max() > p.velocity_std_threshold:
            return False
        impact = drag_free_meeting_time(state.incoming, state.outgoing)
        return impact is None or time >= impact + p.smoothing_window

    def _near_racket(self, state, sample) -> bool:
        """Whether `sample` is within capture_distance of the racket's
        centre in the latest quadrotor state."""
        if state.quadrotor_times.size == 0:
            return False
        centre, _ = self._racket.frame(state.quadrotor_states[-1])
        return bool(np.linalg.norm(sample.position - centre)
                    <= self._params.capture_distance)

    def _measured(self, state):
        """`state` after measuring the bat it follows (if it is one): the
        bat recorded, the descending and rising balls forgotten."""
        bat = self.measure(state)
        state = dataclasses.replace(state, incoming=None, outgoing=None,
                                    rising_since=-1.0)
        if bat is None:
            return state
        weight = 1.0 / max(bat.restitution_std, 1e-9)**2
        return dataclasses.replace(
            state, bats=(state.bats + (bat,))[-self._params.max_bats:],
            count=state.count + 1,
            weight_sum=state.weight_sum + weight,
            weighted_sum=state.weighted_sum + weight * bat.restitution)

    def _update(self, context, state):
        current = self.restitution_state(context)
        updated = self.step(current, context.get_time(),
                            self.ball_estimate_port.Eval(context),
                            self.quadrotor_state_port.Eval(context))
        if updated is not current:
            state.get_mutable_abstract_state(self._index).set_value(updated)

    def _calc_output(self, context, output):
        output.SetFromVector(self.output(self.restitution_state(context)))


def _ball_sample(time: float, ball_estimate) -> BallSample | None:
    """The BallSample of a valid `ball_estimate` whose values are all
    finite, else None."""
    b = BallEstimate(np.asarray(ball_estimate, dtype=float))
    if b.valid != 1.0 or not np.isfinite(b[1:]).all():
        return None
    state, std = b[ESTIMATE_STATE], b[ESTIMATE_STD]
    return BallSample(time, state[BALL_POSITION], state[BALL_VELOCITY],
                      std[BALL_VELOCITY], max(float(b.drag_coefficient), 0.0),
                      float(b.drag_coefficient_std))
