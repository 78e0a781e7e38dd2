"""Juggling: the JugglingLearner (bats observed, apex and landing errors,
the aim correction and its clips, the COR it passes on), the ball
tracker's learn_drag (a new trajectory starts from the last one's drag
coefficient), plan_batting's apex and restitution arguments, the
juggling section of the scenario, juggling._Watch's reasons to stop on
synthetic logs, and one short run of scenarios/juggling.yaml (3 bats),
flown twice for determinism.

The learner's estimates and predictions are built by hand in the
signals layouts; the tracker's frames are two flights of a ball with 30%
more drag than the model's (plants/ball_model.propagate at the mocap
rate, seeded noise of mocap.position_noise), the second starting where
the first ends (a bounce on the batting plane); the watched logs are
drag-free flights between bats sampled every 10 ms."""

import copy
import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from quadbat_drake.estimators.ball_tracker import (
    DRAG_COEFFICIENT,
    DRAG_DRIFT,
    BallTracker,
    TrackerState,
)
from quadbat_drake.juggling import (
    MIN_APEX_FRACTION,
    MISS_DEPTH,
    _Watch,
    bat_metrics,
    juggle,
    juggling_duration,
    juggling_metrics,
)
from quadbat_drake.planning.batting_plan import plan_batting
from quadbat_drake.planning.juggling_learner import (
    MAX_ERROR_STEP,
    JugglingLearner,
    LearnerState,
)
from quadbat_drake.plants.ball_model import (
    apex_height,
    predict_plane_crossing,
    propagate,
)
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    GRAVITY,
    MAX_DURATION,
    ScenarioError,
    believed,
    load_scenario,
    scenario_from_yaml,
)
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import (
    AIM_TARGET,
    PREDICTION_POSITION,
    QUADROTOR_ATTITUDE,
    Aim,
    BallEstimate,
    Impact,
    Prediction,
    RestitutionEstimate,
    size,
    zeros,
)

JUGGLING_PATH = DEFAULT_SCENARIO_PATH.with_name("juggling.yaml")
SCENARIO = load_scenario(JUGGLING_PATH)
HEIGHT = SCENARIO.batting.height  # m, 0.6
APEX = SCENARIO.juggling.apex_height  # m, 1.0
GAIN = SCENARIO.juggling.aim_gain  # 0.3
LIMIT = SCENARIO.juggling.max_aim_correction  # m, 0.3
# Off the origin, so that the nominal aim cannot be mistaken for zeros.
POINT = np.array([0.1, -0.05])  # m, juggling.batting_point of the learner
MODEL_COR = 0.8  # model.racket.restitution, the world's being 0.7


def _learner_scenario(**juggling):
    """The juggling scenario with batting_point POINT, a model COR of
    MODEL_COR and `juggling` changes, as the ground station believes it
    (simulation.py builds the learner from believed(scenario))."""
    scenario = copy.deepcopy(SCENARIO)
    scenario.juggling = dataclasses.replace(
        scenario.juggling, batting_point=list(POINT), **juggling)
    scenario.model.racket.restitution = MODEL_COR
    return believed(scenario)


def _estimate(z, vz, valid=1.0):
    """A BallEstimate at height z (m) moving up at vz (m/s)."""
    estimate = zeros(BallEstimate)
    estimate.valid, estimate.z, estimate.vz = valid, z, vz
    estimate.x, estimate.y = POINT
    return estimate


def _prediction(x, y, valid=1.0):
    """A Prediction of the batting plane crossed at (x, y)."""
    prediction = zeros(Prediction)
    prediction.valid = valid
    prediction[PREDICTION_POSITION] = [x, y, HEIGHT]
    prediction.vz = -4.0
    return prediction


NO_PREDICTION = _prediction(0.0, 0.0, valid=0.0)


def _at_apex_error(error, vz=-0.1):
    """A descending estimate whose observed apex (z + vz^2 / 2g) is
    `error` m above the aimed one."""
    return _estimate(HEIGHT + APEX + error - vz**2 / (2 * GRAVITY), vz)


def _bat(learner, state, apex_error, landing, prediction_valid=1.0):
    """The state after one bat seen by `learner`: the ball rising, then
    descending with `apex_error` and predicted to cross at POINT +
    `landing`."""
    state = learner.observe(state, _estimate(0.8, 3.0), NO_PREDICTION)
    return learner.observe(state, _at_apex_error(apex_error),
                           _prediction(*(POINT + landing),
                                       valid=prediction_valid))


def _descending_state():
    return LearnerState(np.zeros(3), descending=True)


# --- JugglingLearner.observe -------------------------------------------------

