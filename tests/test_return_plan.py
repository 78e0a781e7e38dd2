"""plan_return: which of the return durations is flown home from a bat."""

import dataclasses

import numpy as np
import pytest

from quadbat_drake.planning.batting_plan import plan_return, return_candidates
from quadbat_drake.scenario import load_scenario

SCENARIO = load_scenario()
TIME = 3.0  # s, the return starts then
# [p, v, a, jerk, snap] of a fast bat (development campaign 77, case 41):
# 0.74 m from home, leaving it at 1.8 m/s.
START = np.zeros((5, 3))
START[0] = [-0.32, 0.69, 0.54]
START[1] = [-0.96, 1.43, 0.48]


def _with_planner(**fields):
    return dataclasses.replace(SCENARIO, planner=dataclasses.replace(
        SCENARIO.planner, **fields))


def _duration(reference) -> float:
    """s from TIME to the end of the return `reference`."""
    last = reference.segments[-1]
    return last.start_time + last.duration - TIME


def _peaks(scenario=SCENARIO, start=START) -> dict:
    """stretch -> peak effort of return_candidates from `start`."""
    return {stretch: peak for stretch, peak, *_ in return_candidates(
        scenario, time=TIME, start=start)}


def test_candidates_span_the_stretches_and_ease_with_time():
    """One candidate per planner.return_stretch, each ending at home at
    rest after its duration; the longer the return, the less its peak
    effort, and from this bat the shortest is beyond return_effort."""
    found = return_candidates(SCENARIO, time=TIME, start=START)
    assert [c[0] for c in found] == SCENARIO.planner.return_stretches
    for stretch, _, reference, gap in found:
        assert gap == np.inf  # alone
        duration = SCENARIO.planner.return_duration * stretch
        assert _duration(reference) == pytest.approx(duration, abs=1e-12)
        end = reference.derivatives(TIME + duration)
        np.testing.assert_allclose(end[0], SCENARIO.quadrotor.home_position,
                                   atol=1e-9)
        np.testing.assert_allclose(end[1:], 0.0, atol=1e-9)
    peaks = [c[1] for c in found]
    assert peaks == sorted(peaks, reverse=True)
    assert peaks[0] > SCENARIO.planner.return_effort


def _flown(scenario, start=START) -> float:
    """The stretch plan_return flies (in planner.return_duration)."""
    return _duration(plan_return(scenario, time=TIME, start=start)) / \
        scenario.planner.return_duration


def test_the_first_return_within_the_effort_is_flown():
    """The first stretch whose peak is within return_effort is flown when
    it is home in time: 1.5 by default from this bat, 1.0 once the
    effort allowed is above its peak."""
    peaks = _peaks()
    assert peaks[1.5] <= SCENARIO.planner.return_effort < peaks[1.0] <= 1.0
    assert _flown(SCENARIO) == pytest.approx(1.5)
    assert _flown(_with_planner(return_effort=1.0)) == pytest.approx(1.0)


def test_a_return_home_in_time_is_preferred_to_a_late_one():
    """From a faster bat (2.7 m/s) the first return within the default
    return_effort (0.6) is stretch 2.0, which is not home in time (not in
    planner.return_checks): the in-time return of least effort, 1.5 at
    0.63, is flown instead, being within the vehicle's range, not the
    late one that fails the maneuver by construction. With only the
    1.2 s return counted in time, beyond the range (1.27), the late one."""
    fast = START.copy()
    fast[1] *= 1.5
    peaks = _peaks(start=fast)
    assert 2.0 not in SCENARIO.planner.return_checks
    assert peaks[2.0] <= SCENARIO.planner.return_effort < peaks[1.5] <= 1.0
    assert peaks[1.0] > 1.0
    assert _flown(SCENARIO, fast) == pytest.approx(1.5)
    assert _flown(_with_planner(return_checks=[1.0]), fast) == \
        pytest.approx(2.0)


def test_with_none_within_the_effort_the_last_is_flown():
    """return_effort below every peak, and no in-time stretch in range
    (return_checks naming none of return_stretches): the longest."""
    low = _with_planner(return_effort=min(_peaks().values()) / 2,
                        return_checks=[0.5])
    assert _flown(low) == pytest.approx(SCENARIO.planner.return_stretches[-1])
