"""Juggling (juggling.py): the juggling section of the scenario,
juggling._Watch's reasons to stop on synthetic logs (drag-free flights
between bats sampled every 10 ms), and one short run of
scenarios/juggling.yaml (3 bats), flown twice for determinism."""

import numpy as np
import pytest

from helpers.juggling import APEX, GAIN, HEIGHT, SCENARIO
from quadbat_drake.juggling import (
    CHECK_PERIOD,
    MIN_APEX_FRACTION,
    MISS_DEPTH,
    _Watch,
    bat_metrics,
    juggle,
    juggling_duration,
    juggling_metrics,
)
from quadbat_drake.planning.juggling_learner import MAX_ERROR_STEP
from quadbat_drake.scenario import (
    GRAVITY,
    MAX_DURATION,
    ScenarioError,
    scenario_from_yaml,
)
from quadbat_drake.signals import (
    QUADROTOR_ATTITUDE,
    Aim,
    Impact,
    RestitutionEstimate,
    size,
)


def test_juggling_duration_beyond_the_batting_cap():
    """duration 1000 s loads with juggling.enabled, and is refused
    without it with the batting cap's message."""
    scenario = scenario_from_yaml("duration: 1000\njuggling:\n"
                                  "  enabled: true\n")
    assert scenario.duration == 1000.0
    assert scenario.juggling.enabled
    with pytest.raises(ScenarioError) as raised:
        scenario_from_yaml("duration: 1000\n")
    assert str(raised.value) == (f"duration: must be in (0, "
                                 f"{MAX_DURATION:g}] s, got 1000.0")
    assert str(raised.value) == "duration: must be in (0, 600] s, got 1000.0"


BAD_JUGGLING = {
    "apex_height": ("apex_height: 0",
                    "juggling.apex_height: must be positive, got 0.0"),
    "aim_gain": ("aim_gain: 1.5",
                 "juggling.aim_gain: must be in (0, 1), got 1.5"),
    "bats": ("bats: 0", "juggling.bats: must be at least 1, got 0"),
    "batting_point": ("batting_point: [0.0, 0.1, 0.6]",
                      "juggling.batting_point: expected 2 numbers, got "
                      "[0.0, 0.1, 0.6]"),
}


@pytest.mark.parametrize("line, message", BAD_JUGGLING.values(),
                         ids=BAD_JUGGLING)
def test_bad_juggling_values(line, message):
    """Each bad juggling value gives one line naming its key and value."""
    with pytest.raises(ScenarioError) as raised:
        scenario_from_yaml(f"juggling:\n  enabled: true\n  {line}\n")
    assert str(raised.value) == message
    assert "\n" not in str(raised.value)




WATCH_DT = 0.01  # s between log samples
QUAD_Z = 0.4  # m, the quadrotor's CoM (home)
# s of simulated time, the throw in the watched logs (the scenario's
# ball.release_time: the watch's failures count from it)
RELEASE = SCENARIO.ball.release_time


def _juggled(rises, tail=0.5):
    """Synthetic logs: the ball held at rest on the batting plane until
    RELEASE s (the hover before the throw), thrown up from it to
    rises[0] m above it then, batted at each return to the plane to
    the next rise, then falling on for `tail` s after the last return
    (no bat there); the quadrotor level at QUAD_Z. Samples at odd
    multiples of 5 ms. Returns (logs, bat times (s, simulated time))."""
    assert RELEASE > 0.0  # else the hover and the shift go untested
    starts, speeds, t = [RELEASE], [], RELEASE
    for rise in rises:
        speeds.append(np.sqrt(2 * GRAVITY * rise))
        t += 2 * speeds[-1] / GRAVITY
        starts.append(t)
    times = np.arange(0.5 * WATCH_DT, starts[-1] + tail, WATCH_DT)
    segment = np.minimum(np.searchsorted(starts, times, side="right") - 1,
                         len(rises) - 1)
    held = times < RELEASE
    segment[held] = 0
    tau = np.where(held, 0.0, times - np.take(starts, segment))
    v0 = np.where(held, 0.0, np.take(speeds, segment))
    balls = np.zeros((len(times), 6))
    balls[:, 2] = HEIGHT + v0 * tau - 0.5 * GRAVITY * tau**2
    balls[:, 5] = v0 - GRAVITY * tau
    impacts = np.zeros((len(times), size(Impact)))
    impacts[:, 0] = segment  # count: the bats before this sample
    # time of the last (0: none)
    impacts[:, 1] = np.where(segment > 0, np.take(starts, segment), 0.0)
    quadrotors = np.zeros((len(times), 12))
    quadrotors[:, 2] = QUAD_Z
    return ({"time": times, "impact": impacts, "ball_state": balls,
             "quadrotor_state": quadrotors}, starts[1:-1])


