"""The radio link and the mocap latency: Drake DiscreteTimeDelay blocks
measured alone, the same-instant ordering of Drake's updates that
simulation.py compensates for, and the delays end to end in the batting
diagram.

What the measurements show (Drake 1.51.1):

- Alone, DiscreteTimeDelay(T, N) delays its *samples* by exactly N T: over
  [kT, (k+1)T) the output is the input sampled at (k - N) T (the buffer
  has N + 1 entries; N = 0 is a zero-order hold).
- Drake computes all the discrete updates of one instant from the state
  before any of them, so a discrete system sampling another discrete
  system's state output at the same instants sees it one sample late.
  Likewise for unrestricted updates among themselves. Unrestricted
  updates are applied first, though: a discrete update sees the new
  value of an unrestricted one at the same instant.
- So in LQR -> radio link -> stabiliser (all discrete) the link adds one
  sample and the stabiliser another: link_delay_steps = link.delay *
  stabilizer_rate - 2, and the stabiliser applies an LQR command exactly
  link.delay after the LQR computed it.
- The MocapSensor captures in an unrestricted update. The pose delay line
  (discrete) latches each new frame at once and the estimator (discrete)
  reads the line one frame late: mocap_latency_frames - 1 steps. The
  PointFrame delay line is abstract, hence unrestricted like the sensor's
  capture and the tracker's update: each of them sees its input one frame
  late, so that line has mocap_latency_frames - 2 steps (no line for one
  frame).
"""