def test_the_throw_is_not_a_bat():
    """The thrown ball seen rising with nothing seen descending before it
    leaves the state as it was (no bat); seen descending it only marks
    the state descending, with no bat, error or correction."""
    learner = JugglingLearner(_learner_scenario())
    initial = LearnerState(np.zeros(3))
    state = initial
    for z, vz in ((1.0, 4.5), (1.5, 2.0), (1.9, 0.2)):
        state = learner.observe(state, _estimate(z, vz),
                                _prediction(0.3, 0.2))
    assert state is initial
    state = learner.observe(state, _at_apex_error(0.4),
                            _prediction(0.3, 0.2))
    assert state.descending and not state.rising
    assert state.bats == 0
    assert state.apex_error == 0.0
    np.testing.assert_array_equal(state.landing_error, [0.0, 0.0])
    np.testing.assert_array_equal(state.correction, np.zeros(3))


def test_descending_rising_descending_is_one_bat():
    """Descending, then rising (batted), then descending: one bat at the
    first descending estimate, with apex error = z + vz^2/(2 g) - height
    - apex_height (0.025 m here) and landing error = the prediction's x y
    - batting_point ((0.03, -0.02) m); further descending estimates do
    not count it again, and it takes a rise to count the next."""
    learner = JugglingLearner(_learner_scenario())
    state = learner.observe(LearnerState(np.zeros(3)),
                            _estimate(1.2, -2.0), NO_PREDICTION)
    state = learner.observe(state, _estimate(0.62, -4.0), NO_PREDICTION)
    state = learner.observe(state, _estimate(0.7, 3.5), NO_PREDICTION)
    assert state.rising and not state.descending and state.bats == 0
    z, vz = 1.62, -0.3
    state = learner.observe(state, _estimate(z, vz),
                            _prediction(*(POINT + [0.03, -0.02])))
    assert state.bats == 1
    assert state.descending and not state.rising
    assert state.apex_error == pytest.approx(
        z + vz**2 / (2 * GRAVITY) - HEIGHT - APEX, abs=1e-12)
    assert state.apex_error == pytest.approx(0.0246, abs=1e-3)
    np.testing.assert_allclose(state.landing_error, [0.03, -0.02],
                               atol=1e-12)
    for z in (1.5, 1.0, 0.7):
        state = learner.observe(state, _estimate(z, -3.0),
                                _prediction(0.5, 0.5))
    assert state.bats == 1
    np.testing.assert_allclose(state.landing_error, [0.03, -0.02],
                               atol=1e-12)
    state = _bat(learner, state, -0.05, np.array([0.0, 0.01]))
    assert state.bats == 2
    assert state.apex_error == pytest.approx(-0.05, abs=1e-12)


def test_invalid_prediction_gives_no_landing_error():
    """A bat observed while the prediction is invalid counts, with its
    apex error, but with no landing error and no horizontal
    correction."""
    learner = JugglingLearner(_learner_scenario())
    state = _bat(learner, _descending_state(), 0.05,
                 np.array([0.04, 0.04]), prediction_valid=0.0)
    assert state.bats == 1
    np.testing.assert_array_equal(state.landing_error, [0.0, 0.0])
    np.testing.assert_allclose(state.correction, [0.0, 0.0, -GAIN * 0.05],
                               atol=1e-12)


def test_learning_moves_the_correction_against_the_error():
    """With learning, each bat moves the correction by -aim_gain times its
    errors: landing (0.04, -0.02) m and apex 0.05 m give (-0.012, 0.006,
    -0.015) m, and a second bat adds its own; each error is clipped to
    MAX_ERROR_STEP (0.1 m) first, so a bat 0.5 m off moves it by
    aim_gain * 0.1 = 0.03 m at most on each axis."""
    learner = JugglingLearner(_learner_scenario())
    state = _bat(learner, _descending_state(), 0.05,
                 np.array([0.04, -0.02]))
    expected = -GAIN * np.array([0.04, -0.02, 0.05])
    np.testing.assert_allclose(state.correction, expected, atol=1e-12)
    state = _bat(learner, state, -0.02, np.array([-0.01, 0.03]))
    expected = expected - GAIN * np.array([-0.01, 0.03, -0.02])
    np.testing.assert_allclose(state.correction, expected, atol=1e-12)
    before = state.correction.copy()
    state = _bat(learner, state, -0.5, np.array([0.5, -0.7]))
    np.testing.assert_allclose(
        state.correction - before,
        -GAIN * np.array([MAX_ERROR_STEP, -MAX_ERROR_STEP,
                          -MAX_ERROR_STEP]), atol=1e-12)
    # The reported errors are the bat's own, unclipped.
    assert state.apex_error == pytest.approx(-0.5, abs=1e-12)
    np.testing.assert_allclose(state.landing_error, [0.5, -0.7],
                               atol=1e-12)


