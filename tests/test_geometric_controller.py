"""The geometric strategy (control/geometric.py): Lee et al.'s position
and attitude loops and how the strategy sits in the stations."""

import dataclasses

import numpy as np
import pytest

from quadbat_drake.control.attitude_stabilizer import PdAttitudeStabilizer
from quadbat_drake.control.geometric_controller import (
    GeometricAttitudeController,
    GeometricPositionController,
    attitude_of,
    thrust_vector,
)
from quadbat_drake.diagram import connections, make_batting_diagram, systems
from quadbat_drake.metrics import compute_metrics
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import (
    GRAVITY,
    ScenarioError,
    load_scenario,
    scenario_from_yaml,
    thrust_band,
    with_controller,
)
from quadbat_drake.signals import Command, QuadrotorState, zeros
from quadbat_drake.simulation import simulate

SCENARIO = load_scenario()
GEOMETRIC = with_controller(SCENARIO, "geometric")
GAINS = GEOMETRIC.controller
Q = SCENARIO.quadrotor


def _position_controller():
    return GeometricPositionController(
        Q, position_gain=GAINS.position_gain,
        velocity_gain=GAINS.velocity_gain,
        terminal_window=GAINS.terminal_window,
        thrust_band=thrust_band(GAINS, Q), max_tilt=GAINS.max_tilt,
        rate=SCENARIO.link.rate)


def _state(**values):
    state = zeros(QuadrotorState)
    state.z = 0.4
    for name, value in values.items():
        setattr(state, name, value)
    return state[:]


def test_thrust_vector_and_attitude_are_inverse():
    for phi, theta in ((0.0, 0.0), (0.2, -0.1), (-0.4, 0.3)):
        direction = thrust_vector(2.0, phi, theta)
        assert np.linalg.norm(direction) == pytest.approx(2.0)
        np.testing.assert_allclose(attitude_of(direction), [phi, theta],
                                   atol=1e-12)


def test_on_the_reference_the_position_loop_sends_the_feedforward():
    """No error, no disturbance: the command is the feedforward (the
    thrust along the vehicle's own axis, which is the feedforward's)."""
    feedforward = np.array([7.0, 0.1, -0.05, 0.2, 0.3, 1.0, -1.0])
    state = _state(phi=0.1, theta=-0.05)
    x = QuadrotorState(state)
    reference = [x.x, 0.0, x.y, 0.0, x.z, 0.0, 0.1, -0.05]
    command = _position_controller().compute_command(state, reference,
                                                     feedforward)
    np.testing.assert_allclose(command, feedforward, atol=1e-12)


def test_a_position_error_pushes_back_with_the_gains():
    """0.1 m low at hover: the thrust rises by m k_x 0.1; 0.1 m/s to +x:
    the set-point pitches back by atan(k_v 0.1 / g); the disturbance's
    thrust error divides the thrust."""
    hover = zeros(Command)
    hover.U1 = hover_thrust(Q)
    controller = _position_controller()
    reference = [0, 0, 0, 0, 0.5, 0, 0, 0]
    low = controller.compute_command(_state(z=0.4), reference, hover[:])
    assert low[0] == pytest.approx(hover.U1 + Q.mass * GAINS.position_gain
                                   * 0.1)
    fast = controller.compute_command(_state(z=0.5, x_dot=0.1), reference,
                                      hover[:])
    assert fast[2] == pytest.approx(np.arctan2(-GAINS.velocity_gain * 0.1,
                                               GRAVITY))
    weak = controller.compute_command(_state(z=0.5), reference, hover[:],
                                      disturbance=[0.0, 0.0, -0.1])
    assert weak[0] == pytest.approx(hover.U1 / 0.9)


def test_near_the_bat_the_position_loop_keeps_the_racket_attitude():
    """A lateral error of 2 cm: outside geometric.terminal_window it
    tilts the set-point, inside it (time to go 0.1 s, or just past the
    bat) the set-point is the feedforward's and only the thrust along it
    changes; -1 (no bat planned) is outside."""
    feedforward = zeros(Command)
    feedforward.U1, feedforward.theta = 7.0, 0.1
    reference = [0.0, 0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.1]
    controller = _position_controller()
    state = _state(x=0.02, theta=0.1)
    assert GAINS.terminal_window == 0.2
    for time_to_go in (0.3, -1.0):
        far = controller.compute_command(state, reference, feedforward[:],
                                         time_to_go=time_to_go)
        assert far[2] < 0.1 - 0.01
    for time_to_go in (0.1, -0.02):
        near = controller.compute_command(state, reference, feedforward[:],
                                          time_to_go=time_to_go)
        np.testing.assert_allclose(near[1:3], [0.0, 0.1], atol=1e-12)
        along = -Q.mass * GAINS.position_gain * 0.02 * np.sin(0.1)
        assert near[0] == pytest.approx(7.0 + along)


