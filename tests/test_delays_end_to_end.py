"""The radio link and the mocap latency end to end in the batting diagram
(diagram.py, simulation.py): the stabiliser applies the LQR command
link.delay after it was computed; the sensor holds, and the estimator
and the ball tracker process, the frame captured the latency earlier;
set_initial_conditions fills the delay lines, and without a link leaves
the diagram's own case as it was. Why the lines have the lengths they
have: test_delays_drake.py."""

import dataclasses

import numpy as np
import pytest

from helpers.delays import FRAME, SCENARIO, STABILIZER_PERIOD, _with
from quadbat_drake.scenario import GRAVITY, load_scenario, validate
from quadbat_drake.signals import Command, QuadrotorPose, size
from quadbat_drake.diagram import (
    has_subsystem,
    link_delay_steps,
    make_batting_diagram,
    mocap_latency_frames,
    set_initial_conditions,
    subsystem,
    systems,
)
from quadbat_drake.simulation import make_simulator


# [U1, phi_d, theta_d, phi_dot_d, theta_dot_d, phi_ddot_d, theta_ddot_d]:
# m g and no attitude, rate or acceleration.
HOVER = np.array([SCENARIO.quadrotor.mass * GRAVITY, 0.0, 0.0, 0.0, 0.0,
                  0.0, 0.0])


def _thrown_at_once(scenario):
    """`scenario` with the ball thrown at t = 0 (ball.release_time 0): no
    hover before the throw, so the first samples are of the batting
    flight itself."""
    return _with(scenario, "ball", release_time=0.0)


def _batting(scenario):
    diagram = make_batting_diagram(scenario)
    simulator = make_simulator(diagram, scenario)
    context = simulator.get_mutable_context()
    set_initial_conditions(diagram, context, scenario)

    def output(name, port):
        system = subsystem(diagram, name)
        return system.GetOutputPort(port).Eval(
            system.GetMyContextFromRoot(context))
    return diagram, simulator, context, output


