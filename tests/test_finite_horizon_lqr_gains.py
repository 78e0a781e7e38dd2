"""The FiniteHorizonLqr system's gains (control/finite_horizon_lqr.py):
its ports, the gain schedule of the hover model (stationary when not
batting), the terminal cost on the racket normal, the reference model's
gains along a plan and along hover, and the Drake solver option giving
the Riccati recursion's gains for both LQR models."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw
from pydrake.systems.framework import PortDataType

from helpers.finite_horizon_lqr import (
    DT,
    FEEDFORWARD,
    GAINS,
    HORIZON,
    HOVER,
    HOVER_GAINS,
    QUAD,
    RATE,
    TILTED,
    _batting_plan,
    _drake_along,
    _eq25_by_hand,
    _lqr,
    _quad_state,
    _reference_for,
    _rel_error,
)
from quadbat_drake.control.finite_horizon_lqr import (
    FiniteHorizonLqr,
    infinite_horizon_gain,
    riccati_gains,
)
from quadbat_drake.control.subspace_lqr import SubspaceLqrParams
from quadbat_drake.planning.reference import hover_reference
from quadbat_drake.scenario import Scenario
from quadbat_drake.signals import Command, Disturbance, size


def _module_gains(controller=HOVER_GAINS, rate=RATE):
    """The recursion run here on Eq. 25 with the controller's weights."""
    A, B = _eq25_by_hand(1.0 / rate, QUAD.mass)
    Q = np.diag(controller.q_diagonal)
    R = np.diag(controller.r_diagonal)
    N = int(round(HORIZON * rate))
    K, _ = riccati_gains(A, B, Q, R, controller.terminal_weight * Q, N)
    return K, infinite_horizon_gain(A, B, Q, R), N


def _controller_weights(controller):
    Q = np.diag(controller.q_diagonal)
    return Q, np.diag(controller.r_diagonal), controller.terminal_weight * Q


