"""The Table 1 metrics' functions on hand-made paths and values
(metrics.py): closest_approach (refining a parabola between samples,
ignoring the path before start_time), longest_idle, is_success on one
component above the tolerance, _return_time, and hover_bias."""

import numpy as np
import pytest

from quadbat_drake.metrics import (
    HOME_TOLERANCE,
    HOVER_WINDOW,
    _return_time,
    closest_approach,
    hover_bias,
    is_success,
    longest_idle,
)
from quadbat_drake.scenario import GRAVITY, Scenario


def _parabola(t, p0, v0):
    """Drag-free ballistic path: positions and velocities at times t."""
    t = np.asarray(t)[:, None]
    g = np.array([0.0, 0.0, -GRAVITY])
    return np.hstack([p0 + v0 * t + 0.5 * g * t**2, v0 + g * t])


def test_closest_approach_refines_parabola_between_samples():
    """On a coarsely sampled parabola (100 Hz, ~4 cm apart) the cubic
    Hermite refinement finds the analytic closest point to < 1 mm (its
    sub-samples are 1.6 mm apart), where the best raw sample is > 1 cm
    off."""
    p0, v0 = np.array([0.0, 0.0, 0.0]), np.array([3.0, 1.0, 2.0])
    # A target on a normal of the path through t* = 0.2553 s, between the
    # samples at 0.25 and 0.26 s (and between sub-samples), 5 cm off it.
    t_star = 0.2553
    p_star, v_star = _parabola([t_star], p0, v0)[0].reshape(2, 3)
    normal = np.cross(v_star, [0.0, 0.0, 1.0])
    target = p_star + 0.05 * normal / np.linalg.norm(normal)
    # p* is the analytic closest point only if the distance is minimal
    # there: check with a fine evaluation of the same parabola.
    fine = _parabola(np.linspace(0.0, 0.6, 600_001), p0, v0)[:, :3]
    exact = fine[np.argmin(np.linalg.norm(fine - target, axis=1))]
    assert np.linalg.norm(exact - p_star) < 1e-5

    times = np.arange(0.0, 0.6, 0.01)
    states = _parabola(times, p0, v0)
    raw = states[np.argmin(np.linalg.norm(states[:, :3] - target, axis=1)),
                 :3]
    found = closest_approach(times, states, target, start_time=0.0)
    assert np.linalg.norm(raw - p_star) > 0.01
    assert np.linalg.norm(found - p_star) < 0.001


def test_closest_approach_ignores_the_path_before_start_time():
    """A straight path that passes the target early is only searched after
    start_time; fewer than two samples left gives None."""
    times = np.linspace(0.0, 1.0, 11)
    velocity = np.array([1.0, 0.0, 0.0])
    states = np.hstack([times[:, None] * velocity, np.tile(velocity,
                                                           (11, 1))])
    target = np.array([0.2, 0.1, 0.0])  # closest at t = 0.2 s
    found = closest_approach(times, states, target, start_time=0.0)
    np.testing.assert_allclose(found, [0.2, 0.0, 0.0], atol=1e-12)
    later = closest_approach(times, states, target, start_time=0.5)
    np.testing.assert_allclose(later, [0.5, 0.0, 0.0], atol=1e-12)
    assert closest_approach(times, states, target, start_time=0.95) is None


@pytest.mark.parametrize("idle, expected", [
    # Rotor thrusts (N) at 0.002 s samples, the rotors not listed at 1 N.
    ({2: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]}, 0.006),
    # Below 1e-3 N counts as zero thrust; 2e-3 N does not.
    ({2: [0.0, 1.0, 0.0, 0.0005, 1.0, 0.0]}, 0.004),
    ({2: [1.0, 0.002, 1.0, 1.0, 1.0, 1.0]}, 0.0),
    # Two rotors idle one after the other: each rotor's run counts alone.
    ({0: [0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
      1: [1.0, 1.0, 0.0, 0.0, 0.0, 1.0]}, 0.006),
], ids=["three_samples", "below_the_floor", "above_the_floor",
        "per_rotor"])