def _watch(logs, bats, chunk=None):
    """A _Watch of `bats` bats fed `logs` in drains of `chunk` samples
    (all at once by default); (watch, the index of the sample it ended
    at, or None)."""
    watch = _Watch(SCENARIO, bats)
    n = len(logs["time"])
    chunk = chunk or n
    for begin in range(0, n, chunk):
        if watch.update({key: value[begin:begin + chunk]
                         for key, value in logs.items()}):
            return watch, begin if chunk == 1 else None
    return watch, None


def _first(mask):
    assert mask.any()
    return int(np.argmax(mask))


def test_watch_ends_at_the_requested_bats():
    """Three 1 m bats requested, fed one sample per drain: the run ends,
    without failure, at the first sample after the third bat whose ball
    descends (not at the second bat's descent), with 3 bats; an empty
    drain changes nothing."""
    logs, bat_times = _juggled([1.0, 1.0, 1.0, 1.0])
    watch = _Watch(SCENARIO, 3)
    assert watch.update({key: value[:0] for key, value in logs.items()}) \
        is False
    watch, end = _watch(logs, 3, chunk=1)
    times, vz = logs["time"], logs["ball_state"][:, 5]
    assert end == _first((times > bat_times[2]) & (vz < 0))
    assert watch.failure is None
    assert watch.bats == 3
    assert watch.last_bat == bat_times[2]
    # Fed all at once, the same.
    watch, _ = _watch(logs, 3)
    assert watch.failure is None and watch.bats == 3


def test_watch_missed_ball():
    """The thrown ball never batted: a miss at the first descending sample
    more than MISS_DEPTH (0.2 m) below the quadrotor's CoM (0.995 s
    after the throw), and not before: the run ends there, its time in
    the failure counted from the release."""
    logs, _ = _juggled([1.0], tail=1.0)
    watch, end = _watch(logs, 3, chunk=1)
    k = _first(logs["ball_state"][:, 2] < QUAD_Z - MISS_DEPTH)
    assert end == k
    t = logs["time"][k] - RELEASE
    assert watch.failure == f"the racket missed the ball at {t:.2f} s"
    assert t == pytest.approx(0.995)


def test_watch_no_bat_within_max_bat_interval():
    """A throw high enough not to come down for 5 s: failure at the first
    sample more than max_bat_interval (3 s) after it (not counting the
    hover before it); after a bat at 0.9 s sending it as high, 3 s after
    that bat; the times in the failure from the release."""
    interval = SCENARIO.juggling.max_bat_interval
    for rises, since in (([30.0], RELEASE), ([1.0, 30.0], None)):
        logs, bat_times = _juggled(rises)
        if since is None:
            since = bat_times[0]
        watch, _ = _watch(logs, 3)
        times = logs["time"]
        t = times[_first(times - since > interval)] - RELEASE
        assert watch.failure == (
            f"no bat within juggling.max_bat_interval = {interval:g} s "
            f"at {t:.2f} s")
    assert watch.failure.startswith(
        "no bat within juggling.max_bat_interval = 3 s at 3.9")


def test_watch_low_bat():
    """A bat sending the ball 0.45 m above the batting plane (less than
    MIN_APEX_FRACTION * apex_height = 0.5 m) fails as its ball starts
    down; one of 0.55 m does not."""
    assert MIN_APEX_FRACTION * APEX == 0.5
    logs, bat_times = _juggled([1.0, 0.45, 1.0])
    watch, _ = _watch(logs, 3)
    assert watch.failure == ("bat 1 sent the ball only 0.45 m above the "
                             "batting plane")
    assert watch.bats == 1
    logs, _ = _juggled([1.0, 0.55, 1.0])
    watch, _ = _watch(logs, 2)
    assert watch.failure is None and watch.bats == 2


@pytest.mark.parametrize("axis, tilt, tumbled", [
    (0, 1.6, True), (1, -1.6, True), (0, 1.5, False), (2, 3.0, False)])
def test_watch_tumble(axis, tilt, tumbled):
    """Roll or pitch beyond pi/2 at one sample (0.505 s after the throw)
    is a tumble there, ending the run, its time from the release; 1.5 rad
    of roll, or yaw, is not."""
    logs, _ = _juggled([1.0, 1.0, 1.0])
    k = int(np.searchsorted(logs["time"], RELEASE)) + 50
    logs["quadrotor_state"][k, QUADROTOR_ATTITUDE.start + axis] = tilt
    watch, end = _watch(logs, 2, chunk=1)
    if tumbled:
        assert end == k
        assert watch.failure == (f"the quadrotor tumbled at "
                                 f"{logs['time'][k] - RELEASE:.2f} s")
    else:
        assert watch.failure is None and watch.bats == 2




BATS = 3


@pytest.fixture(scope="module")
def run():
    """scenarios/juggling.yaml (seed 0) juggled for 3 bats: (result, made,
    failure, bat_metrics)."""
    result, made, failure = juggle(SCENARIO, bats=BATS)
    return result, made, failure, bat_metrics(result, made)


