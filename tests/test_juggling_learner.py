"""The JugglingLearner (planning/juggling_learner.py) on estimates and
predictions built by hand in the signals layouts: the bats it observes
(the throw is not one), the apex and landing errors, the aim correction
and its clips, learning switched off, invalid estimates, and its aim
output (nominal before any bat, the COR it passes on, the learnt
correction)."""

import copy
import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from helpers.juggling import APEX, GAIN, HEIGHT, SCENARIO
from quadbat_drake.planning.juggling_learner import (
    MAX_ERROR_STEP,
    JugglingLearner,
    LearnerState,
)
from quadbat_drake.scenario import GRAVITY, believed
from quadbat_drake.signals import (
    AIM_TARGET,
    PREDICTION_POSITION,
    Aim,
    BallEstimate,
    Prediction,
    RestitutionEstimate,
    zeros,
)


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