def _attitude(command, **state):
    controller = GeometricAttitudeController(
        Q, attitude_gain=GAINS.attitude_gain, rate_gain=GAINS.rate_gain,
        rate=GAINS.stabilizer_rate)
    return controller.compute_control(command, _state(**state))


def test_on_the_set_point_the_attitude_loop_needs_no_torque():
    command = zeros(Command)
    command.U1, command.phi, command.theta = 6.0, 0.2, -0.1
    np.testing.assert_allclose(_attitude(command[:], phi=0.2, theta=-0.1),
                               [6.0, 0.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("error", [("phi", 0.01), ("theta", -0.01),
                                   ("phi_dot", 0.05)])
def test_about_small_angles_the_attitude_loop_is_the_pd_stabiliser(error):
    """At hover, a small attitude or rate error: Lee's torques are the
    paper's PD stabiliser's (Eq. 21) at the gains they share, within 2 %
    (k_R / J = kd kp, k_Omega / J = kd, the Smith predictor's model)."""
    name, value = error
    command = zeros(Command)
    command.U1 = hover_thrust(Q)
    geometric = _attitude(command[:], **{name: value})
    controller = dataclasses.replace(SCENARIO.controller, attitude_ki=0.0)
    pd = PdAttitudeStabilizer(
        Q, controller.attitude_gains(),
        rate=controller.stabilizer_rate).compute_control(
        command[:], _state(**{name: value}))
    axis = 2 if name == "theta" else 1
    assert geometric[axis] == pytest.approx(pd[axis], rel=0.02)
    assert abs(geometric[axis]) > 0


def test_the_strategy_sits_in_the_stations():
    """The planner (with the primitive), the Smith predictor on the
    position loop's command and Lee's attitude loop on board; the link
    carries the position loop's command."""
    diagram = make_batting_diagram(GEOMETRIC)
    wiring = connections(diagram)
    found = set(systems(diagram))
    assert {"ground_station::planner", "ground_station::smith_predictor",
            "ground_station::position_controller",
            "on_board::attitude_controller"} <= found
    assert "ground_station::lqr" not in found
    assert wiring[("radio_link", "u")] == (
        "ground_station::position_controller", "command")
    assert wiring[("ground_station::position_controller",
                   "quadrotor_state")] == (
        "ground_station::smith_predictor", "predicted_state")
    assert wiring[("ground_station::smith_predictor", "command")] == (
        "ground_station::position_controller", "command")
    assert wiring[("on_board::attitude_controller", "command")] == (
        "radio_link", "delayed_u")


def test_the_geometric_controller_bats_the_paper_throw():
    """Default conditions, seed 0: a hit within 0.15 m on each axis."""
    metrics = compute_metrics(simulate(scenario=GEOMETRIC))
    assert metrics["hit"] and metrics.get("failure") is None
    for axis in "xyz":
        assert abs(metrics["aiming_error"][axis]) <= 0.15


@pytest.mark.parametrize("yaml, message", [
    ("controller:\n  kind: geometric\njuggling:\n  enabled: true\n",
     r"^controller.kind: 'geometric' passes but does not juggle alone: "
     r"its bats are motion primitives, not juggling strokes "
     r"\(juggling.enabled without passing.enabled\)$"),
    ("controller:\n  kind: geometric\n  position_gain: 0\n",
     r"^controller.position_gain: must be positive, got 0.0$"),
    ("controller:\n  kind: geometric\n  rate_gain: -1.0\n",
     r"^controller.rate_gain: must be positive, got -1.0$"),
    ("controller:\n  kind: geometric\n  attitude_kp: 10\n",
     r"^controller.attitude_kp: unknown key for controller.kind geometric, a "
     r"key of subspace_lqr \(its keys: kind, smith_predictor, "),
    ("controller:\n  position_gain: 16\n",
     r"^controller.position_gain: unknown key for controller.kind subspace_lqr, "
     r"a key of geometric \(its keys: "),
    ("geometric:\n  position_gain: 16\n",
     r"^geometric: is now controller \(with kind: geometric\)$"),
])
def test_bad_geometric_settings_are_refused(yaml, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_from_yaml(yaml)


def test_the_attitude_gains_are_the_default_stabilisers():
    """About small angles Lee's loop is the paper's default stabiliser,
    which the Smith predictor models."""
    c = SCENARIO.controller
    assert GAINS.attitude_gain == c.attitude_kd * c.attitude_kp
    assert GAINS.rate_gain == c.attitude_kd
