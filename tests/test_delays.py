"""The radio link's and the mocap latency's configuration (diagram.py,
scenario validation): the delay lengths in samples (link_delay_steps,
mocap_latency_frames), the Smith predictor's transport delay, the delay
blocks in the batting diagram and their connections, delays too short
for the sampling rejected and the shortest ones accepted. How Drake's
delays and updates behave is measured in test_delays_drake.py, the
delays end to end in the batting diagram in test_delays_end_to_end.py."""

import pytest

from helpers.delays import FRAME, SCENARIO, STABILIZER_PERIOD, _with
from quadbat_drake.scenario import (
    ScenarioError,
    load_scenario,
    scenario_from_yaml,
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
    subsystem,
)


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