@pytest.mark.parametrize("link_delay", [0.03, 0.02, 0.06, 0.004, 0.0])
def test_stabiliser_applies_the_lqr_command_exactly_link_delay_later(
        link_delay):
    """In the batting diagram (the paper's scenario) the stabiliser's
    `control` over [kP, (k+1)P) is its control law on the LQR's command
    of exactly link.delay = D P earlier and the quadrotor's state at kP,
    exactly; with D one period less or more the commands do not match
    (they change at every LQR tick). Before D periods it applies the
    hover commands the link was filled with. Without a link (0 s) the
    stabiliser's own sampling delays by one period. The control law
    includes the attitude error's integral (controller.attitude_ki),
    replayed here sample by sample from zero with the same commands and
    states. The ball is thrown at t = 0: the window is the flight's
    start."""
    scenario = _thrown_at_once(_with(load_scenario(), "link",
                                     delay=link_delay))
    samples = max(int(round(link_delay / STABILIZER_PERIOD)), 1)
    diagram, simulator, _, output = _batting(scenario)
    stabilizer = subsystem(diagram, "on_board::stabilizer")
    period = STABILIZER_PERIOD
    command, control, state = [], [], []
    for k in range(samples + 110):
        simulator.AdvanceTo(k * period)  # before the updates at kP
        state.append(output("world::quadrotor", "state").copy())
        simulator.AdvanceTo((k + 0.5) * period)
        command.append(output("ground_station::lqr", "command").copy())
        control.append(output("on_board::stabilizer", "control").copy())
    command, control = np.array(command), np.array(control)
    # The LQR's command changes at each of its ticks in the window.
    ticks = int(round(1 / (SCENARIO.link.rate * period)))  # 10 periods
    changes = np.nonzero(np.any(np.diff(command, axis=0) != 0, axis=1))[0]
    np.testing.assert_array_equal(
        changes + 1, np.arange(1, (len(command) - 1) // ticks + 1) * ticks)
    integral, expected = np.zeros(3), []
    for k in range(len(control)):
        applied = command[k - samples] if k >= samples else HOVER
        integral = stabilizer.integrate(integral, applied, state[k])
        expected.append(stabilizer.compute_control(applied, state[k],
                                                   integral))
    assert scenario.controller.attitude_ki > 0 and np.any(integral != 0)
    np.testing.assert_array_equal(control, expected)
    # The collective thrust passes through: the delay seen directly.
    np.testing.assert_array_equal(control[samples:, 0],
                                  command[:-samples, 0])
    for wrong in (samples - 1, samples + 1):
        if wrong > 0:
            assert not np.array_equal(control[wrong:, 0],
                                      command[:-wrong, 0])
    np.testing.assert_array_equal(control[:samples, 0], HOVER[0])
    # Each time the LQR changes its command (at an LQR tick), the thrust
    # applied changes to it exactly D periods (link.delay) later.
    for j in changes + 1:
        if j + samples < len(control):
            assert control[j + samples, 0] == command[j, 0] \
                != control[j + samples - 1, 0]


@pytest.fixture(scope="module", params=[0.005, 0.01, 0.015])
def mocap_samples(request):
    """The first 0.25 s of the paper's experiment (the ball thrown at
    t = 0) with mocap.latency 5, 10 and 15 ms, sampled mid-frame: the
    estimator's and the ball tracker's state and the sensor's frames (the
    frame captured at kT is held over [kT, (k+1)T))."""
    scenario = _thrown_at_once(_with(load_scenario(), "mocap",
                                     latency=request.param))
    diagram, simulator, context, output = _batting(scenario)
    estimator = subsystem(diagram, "ground_station::estimator")
    tracker = subsystem(diagram, "ground_station::ball_tracker")
    samples = dict(scenario=scenario, estimator=estimator, tracker=tracker,
                   pose=[], points=[], estimator_state=[], tracker_state=[])
    # Before any update.
    samples["initial_estimator_state"] = estimator.GetMyContextFromRoot(
        context).get_discrete_state(0).value().copy()
    samples["initial_tracker_state"] = tracker.tracker_state(
        tracker.GetMyContextFromRoot(context))
    for k in range(50):
        simulator.AdvanceTo((k + 0.5) * FRAME)
        samples["pose"].append(
            output("motion_capture::mocap", "quadrotor_pose").copy())
        samples["points"].append(output("motion_capture::mocap", "points"))
        samples["estimator_state"].append(estimator.GetMyContextFromRoot(
            context).get_discrete_state(0).value().copy())
        samples["tracker_state"].append(tracker.tracker_state(
            tracker.GetMyContextFromRoot(context)))
    return samples


def test_the_sensor_holds_the_frame_of_the_last_instant(mocap_samples):
    s = mocap_samples
    for k, (pose, points) in enumerate(zip(s["pose"], s["points"])):
        assert QuadrotorPose(pose).time == pytest.approx(k * FRAME,
                                                         abs=1e-12)
        assert points.capture_time == pytest.approx(k * FRAME, abs=1e-12)


def test_estimator_processes_the_frame_captured_latency_earlier(
        mocap_samples):
    """At its update at kT the estimator takes exactly the frame captured
    at kT - mocap.latency: its state is filter_step of its previous state
    with that frame (bit for bit), so the last processed capture time is
    kT - latency after every valid frame (dropped ones are skipped);
    before the first such frame it has processed nothing."""
    s = mocap_samples
    frames = mocap_latency_frames(s["scenario"])
    latency = s["scenario"].mocap.latency
    estimator = s["estimator"]
    previous = s["initial_estimator_state"]
    valid = 0
    for k, state in enumerate(s["estimator_state"]):
        if k < frames:
            np.testing.assert_array_equal(state, previous)
        else:
            frame = s["pose"][k - frames]
            pose = QuadrotorPose(frame)
            assert pose.time == pytest.approx(k * FRAME - latency,
                                              abs=1e-12)
            np.testing.assert_array_equal(
                state, estimator.filter_step(previous, frame))
            if pose.valid == 1.0:
                valid += 1
                assert state[0] == pose.time
            else:
                assert state[0] < pose.time
        previous = state
    assert valid > 0.9 * (len(s["estimator_state"]) - frames)
    # No other lag fits: one frame less or more is a different filter.
    for wrong in (frames - 1, frames + 1):
        if wrong < 0:
            continue
        assert any(
            not np.array_equal(s["estimator_state"][k], estimator.filter_step(
                s["estimator_state"][k - 1], s["pose"][k - wrong]))
            for k in range(wrong + 1, len(s["pose"])))


def _same_tracker_state(a, b):
    assert a.time == b.time and a.next_label == b.next_label
    np.testing.assert_array_equal(a.previous_points, b.previous_points)
    assert len(a.trajectories) == len(b.trajectories)
    for x, y in zip(a.trajectories, b.trajectories):
        assert (x.label, x.time, x.samples, x.missing) == \
            (y.label, y.time, y.samples, y.missing)
        np.testing.assert_array_equal(x.mean, y.mean)
        np.testing.assert_array_equal(x.covariance, y.covariance)


def test_tracker_processes_the_points_captured_latency_earlier(
        mocap_samples):
    """At its update at kT the ball tracker takes exactly the point frame
    captured at kT - mocap.latency: its state is process_frame of its
    previous state with that frame (bit for bit) and its time kT -
    latency. It does track the ball meanwhile (a confirmed trajectory)."""
    s = mocap_samples
    frames = mocap_latency_frames(s["scenario"])
    latency = s["scenario"].mocap.latency
    tracker = s["tracker"]
    states = s["tracker_state"]
    for k in range(frames, len(states)):
        frame = s["points"][k - frames]
        assert frame.capture_time == pytest.approx(k * FRAME - latency,
                                                   abs=1e-12)
        assert states[k].time == frame.capture_time
        _same_tracker_state(states[k],
                            tracker.process_frame(states[k - 1], frame))
    assert tracker.chosen(states[-1]) is not None
    for k in range(frames - 1):  # nothing captured reached it yet
        assert states[k].time < 0




@pytest.mark.parametrize("link_delay", [0.03, 0.004])
def test_set_initial_conditions_fills_the_link_with_hover_commands(
        link_delay):
    """The default link state is zeros (a thrust-free link.delay); after
    set_initial_conditions every buffer entry (link_delay_steps + 1 of
    them: 14 at 0.03 s, one at 0.004 s), hence the output, is the hover
    command [m g, 0, 0, 0, 0, 0, 0]."""
    scenario = _with(load_scenario(), "link", delay=link_delay)
    diagram = make_batting_diagram(scenario)
    context = diagram.CreateDefaultContext()
    link = subsystem(diagram, "radio_link")
    link_context = link.GetMyContextFromRoot(context)
    steps = link_delay_steps(scenario)
    assert link_context.get_discrete_state(0).size() == \
        size(Command) * (steps + 1)
    np.testing.assert_array_equal(
        link.get_output_port().Eval(link_context), np.zeros(size(Command)))
    set_initial_conditions(diagram, context, scenario)
    np.testing.assert_allclose(link.get_output_port().Eval(link_context),
                               [scenario.quadrotor.mass * GRAVITY, 0, 0, 0,
                                0, 0, 0], rtol=1e-15)
    np.testing.assert_array_equal(
        link_context.get_discrete_state(0).value(),
        np.tile(HOVER, steps + 1))


def _vectors(diagram, context):
    """Every vector a Context holds, by (system, kind, index): each
    subsystem's continuous state, discrete state groups and numeric
    parameters (set_initial_conditions writes nothing else)."""
    vectors = {}
    for name, system in systems(diagram).items():
        own = system.GetMyContextFromRoot(context)
        if own.num_continuous_states():
            vectors[name, "continuous", 0] = \
                own.get_continuous_state_vector().CopyToVector()
        for i in range(own.num_discrete_state_groups()):
            vectors[name, "discrete", i] = own.get_discrete_state(i).value()
        for i in range(own.num_numeric_parameter_groups()):
            vectors[name, "numeric parameter", i] = \
                own.get_numeric_parameter(i).CopyToVector()
    return {key: np.array(value) for key, value in vectors.items()}


def _changed(before, after):
    """The keys of two _vectors of one context whose values differ."""
    return {key for key in before
            if not np.array_equal(before[key], after[key], equal_nan=True)}


@pytest.mark.parametrize("release_time", [2.0, 0.0])
def test_set_initial_conditions_without_a_link(release_time):
    """With link.delay = 0 there is no link to fill, and with the
    diagram's own case (throw, target and seed) the call changes nothing:
    every continuous and discrete state and numeric parameter is as the
    diagram made it. Another case (another seed, so another drawn world)
    makes the context that of the case's own diagram, setting exactly the
    ball's throw, the planner's target, the mocap seed and the world: the
    ball's drag and COR, and the quadrotor's parameters, its hover's
    rotor thrusts among them, from which its motors' state departs (so
    the comparison does see what the call writes). The
    throw's velocity is the ball's numeric parameter; the ball's state
    takes it only if the ball is already flying (release_time 0): the
    default scenario's ball, released at 2 s, stays at rest at its
    (unchanged) position."""
    scenario = _with(load_scenario(), "link", delay=0.0)
    assert scenario.ball.release_time == 2.0
    scenario = _with(scenario, "ball", release_time=release_time)
    diagram = make_batting_diagram(scenario)
    assert not has_subsystem(diagram, "radio_link")
    context = diagram.CreateDefaultContext()
    before = _vectors(diagram, context)
    set_initial_conditions(diagram, context, scenario)
    assert _changed(before, _vectors(diagram, context)) == set()
    other = validate(dataclasses.replace(
        scenario, seed=scenario.seed + 7,
        ball=dataclasses.replace(scenario.ball,
                                 initial_velocity=[1.45, 1.8, 5.55]),
        batting=dataclasses.replace(scenario.batting,
                                    target=[0.3, -0.2, 0.6])))
    set_initial_conditions(diagram, context, other)
    after = _vectors(diagram, context)
    own = make_batting_diagram(other)
    own_context = own.CreateDefaultContext()
    set_initial_conditions(own, own_context, other)
    assert _changed(after, _vectors(own, own_context)) == set()
    changed = _changed(before, after)
    flying = ({("world::ball", "continuous", 0)} if release_time == 0.0
              else set())
    quadrotor = "world::quadrotor"
    assert {key for key in changed if key[0] != quadrotor} == flying | {
        ("world::ball", "numeric parameter", 0),
        ("world::ball", "numeric parameter", 1),
        ("ground_station::planner", "numeric parameter", 0),
        ("motion_capture::mocap", "numeric parameter", 0)}
    # Four of the quadrotor's parameter groups: the body's spatial
    # inertia, the mixer's rotors, the motors' world and the wind; its
    # state (the motors depart from the hover of each world) stays.
    assert sorted(key[1:] for key in changed if key[0] == quadrotor) == [
        ("numeric parameter", i) for i in (2, 4, 5, 6)]
