"""The radio link and the mocap latency: Drake DiscreteTimeDelay blocks
configured as simulation.py does, measured alone and in the batting
diagram.

What the measurements show (Drake 1.51.1):

- Alone, DiscreteTimeDelay(T, N) delays its *samples* by exactly N T: over
  [kT, (k+1)T) the output is the input sampled at (k - N) T (the buffer
  has N + 1 entries).
- Anything that samples the delay's output at the same instants (a
  LogVectorOutput at period T, or a discrete system at the same rate)
  reads it before the delay's own update at that instant, so it sees
  N + 1 samples.
- In the same way, a delay whose input is another discrete system's state
  output (the LQR's command) samples the value from before that system's
  update at the same instant. In the batting diagram the radio link's
  output therefore lags the LQR's command by link_delay_steps + 1 = 16
  stabiliser periods (0.032 s, not link.delay = 0.03 s), and the
  stabiliser applies it one period later still (0.034 s).
- The mocap pose delay is discrete and the MocapSensor captures in an
  unrestricted update (Drake applies those first), so the pose delay lags
  the capture by exactly mocap_latency_frames frames. The PointFrame delay
  is abstract, hence an unrestricted update simultaneous with the
  sensor's: it latches the previous frame, so the points lag the capture
  by one frame more than the pose (10 ms instead of 5 ms).
"""

import dataclasses

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    DiscreteTimeDelay,
    LogVectorOutput,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.scenario import GRAVITY, load_scenario
from quadbat_drake.sensors.mocap_sensor import POSE_SIZE, POSE_TIME, PointFrame
from quadbat_drake.simulation import (
    link_delay_steps,
    make_batting_diagram,
    make_simulator,
    mocap_latency_frames,
    resolve,
    set_initial_conditions,
)

SCENARIO = resolve(load_scenario())
HOVER = np.array([SCENARIO.quadrotor.mass * GRAVITY, 0.0, 0.0])


def _with(scenario, component, **changes):
    return dataclasses.replace(scenario, **{component: dataclasses.replace(
        getattr(scenario, component), **changes)})


def _ramp(size, duration=1.0):
    """u(t) = offset + slope t, a distinct line per element, offset away
    from 0 so that the delay's initial zeros are never mistaken for it."""
    offset = np.arange(1.0, size + 1)
    slope = np.linspace(-2.0, 3.0, size)
    return (PiecewisePolynomial.FirstOrderHold(
        [0.0, duration], np.stack([offset, offset + slope * duration], 1)),
        offset, slope)


def test_delay_lengths_in_samples():
    """The default scenario and the 0.02 s variant, at the 500 Hz
    stabiliser rate and the 200 Hz mocap rate."""
    assert SCENARIO.controller.stabilizer_rate == 500.0
    assert SCENARIO.link.delay == 0.03
    assert link_delay_steps(SCENARIO) == 15
    assert link_delay_steps(_with(SCENARIO, "link", delay=0.02)) == 10
    assert mocap_latency_frames(SCENARIO) == 1
    assert mocap_latency_frames(_with(SCENARIO, "mocap", latency=0.01)) == 2


def test_batting_diagram_delays_are_configured_as_tested_here():
    """The blocks measured below are built like the diagram's: period,
    offset 0 and buffer length (N + 1 entries) match."""
    diagram = make_batting_diagram(SCENARIO)
    context = diagram.CreateDefaultContext()
    expected = {
        "radio_link": (1 / SCENARIO.controller.stabilizer_rate,
                       link_delay_steps(SCENARIO)),
        "mocap_latency_pose": (1 / SCENARIO.mocap.rate,
                               mocap_latency_frames(SCENARIO)),
    }
    for name, (period, steps) in expected.items():
        block = diagram.GetSubsystemByName(name)
        event = block.GetUniquePeriodicDiscreteUpdateAttribute()
        assert event.period_sec() == pytest.approx(period, rel=1e-12)
        assert event.offset_sec() == 0.0
        size = block.get_input_port().size()
        state = block.GetMyContextFromRoot(context).get_discrete_state(0)
        assert state.size() == (steps + 1) * size
    assert diagram.GetSubsystemByName("radio_link").get_input_port() \
        .size() == 3
    points = diagram.GetSubsystemByName("mocap_latency_points")
    points_context = points.GetMyContextFromRoot(context)
    # Abstract: N + 1 PointFrames and the index of the oldest, no discrete
    # state, so its update is an unrestricted one (see the module notes).
    assert points_context.num_abstract_states() \
        == mocap_latency_frames(SCENARIO) + 2
    assert points_context.num_discrete_state_groups() == 0
    assert isinstance(points_context.get_abstract_state(0).get_value(),
                      PointFrame)