def test_correction_is_clipped_to_max_aim_correction():
    """Bats that keep landing (0.5, 0.5) m off and 0.5 m high: the
    correction grows by 0.03 m per axis per bat until its horizontal norm
    is max_aim_correction (0.3 m, after 8 bats), pointing against the
    error, and its apex part -0.3 m (after 10); it stays there. Errors
    of the other sign then take it back in by aim_gain * 0.1 per axis."""
    learner = JugglingLearner(_learner_scenario())
    state = _descending_state()
    norms = []
    for _ in range(14):
        state = _bat(learner, state, 0.5, np.array([0.5, 0.5]))
        norms.append(np.linalg.norm(state.correction[:2]))
    assert state.bats == 14
    assert norms[6] == pytest.approx(7 * GAIN * MAX_ERROR_STEP * np.sqrt(2))
    assert norms[6] < LIMIT
    np.testing.assert_allclose(norms[7:], LIMIT, rtol=1e-12)
    np.testing.assert_allclose(state.correction[:2],
                               -LIMIT / np.sqrt(2) * np.ones(2), rtol=1e-12)
    assert state.correction[2] == pytest.approx(-LIMIT, abs=1e-12)
    state = _bat(learner, state, -0.5, np.array([-0.5, -0.5]))
    np.testing.assert_allclose(
        state.correction, [-LIMIT / np.sqrt(2) + GAIN * MAX_ERROR_STEP] * 2
        + [-LIMIT + GAIN * MAX_ERROR_STEP], atol=1e-12)


def test_without_learning_the_correction_stays_zero():
    """juggling.learning false: bats are still counted and their errors
    reported, but the correction stays exactly zero."""
    learner = JugglingLearner(_learner_scenario(learning=False))
    state = _descending_state()
    for n, (apex_error, landing) in enumerate(
            [(0.05, [0.04, -0.02]), (-0.3, [0.5, 0.5]),
             (0.02, [-0.01, 0.0])], start=1):
        state = _bat(learner, state, apex_error, np.array(landing))
        assert state.bats == n
        assert state.apex_error == pytest.approx(apex_error, abs=1e-12)
        np.testing.assert_allclose(state.landing_error, landing,
                                   atol=1e-12)
        np.testing.assert_array_equal(state.correction, np.zeros(3))


@pytest.mark.parametrize("vz", [3.0, -0.1])
def test_invalid_estimates_change_nothing(vz):
    """An estimate with valid 0 (or anything but 1), rising or
    descending, returns the very state it was given, in each phase
    (initial, descending, rising): no bat, error or correction."""
    learner = JugglingLearner(_learner_scenario())
    rising = learner.observe(_descending_state(), _estimate(0.8, 3.0),
                             NO_PREDICTION)
    assert rising.rising
    for state in (LearnerState(np.zeros(3)), _descending_state(), rising):
        for valid in (0.0, 0.5):
            assert learner.observe(state, _estimate(1.6, vz, valid),
                                   _prediction(0.3, 0.3)) is state


# --- JugglingLearner's aim output --------------------------------------------

def _cor(count, mean):
    cor = zeros(RestitutionEstimate)
    cor.count = count
    cor.restitution = cor.mean_restitution = mean
    cor.restitution_std = cor.mean_restitution_std = 0.01
    return cor


def _aim_context(learner):
    context = learner.CreateDefaultContext()
    learner.ball_estimate_port.FixValue(context, _estimate(1.5, 4.0)[:])
    learner.prediction_port.FixValue(context, _prediction(0.3, 0.3)[:])
    learner.restitution_port.FixValue(context, _cor(0, 0.0)[:])
    return context


def _aim(learner, context):
    return Aim(learner.aim_port.Eval(context).copy())


@pytest.mark.parametrize("learning", [True, False])
def test_aim_is_nominal_before_any_bat(learning):
    """The default context's aim: target (batting_point, batting.height),
    apex juggling.apex_height, the model's COR (0.8, not the world's
    0.7), no bat, no error."""
    learner = JugglingLearner(_learner_scenario(learning=learning))
    aim = _aim(learner, _aim_context(learner))
    np.testing.assert_array_equal(aim[AIM_TARGET], [*POINT, HEIGHT])
    assert aim.apex_height == APEX
    assert aim.restitution == MODEL_COR
    assert aim.bats == 0
    assert aim.landing_error_x == aim.landing_error_y == aim.apex_error == 0


@pytest.mark.parametrize("learning", [True, False])
def test_aim_restitution_follows_the_measured_cor(learning):
    """The aim's COR is the model's (0.8) while the restitution input's
    count is 0 (whatever its mean says), then its mean_restitution
    (0.87, then 0.86 as more bats are measured) with learning, and still
    the model's without."""
    learner = JugglingLearner(_learner_scenario(learning=learning))
    context = _aim_context(learner)
    learner.restitution_port.FixValue(context, _cor(0, 0.7)[:])
    assert _aim(learner, context).restitution == MODEL_COR
    for count, mean in ((1, 0.87), (3, 0.86)):
        learner.restitution_port.FixValue(context, _cor(count, mean)[:])
        assert _aim(learner, context).restitution == (
            mean if learning else MODEL_COR)


