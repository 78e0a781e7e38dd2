"""The ball's drag coefficient identified online: its Jacobian in the
ball's model (plants/ball_model.py), BallTracker's 7-state EKF on balls
whose true drag coefficient is or is not the model's, and the batting
planner shooting with the identified one.

The throws are the paper's (BallParams' initial position and velocity),
flown with plants/ball_model.propagate frame by frame at the mocap rate
(200 Hz) with the world's drag coefficient, seen with seeded Gaussian
noise of mocap.position_noise (0.5 mm), and fed to
BallTracker.process_frame as PointFrames; the tracker has the model's
BallParams. "At the bat" is the last frame before the ball descends
through the batting plane (z = 0.6 m, 1.18 s after the throw)."""

import dataclasses
import functools

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from quadbat_drake.estimators.ball_tracker import (
    DRAG_COEFFICIENT,
    BallTracker,
    TrackerState,
    crossing_prediction,
)
from quadbat_drake.planning.batting_plan import plan_batting
from quadbat_drake.planning.batting_planner import (
    BATTING,
    BattingPlanner,
    crossing_from_prediction,
)
from quadbat_drake.plants.ball_model import (
    ball_acceleration,
    drag_coefficient_jacobian,
    drag_constant,
    drag_constant_per_coefficient,
    predict_plane_crossing,
    propagate,
)
from quadbat_drake.scenario import GRAVITY, Scenario, load_scenario
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import (
    ESTIMATE_STATE,
    PREDICTION_POSITION,
    BallEstimate,
    Prediction,
    zeros,
)

SCENARIO = Scenario()
MODEL = SCENARIO.ball  # what the tracker and the planner assume
HEIGHT = SCENARIO.batting.height
DT = 1.0 / SCENARIO.mocap.rate  # s
NOISE = SCENARIO.mocap.position_noise  # m
SEEDS = range(10)
CHECKS = (60, 100, 140, 180)  # frames: 0.3 to 0.9 s after the throw


def _world(ratio):
    """The model's ball with `ratio` times its drag coefficient."""
    return dataclasses.replace(
        MODEL, drag_coefficient=ratio * MODEL.drag_coefficient)


@functools.cache
def _runs(ratio, drag_coefficient_std=SCENARIO.estimator
          .drag_coefficient_std, drag_law="norm"):
    """The tracker (model drag, prior std `drag_coefficient_std`) on the
    paper's throw of a ball with `ratio` times the model's drag
    coefficient, for each seed: {frame: chosen Trajectory} at CHECKS and
    at the bat, the bat's frame, and the true crossing (PlaneCrossing,
    from the throw)."""
    model = dataclasses.replace(MODEL, drag_law=drag_law)
    world = dataclasses.replace(
        model, drag_coefficient=ratio * model.drag_coefficient)
    estimator = dataclasses.replace(
        SCENARIO.estimator, drag_coefficient_std=drag_coefficient_std)
    tracker = BallTracker(model, HEIGHT, SCENARIO.mocap, estimator)
    crossing = predict_plane_crossing(world.initial_position,
                                      world.initial_velocity, HEIGHT, world)
    bat = int(np.ceil(crossing.time / DT)) - 1
    p = np.array(world.initial_position, dtype=float)
    v = np.array(world.initial_velocity, dtype=float)
    truth = []
    for _ in range(bat + 1):
        truth.append(p)
        p, v = propagate(p, v, DT, world)
    runs = []
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        points = np.array(truth) + rng.normal(0.0, NOISE, (bat + 1, 3))
        state = TrackerState(-1.0, np.zeros((0, 3)), ())
        chosen = {}
        for k in range(bat + 1):
            state = tracker.process_frame(state,
                                          PointFrame(k * DT, points[k][None]))
            if k in CHECKS or k == bat:
                chosen[k] = tracker.chosen(state)
        runs.append(chosen)
    return runs, bat, crossing, world


def _drag(track):
    """(C_d, its std) of a Trajectory."""
    return (track.mean[DRAG_COEFFICIENT],
            np.sqrt(track.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT]))