import dataclasses

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector,
    DiagramBuilder,
    DiscreteStateIndex,
    LeafSystem,
)
from pydrake.systems.primitives import (
    DiscreteTimeDelay,
    LogVectorOutput,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.scenario import (
    GRAVITY,
    ScenarioError,
    load_scenario,
    scenario_from_yaml,
    validate,
)
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import Command, QuadrotorPose, size
from quadbat_drake.control.smith_predictor import smith_delay
from quadbat_drake.diagram import (
    connections,
    has_subsystem,
    link_delay_steps,
    make_batting_diagram,
    mocap_latency_frames,
    set_initial_conditions,
    subsystem,
    systems,
)
from quadbat_drake.simulation import make_simulator

SCENARIO = load_scenario()
# [U1, phi_d, theta_d, phi_dot_d, theta_dot_d, phi_ddot_d, theta_ddot_d]:
# m g and no attitude, rate or acceleration.
HOVER = np.array([SCENARIO.quadrotor.mass * GRAVITY, 0.0, 0.0, 0.0, 0.0,
                  0.0, 0.0])
STABILIZER_PERIOD = 1 / SCENARIO.controller.stabilizer_rate  # 2 ms
FRAME = 1 / SCENARIO.mocap.rate  # 5 ms


def _with(scenario, component, **changes):
    """`scenario` with fields of one section replaced, validated."""
    return validate(dataclasses.replace(scenario, **{
        component: dataclasses.replace(getattr(scenario, component),
                                       **changes)}))


def _thrown_at_once(scenario):
    """`scenario` with the ball thrown at t = 0 (ball.release_time 0): no
    hover before the throw, so the first samples are of the batting
    flight itself."""
    return _with(scenario, "ball", release_time=0.0)


def _ramp(size, duration=1.0):
    """u(t) = offset + slope t, a distinct line per element, offset away
    from 0 so that the delay's initial zeros are never mistaken for it."""
    offset = np.arange(1.0, size + 1)
    slope = np.linspace(-2.0, 3.0, size)
    return (PiecewisePolynomial.FirstOrderHold(
        [0.0, duration], np.stack([offset, offset + slope * duration], 1)),
        offset, slope)


# --- configuration -----------------------------------------------------------

def test_delay_lengths_in_samples():
    """The delay lines are the configured delays less the samples the
    updates' ordering adds: two stabiliser samples for the link (0.03 s:
    15 - 2), none below that; whole mocap frames for the latency."""
    assert SCENARIO.controller.stabilizer_rate == 500.0
    assert SCENARIO.mocap.rate == 200.0
    assert SCENARIO.link.delay == 0.03
    assert SCENARIO.mocap.latency == 0.005
    for delay, steps in ((0.03, 13), (0.02, 8), (0.06, 28), (0.004, 0)):
        assert link_delay_steps(_with(SCENARIO, "link", delay=delay)) \
            == steps
    for latency, frames in ((0.005, 1), (0.01, 2), (0.015, 3)):
        assert mocap_latency_frames(
            _with(SCENARIO, "mocap", latency=latency)) == frames


def test_smith_delay_is_the_transport_delay():
    """By default the Smith predictor's delay is link.delay, and the
    stabiliser's 2 ms sampling without a link; smith.delay overrides."""
    assert smith_delay(SCENARIO) == 0.03
    assert smith_delay(_with(SCENARIO, "link", delay=0.02)) == 0.02
    assert smith_delay(_with(SCENARIO, "link", delay=0.0)) \
        == STABILIZER_PERIOD
    assert smith_delay(_with(SCENARIO, "smith", delay=0.01)) == 0.01
    assert smith_delay(_with(_with(SCENARIO, "link", delay=0.0), "smith",
                             delay=0.0)) == 0.0


@pytest.mark.parametrize("link_delay", [0.0, 0.004, 0.02, 0.03, 0.06])
def test_radio_link_block(link_delay):
    """The radio link exists whenever link.delay > 0 (also with no step
    at 0.004 s) and feeds the stabiliser; without it the LQR does. Period
    1/stabilizer_rate, offset 0, link_delay_steps + 1 entries of the
    7-long command."""
    scenario = _with(SCENARIO, "link", delay=link_delay)
    diagram = make_batting_diagram(scenario)
    wiring = connections(diagram)
    if link_delay == 0:
        assert not has_subsystem(diagram, "radio_link")
        assert wiring[("on_board::stabilizer", "command")] == \
            ("ground_station::lqr", "command")
        return
    link = subsystem(diagram, "radio_link")
    assert wiring[("radio_link", "u")] == ("ground_station::lqr", "command")
    assert wiring[("on_board::stabilizer", "command")] == \
        ("radio_link", "delayed_u")
    event = link.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == pytest.approx(STABILIZER_PERIOD,
                                               rel=1e-12)
    assert event.offset_sec() == 0.0
    assert size(Command) == 7
    assert link.get_input_port().size() == size(Command)
    assert link.get_output_port().size() == size(Command)
    state = link.GetMyContextFromRoot(diagram.CreateDefaultContext()) \
        .get_discrete_state(0)
    assert state.size() == (link_delay_steps(scenario) + 1) * size(Command)


@pytest.mark.parametrize("latency", [0.005, 0.01, 0.015])
def test_mocap_latency_blocks(latency):
    """The pose delay line (discrete, frames - 1 steps, at 5 ms a
    zero-order hold) always feeds the estimator; the PointFrame line
    (abstract: N + 1 frames and the index of the oldest, no discrete
    state; frames - 2 steps) feeds the tracker from two frames up, the
    sensor itself at one. Both at the mocap rate, offset 0."""
    scenario = _with(SCENARIO, "mocap", latency=latency)
    frames = mocap_latency_frames(scenario)
    diagram = make_batting_diagram(scenario)
    context = diagram.CreateDefaultContext()
    wiring = connections(diagram)

    pose = subsystem(diagram, "motion_capture::mocap_latency_pose")
    assert wiring[("motion_capture::mocap_latency_pose", "u")] == \
        ("motion_capture::mocap", "quadrotor_pose")
    assert wiring[("ground_station::estimator", "quadrotor_pose")] == \
        ("motion_capture::mocap_latency_pose", "delayed_u")
    event = pose.GetUniquePeriodicDiscreteUpdateAttribute()
    assert event.period_sec() == pytest.approx(FRAME, rel=1e-12)
    assert event.offset_sec() == 0.0
    assert pose.GetMyContextFromRoot(context).get_discrete_state(0).size() \
        == frames * size(QuadrotorPose)

    if frames == 1:
        assert not has_subsystem(diagram,
                                 "motion_capture::mocap_latency_points")
        assert wiring[("ground_station::ball_tracker", "points")] == \
            ("motion_capture::mocap", "points")
        return
    points = subsystem(diagram, "motion_capture::mocap_latency_points")
    assert wiring[("motion_capture::mocap_latency_points", "u")] == \
        ("motion_capture::mocap", "points")
    assert wiring[("ground_station::ball_tracker", "points")] == \
        ("motion_capture::mocap_latency_points", "delayed_u")
    # Not a discrete update (its period is measured alone, below).
    assert points.GetUniquePeriodicDiscreteUpdateAttribute() is None
    points_context = points.GetMyContextFromRoot(context)
    assert points_context.num_abstract_states() == (frames - 2 + 1) + 1
    assert points_context.num_discrete_state_groups() == 0
    assert isinstance(points_context.get_abstract_state(0).get_value(),
                      PointFrame)


# --- validation --------------------------------------------------------------

@pytest.mark.parametrize("yaml, key, words", [
    ("link:\n  delay: 0.002\n", "link.delay", "at least two stabiliser"),
    ("mocap:\n  latency: 0\n", "mocap.latency", "at least one frame"),
    ("mocap:\n  latency: 0.0\n", "mocap.latency", "at least one frame"),
], ids=["link_one_sample", "mocap_no_latency", "mocap_no_latency_float"])
def test_delays_too_short_for_the_sampling_are_refused(yaml, key, words):
    """The sampling alone delays a command by two stabiliser samples and a
    frame by one: a link.delay of one sample and a zero mocap latency
    cannot be made and are refused, the key named first."""
    with pytest.raises(ScenarioError, match=rf"^{key}: .*{words}"):
        scenario_from_yaml(yaml)
    section, field = key.split(".")
    value = float(yaml.split(":")[-1])
    with pytest.raises(ScenarioError, match=rf"^{key}: .*{words}"):
        _with(load_scenario(), section, **{field: value})


@pytest.mark.parametrize("yaml, key, value, lines", [
    ("link:\n  delay: 0\n", "link.delay", 0.0, None),
    ("link:\n  delay: 0.004\n", "link.delay", 0.004, 0),
    ("mocap:\n  latency: 0.005\n", "mocap.latency", 0.005, 1),
], ids=["no_link", "link_two_samples", "mocap_one_frame"])
def test_the_shortest_delays_are_accepted(yaml, key, value, lines):
    """No link (0), two stabiliser samples and one frame are fine: the
    scenario keeps the value, and the diagram built from it has no radio
    link at 0, a link of 0 steps (a hold, 1 buffered command) at 0.004 s,
    and one mocap frame of latency (a 0-step pose line, no point line)."""
    scenario = scenario_from_yaml(yaml)
    section, field = key.split(".")
    assert getattr(getattr(scenario, section), field) == value
    diagram = make_batting_diagram(scenario)
    context = diagram.CreateDefaultContext()
    if key == "link.delay":
        assert has_subsystem(diagram, "radio_link") == (lines is not None)
        if lines is not None:
            assert link_delay_steps(scenario) == lines
            link = subsystem(diagram, "radio_link")
            assert link.GetMyContextFromRoot(context).get_discrete_state(
                0).size() == (lines + 1) * size(Command)
    else:
        assert mocap_latency_frames(scenario) == lines
        pose = subsystem(diagram, "motion_capture::mocap_latency_pose")
        assert pose.GetMyContextFromRoot(context).get_discrete_state(
            0).size() == lines * size(QuadrotorPose)
        assert not has_subsystem(diagram,
                                 "motion_capture::mocap_latency_points")


# --- a delay alone -----------------------------------------------------------

@pytest.mark.parametrize("period, steps, size", [
    # The radio link (the 7-long command) at 0.03 s, 0.02 s and 0.004 s.
    (STABILIZER_PERIOD, 13, 7),
    (STABILIZER_PERIOD, 8, 7),
    (STABILIZER_PERIOD, 0, 7),
    # The mocap pose at 5 ms, 10 ms and 15 ms.
    (FRAME, 0, size(QuadrotorPose)),
    (FRAME, 1, size(QuadrotorPose)),
    (FRAME, 2, size(QuadrotorPose)),
])
def test_vector_delay_holds_the_input_of_exactly_n_samples_ago(
        period, steps, size):
    """Between samples k and k+1 the output is u((k - N) T) (zeros for
    k < N), so the measured delay of the samples is N T exactly (to
    rounding). A LogVectorOutput at the same period records, at kT, the
    value from before the update at kT: u((k - 1 - N) T), i.e. N + 1
    samples in a log."""
    ramp, offset, slope = _ramp(size)
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(ramp))
    delay = builder.AddSystem(DiscreteTimeDelay(period, steps, size))
    builder.Connect(source.get_output_port(), delay.get_input_port())
    logger = LogVectorOutput(delay.get_output_port(), builder, period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    measured = []
    for k in range(steps + 10):
        for fraction in (0.25, 0.75):
            simulator.AdvanceTo((k + fraction) * period)
            output = delay.get_output_port().Eval(
                delay.GetMyContextFromRoot(simulator.get_context()))
            if k < steps:
                np.testing.assert_array_equal(output, np.zeros(size))
                continue
            np.testing.assert_allclose(
                output, offset + slope * (k - steps) * period, atol=1e-12)
            # The input time whose value is held, from the first element.
            measured.append(k * period - (output[1] - offset[1]) / slope[1])
    np.testing.assert_allclose(measured, steps * period, atol=1e-12)
    log = logger.FindLog(simulator.get_context())
    times, data = log.sample_times(), log.data()
    late = times > (steps + 0.5) * period
    np.testing.assert_allclose(times[late] - (
        (data[1, late] - offset[1]) / slope[1]), (steps + 1) * period,
        atol=1e-12)


class _FrameClock(LeafSystem):
    """A PointFrame stamped with the current time, with one point at
    (t, -t, 2t)."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort(
            "points", lambda: AbstractValue.Make(
                PointFrame(0.0, np.zeros((0, 3)))), self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        output.set_value(PointFrame(t, np.array([[t, -t, 2 * t]])))


@pytest.mark.parametrize("steps", [0, 1, 2])
def test_point_frame_delay_holds_the_frame_of_exactly_n_frames_ago(steps):
    """The abstract delay alone, fed a time-computed input: over
    [kT, (k+1)T) it holds the frame of (k - N) T, and the model value
    (here an empty frame stamped -1 s, as the diagram's) before."""
    builder = DiagramBuilder()
    source = builder.AddSystem(_FrameClock())
    delay = builder.AddSystem(DiscreteTimeDelay(
        FRAME, steps,
        AbstractValue.Make(PointFrame(-1.0, np.zeros((0, 3))))))
    builder.Connect(source.get_output_port(), delay.get_input_port())
    simulator = Simulator(builder.Build())
    for k in range(steps + 8):
        simulator.AdvanceTo((k + 0.5) * FRAME)
        frame = delay.get_output_port().Eval(
            delay.GetMyContextFromRoot(simulator.get_context()))
        if k < steps:
            assert frame.capture_time == -1.0 and len(frame.points) == 0
            continue
        captured = (k - steps) * FRAME
        assert frame.capture_time == pytest.approx(captured, abs=1e-12)
        np.testing.assert_allclose(frame.points,
                                   [[captured, -captured, 2 * captured]],
                                   atol=1e-12)


def test_a_same_rate_consumer_of_a_discrete_command_adds_a_sample_per_hop():
    """The LQR -> radio link -> stabiliser chain with stand-ins of the same
    event kind (periodic discrete updates at offset 0, state outputs) and
    the diagram's link_delay_steps (13): a command that changes at 0.02 s
    (the LQR's second update) leaves the link N + 1 = 14 periods later
    and reaches the stabiliser's state at N + 2 = 15 periods, 0.03 s =
    link.delay: the two samples link_delay_steps leaves out."""
    period = STABILIZER_PERIOD
    steps = link_delay_steps(SCENARIO)
    builder = DiagramBuilder()
    step = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold([0.0, 0.011, 1.0],
                                          [[0.0, 1.0, 1.0]])))
    lqr = builder.AddSystem(ZeroOrderHold(1 / SCENARIO.link.rate, 1))
    link = builder.AddSystem(DiscreteTimeDelay(period, steps, 1))
    stabilizer = builder.AddSystem(ZeroOrderHold(period, 1))
    builder.Connect(step.get_output_port(), lqr.get_input_port())
    builder.Connect(lqr.get_output_port(), link.get_input_port())
    builder.Connect(link.get_output_port(), stabilizer.get_input_port())
    simulator = Simulator(builder.Build())
    changed = {}
    for k in range(40):
        simulator.AdvanceTo((k + 0.5) * period)
        for name, system in (("lqr", lqr), ("link", link),
                             ("stabilizer", stabilizer)):
            value = system.get_output_port().Eval(
                system.GetMyContextFromRoot(simulator.get_context()))[0]
            if value == 1.0 and name not in changed:
                changed[name] = k * period
    assert changed["lqr"] == pytest.approx(0.02, abs=1e-12)
    assert changed["link"] - changed["lqr"] == pytest.approx(
        (steps + 1) * period, abs=1e-12)  # 0.028 s
    assert changed["stabilizer"] - changed["lqr"] == pytest.approx(
        SCENARIO.link.delay, abs=1e-12)  # 0.03 s