def test_longest_rotor_idle(idle, expected):
    """The longest run of samples in which one rotor sits at zero thrust,
    in seconds (samples times the log period)."""
    times = np.arange(6) * 0.002
    thrusts = np.ones((6, 4))
    for rotor, column in idle.items():
        thrusts[:, rotor] = column
    assert longest_idle(times, thrusts) == pytest.approx(expected)


def test_a_component_above_the_tolerance_is_no_success():
    """One component just above batting.aim_tolerance fails the whole
    maneuver, whatever the others; at the tolerance it passes."""
    tolerance = Scenario().batting.aim_tolerance
    assert tolerance == 0.15
    for key in "xyz":
        aim = dict(x=0.0, y=0.0, z=0.0, norm=tolerance)
        aim[key] = -tolerance
        assert is_success({"hit": True, "aiming_error": aim}, tolerance)
        aim[key] = -np.nextafter(tolerance, 1.0)
        assert not is_success({"hit": True, "aiming_error": aim},
                              tolerance), key


def _path(distances):
    """Times 0, 1, ... s and states at those distances from home along x."""
    times = np.arange(len(distances), dtype=float)
    states = np.zeros((len(distances), 12))
    states[:, 0] = distances
    return times, states


@pytest.mark.parametrize("distances, start, expected", [
    # Arrives at t = 4 s and stays.
    ([0.0, 0.5, 0.5, 0.3, 0.01, 0.0, 0.02], 1.0, 3.0),
    # Passes through home at t = 2 s, leaves, settles at t = 5 s.
    ([0.0, 0.5, 0.0, 0.5, 0.2, 0.04, 0.0], 1.0, 4.0),
    # Still away at the last sample: never reached.
    ([0.0, 0.5, 0.3, 0.2, 0.1, 0.06], 1.0, None),
    # Home all along; counted from the first sample at or after start.
    ([0.0, 0.0, 0.0, 0.0], 1.5, 0.5),
    ([0.0, 0.0, 0.0, 0.0], 0.0, 0.0),
    # Exactly at the tolerance counts as home.
    ([0.0, 0.5, HOME_TOLERANCE, HOME_TOLERANCE], 1.0, 1.0),
])
def test_return_time(distances, start, expected):
    """s from the return's start until within HOME_TOLERANCE for good."""
    times, states = _path(distances)
    assert _return_time(times, states, start, [0.0, 0.0, 0.0]) == expected


def test_return_time_without_a_return():
    """No return started: None, even when the quadrotor is at home."""
    times, states = _path([0.0, 0.0, 0.0])
    assert _return_time(times, states, None, [0.0, 0.0, 0.0]) is None


def test_return_time_uses_the_home_position():
    """The distance is measured from `home`, not from the origin."""
    times, states = _path([1.0, 1.0, 0.0])
    assert _return_time(times, states, 0.0, [1.0, 0.0, 0.0]) is None
    times, states = _path([0.0, 0.0, 1.0])
    assert _return_time(times, states, 0.0, [1.0, 0.0, 0.0]) == 2.0


def test_hover_bias_is_the_mean_offset_over_the_last_window():
    """hover_bias averages the position error from home over the last
    HOVER_WINDOW s: a quadrotor 3 mm high with 1 mm of noise there (and
    far away before the window) gives (0, 0, 0.003) to the noise's
    standard error; None when it was not home before the window began."""
    times = np.arange(0.0, 3.5 + 1e-9, 0.01)
    home = np.array([0.0, 0.0, 0.4])
    states = np.zeros((len(times), 12))
    states[:, :3] = home + [0.0, 0.0, 0.003]
    rng = np.random.default_rng(0)
    window = times >= times[-1] - HOVER_WINDOW
    states[window, :3] += rng.normal(0.0, 0.001, (window.sum(), 3))
    states[~window, :3] += 1.0  # away: not in the window
    bias = hover_bias(times, states, home, home_time=2.0)
    error = 3 * 0.001 / np.sqrt(window.sum())
    assert bias["z"] == pytest.approx(0.003, abs=error)
    assert abs(bias["x"]) < error and abs(bias["y"]) < error
    assert bias["norm"] == pytest.approx(np.linalg.norm(
        [bias["x"], bias["y"], bias["z"]]))
    assert hover_bias(times, states, home, home_time=3.2) is None
    assert hover_bias(times, states, home, home_time=None) is None
