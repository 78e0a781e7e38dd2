"""The geometric controller's minimum-jerk primitive to the bat
(planning/motion_primitives.py)."""

import numpy as np
import pytest
from scipy.integrate import quad

from quadbat_drake.planning.batting_plan import (
    PlanningFailure,
    batting_terminals,
)
from quadbat_drake.planning.effort import (
    EffortLimits,
    sampled_effort,
    sampled_peak,
)
from quadbat_drake.planning.motion_primitives import (
    cost,
    plan_primitive,
    primitive_ends,
)
from quadbat_drake.planning.reference import boundary_coefficients, evaluate
from quadbat_drake.plants.ball_model import predict_plane_crossing
from quadbat_drake.scenario import GRAVITY, load_scenario

SCENARIO = load_scenario()
START = np.array([[0.0, 0.0, 0.4], [0.1, -0.2, 0.3], [0.5, 0.2, -1.0]])
NORMAL = np.array([0.1, -0.05, 1.0]) / np.linalg.norm([0.1, -0.05, 1.0])


def _crossing(scenario=SCENARIO):
    ball = scenario.ball
    return predict_plane_crossing(
        np.array(ball.initial_position), np.array(ball.initial_velocity),
        scenario.batting.height, ball)


def _rest():
    start = np.zeros((5, 3))
    start[0] = SCENARIO.quadrotor.initial_position
    return start


@pytest.mark.parametrize("order", [3, 4])
def test_the_cost_is_the_integral_of_the_squared_jerk_or_snap(order):
    end = np.array([[0.3, 0.2, 0.6], [0.0, 0.1, 0.8], [1.0, 0.5, 2.0],
                    [0.0, 0.0, 0.0]])[:order]
    start = np.concatenate([START, [[0.2, -0.1, 0.4]]])[:order]
    c = boundary_coefficients(start, end, 0.9)
    numeric = quad(lambda t: float(np.sum(evaluate(c, t)[order] ** 2)),
                   0.0, 0.9)[0]
    assert cost(c, 0.9, order) == pytest.approx(numeric, rel=1e-9)


@pytest.mark.parametrize("order", [3, 4])
def test_the_terminal_thrust_is_the_least_cost_along_the_normal(order):
    """The end acceleration is u n - g e_z + d, u the minimiser of the
    cost (a neighbour on either side costs more), unless clipped to the
    band; for the snap's, the end jerk is zero."""
    disturbance = np.array([0.3, -0.2, 0.0])
    position, velocity = np.array([0.2, 0.3, 0.6]), np.array([0, 0, 0.5])
    start = np.concatenate([START, [[0.2, -0.1, 0.4]]])[:order]

    def cost_at(u):
        end = np.stack([position, velocity,
                        u * NORMAL - [0, 0, GRAVITY] + disturbance,
                        np.zeros(3)])[:order]
        return cost(boundary_coefficients(start, end, 1.0), 1.0, order)

    end = primitive_ends(start, position, velocity, NORMAL, 1.0,
                         disturbance, (0.0, 50.0), order)
    assert end.shape == (order, 3)
    np.testing.assert_array_equal(end[3:], 0.0)
    np.testing.assert_allclose(end[:2], [position, velocity])
    thrust = end[2] + [0, 0, GRAVITY] - disturbance
    u = float(np.linalg.norm(thrust))
    np.testing.assert_allclose(thrust / u, NORMAL, atol=1e-12)
    assert cost_at(u) < min(cost_at(u - 0.05), cost_at(u + 0.05))
    clipped = primitive_ends(start, position, velocity, NORMAL, 1.0,
                             disturbance, (u + 1.0, 50.0), order)
    assert np.linalg.norm(clipped[2] + [0, 0, GRAVITY] - disturbance) == \
        pytest.approx(u + 1.0)


@pytest.mark.parametrize("primitive", ["jerk", "snap"])
def test_the_primitive_meets_the_racket_at_the_bat(primitive):
    """From rest, on the default throw: the reference starts at the
    vehicle's state and meets Eq. 32's terminal state at the bat (its
    position, velocity and, through the thrust's direction, the racket
    attitude; for the snap's, no attitude rate), within the limits;
    past the bat it runs on at the terminal acceleration."""
    terminal, reference, choice = plan_primitive(
        SCENARIO, time=0.0, start=_rest(), crossing=_crossing(),
        primitive=primitive)
    start = reference.derivatives(0.0)
    np.testing.assert_allclose(start[:3], _rest()[:3], atol=1e-12)
    end = reference.derivatives(terminal.time)
    np.testing.assert_allclose(end[0], terminal.position, atol=1e-9)
    np.testing.assert_allclose(end[1], terminal.racket_velocity, atol=1e-9)
    feedforward = reference.feedforward(terminal.time)
    np.testing.assert_allclose(feedforward[1:3],
                               [terminal.phi, terminal.theta], atol=1e-9)
    if primitive == "snap":
        np.testing.assert_allclose(end[3], 0.0, atol=1e-9)
        np.testing.assert_allclose(feedforward[3:5], 0.0, atol=1e-9)
    later = reference.derivatives(terminal.time + 0.05)
    np.testing.assert_allclose(later[2], end[2], atol=1e-9)
    assert 0.0 < choice.effort <= 1.0
    assert choice.flight_time in [t for t, _ in batting_terminals(
        SCENARIO, _crossing(), SCENARIO.batting.target, SCENARIO.ball,
        None, SCENARIO.racket)]
    limits = EffortLimits.of(SCENARIO.quadrotor, SCENARIO.controller)
    d, _ = reference.derivatives_at(np.linspace(0.0, terminal.time, 200))
    peak = sampled_effort(d, SCENARIO.quadrotor.mass, limits,
                          np.zeros(3))[0]
    assert np.array_equal(sampled_peak(d, SCENARIO.quadrotor.mass, limits,
                                       np.zeros(3)), peak)
    peak = peak.max()
    assert peak <= 1.0 + 0.05  # 16 samples chose it; 200 see a bit more


def test_a_bat_out_of_the_band_is_refused_with_its_effort():
    """The same bat 0.25 s away asks for more than the rotors have."""
    crossing = _crossing()
    with pytest.raises(PlanningFailure, match=(
            r"^no motion primitive to the bat within the limits \(least "
            r"peak effort [0-9.]+ over 7 batted flight times\)$")):
        plan_primitive(SCENARIO, time=crossing.time - 0.25,
                       start=_rest(), crossing=crossing)
    with pytest.raises(PlanningFailure, match="out of reach"):
        plan_primitive(SCENARIO, time=crossing.time - 0.1,
                       start=_rest(), crossing=crossing)