def test_aim_output_carries_the_learnt_correction():
    """The learner simulated at the link rate on a fed sequence (throw
    rising, descending, batted, descending 0.05 m high and landing
    (0.04, -0.02) m off): the aim is nominal until the observation, then
    the nominal minus aim_gain times the errors, with 1 bat and those
    errors reported; invalid estimates after it change nothing."""
    scenario = _learner_scenario()
    learner = JugglingLearner(scenario)
    context = _aim_context(learner)
    simulator = Simulator(learner, context)
    simulator.Initialize()
    period = 1.0 / scenario.link.rate
    sequence = [(_estimate(1.2, 3.0), NO_PREDICTION),
                (_estimate(0.9, -3.0), NO_PREDICTION),
                (_estimate(0.8, 3.0), NO_PREDICTION),
                (_at_apex_error(0.05), _prediction(*(POINT + [0.04, -0.02])))]
    for k, (estimate, prediction) in enumerate(sequence):
        aim = _aim(learner, context)
        assert aim.bats == 0
        np.testing.assert_array_equal(aim[AIM_TARGET], [*POINT, HEIGHT])
        learner.ball_estimate_port.FixValue(context, estimate[:])
        learner.prediction_port.FixValue(context, prediction[:])
        simulator.AdvanceTo((k + 1.5) * period)
    aim = _aim(learner, context)
    assert aim.bats == 1
    np.testing.assert_allclose(
        aim[AIM_TARGET], [*(POINT - GAIN * np.array([0.04, -0.02])),
                          HEIGHT], atol=1e-12)
    assert aim.apex_height == pytest.approx(APEX - GAIN * 0.05, abs=1e-12)
    np.testing.assert_allclose(
        [aim.landing_error_x, aim.landing_error_y, aim.apex_error],
        [0.04, -0.02, 0.05], atol=1e-12)
    learner.ball_estimate_port.FixValue(context,
                                        _estimate(0.0, 3.0, valid=0.0)[:])
    simulator.AdvanceTo(simulator.get_context().get_time() + 3 * period)
    np.testing.assert_array_equal(_aim(learner, context)[:], aim[:])


# --- BallTracker learn_drag -------------------------------------------------

TRACKER_MODEL = SCENARIO.ball
DT = 1.0 / SCENARIO.mocap.rate  # s
TRACKER_SEED = 0


@pytest.fixture(scope="module")
def bounce_frames():
    """Two flights of a ball with 1.3 times the model's C_d: the
    juggling throw down to its last frame above the batting plane, then,
    from that very point, a bounce (vz reversed at 0.85, the horizontal
    velocity at 0.3 and reversed) flown 0.6 s. (points (N, 3), index of
    the first flight's last frame, the world's ball)."""
    world = dataclasses.replace(
        TRACKER_MODEL, drag_coefficient=1.3 * TRACKER_MODEL.drag_coefficient)
    crossing = predict_plane_crossing(world.initial_position,
                                      world.initial_velocity, HEIGHT, world)
    last = int(np.floor(crossing.time / DT))
    p = np.array(world.initial_position, dtype=float)
    v = np.array(world.initial_velocity, dtype=float)
    truth = []
    for _ in range(last + 1):
        truth.append(p)
        p, v = propagate(p, v, DT, world)
    _, v = propagate(world.initial_position, world.initial_velocity,
                     last * DT, world)
    p, v = truth[-1], v * [-0.3, -0.3, -0.85]
    for _ in range(120):
        p, v = propagate(p, v, DT, world)
        truth.append(p)
    rng = np.random.default_rng(TRACKER_SEED)
    points = np.array(truth) + rng.normal(
        0.0, SCENARIO.mocap.position_noise, (len(truth), 3))
    return points, last, world


def _track(points, learn_drag):
    """The tracker (model ball) on the frames: its TrackerState after
    each frame."""
    tracker = BallTracker(TRACKER_MODEL, HEIGHT, SCENARIO.mocap,
                          SCENARIO.estimator, learn_drag=learn_drag)
    state = TrackerState(-1.0, np.zeros((0, 3)), ())
    states = []
    for k, point in enumerate(points):
        state = tracker.process_frame(state, PointFrame(k * DT, point[None]))
        states.append(state)
    return tracker, states


def _second(states, last):
    """(frame, Trajectory) of the second flight's trajectory where it
    first appears (label 1 after the bounce)."""
    for k in range(last + 1, len(states)):
        found = [tr for tr in states[k].trajectories if tr.label == 1]
        if found:
            return k, found[0]
    raise AssertionError("the second flight was never tracked")


def _gap(tracker, states, start):
    """The frames from `start` on with no trajectory chosen, up to the
    first with one (the old trajectory lost, the new not yet
    confirmed)."""
    chosen = [tracker.chosen(state) is not None for state in states]
    begin = chosen.index(False, start)
    return list(range(begin, chosen.index(True, begin)))