# --- a delay alone -----------------------------------------------------------

@pytest.mark.parametrize("period, steps, size", [
    # The radio link (3 commands) at 0.03 s and 0.02 s.
    (1 / 500, link_delay_steps(SCENARIO), 3),
    (1 / 500, link_delay_steps(_with(SCENARIO, "link", delay=0.02)), 3),
    # The mocap pose at 5 ms and 10 ms.
    (1 / 200, mocap_latency_frames(SCENARIO), POSE_SIZE),
    (1 / 200, mocap_latency_frames(_with(SCENARIO, "mocap", latency=0.01)),
     POSE_SIZE),
])
def test_vector_delay_holds_the_input_of_exactly_n_samples_ago(
        period, steps, size):
    """Between samples k and k+1 the output is u((k - N) T) (zeros for
    k < N), so the measured delay of the samples is N T exactly (to
    rounding): 0.03 s, 0.02 s, 5 ms, 10 ms. A LogVectorOutput at the
    same period records, at kT, the value from before the update at kT:
    u((k - 1 - N) T), i.e. N + 1 samples in a log."""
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


@pytest.mark.parametrize("latency", [0.005, 0.01])
def test_point_frame_delay_holds_the_frame_of_exactly_n_frames_ago(latency):
    """The abstract delay alone, fed a time-computed input: over
    [kT, (k+1)T) it holds the frame of (k - N) T, and the model value
    (an empty frame at 0 s) before."""
    period = 1 / SCENARIO.mocap.rate
    frames = mocap_latency_frames(_with(SCENARIO, "mocap", latency=latency))
    builder = DiagramBuilder()
    source = builder.AddSystem(_FrameClock())
    delay = builder.AddSystem(DiscreteTimeDelay(
        period, frames, AbstractValue.Make(PointFrame(0.0, np.zeros((0, 3))))))
    builder.Connect(source.get_output_port(), delay.get_input_port())
    simulator = Simulator(builder.Build())
    for k in range(frames + 8):
        simulator.AdvanceTo((k + 0.5) * period)
        frame = delay.get_output_port().Eval(
            delay.GetMyContextFromRoot(simulator.get_context()))
        if k < frames:
            assert frame.capture_time == 0.0 and len(frame.points) == 0
            continue
        captured = (k - frames) * period
        assert frame.capture_time == pytest.approx(captured, abs=1e-12)
        np.testing.assert_allclose(frame.points,
                                   [[captured, -captured, 2 * captured]],
                                   atol=1e-12)


def test_a_same_rate_consumer_of_a_discrete_command_adds_a_sample_per_hop():
    """The LQR -> radio link -> stabiliser chain with stand-ins of the same
    event kind (periodic discrete updates at offset 0, state outputs): a
    command that changes at 0.02 s (the LQR's second update) leaves the
    link at 0.052 s (N + 1 = 16 periods) and reaches the stabiliser's
    state at 0.054 s (N + 2), against the nominal 0.05 s."""
    period = 1 / SCENARIO.controller.stabilizer_rate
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
        (steps + 1) * period, abs=1e-12)  # 0.032 s
    assert changed["stabilizer"] - changed["lqr"] == pytest.approx(
        (steps + 2) * period, abs=1e-12)  # 0.034 s


# --- in the batting diagram --------------------------------------------------