def test_structure():
    """Ports by name and size (the trajectory abstract, for the planner's
    Reference; the Smith predictor's disturbance, the Disturbance layout,
    which may stay unconnected), a command of 7 (the Command layout), one
    discrete
    group holding hover thrust, level attitude and no feed-forward at
    start, and one periodic update at the link rate."""
    lqr = _lqr()
    sizes = {"quadrotor_state": 12, "reference": 8,
             "feedforward": size(Command), "time_to_go": 1,
             "disturbance": size(Disturbance)}
    assert size(Disturbance) == 3
    assert lqr.num_input_ports() == len(sizes) + 1
    for name, length in sizes.items():
        assert lqr.GetInputPort(name).size() == length
    trajectory = lqr.GetInputPort("trajectory")
    assert trajectory.get_data_type() == PortDataType.kAbstractValued
    context = lqr.CreateDefaultContext()
    trajectory.FixValue(context, AbstractValue.Make(_batting_plan()[1]))
    assert lqr.num_output_ports() == 1
    assert lqr.GetOutputPort("command").size() == size(Command)
    assert lqr.num_continuous_states() == 0
    assert lqr.num_discrete_state_groups() == 1
    np.testing.assert_array_equal(
        lqr.GetOutputPort("command").Eval(context),
        [HOVER, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    timing = lqr.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == pytest.approx(1.0 / RATE)
    assert timing.offset_sec() == 0.0


@pytest.mark.parametrize("time_to_go, steps", [
    (0.06, 3),  # on a multiple of dt (0.06 / 0.02 rounds below 3)
    (0.06 + 1e-6, 4),  # just above it: one more step
    (0.05, 3),  # between samples: rounds up
    (0.02, 1),
    (0.001, 1),
    (1e-15, 1),  # rounding residue of T - t at the batting time
    (0.4, 20),
    (1.0, 50),  # the whole horizon
    (5.0, 50),  # beyond it: the first gain
])
def test_gain_schedule(time_to_go, steps):
    """lqr_model "hover" (the old behaviour, the paper's Eq. 25):
    gain(time_to_go) is the recursion's K[N - ceil(time_to_go / dt)]
    (exactly the same arithmetic, so 1e-12), and never the stationary gain
    while time_to_go > 0."""
    K, K_stationary, N = _module_gains()
    lqr = _lqr(HOVER_GAINS)
    np.testing.assert_allclose(lqr.gain(time_to_go), K[N - steps],
                               rtol=1e-12, atol=1e-12)
    if steps < 20:  # near the end the gains differ from the stationary
        assert _rel_error(lqr.gain(time_to_go), K_stationary) > 1e-3


@pytest.mark.parametrize("time_to_go, now", [(0.4, 0.0), (0.06, 1.1)])
def test_hover_model_ignores_the_trajectory(time_to_go, now):
    """With lqr_model "hover" the gain does not depend on the trajectory:
    along the tilted batting plan it is the Eq. 25 table's, bit for bit."""
    lqr = _lqr(HOVER_GAINS)
    np.testing.assert_array_equal(
        lqr.gain(time_to_go, _batting_plan()[1], now), lqr.gain(time_to_go))


@pytest.mark.parametrize("controller", [HOVER_GAINS, GAINS])
@pytest.mark.parametrize("time_to_go", [0.0, -1.0, -1e-12])
def test_stationary_gain_when_not_batting(controller, time_to_go):
    """time_to_go <= 0 (hover, return) uses the DARE gain of Eq. 25,
    whichever the LQR model and whatever the trajectory."""
    _, K_stationary, _ = _module_gains(controller)
    # atol: the entries that are zero in exact arithmetic come out of the
    # DARE at about 1e-12 (gains up to 27).
    np.testing.assert_allclose(
        _lqr(controller).gain(time_to_go, _batting_plan()[1], 0.3),
        K_stationary, rtol=1e-12, atol=1e-10)


# (time_to_go, now) along the batting plan (T = 1.18 s): from the plan's
# start, from between two link samples half-way, near the end (3 steps),
# at the rounding residue of the batting time (1 step).
ALONG_PLAN = [(None, 0.0), (None, 0.53), (0.05, -0.05), (1e-15, 0.0)]


def _along_plan(case):
    """(time_to_go, now) for an ALONG_PLAN entry: None = to the batting
    time; a negative `now` counts from the batting time."""
    batting_time, _ = _batting_plan()
    time_to_go, now = case
    if now < 0 or time_to_go == 1e-15:
        now += batting_time
    if time_to_go is None:
        time_to_go = batting_time - now
    return time_to_go, now


def _unit_body_z(nominal):
    """The racket normal (body z) at nominal [U1, phi, theta], yaw 0."""
    return RollPitchYaw(nominal[1], nominal[2], 0.0).ToRotationMatrix() \
        .matrix()[:, 2]


@pytest.mark.parametrize("weight", [0.01, 0.3, 1.0])
@pytest.mark.parametrize("nominal", [[HOVER, 0.0, 0.0]] + TILTED)
def test_terminal_cost_weighs_the_racket_normal_velocity(nominal, weight):
    """The reference model's Qf at the batting time (terminal_cost of the
    nominal there): the position entries are terminal_weight Q's; a
    velocity error along the racket normal (body z at the nominal
    attitude) costs what terminal_weight Q charges for it, one across the
    normal `tangential_velocity_weight` times that (the frictionless
    impact does not see it), and the two do not mix; Qf is symmetric
    positive semi-definite. At weight 1 it is terminal_weight Q itself.
    1e-12: rounding."""
    controller = dataclasses.replace(GAINS,
                                     tangential_velocity_weight=weight)
    Qf = _lqr(controller).terminal_cost(np.asarray(nominal))
    Q, _, Qf_plain = _controller_weights(controller)
    position, velocity = [0, 2, 4], [1, 3, 5]
    np.testing.assert_array_equal(Qf[np.ix_(position, position)],
                                  Qf_plain[np.ix_(position, position)])
    np.testing.assert_array_equal(Qf[np.ix_(position, velocity)], 0.0)
    # The presets weigh the three velocities alike: q_v.
    q_v = Qf_plain[1, 1]
    assert np.all(np.diag(Qf_plain)[velocity] == q_v)
    normal = _unit_body_z(nominal)
    across = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9
                      else [0.0, 1.0, 0.0])
    across /= np.linalg.norm(across)
    V = Qf[np.ix_(velocity, velocity)]
    assert normal @ V @ normal == pytest.approx(q_v, rel=1e-12)
    assert across @ V @ across == pytest.approx(weight * q_v, rel=1e-12)
    assert abs(normal @ V @ across) < 1e-12 * q_v
    np.testing.assert_allclose(Qf, Qf.T, rtol=0, atol=1e-12 * q_v)
    assert np.linalg.eigvalsh(Qf).min() > -1e-12 * q_v
    if weight == 1.0:
        np.testing.assert_allclose(Qf, Qf_plain, rtol=0, atol=1e-12 * q_v)


def _reference_model_drake_gain(controller, reference, time_to_go, now):
    """The first gain of Drake's LQR (_drake_along) for the reference
    model: the ceil(time_to_go / dt) steps left from `now`, Qf the
    terminal cost of the nominal at the step after the last."""
    steps = FiniteHorizonLqr.steps_left(time_to_go, DT)
    times = now + DT * np.arange(steps)
    Q, R, _ = _controller_weights(controller)
    Qf = _lqr(controller).terminal_cost(
        reference.nominal_inputs([now + steps * DT])[0])
    return _drake_along(reference, times, Q, R, Qf)[0][0]


@pytest.mark.parametrize("weight", [0.01, 1.0])
@pytest.mark.parametrize("case", ALONG_PLAN)
def test_reference_model_gain_is_drakes_along_the_trajectory(case, weight):
    """lqr_model "reference" (the default preset): gain(time_to_go,
    trajectory, now) is the first gain of Drake's finite-horizon LQR on
    the independent Eq2Translation_ linearised along the trajectory at
    now, now + dt, ... for the ceil(time_to_go / dt) steps left, with the
    controller's Q, R and the terminal cost at the batting step (plain
    terminal_weight Q at tangential weight 1); relative error 1e-9. Where
    the plan is tilted it is not the hover gain (more than 1 % off)."""
    time_to_go, now = _along_plan(case)
    _, reference = _batting_plan()
    controller = dataclasses.replace(GAINS,
                                     tangential_velocity_weight=weight)
    gain = _lqr(controller).gain(time_to_go, reference, now)
    K_drake = _reference_model_drake_gain(controller, reference, time_to_go,
                                          now)
    assert _rel_error(gain, K_drake) < 1e-9
    hover = _lqr(dataclasses.replace(controller, lqr_model="hover"))
    assert _rel_error(gain, hover.gain(time_to_go)) > 0.01


def test_reference_model_ticks_along_one_plan_reuse_its_recursion():
    """Ticks dt apart on one trajectory (the LQR's 50 Hz along a plan)
    take the gains of the first tick's recursion: each equals a fresh
    LQR's gain at that tick (relative 1e-12: the same recursion on the
    same grid); another trajectory object is solved afresh."""
    T, reference = _batting_plan()
    lqr = _lqr()
    now = 0.3
    first = lqr.gain(T - now, reference, now)
    memo = lqr._plan_gains
    for k in range(1, 6):
        t = now + k * DT
        np.testing.assert_allclose(lqr.gain(T - t, reference, t),
                                   _lqr().gain(T - t, reference, t),
                                   rtol=1e-12, atol=1e-12)
        assert lqr._plan_gains is memo
    replanned = dataclasses.replace(reference)
    np.testing.assert_allclose(lqr.gain(T - now, replanned, now), first,
                               rtol=1e-12, atol=1e-12)
    assert lqr._plan_gains[0] is replanned


@pytest.mark.parametrize("time_to_go", [0.02, 0.3, 1.0])
def test_reference_model_along_hover_is_the_hover_model(time_to_go):
    """Along a hover reference the reference model's nominal is [m g, 0,
    0] at every step, so with tangential weight 1 its gain is Eq. 25's
    (1e-12: m g through the flat outputs may differ in the last bit).
    With the default weight (0.01) the horizontal velocity at the end
    (across the level racket's normal) is barely weighed, and the gain
    differs within reach of the batting time, most near it (measured with
    the default preset's P_N = Q, R = diag(0.01, 30, 30): 2.4e-3 one step
    before, 2.1e-4 at 0.3 s); over a 1 s horizon that has faded (3.9e-5)."""
    trajectory = hover_reference(QUAD.initial_position, 0.0, QUAD.mass)
    plain = dataclasses.replace(GAINS, tangential_velocity_weight=1.0)
    hover = _lqr(dataclasses.replace(plain, lqr_model="hover"))
    np.testing.assert_allclose(
        _lqr(plain).gain(time_to_go, trajectory, 0.2),
        hover.gain(time_to_go), rtol=1e-12, atol=1e-12)
    difference = _rel_error(_lqr(GAINS).gain(time_to_go, trajectory, 0.2),
                            hover.gain(time_to_go))
    assert difference > {0.02: 1e-3, 0.3: 1e-4, 1.0: 1e-5}[time_to_go]


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_drake_solver_option_gives_riccati_gains(preset):
    """lqr_model "hover" with lqr_solver "drake" fills the same gain table
    (1e-9 relative)."""
    base = Scenario(controller=SubspaceLqrParams(preset=preset,
                                                lqr_model="hover"))
    riccati = _lqr(base.controller)
    drake = _lqr(dataclasses.replace(base.controller, lqr_solver="drake"))
    assert drake.gains.shape == riccati.gains.shape == (50, 3, 6)
    for k in range(50):
        assert _rel_error(drake.gains[k], riccati.gains[k]) < 1e-9, k
    np.testing.assert_allclose(drake.stationary_gain,
                               riccati.stationary_gain, rtol=1e-12)


@pytest.mark.parametrize("case", [
    pytest.param(ALONG_PLAN[0], id="on-grid"),
    pytest.param(ALONG_PLAN[1], id="off-grid"),
    pytest.param(ALONG_PLAN[2], id="off-grid-end")])
def test_drake_solver_along_the_reference_gives_riccati_command(case):
    """lqr_model "reference" with lqr_solver "drake" (Drake's LQR on
    TranslationalDynamics along the trajectory) gives the command of
    lqr_solver "riccati" for the same inputs: the correction -K dw within
    1e-9 relative."""
    time_to_go, now = _along_plan(case)
    trajectory = _batting_plan()[1]
    state = _quad_state()
    state[0:3] += (0.04, -0.03, 0.02)
    reference = _reference_for(_quad_state())
    commands = [
        _lqr(dataclasses.replace(GAINS, lqr_solver=solver)).compute_command(
            state, reference, FEEDFORWARD, time_to_go, trajectory, now)
        for solver in ("riccati", "drake")]
    correction = commands[0] - FEEDFORWARD
    assert np.abs(correction).max() > 1e-3
    assert _rel_error(commands[1] - FEEDFORWARD, correction) < 1e-9