def test_learn_drag_carries_the_drag_coefficient(bounce_frames):
    """learn_drag: the second flight's trajectory (started the frame after
    the bounce) has the first trajectory's C_d as identified at its last
    frame (measured: 0.617 against the truth 0.611; the prior is 0.47),
    exactly, and its variance plus (DRAG_DRIFT * model C_d)^2;
    drag_prior holds that (mean, variance) from the first trajectory's
    last frame on, and through the frames with no trajectory chosen (6
    to 8 after the bounce). At the second trajectory's confirmation its
    C_d is within 2% of the truth (measured: 0.9%; the prior is 23%
    off)."""
    points, last, world = bounce_frames
    tracker, states = _track(points, learn_drag=True)
    first = tracker.chosen(states[last])
    assert first.label == 0
    assert abs(first.mean[DRAG_COEFFICIENT] - world.drag_coefficient) \
        < 0.05 * world.drag_coefficient
    drift = (DRAG_DRIFT * TRACKER_MODEL.drag_coefficient)**2
    carried = (first.mean[DRAG_COEFFICIENT],
               first.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT] + drift)
    k, second = _second(states, last)
    print(f"\nfirst C_d {carried[0]:.4f} (truth {world.drag_coefficient:.4f},"
          f" prior {TRACKER_MODEL.drag_coefficient}), second starts at "
          f"frame {k - last} after the bounce")
    assert k == last + 1
    assert second.samples == 2
    assert second.mean[DRAG_COEFFICIENT] == carried[0]
    assert second.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT] == \
        pytest.approx(carried[1], rel=1e-12)
    assert states[last].drag_prior[0] == carried[0]
    assert states[last].drag_prior[1] == pytest.approx(carried[1],
                                                       rel=1e-12)
    gap = _gap(tracker, states, k)
    for j in gap:
        assert states[j].drag_prior[0] == carried[0]
        assert states[j].drag_prior[1] == pytest.approx(carried[1],
                                                        rel=1e-12)
    confirmed = tracker.chosen(states[gap[-1] + 1])
    assert confirmed.label == 1
    assert abs(confirmed.mean[DRAG_COEFFICIENT] - world.drag_coefficient) \
        < 0.02 * world.drag_coefficient


def test_without_learn_drag_each_flight_starts_from_the_prior(bounce_frames):
    """learn_drag False: the second flight's trajectory starts from the
    model's C_d (0.47) with the prior's variance ((0.3 * 0.47)^2), and
    drag_prior stays None; at its confirmation its C_d is still over 10%
    below the truth (measured: 0.464 against 0.611)."""
    points, last, world = bounce_frames
    tracker, states = _track(points, learn_drag=False)
    _, second = _second(states, last)
    assert second.mean[DRAG_COEFFICIENT] == TRACKER_MODEL.drag_coefficient
    assert second.covariance[DRAG_COEFFICIENT, DRAG_COEFFICIENT] == \
        pytest.approx((SCENARIO.estimator.drag_coefficient_std
                       * TRACKER_MODEL.drag_coefficient)**2, rel=1e-12)
    assert all(state.drag_prior is None for state in states)
    gap = _gap(tracker, states, last + 1)
    confirmed = tracker.chosen(states[gap[-1] + 1])
    assert confirmed.label == 1
    assert confirmed.mean[DRAG_COEFFICIENT] < 0.9 * world.drag_coefficient


# --- plan_batting's apex and restitution -----------------------------------

START = np.zeros((5, 3))
START[0] = SCENARIO.quadrotor.initial_position
CROSSING = predict_plane_crossing(SCENARIO.ball.initial_position,
                                  SCENARIO.ball.initial_velocity, HEIGHT,
                                  SCENARIO.ball)
TARGET = [0.0, 0.0, HEIGHT]


def _terminal(**kwargs):
    terminal, _, _ = plan_batting(SCENARIO, time=0.0, start=START,
                                  crossing=CROSSING, target=TARGET, **kwargs)
    return terminal


@pytest.mark.parametrize("apex", [0.6, 1.0, 1.4])
def test_plan_batting_apex(apex):
    """plan_batting(apex=...): the batted ball (ball_velocity_after from
    the terminal state's ball position, scenario.ball's drag) rises
    `apex` m above the batting point (to 0.1 mm), and a higher apex
    takes a faster ball."""
    terminal = _terminal(apex=apex)
    rise = apex_height(terminal.ball_position, terminal.ball_velocity_after,
                       SCENARIO.ball) - terminal.ball_position[2]
    assert rise == pytest.approx(apex, abs=1e-4)
    lower = _terminal(apex=apex - 0.2)
    assert terminal.ball_velocity_after[2] > lower.ball_velocity_after[2]