@pytest.fixture(scope="module")
def batting_samples():
    """The first 0.12 s of the paper's experiment, sampled at a quarter of
    each stabiliser period (never on a mocap or LQR sample instant)."""
    diagram = make_batting_diagram(SCENARIO)
    simulator = make_simulator(diagram, SCENARIO)
    context = simulator.get_mutable_context()
    set_initial_conditions(diagram, context, SCENARIO)
    systems = {name: diagram.GetSubsystemByName(name) for name in (
        "lqr", "radio_link", "mocap", "mocap_latency_pose",
        "mocap_latency_points", "estimator", "ball_tracker")}

    def output(name, port=None):
        system = systems[name]
        port = system.GetOutputPort(port) if port else \
            system.get_output_port()
        return port.Eval(system.GetMyContextFromRoot(context))

    period = 1 / SCENARIO.controller.stabilizer_rate
    samples = {key: [] for key in (
        "time", "command", "link", "capture", "pose_delay", "points_delay",
        "estimator", "tracker")}
    for k in range(60):
        t = (k + 0.25) * period
        simulator.AdvanceTo(t)
        samples["time"].append(t)
        samples["command"].append(output("lqr", "command").copy())
        samples["link"].append(output("radio_link").copy())
        samples["capture"].append(output("mocap", "quadrotor_pose")[POSE_TIME])
        samples["pose_delay"].append(output("mocap_latency_pose")[POSE_TIME])
        samples["points_delay"].append(
            output("mocap_latency_points").capture_time)
        estimator = systems["estimator"]
        samples["estimator"].append(estimator.GetMyContextFromRoot(
            context).get_discrete_state(0).value()[0])
        tracker = systems["ball_tracker"]
        samples["tracker"].append(tracker.tracker_state(
            tracker.GetMyContextFromRoot(context)).time)
    return {key: np.array(value) for key, value in samples.items()}


def test_radio_link_lags_the_lqr_command_by_one_step_more_than_nominal(
        batting_samples):
    """In the batting diagram the radio link's output is the LQR's command
    of 16 stabiliser periods (0.032 s) earlier, not 15 (link.delay = 0.03
    s): the link samples the LQR's state output before the LQR's update
    at the same instant. The LQR's command changes during the run, so 15
    periods do not match."""
    steps = link_delay_steps(SCENARIO)
    command, link = batting_samples["command"], batting_samples["link"]
    assert np.any(np.diff(command[steps:], axis=0) != 0)
    np.testing.assert_array_equal(link[steps + 1:], command[:-(steps + 1)])
    assert not np.array_equal(link[steps:], command[:-steps])
    # Until then the link plays out the hover commands it was filled with.
    np.testing.assert_array_equal(link[:steps + 1],
                                  np.tile(HOVER, (steps + 1, 1)))


def test_mocap_latency_of_the_pose_and_of_the_points(batting_samples):
    """Capture time held by each block minus the current frame's capture
    time: the pose delay lags by exactly mocap_latency_frames (5 ms); the
    points delay by one frame more (10 ms). The estimator and the ball
    tracker, updating at the same instants, process the frames of 2 and
    3 frames before their update (they stamp with the capture time and
    the estimator predicts to the current time)."""
    period = 1 / SCENARIO.mocap.rate
    frames = mocap_latency_frames(SCENARIO)
    s = batting_samples
    settled = s["time"] > 0.03
    # The sensor holds the frame of floor(t / T) T.
    np.testing.assert_allclose(s["capture"],
                               np.floor(s["time"] / period) * period,
                               atol=1e-12)
    lag = {name: (s["capture"] - s[name])[settled] / period
           for name in ("pose_delay", "points_delay")}
    np.testing.assert_allclose(lag["pose_delay"], frames, atol=1e-9)
    np.testing.assert_allclose(lag["points_delay"], frames + 1, atol=1e-9)
    # The processed frames; the estimator skips dropped frames (their
    # time is not taken), so it lags by at least frames + 1.
    last_update = np.floor(s["time"] / period) * period
    tracker_lag = (last_update - s["tracker"])[settled] / period
    np.testing.assert_allclose(tracker_lag, frames + 2, atol=1e-9)
    estimator_lag = np.round((last_update - s["estimator"])[settled]
                             / period)
    assert estimator_lag.min() == frames + 1
    assert np.mean(estimator_lag == frames + 1) > 0.9


# --- initial conditions ------------------------------------------------------

def test_set_initial_conditions_fills_the_link_with_hover_commands():
    """The default link state is zeros (a thrust-free 0.03 s); after
    set_initial_conditions every buffer entry, hence the output, is
    [m g, 0, 0]."""
    scenario = load_scenario()
    diagram = make_batting_diagram(scenario)
    context = diagram.CreateDefaultContext()
    link = diagram.GetSubsystemByName("radio_link")
    link_context = link.GetMyContextFromRoot(context)
    np.testing.assert_array_equal(
        link.get_output_port().Eval(link_context), np.zeros(3))
    set_initial_conditions(diagram, context, scenario)
    np.testing.assert_allclose(link.get_output_port().Eval(link_context),
                               [scenario.quadrotor.mass * GRAVITY, 0, 0],
                               rtol=1e-15)
    steps = link_delay_steps(scenario)
    np.testing.assert_array_equal(
        link_context.get_discrete_state(0).value(),
        np.tile(HOVER, steps + 1))