def test_run_makes_the_bats(run):
    """3 bats made, no failure; the run's duration is juggling_duration's
    (12 s from the release) though it ends soon after the third bat
    (3.3 s after the release, ball.release_time); 3 records, their times
    from the release,
    apex errors within 0.15 m and landing errors within 0.1 m
    (measured: at most 0.02 and 0.06 m), the ball re-acquired rising
    0.02 to 0.15 s after each bat (measured: about 0.06 s)."""
    result, made, failure, records = run
    assert made == BATS
    assert failure is None
    assert result.scenario.duration == juggling_duration(SCENARIO, BATS)
    release = result.scenario.ball.release_time
    assert release == RELEASE > 0.0
    assert result.logs["time"][-1] < release + BATS * 1.5
    assert len(records) == BATS
    impacts = Impact(result.logs["impact"].T)
    assert [record["time"] for record in records] == [
        float(impacts.time[_first(impacts.count >= n)]) - release
        for n in range(1, BATS + 1)]
    for record in records:
        print(f"\nbat at {record['time']:.3f} s: apex error "
              f"{record['apex_error']:+.4f} m, landing error "
              f"{record['landing_error']:.4f} m, re-acquired after "
              f"{record['reacquired_after']:.3f} s, COR "
              f"{record['restitution']:.3f}, aim {record['aim']}")
        assert abs(record["apex_error"]) < 0.15
        assert record["landing_error"] < 0.1
        assert 0.02 < record["reacquired_after"] < 0.15
    times = [record["time"] for record in records]
    assert np.all(np.diff(times) > 0.5)
    metrics = juggling_metrics(result, made, failure)
    assert metrics["consecutive_bats"] == BATS
    assert metrics["failure"] is None
    assert metrics["abs_apex_error"]["max"] < 0.15


def test_run_learner_in_the_loop(run):
    """The logged aim: nominal at the first bat; its COR the model's until
    the COR estimator has measured a bat and that estimate's mean after
    (on every sample); its bats count the observed bats, and its target
    and apex are the nominal minus aim_gain times the sum of the
    (clipped) errors it reported so far."""
    result, _, _, records = run
    logs = result.logs
    aims = Aim(logs["aim"].T)
    cor = RestitutionEstimate(logs["restitution"].T)
    first = records[0]["aim"]
    assert first["target"] == [0.0, 0.0, HEIGHT]
    assert first["apex_height"] == APEX
    measured = cor.count >= 1
    assert measured.any() and not measured.all()
    np.testing.assert_array_equal(aims.restitution[~measured],
                                  SCENARIO.racket.restitution)
    np.testing.assert_array_equal(aims.restitution[measured],
                                  cor.mean_restitution[measured])
    correction = np.zeros(3)
    seen = 0
    assert aims.bats.max() >= BATS - 1
    for k in range(len(logs["time"])):
        if aims.bats[k] > seen:
            assert aims.bats[k] == seen + 1
            seen += 1
            errors = np.array([aims.landing_error_x[k],
                               aims.landing_error_y[k], aims.apex_error[k]])
            correction -= GAIN * np.clip(errors, -MAX_ERROR_STEP,
                                         MAX_ERROR_STEP)
        np.testing.assert_allclose(
            [aims.x[k], aims.y[k], aims.apex_height[k]],
            np.array([*SCENARIO.juggling.batting_point, APEX]) + correction,
            atol=1e-12)
        assert aims.z[k] == HEIGHT


def test_run_is_deterministic(run):
    """The same scenario juggled again in a new simulation, with a hook
    between its checks: every log array is bit-identical, and so are the
    bats and failure; the hook saw each check's simulated time, CHECK_PERIOD
    apart, and the Simulator's wall time so far, up to the run's."""
    result, made, failure, _ = run
    seen = []
    again, made_again, failure_again = juggle(
        SCENARIO, bats=BATS, between=lambda t, wall: seen.append((t, wall)))
    times, walls = np.array(seen).T
    np.testing.assert_allclose(np.diff(times), CHECK_PERIOD, rtol=1e-9)
    assert np.all(np.diff(walls) >= 0) and walls[-1] == again.sim_wall_time
    assert (made_again, failure_again) == (made, failure)
    assert again.logs.keys() == result.logs.keys()
    for name, values in result.logs.items():
        assert np.array_equal(again.logs[name], values), name


def test_metrics_requested_bats_are_the_bats_juggled(run):
    """The metrics of juggle(scenario, bats=3) request 3 bats, as their
    scenario does (juggling.yaml asks for 200)."""
    result, made, failure, _ = run
    metrics = juggling_metrics(result, made, failure)
    assert metrics["requested_bats"] == BATS
    assert metrics["scenario"]["juggling"]["bats"] == BATS