def test_plan_batting_restitution():
    """plan_batting(restitution=...): the same batted velocity (apex 1 m)
    whatever the COR, the terminal state satisfies the impact law with
    that COR ((v+ - u) . n = -e (v- - u) . n, u the racket velocity), and
    a higher COR gives a lower racket speed along its normal (measured:
    0.40, -0.07, -0.34 m/s for 0.7, 0.85, 0.95: the racket pushes, then
    gives way); unset, it is racket.restitution's."""
    terminals = {cor: _terminal(apex=APEX, restitution=cor)
                 for cor in (0.5, 0.7, 0.85)}
    speeds = []
    for cor, terminal in terminals.items():
        np.testing.assert_allclose(terminal.ball_velocity_after,
                                   terminals[0.7].ball_velocity_after,
                                   atol=1e-12)
        n, u = terminal.normal, terminal.racket_velocity
        assert (terminal.ball_velocity_after - u) @ n == pytest.approx(
            -cor * (terminal.ball_velocity_before - u) @ n, abs=1e-9)
        speeds.append(float(u @ terminal.body_z))
    print(f"\nracket speed along its normal: {np.round(speeds, 3)} m/s")
    assert speeds[0] > speeds[1] > speeds[2]
    assert SCENARIO.racket.restitution == 0.7
    default = _terminal(apex=APEX)
    assert default.normal_speed == terminals[0.7].normal_speed


# --- the juggling section of the scenario ------------------------------------

def test_juggling_duration_beyond_the_batting_cap():
    """duration 1000 s loads with juggling.enabled, and is refused
    without it with the batting cap's message."""
    scenario = scenario_from_yaml("duration: 1000\njuggling:\n"
                                  "  enabled: true\n")
    assert scenario.duration == 1000.0
    assert scenario.juggling.enabled
    with pytest.raises(ScenarioError) as raised:
        scenario_from_yaml("duration: 1000\n")
    assert str(raised.value) == (f"duration: must be in (0, "
                                 f"{MAX_DURATION:g}] s, got 1000.0")
    assert str(raised.value) == "duration: must be in (0, 600] s, got 1000.0"


BAD_JUGGLING = {
    "apex_height": ("apex_height: 0",
                    "juggling.apex_height: must be positive, got 0.0"),
    "aim_gain": ("aim_gain: 1.5",
                 "juggling.aim_gain: must be in (0, 1), got 1.5"),
    "bats": ("bats: 0", "juggling.bats: must be at least 1, got 0"),
    "batting_point": ("batting_point: [0.0, 0.1, 0.6]",
                      "juggling.batting_point: expected 2 numbers, got "
                      "[0.0, 0.1, 0.6]"),
}


@pytest.mark.parametrize("line, message", BAD_JUGGLING.values(),
                         ids=BAD_JUGGLING)
def test_bad_juggling_values(line, message):
    """Each bad juggling value gives one line naming its key and value."""
    with pytest.raises(ScenarioError) as raised:
        scenario_from_yaml(f"juggling:\n  enabled: true\n  {line}\n")
    assert str(raised.value) == message
    assert "\n" not in str(raised.value)


# --- juggling._Watch ---------------------------------------------------------

WATCH_DT = 0.01  # s between log samples
QUAD_Z = 0.4  # m, the quadrotor's CoM (home)
# s of simulated time, the throw in the watched logs (the scenario's
# ball.release_time: the watch's failures count from it)
RELEASE = SCENARIO.ball.release_time


def _juggled(rises, tail=0.5):
    """Synthetic logs: the ball held at rest on the batting plane until
    RELEASE s (the hover before the throw), thrown up from it to
    rises[0] m above it then, batted at each return to the plane to
    the next rise, then falling on for `tail` s after the last return
    (no bat there); the quadrotor level at QUAD_Z. Samples at odd
    multiples of 5 ms. Returns (logs, bat times (s, simulated time))."""
    assert RELEASE > 0.0  # else the hover and the shift go untested
    starts, speeds, t = [RELEASE], [], RELEASE
    for rise in rises:
        speeds.append(np.sqrt(2 * GRAVITY * rise))
        t += 2 * speeds[-1] / GRAVITY
        starts.append(t)
    times = np.arange(0.5 * WATCH_DT, starts[-1] + tail, WATCH_DT)
    segment = np.minimum(np.searchsorted(starts, times, side="right") - 1,
                         len(rises) - 1)
    held = times < RELEASE
    segment[held] = 0
    tau = np.where(held, 0.0, times - np.take(starts, segment))
    v0 = np.where(held, 0.0, np.take(speeds, segment))
    balls = np.zeros((len(times), 6))
    balls[:, 2] = HEIGHT + v0 * tau - 0.5 * GRAVITY * tau**2
    balls[:, 5] = v0 - GRAVITY * tau
    impacts = np.zeros((len(times), size(Impact)))
    impacts[:, 0] = segment  # count: the bats before this sample
    # time of the last (0: none)
    impacts[:, 1] = np.where(segment > 0, np.take(starts, segment), 0.0)
    quadrotors = np.zeros((len(times), 12))
    quadrotors[:, 2] = QUAD_Z
    return ({"time": times, "impact": impacts, "ball_state": balls,
             "quadrotor_state": quadrotors}, starts[1:-1])


