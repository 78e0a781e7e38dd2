"""BallTracker (estimators/ball_tracker.py: Algorithm 1 with an EKF on
Eq. 31 and the drag coefficient) on synthetic mocap frames: its ports,
convergence on noisy throws, its outputs through a Drake context, and
the uncertainty of crossing_prediction (against Monte Carlo, exact
without noise). Frames that are hard to associate (static markers,
dropouts, outliers, two balls) are in test_ball_tracker_frames.py,
PerfectBallTracker in test_perfect_ball_tracker.py; identifying a drag
coefficient other than the model's: tests/test_drag_identification.py.

Throws are integrated with plants/ball_model.propagate (drag), sampled
at the mocap rate, with seeded Gaussian noise of mocap.position_noise.
The frames are fed to BallTracker.process_frame directly (fast); one test
runs the same frames through a Drake Simulator."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from helpers.ball_tracker import (
    BALL,
    DT,
    HEIGHT,
    PARAMS,
    SCENARIO,
    _errors,
    _flight,
    _noisy,
    _run,
    _same_tracks,
    _tracker,
)
from quadbat_drake.estimators.ball_tracker import (
    DRAG_COEFFICIENT,
    crossing_prediction,
)
from quadbat_drake.plants.ball_model import (
    predict_plane_crossing,
    propagate,
    with_drag_coefficient,
)
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import (
    BALL_POSITION,
    BALL_VELOCITY,
    ESTIMATE_STATE,
    ESTIMATE_STD,
    BallEstimate,
    Prediction,
    size,
)


def test_structure():
    """Ports by name and size and one abstract state (the update's timing,
    every 1/mocap.rate s from 0, is checked through a Simulator below)."""
    tracker = _tracker(SCENARIO)
    assert tracker.num_input_ports() == 1
    assert tracker.GetInputPort("points") is not None
    assert tracker.GetOutputPort("ball_estimate").size() \
        == size(BallEstimate)
    assert tracker.GetOutputPort("prediction").size() == size(Prediction)
    context = tracker.CreateDefaultContext()
    assert context.num_abstract_states() == 1
    assert context.num_continuous_states() == 0
    assert context.num_discrete_state_groups() == 0


def test_converges_on_noisy_throws():
    """Ten seeded noisy throws. From 0.3 s on the chosen trajectory's
    crossing is within 3 reported standard deviations and within 5 cm /
    5 ms of the truth (the racket is 6.5 cm in radius). 3 sigma: the
    filter is conservative here (the truth has no process noise; over 30
    seeds the RMS error was about 0.6 sigma), so 3 sigma fails only for a
    biased or overconfident filter. The estimated state is within 4 sigma
    of the truth at every check, and so is the drag coefficient (the
    model's, the ball's here). The reported prediction std falls
    strictly with time (shorter horizon), the velocity std far below its
    value at the start (0.15 m/s from one pair of points), and the RMS
    error over the seeds at 0.5 s is below the one at 0.05 s."""
    tracker = _tracker(SCENARIO)
    truth = _flight()
    checks = (10, 20, 40, 60, 100)  # frames: 0.05 to 0.5 s
    table = np.zeros((10, len(checks), 4))
    velocity_std = np.zeros((10, len(checks)))
    for seed in range(10):
        history = _run(tracker, [p[None] for p in _noisy(truth, seed)])
        for j, k in enumerate(checks):
            track = tracker.chosen(history[k])
            assert track.label == 0 and len(history[k].trajectories) == 1
            table[seed, j] = _errors(track, truth[k], k * DT)
            std = np.sqrt(np.diag(track.covariance))
            np.testing.assert_array_less(
                np.abs(track.mean - np.r_[truth[k], BALL.drag_coefficient]),
                4 * std)
            velocity_std[seed, j] = std[BALL_VELOCITY].max()
    rms_position = np.sqrt(np.mean(table[:, :, 0]**2, axis=0))
    rms_time = np.sqrt(np.mean(table[:, :, 1]**2, axis=0))
    print("\nt (s)  RMS pos (mm)  pos std (mm)  RMS time (ms)  time std (ms)"
          "  vel std (m/s)")
    for j, k in enumerate(checks):
        print(f"{k * DT:5.2f} {1e3 * rms_position[j]:11.2f} "
              f"{1e3 * table[0, j, 2]:12.2f} {1e3 * rms_time[j]:13.3f} "
              f"{1e3 * table[0, j, 3]:13.3f} {velocity_std[0, j]:13.4f}")
    late = table[:, 3:]  # 0.3 s and 0.5 s
    assert np.all(late[..., 0] < 3 * late[..., 2])
    assert np.all(np.abs(late[..., 1]) < 3 * late[..., 3])
    assert np.all(late[..., 0] < 0.05)
    assert np.all(np.abs(late[..., 1]) < 0.005)
    assert np.all(np.diff(table[:, :, 2], axis=1) < 0)
    assert np.all(np.diff(table[:, :, 3], axis=1) < 0)
    assert np.all(velocity_std < 0.2 * 0.15)
    assert rms_position[-1] < rms_position[0]
    assert rms_time[-1] < rms_time[0]


class _FrameSource(LeafSystem):
    """Emits PointFrame k of a list at time k DT (sample-and-hold)."""

    def __init__(self, frames):
        super().__init__()
        self._frames = frames
        self.DeclareAbstractOutputPort(
            "points", lambda: AbstractValue.Make(
                PointFrame(0.0, np.zeros((0, 3)))), self._calc)

    def _calc(self, context, output):
        k = min(int(np.floor(context.get_time() / DT + 1e-9)),
                len(self._frames) - 1)
        output.set_value(PointFrame(k * DT, self._frames[k]))


def test_outputs_through_a_drake_context():
    """The same frames through a Drake Simulator: the abstract state equals
    process_frame's; both outputs are zero before confirmation (9 samples
    at 0.04 s) and valid after; the estimate is the chosen trajectory
    moved to the context time (also between frames) with the std of its
    propagated covariance, within 4 sigma of the truth there, its drag
    coefficient and that one's std too, and the prediction is
    crossing_prediction of that state (with its drag coefficient)."""
    truth = _flight()
    frames = [p[None] for p in _noisy(truth, 0)]
    builder = DiagramBuilder()
    source = builder.AddSystem(_FrameSource(frames))
    tracker = builder.AddSystem(_tracker(SCENARIO))
    builder.Connect(source.get_output_port(), tracker.GetInputPort("points"))
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    context = tracker.GetMyContextFromRoot(root)
    estimate_port = tracker.GetOutputPort("ball_estimate")
    prediction_port = tracker.GetOutputPort("prediction")
    history = _run(_tracker(SCENARIO), frames)

    simulator.AdvanceTo(0.0425)  # frames 0 to 8 (k DT, k = 0..8) processed
    assert _same_tracks(tracker.tracker_state(context), history[8])
    assert tracker.tracker_state(context).trajectories[0].samples == 9
    np.testing.assert_array_equal(estimate_port.Eval(context),
                                  np.zeros(size(BallEstimate)))
    np.testing.assert_array_equal(prediction_port.Eval(context),
                                  np.zeros(size(Prediction)))

    for t in (0.0475, 0.3, 0.3025):
        simulator.AdvanceTo(t)
        # Last frame processed: AdvanceTo(t) leaves the update at t itself
        # for the next step.
        k = int(np.ceil(t / DT - 1e-9)) - 1
        state = tracker.tracker_state(context)
        assert state.time == pytest.approx(k * DT)
        assert _same_tracks(state, history[k])
        estimate = BallEstimate(estimate_port.Eval(context))
        assert estimate.valid == 1.0
        track = state.trajectories[0]
        mean, cov = tracker._predict(track.mean, track.covariance,
                                     t - track.time)
        np.testing.assert_allclose(estimate[ESTIMATE_STATE], mean[:6],
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(estimate[ESTIMATE_STD],
                                   np.sqrt(np.diag(cov))[:6], rtol=1e-12)
        assert estimate.drag_coefficient == mean[DRAG_COEFFICIENT]
        assert estimate.drag_coefficient_std == pytest.approx(
            np.sqrt(cov[DRAG_COEFFICIENT, DRAG_COEFFICIENT]), rel=1e-12)
        assert 0 < estimate.drag_coefficient_std \
            < PARAMS.drag_coefficient_std * BALL.drag_coefficient
        assert abs(estimate.drag_coefficient - BALL.drag_coefficient) \
            < 4 * estimate.drag_coefficient_std
        p, v = propagate(truth[k, BALL_POSITION], truth[k, BALL_VELOCITY],
                         t - k * DT, BALL)
        np.testing.assert_array_less(
            np.abs(estimate[ESTIMATE_STATE] - np.concatenate([p, v])),
            4 * estimate[ESTIMATE_STD])
        np.testing.assert_allclose(
            prediction_port.Eval(context),
            crossing_prediction(mean, cov, t, HEIGHT, BALL), rtol=0,
            atol=1e-12)


def _crossing(x, ball):
    """[x_c, y_c, t_c] of predict_plane_crossing for a state [p, v] flown
    with `ball`'s drag, or [p, v, C_d] flown with C_d."""
    if len(x) > DRAG_COEFFICIENT:
        ball = with_drag_coefficient(ball, x[DRAG_COEFFICIENT])
    c = predict_plane_crossing(x[BALL_POSITION], x[BALL_VELOCITY], HEIGHT,
                               ball)
    return np.r_[c.position[:2], c.time]


