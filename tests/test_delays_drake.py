"""Drake DiscreteTimeDelay blocks measured alone, and the same-instant
ordering of Drake's updates that simulation.py compensates for.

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
  frame)."""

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

from helpers.delays import FRAME, SCENARIO, STABILIZER_PERIOD
from quadbat_drake.sensors.mocap_sensor import PointFrame
from quadbat_drake.signals import QuadrotorPose, size
from quadbat_drake.diagram import link_delay_steps


def _ramp(size, duration=1.0):
    """u(t) = offset + slope t, a distinct line per element, offset away
    from 0 so that the delay's initial zeros are never mistaken for it."""
    offset = np.arange(1.0, size + 1)
    slope = np.linspace(-2.0, 3.0, size)
    return (PiecewisePolynomial.FirstOrderHold(
        [0.0, duration], np.stack([offset, offset + slope * duration], 1)),
        offset, slope)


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