def _watch(logs, bats, chunk=None):
    """A _Watch of `bats` bats fed `logs` in drains of `chunk` samples
    (all at once by default); (watch, the index of the sample it ended
    at, or None)."""
    watch = _Watch(SCENARIO, bats)
    n = len(logs["time"])
    chunk = chunk or n
    for begin in range(0, n, chunk):
        if watch.update({key: value[begin:begin + chunk]
                         for key, value in logs.items()}):
            return watch, begin if chunk == 1 else None
    return watch, None


def _first(mask):
    assert mask.any()
    return int(np.argmax(mask))


def test_watch_ends_at_the_requested_bats():
    """Three 1 m bats requested, fed one sample per drain: the run ends,
    without failure, at the first sample after the third bat whose ball
    descends (not at the second bat's descent), with 3 bats; an empty
    drain changes nothing."""
    logs, bat_times = _juggled([1.0, 1.0, 1.0, 1.0])
    watch = _Watch(SCENARIO, 3)
    assert watch.update({key: value[:0] for key, value in logs.items()}) \
        is False
    watch, end = _watch(logs, 3, chunk=1)
    times, vz = logs["time"], logs["ball_state"][:, 5]
    assert end == _first((times > bat_times[2]) & (vz < 0))
    assert watch.failure is None
    assert watch.bats == 3
    assert watch.last_bat == bat_times[2]
    # Fed all at once, the same.
    watch, _ = _watch(logs, 3)
    assert watch.failure is None and watch.bats == 3


def test_watch_missed_ball():
    """The thrown ball never batted: a miss at the first descending sample
    more than MISS_DEPTH (0.2 m) below the quadrotor's CoM (0.995 s
    after the throw), and not before: the run ends there, its time in
    the failure counted from the release."""
    logs, _ = _juggled([1.0], tail=1.0)
    watch, end = _watch(logs, 3, chunk=1)
    k = _first(logs["ball_state"][:, 2] < QUAD_Z - MISS_DEPTH)
    assert end == k
    t = logs["time"][k] - RELEASE
    assert watch.failure == f"the racket missed the ball at {t:.2f} s"
    assert t == pytest.approx(0.995)


def test_watch_no_bat_within_max_bat_interval():
    """A throw high enough not to come down for 5 s: failure at the first
    sample more than max_bat_interval (3 s) after it (not counting the
    hover before it); after a bat at 0.9 s sending it as high, 3 s after
    that bat; the times in the failure from the release."""
    interval = SCENARIO.juggling.max_bat_interval
    for rises, since in (([30.0], RELEASE), ([1.0, 30.0], None)):
        logs, bat_times = _juggled(rises)
        if since is None:
            since = bat_times[0]
        watch, _ = _watch(logs, 3)
        times = logs["time"]
        t = times[_first(times - since > interval)] - RELEASE
        assert watch.failure == (
            f"no bat within juggling.max_bat_interval = {interval:g} s "
            f"at {t:.2f} s")
    assert watch.failure.startswith(
        "no bat within juggling.max_bat_interval = 3 s at 3.9")


def test_watch_low_bat():
    """A bat sending the ball 0.45 m above the batting plane (less than
    MIN_APEX_FRACTION * apex_height = 0.5 m) fails as its ball starts
    down; one of 0.55 m does not."""
    assert MIN_APEX_FRACTION * APEX == 0.5
    logs, bat_times = _juggled([1.0, 0.45, 1.0])
    watch, _ = _watch(logs, 3)
    assert watch.failure == ("bat 1 sent the ball only 0.45 m above the "
                             "batting plane")
    assert watch.bats == 1
    logs, _ = _juggled([1.0, 0.55, 1.0])
    watch, _ = _watch(logs, 2)
    assert watch.failure is None and watch.bats == 2


@pytest.mark.parametrize("axis, tilt, tumbled", [
    (0, 1.6, True), (1, -1.6, True), (0, 1.5, False), (2, 3.0, False)])
def test_watch_tumble(axis, tilt, tumbled):
    """Roll or pitch beyond pi/2 at one sample (0.505 s after the throw)
    is a tumble there, ending the run, its time from the release; 1.5 rad
    of roll, or yaw, is not."""
    logs, _ = _juggled([1.0, 1.0, 1.0])
    k = int(np.searchsorted(logs["time"], RELEASE)) + 50
    logs["quadrotor_state"][k, QUADROTOR_ATTITUDE.start + axis] = tilt
    watch, end = _watch(logs, 2, chunk=1)
    if tumbled:
        assert end == k
        assert watch.failure == (f"the quadrotor tumbled at "
                                 f"{logs['time'][k] - RELEASE:.2f} s")
    else:
        assert watch.failure is None and watch.bats == 2