class _Capture(LeafSystem):
    """A MocapSensor stand-in: every T its unrestricted update latches the
    time into a discrete state (the pose, a state output) and a PointFrame
    (an abstract state and output), both -1 at first."""

    def __init__(self, period):
        super().__init__()
        index = self.DeclareDiscreteState(BasicVector([-1.0]))
        self._frame = self.DeclareAbstractState(
            AbstractValue.Make(PointFrame(-1.0, np.zeros((0, 3)))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0,
                                                    self._capture)
        self.DeclareStateOutputPort("pose", DiscreteStateIndex(index))
        self.DeclareAbstractOutputPort(
            "points", lambda: AbstractValue.Make(
                PointFrame(-1.0, np.zeros((0, 3)))),
            lambda context, output: output.set_value(
                context.get_abstract_state(self._frame).get_value()))

    def _capture(self, context, state):
        t = context.get_time()
        state.get_mutable_discrete_state(0).SetFromVector([t])
        state.get_mutable_abstract_state(self._frame).set_value(
            PointFrame(t, np.zeros((0, 3))))


class _UnrestrictedLatch(LeafSystem):
    """A BallTracker stand-in: every T its unrestricted update latches the
    capture time of the PointFrame at its input."""

    def __init__(self, period):
        super().__init__()
        self._index = self.DeclareAbstractState(AbstractValue.Make(-1.0))
        self.DeclareAbstractInputPort(
            "points", AbstractValue.Make(PointFrame(-1.0, np.zeros((0, 3)))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0,
                                                    self._latch)

    def latched(self, context):
        return context.get_abstract_state(self._index).get_value()

    def _latch(self, context, state):
        state.get_mutable_abstract_state(self._index).set_value(
            self.get_input_port().Eval(context).capture_time)


@pytest.mark.parametrize("steps", [None, 0, 1, 2])
def test_consumers_of_an_unrestricted_capture(steps):
    """The mocap chain with stand-ins: a discrete consumer (the
    estimator) of the capture, directly or through a vector delay line of
    N steps, sees the frame of 0 and N + 1 frames before its update
    (unrestricted updates are applied first); an unrestricted consumer
    (the tracker) sees the frame of 1 frame before directly, and N + 2
    through an abstract delay line (which updates with the capture)."""
    builder = DiagramBuilder()
    capture = builder.AddSystem(_Capture(FRAME))
    estimator = builder.AddSystem(ZeroOrderHold(FRAME, 1))
    tracker = builder.AddSystem(_UnrestrictedLatch(FRAME))
    pose, points = capture.GetOutputPort("pose"), \
        capture.GetOutputPort("points")
    if steps is not None:
        pose_delay = builder.AddSystem(DiscreteTimeDelay(FRAME, steps, 1))
        points_delay = builder.AddSystem(DiscreteTimeDelay(
            FRAME, steps,
            AbstractValue.Make(PointFrame(-1.0, np.zeros((0, 3))))))
        builder.Connect(pose, pose_delay.get_input_port())
        builder.Connect(points, points_delay.get_input_port())
        pose, points = pose_delay.get_output_port(), \
            points_delay.get_output_port()
    builder.Connect(pose, estimator.get_input_port())
    builder.Connect(points, tracker.get_input_port())
    simulator = Simulator(builder.Build())
    context = simulator.get_context()
    estimator_lag, tracker_lag = (0, 1) if steps is None else \
        (steps + 1, steps + 2)
    for k in range(12):
        simulator.AdvanceTo((k + 0.5) * FRAME)
        seen = {
            "estimator": estimator.get_output_port().Eval(
                estimator.GetMyContextFromRoot(context))[0],
            "tracker": tracker.latched(tracker.GetMyContextFromRoot(context)),
        }
        for name, lag in (("estimator", estimator_lag),
                          ("tracker", tracker_lag)):
            if k >= lag:
                assert seen[name] == pytest.approx((k - lag) * FRAME,
                                                   abs=1e-12), name
            else:  # the initial values (a vector line starts at zeros)
                assert seen[name] in (-1.0, 0.0), name


# --- in the batting diagram --------------------------------------------------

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


# --- initial conditions ------------------------------------------------------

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