def _crossing_jacobian(mean, ball, step=1e-5):
    """d[x_c, y_c, t_c]/d(mean) of predict_plane_crossing by central
    differences (mean: [p, v] or [p, v, C_d])."""
    J = np.zeros((3, len(mean)))
    for i in range(len(mean)):
        e = np.zeros(len(mean))
        e[i] = step
        J[:, i] = (_crossing(mean + e, ball)
                   - _crossing(mean - e, ball)) / (2 * step)
    return J


def _tracked(seed=0, frame=60):
    tracker = _tracker(SCENARIO)
    history = _run(tracker, [p[None] for p in _noisy(_flight(), seed)])
    return history[frame].trajectories[0]


def test_crossing_uncertainty_matches_monte_carlo():
    """crossing_prediction's stds (drag-free linearisation in [p, v],
    Simpson's rule for the drag coefficient) against 400 samples of the
    tracker's 7-state covariance at 0.3 s, each propagated by
    predict_plane_crossing with its own drag coefficient. Within 20%: the
    sample std of 400 draws is good to about 4% (1/sqrt(2N)), and the
    drag-free Jacobian overstates the sensitivities by a few % (drag
    slows the ball over the remaining 0.9 s; 3% with the default ball);
    the deterministic finite-difference Jacobian agrees within 10% for the
    same reason. The drag coefficient matters here: its std (6% of it at
    0.3 s) makes about half of the crossing's variance, and without its
    column the position std would be 25% short of the Monte Carlo one."""
    track = _tracked()
    prediction = Prediction(crossing_prediction(
        track.mean, track.covariance, track.time, HEIGHT, BALL))
    rng = np.random.default_rng(3)
    samples = rng.multivariate_normal(track.mean, track.covariance, 400)
    crossings = np.array([_crossing(s, BALL) for s in samples])
    mc_position = np.sqrt(crossings[:, 0].var(ddof=1)
                          + crossings[:, 1].var(ddof=1))
    mc_time = crossings[:, 2].std(ddof=1)
    J = _crossing_jacobian(track.mean, BALL)
    sigma = J @ track.covariance @ J.T
    fd_position, fd_time = np.sqrt(sigma[0, 0] + sigma[1, 1]), \
        np.sqrt(sigma[2, 2])
    # The same crossing with C_d taken as known (its 6x6 part).
    known = Prediction(crossing_prediction(
        track.mean[:6], track.covariance[:6, :6], track.time, HEIGHT,
        with_drag_coefficient(BALL, track.mean[DRAG_COEFFICIENT])))
    print(f"\nposition std: linearised "
          f"{1e3 * prediction.position_std:.2f} mm "
          f"({1e3 * known.position_std:.2f} mm without C_d's), "
          f"Monte Carlo {1e3 * mc_position:.2f} mm, "
          f"finite differences {1e3 * fd_position:.2f} mm; "
          f"time std: {1e3 * prediction.time_std:.3f}, "
          f"{1e3 * mc_time:.3f}, {1e3 * fd_time:.3f} ms")
    assert prediction.position_std == pytest.approx(mc_position, rel=0.2)
    assert prediction.time_std == pytest.approx(mc_time, rel=0.2)
    assert prediction.position_std == pytest.approx(fd_position, rel=0.1)
    assert prediction.time_std == pytest.approx(fd_time, rel=0.1)
    assert known.position_std < 0.8 * mc_position


def test_crossing_uncertainty_is_exact_without_drag():
    """With no drag the linearisation is the ballistic Jacobian itself:
    its stds equal those of the finite-difference Jacobian of
    predict_plane_crossing to 1e-5 (finite-difference error), for a full,
    correlated covariance."""
    scenario = dataclasses.replace(
        SCENARIO, ball=dataclasses.replace(BALL, drag_coefficient=0.0))
    track = _tracked()
    mean = track.mean[:6]  # [p, v]: flown with scenario.ball's drag
    rng = np.random.default_rng(8)
    root = rng.normal(size=(6, 6)) * np.r_[[0.01] * 3, [0.05] * 3]
    covariance = root @ root.T + track.covariance[:6, :6]
    prediction = Prediction(crossing_prediction(
        mean, covariance, 0.0, scenario.batting.height, scenario.ball))
    J = _crossing_jacobian(mean, scenario.ball)
    sigma = J @ covariance @ J.T
    assert prediction.position_std == pytest.approx(
        np.sqrt(sigma[0, 0] + sigma[1, 1]), rel=1e-5)
    assert prediction.time_std == pytest.approx(np.sqrt(sigma[2, 2]),
                                                rel=1e-5)