# --- one short juggling run --------------------------------------------------

BATS = 3


@pytest.fixture(scope="module")
def run():
    """scenarios/juggling.yaml (seed 0) juggled for 3 bats: (result, made,
    failure, bat_metrics)."""
    result, made, failure = juggle(SCENARIO, bats=BATS)
    return result, made, failure, bat_metrics(result, made)


def test_run_makes_the_bats(run):
    """3 bats made, no failure; the run's duration is juggling_duration's
    (12 s from the release) though it ends soon after the third bat
    (3.3 s after the release, ball.release_time); 3 records, their times
    from the release,
    apex errors within 0.15 m and landing errors within 0.1 m
    (measured: at most 0.02 and 0.06 m), the ball re-acquired rising
    0.02 to 0.15 s after each bat (measured: about 0.06 s)."""
    result, made, failure, records = run
    assert made == BATS
    assert failure is None
    assert result.scenario.duration == juggling_duration(SCENARIO, BATS)
    release = result.scenario.ball.release_time
    assert release == RELEASE > 0.0
    assert result.logs["time"][-1] < release + BATS * 1.5
    assert len(records) == BATS
    impacts = Impact(result.logs["impact"].T)
    assert [record["time"] for record in records] == [
        float(impacts.time[_first(impacts.count >= n)]) - release
        for n in range(1, BATS + 1)]
    for record in records:
        print(f"\nbat at {record['time']:.3f} s: apex error "
              f"{record['apex_error']:+.4f} m, landing error "
              f"{record['landing_error']:.4f} m, re-acquired after "
              f"{record['reacquired_after']:.3f} s, COR "
              f"{record['restitution']:.3f}, aim {record['aim']}")
        assert abs(record["apex_error"]) < 0.15
        assert record["landing_error"] < 0.1
        assert 0.02 < record["reacquired_after"] < 0.15
    times = [record["time"] for record in records]
    assert np.all(np.diff(times) > 0.5)
    metrics = juggling_metrics(result, made, failure)
    assert metrics["consecutive_bats"] == BATS
    assert metrics["failure"] is None
    assert metrics["abs_apex_error"]["max"] < 0.15


def test_run_learner_in_the_loop(run):
    """The logged aim: nominal at the first bat; its COR the model's until
    the COR estimator has measured a bat and that estimate's mean after
    (on every sample); its bats count the observed bats, and its target
    and apex are the nominal minus aim_gain times the sum of the
    (clipped) errors it reported so far."""
    result, _, _, records = run
    logs = result.logs
    aims = Aim(logs["aim"].T)
    cor = RestitutionEstimate(logs["restitution"].T)
    first = records[0]["aim"]
    assert first["target"] == [0.0, 0.0, HEIGHT]
    assert first["apex_height"] == APEX
    measured = cor.count >= 1
    assert measured.any() and not measured.all()
    np.testing.assert_array_equal(aims.restitution[~measured],
                                  SCENARIO.racket.restitution)
    np.testing.assert_array_equal(aims.restitution[measured],
                                  cor.mean_restitution[measured])
    correction = np.zeros(3)
    seen = 0
    assert aims.bats.max() >= BATS - 1
    for k in range(len(logs["time"])):
        if aims.bats[k] > seen:
            assert aims.bats[k] == seen + 1
            seen += 1
            errors = np.array([aims.landing_error_x[k],
                               aims.landing_error_y[k], aims.apex_error[k]])
            correction -= GAIN * np.clip(errors, -MAX_ERROR_STEP,
                                         MAX_ERROR_STEP)
        np.testing.assert_allclose(
            [aims.x[k], aims.y[k], aims.apex_height[k]],
            np.array([*SCENARIO.juggling.batting_point, APEX]) + correction,
            atol=1e-12)
        assert aims.z[k] == HEIGHT


def test_run_is_deterministic(run):
    """The same scenario juggled again in a new simulation: every log
    array is bit-identical, and so are the bats and failure."""
    result, made, failure, _ = run
    again, made_again, failure_again = juggle(SCENARIO, bats=BATS)
    assert (made_again, failure_again) == (made, failure)
    assert again.logs.keys() == result.logs.keys()
    for name, values in result.logs.items():
        assert np.array_equal(again.logs[name], values), name


def test_metrics_requested_bats_are_the_bats_juggled(run):
    """The metrics of juggle(scenario, bats=3) request 3 bats, as their
    scenario does (juggling.yaml asks for 200)."""
    result, made, failure, _ = run
    metrics = juggling_metrics(result, made, failure)
    assert metrics["requested_bats"] == BATS
    assert metrics["scenario"]["juggling"]["bats"] == BATS