def _crossing_errors(runs, crossing, frame):
    """Per seed: (horizontal error (m), time error (s), position std,
    time std) of the chosen trajectory's prediction at `frame`."""
    rows = []
    for chosen in runs:
        track = chosen[frame]
        prediction = Prediction(crossing_prediction(
            track.mean, track.covariance, track.time, HEIGHT, MODEL))
        assert prediction.valid == 1.0
        rows.append((np.linalg.norm(prediction[PREDICTION_POSITION][:2]
                                    - crossing.position[:2]),
                     prediction.time - crossing.time,
                     prediction.position_std, prediction.time_std))
    return np.array(rows)


# --- plants/ball_model.py ---------------------------------------------------

@pytest.mark.parametrize("drag_law", ["norm", "elementwise"])
def test_drag_coefficient_jacobian(drag_law):
    """d(a)/d(C_d) against central differences of ball_acceleration in
    drag_coefficient (Eq. 31 is linear in it: to round-off), a = C_d
    times it minus g z, its array form row by row, zero at rest, and
    opposing the velocity (norm law) or each of its components
    (elementwise); drag_constant is C_d drag_constant_per_coefficient."""
    ball = dataclasses.replace(MODEL, drag_law=drag_law)
    velocities = np.array([[1.5, 1.8, 5.5], [-3.0, 0.4, -2.0],
                           [0.0, 0.0, -6.0]])
    step = 1e-4
    for v in velocities:
        ends = [ball_acceleration(v, dataclasses.replace(
            ball, drag_coefficient=ball.drag_coefficient + sign * step))
            for sign in (1, -1)]
        jacobian = drag_coefficient_jacobian(v, ball)
        np.testing.assert_allclose(jacobian, (ends[0] - ends[1]) / (2 * step),
                                   rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(
            ball_acceleration(v, ball),
            ball.drag_coefficient * jacobian + [0.0, 0.0, -GRAVITY],
            rtol=1e-12, atol=1e-12)
        if drag_law == "norm":
            assert jacobian @ v < 0
            np.testing.assert_allclose(np.cross(jacobian, v), 0.0,
                                       atol=1e-12)
        else:
            assert np.all(jacobian * v <= 0)
    np.testing.assert_allclose(
        drag_coefficient_jacobian(velocities, ball),
        [drag_coefficient_jacobian(v, ball) for v in velocities],
        rtol=1e-12)
    np.testing.assert_array_equal(
        drag_coefficient_jacobian(np.zeros(3), ball), np.zeros(3))
    assert drag_constant(ball) == pytest.approx(
        ball.drag_coefficient * drag_constant_per_coefficient(ball),
        rel=1e-12)


# --- BallTracker -------------------------------------------------------------

def test_identifies_a_draggier_ball():
    """The world's ball has 30% more drag than the model's: by the bat
    the identified C_d is within 10% of the truth on every seed (measured:
    1% RMS, 2% at worst, from the prior's 23% off), within 3 reported
    stds (measured: at most 0.8 std of 0.016), and the std is well below
    the prior's (0.3 C_d). Already at 0.5 s it is within 5%."""
    runs, bat, _, world = _runs(1.3)
    truth = world.drag_coefficient
    prior = SCENARIO.estimator.drag_coefficient_std * MODEL.drag_coefficient
    errors = np.array([[_drag(chosen[k])[0] - truth for k in (100, bat)]
                       for chosen in runs])
    stds = np.array([[_drag(chosen[k])[1] for k in (100, bat)]
                     for chosen in runs])
    print(f"\nC_d at the bat: RMS error "
          f"{100 * np.sqrt(np.mean(errors[:, 1]**2)) / truth:.2f}%, worst "
          f"{100 * np.abs(errors[:, 1]).max() / truth:.2f}%, std "
          f"{stds[:, 1].mean():.4f} ({100 * stds[:, 1].mean() / truth:.1f}"
          f"%), worst |error| / std {np.max(np.abs(errors) / stds):.2f}")
    assert np.all(np.abs(errors[:, 1]) < 0.1 * truth)
    assert np.all(np.abs(errors[:, 0]) < 0.05 * truth)
    assert np.all(np.abs(errors) < 3 * stds)
    assert np.all(stds < 0.25 * prior)


def test_matched_drag_stays_near_the_truth():
    """The world's ball is the model's: the identified C_d stays within 3
    reported stds of it at every check, within 5% of it by the bat, and
    its std falls from the prior's."""
    runs, bat, _, _ = _runs(1.0)
    truth = MODEL.drag_coefficient
    prior = SCENARIO.estimator.drag_coefficient_std * truth
    for chosen in runs:
        drags = [_drag(chosen[k]) for k in (*CHECKS, bat)]
        for value, std in drags:
            assert abs(value - truth) < 3 * std < 3 * prior
        assert abs(drags[-1][0] - truth) < 0.05 * truth
        assert drags[-1][1] < drags[0][1]


@pytest.mark.parametrize("ratio", [0.7, 1.3])
def test_elementwise_drag_law_is_identified(ratio):
    """With Eq. 31 as printed (elementwise drag) in model and world, a
    ball with 0.7 or 1.3 times the model's C_d is identified within 10%
    and 3 stds by the bat (one seed is enough for the other branch of
    the Jacobians)."""
    runs, bat, _, world = _runs(ratio, drag_law="elementwise")
    for chosen in runs[:1]:
        value, std = _drag(chosen[bat])
        error = value - world.drag_coefficient
        assert abs(error) < 0.1 * world.drag_coefficient
        assert abs(error) < 3 * std


def test_identified_drag_predicts_the_crossing_better():
    """Against the same tracker with the model's drag fixed (prior std 0),
    on the 30% draggier ball: the RMS horizontal error of the predicted
    batting point over the seeds is less than half of the fixed-drag one
    at 0.3, 0.5 and 0.7 s (measured: 4.7 vs 18.4, 1.5 vs 7.7, 1.3 vs 4.2
    mm) and so is the batting time's at 0.5 and 0.7 s (0.2 vs 1.4 ms;
    at 0.3 s both are 0.3 to 0.4 ms). The identified predictions are
    within 3 of their stds on every seed; the fixed-drag ones are not
    (overconfident: their RMS error is over 3 stds at 0.3 s)."""
    identified, _, crossing, _ = _runs(1.3)
    fixed, _, _, _ = _runs(1.3, 0.0)
    print("\nt (s)  horizontal RMS (mm): identified, fixed; "
          "time RMS (ms): identified, fixed")
    for k in (60, 100, 140):
        ours = _crossing_errors(identified, crossing, k)
        theirs = _crossing_errors(fixed, crossing, k)
        rms_ours = np.sqrt(np.mean(ours[:, :2]**2, axis=0))
        rms_theirs = np.sqrt(np.mean(theirs[:, :2]**2, axis=0))
        print(f"{k * DT:5.2f} {1e3 * rms_ours[0]:8.2f} "
              f"{1e3 * rms_theirs[0]:8.2f} {1e3 * rms_ours[1]:10.3f} "
              f"{1e3 * rms_theirs[1]:8.3f}")
        assert rms_ours[0] < 0.5 * rms_theirs[0]
        if k >= 100:
            assert rms_ours[1] < 0.5 * rms_theirs[1]
        assert np.all(ours[:, 0] < 3 * ours[:, 2])
        assert np.all(np.abs(ours[:, 1]) < 3 * ours[:, 3])
    early = _crossing_errors(fixed, crossing, 60)
    assert np.sqrt(np.mean(early[:, 0]**2)) > 3 * early[:, 2].mean()


def test_zero_prior_std_keeps_the_model_drag():
    """drag_coefficient_std 0: the drag coefficient is the model's at
    every check, exactly, with a zero row and column in the covariance
    (the filter on [p, v] with the drag known)."""
    runs, bat, _, _ = _runs(1.3, 0.0)
    for chosen in runs:
        for k in (*CHECKS, bat):
            track = chosen[k]
            assert track.mean[DRAG_COEFFICIENT] == MODEL.drag_coefficient
            assert not track.covariance[DRAG_COEFFICIENT].any()
            assert not track.covariance[:, DRAG_COEFFICIENT].any()


# --- BattingPlanner ----------------------------------------------------------

PLANNING = load_scenario()
THROW = np.concatenate([PLANNING.ball.initial_position,
                        PLANNING.ball.initial_velocity])
PREDICTION = crossing_prediction(THROW, np.zeros((6, 6)), 0.0,
                                 PLANNING.batting.height, PLANNING.ball)
CROSSING = crossing_from_prediction(PREDICTION)
HOVER_START = np.zeros((5, 3))
HOVER_START[0] = PLANNING.quadrotor.initial_position


def _first_plan(drag_coefficient):
    """The PlannerState after the planner's first tick at t = 0, its
    ball_estimate the paper's throw (valid) with `drag_coefficient`."""
    estimate = zeros(BallEstimate)
    estimate.valid = 1.0
    estimate[ESTIMATE_STATE] = THROW
    estimate.drag_coefficient = drag_coefficient
    planner = BattingPlanner(PLANNING)
    context = planner.CreateDefaultContext()
    planner.quadrotor_state_port.FixValue(
        context, np.concatenate([PLANNING.quadrotor.initial_position,
                                 np.zeros(9)]))
    planner.ball_estimate_port.FixValue(context, estimate[:])
    planner.prediction_port.FixValue(context, PREDICTION)
    simulator = Simulator(planner, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.001)
    return planner.planner_state(context)


def _landing(terminal, flight_time, ball):
    """Where the batted ball is after `flight_time` s flying as `ball`."""
    p, _ = propagate(terminal.ball_position, terminal.ball_velocity_after,
                     flight_time, ball)
    return p


def test_planner_shoots_with_the_identified_drag():
    """A ball_estimate whose drag coefficient is 1.3 times the model's:
    the plan is plan_batting's with that drag, and its batted ball,
    flown with it, reaches the target (to the shooting tolerance), where
    the plan made with the model's drag would miss it by 8 mm (measured,
    on the chosen batted flight of 0.8 s)."""
    drag = 1.3 * PLANNING.ball.drag_coefficient
    draggy = dataclasses.replace(PLANNING.ball, drag_coefficient=drag)
    state = _first_plan(drag)
    assert state.phase == BATTING
    terminal, _, choice = plan_batting(PLANNING, time=0.0,
                                       start=HOVER_START, crossing=CROSSING,
                                       ball=draggy)
    assert state.choice == choice
    np.testing.assert_allclose(state.terminal.ball_velocity_after,
                               terminal.ball_velocity_after, atol=1e-9)
    target = np.array(PLANNING.batting.target)
    flight_time = state.choice.flight_time
    assert np.linalg.norm(_landing(state.terminal, flight_time, draggy)
                          - target) < 1e-5
    model_miss = np.linalg.norm(_landing(state.terminal, flight_time,
                                         PLANNING.ball) - target)
    print(f"\nthe same shot flown with the model's drag misses by "
          f"{1e3 * model_miss:.1f} mm after {flight_time:.2f} s")
    assert model_miss > 0.005


@pytest.mark.parametrize("drag_coefficient", [0.0, np.nan, -0.2, np.inf])
def test_planner_falls_back_to_the_model_drag(drag_coefficient):
    """A drag coefficient of 0 (an estimate without one), NaN, negative
    or infinite: the plan is the one with scenario.ball's drag, as
    plan_batting gives it by default."""
    state = _first_plan(drag_coefficient)
    assert state.phase == BATTING
    terminal, _, choice = plan_batting(PLANNING, time=0.0,
                                       start=HOVER_START, crossing=CROSSING)
    assert state.choice == choice
    np.testing.assert_allclose(state.terminal.ball_velocity_after,
                               terminal.ball_velocity_after, atol=1e-12)
