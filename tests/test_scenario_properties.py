"""Hypothesis properties of scenario loading (scenario/, scenario_from_yaml)
over generated values of several keys: a generated value loads or the
error names its key, the thrust band must contain hover, the restitution
respects the rim's, the duration must outlast the delays, and generated
link delays and seeds."""

import dataclasses
import math

import pytest
from helpers import HUGE, get_path, set_path
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from quadbat_drake.scenario import (
    MAX_DURATION,
    MAX_RATE,
    Scenario,
    ScenarioError,
    scenario_from_yaml,
)
from quadbat_drake.scenario.rules import shown


def _yaml_number(value) -> str:
    """`value` as a YAML number: repr for finite floats (5e-324, 1e+300),
    .nan/.inf for the others, the digits for integers."""
    if isinstance(value, int):
        return str(value)
    if math.isnan(value):
        return ".nan"
    if math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    return repr(value)


def _yaml_for(path, value) -> str:
    *parents, leaf = path.split(".")
    lines = [f"{'  ' * i}{part}:" for i, part in enumerate(parents)]
    lines.append(f"{'  ' * len(parents)}{leaf}: {_yaml_number(value)}")
    return "\n".join(lines) + "\n"


# Every YAML number: floats including NaN, +-inf, subnormals and huge
# ones; integers including ones beyond the float range; and, often, numbers
# near the limits of the keys below (0, 0.03, 0.5, 1, 600 and 10000).
NUMBERS = st.one_of(st.floats(), st.integers(),
                    st.sampled_from([HUGE, -HUGE, 0, -0.0, 1, 1.0]),
                    st.floats(min_value=-0.5, max_value=1.5),
                    st.floats(min_value=0.0, max_value=0.05),
                    st.floats(min_value=500.0, max_value=20000.0))


def _finite(value) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _positive(x):
    return None if x > 0 else "must be positive"


def _rate(x):
    return None if 1 <= x <= MAX_RATE else f"must be in [1, {MAX_RATE:g}] Hz"


def _duration(x):
    return (None if 0 < x <= MAX_DURATION
            else f"must be in (0, {MAX_DURATION:g}] s")


def _restitution(x):
    if not 0 < x <= 1:
        return "must be in (0, 1]"
    return None


def _open_probability(x):
    return None if 0 <= x < 1 else "must be in [0, 1)"


def _probability(x):
    return None if 0 <= x <= 1 else "must be in [0, 1]"


WEIGHT = Scenario().quadrotor.mass * 9.81  # N
MARGIN = Scenario().controller.thrust_margin


def _rotor_thrust(x):
    """Positive; four rotors lift m g; the default thrust band (margin
    MARGIN at each end) still contains m g."""
    if _positive(x):
        return _positive(x)
    if 4 * x <= WEIGHT:
        return f"four rotors must lift the quadrotor (m g = {WEIGHT:.2f} N)"
    return None


# key -> the requirement a value x must meet (None: it loads). These keys
# do not interact with others at their defaults (duration and restitution
# do, and have their own properties below; a rotor thrust so low that the
# default thrust band misses hover has its own test).
SIMPLE_KEYS = {
    "link.rate": _rate,
    "simulation.log_rate": _rate,
    "quadrotor.max_rotor_thrust": _rotor_thrust,
    "batting.flight_time": _positive,
    "planner.segment_two_duration": _positive,
    "mocap.dropout_probability": _open_probability,
    "mocap.faults.nan_probability": _probability,
    "mocap.faults.outlier_probability": _probability,
    "controller.thrust_margin": lambda x: _thrust_margin(x),
}


def _thrust_margin(x):
    """In [0, 0.5), and the band it leaves contains m g (x below the hover
    share of the default rotors, 0.278)."""
    if not 0 <= x < 0.5:
        return "must be in [0, 0.5)"
    share = WEIGHT / (4 * Scenario().quadrotor.max_rotor_thrust)
    if x >= min(share, 1 - share):
        return ("the band [m, 1 - m] 4 quadrotor.max_rotor_thrust must "
                f"contain m g = {WEIGHT:.2f} N (m below "
                f"{min(share, 1 - share):.3f})")
    return None


def _expect(path, value, requirement):
    """Loads `value` at `path`: either it loads and changes only that key
    (to the float of value), or the message is exactly the one
    ScenarioError must give."""
    text = _yaml_for(path, value)
    if not _finite(value):
        with pytest.raises(ScenarioError) as info:
            scenario_from_yaml(text)
        assert str(info.value) == f"{path}: must be finite, got {shown(value)}"
        return
    x = float(value)
    problem = requirement(x)
    if problem is None:
        expected = Scenario()
        set_path(expected, path, x)
        # A new Scenario, whose max_tilt follows the thrust band.
        expected = dataclasses.replace(expected)
        loaded = scenario_from_yaml(text)
        assert loaded == expected
        assert type(get_path(loaded, path)) is float
    else:
        with pytest.raises(ScenarioError) as info:
            scenario_from_yaml(text)
        assert str(info.value) == f"{path}: {problem}, got {shown(x)}"


@pytest.mark.parametrize("path", SIMPLE_KEYS)
@seed(0)
@settings(max_examples=40, deadline=None, database=None)
@given(value=NUMBERS)
def test_generated_value_loads_or_names_the_key(path, value):
    if path == "quadrotor.max_rotor_thrust" and _finite(value) and (
            4 * float(value) > WEIGHT):
        share = WEIGHT / (4 * float(value))
        if MARGIN >= min(share, 1 - share):
            return  # the band check: test_thrust_band_must_contain_hover
    """Any YAML number for a rate, duration-like or probability key either
    loads as exactly that float, or raises one ScenarioError naming the
    key, its requirement and the value (a non-finite one included; an
    integer beyond the float range is not finite either)."""
    _expect(path, value, SIMPLE_KEYS[path])


def test_thrust_band_must_contain_hover():
    """A thrust margin, or a rotor thrust, that leaves the hover thrust
    outside the LQR's band is one error naming controller.thrust_margin,
    the band and the bound."""
    for text, bound in (("controller:\n  thrust_margin: 0.3\n", 0.278),
                        ("quadrotor:\n  max_rotor_thrust: 1.7\n", 0.019)):
        with pytest.raises(ScenarioError) as info:
            scenario_from_yaml(text)
        margin = 0.3 if "margin" in text else MARGIN
        assert str(info.value) == (
            "controller.thrust_margin: the band [m, 1 - m] 4 "
            f"quadrotor.max_rotor_thrust must contain m g = {WEIGHT:.2f} N "
            f"(m below {bound:.3f}), got {shown(margin)}")


@seed(0)
@settings(max_examples=60, deadline=None, database=None)
@given(value=NUMBERS)
def test_generated_restitution_respects_the_rim(value):
    """racket.restitution is a COR in (0, 1], and not below the rim's
    (0.5 by default): a value in (0, 0.5) is rejected with the message of
    racket.rim_restitution, which it would then exceed."""
    rim = Scenario().racket.rim_restitution
    text = _yaml_for("racket.restitution", value)
    if _finite(value) and _restitution(float(value)) is None \
            and float(value) < rim:
        with pytest.raises(ScenarioError) as info:
            scenario_from_yaml(text)
        assert str(info.value) == (
            "racket.rim_restitution: must not exceed racket.restitution, "
            f"got {shown(rim)}")
    else:
        _expect("racket.restitution", value, _restitution)


@seed(0)
@settings(max_examples=60, deadline=None, database=None)
@given(value=NUMBERS)
def test_generated_duration_must_outlast_the_delays(value):
    """duration must be in (0, MAX_DURATION] s, and longer than the
    0.03 s radio delay (the longest default delay): a positive duration up
    to it is rejected by link.delay's rule, which names the duration."""
    delay = Scenario().link.delay
    text = _yaml_for("duration", value)
    if _finite(value) and 0 < float(value) <= delay:
        with pytest.raises(ScenarioError) as info:
            scenario_from_yaml(text)
        assert str(info.value) == (
            f"link.delay: must be shorter than duration ({float(value)} s),"
            f" got {shown(delay)}")
    else:
        _expect("duration", value, _duration)


@seed(0)
@settings(max_examples=80, deadline=None, database=None)
@given(samples=st.integers(min_value=-100, max_value=2500),
       fraction=st.sampled_from([0.0, 0.0, 0.25, 0.5, 0.9]))
def test_generated_link_delay(samples, fraction):
    """link.delay = (samples + fraction) stabiliser periods (2 ms): it
    loads if and only if it is a whole, non-negative number of periods
    shorter than the default duration; otherwise the message says which of
    the three it breaks, checked in that order."""
    period = 1.0 / Scenario().controller.stabilizer_rate
    delay = (samples + fraction) * period
    text = _yaml_for("link.delay", delay)
    if delay < 0:
        problem = "must be non-negative"
    elif delay >= Scenario().duration:
        problem = f"must be shorter than duration ({Scenario().duration} s)"
    elif fraction:
        problem = ("must be a whole number of 1/controller.stabilizer_rate"
                   " = 0.002 s samples")
    else:
        assert scenario_from_yaml(text).link.delay == delay
        return
    with pytest.raises(ScenarioError) as info:
        scenario_from_yaml(text)
    assert str(info.value) == f"link.delay: {problem}, got {shown(delay)}"


@seed(0)
@settings(max_examples=60, deadline=None, database=None)
@given(value=st.one_of(st.integers(), st.floats(allow_nan=False),
                       st.sampled_from([2**32 - 1, 2**32, HUGE, -1])))
def test_generated_seed(value):
    """seed is an integer in [0, 2^32): integers load as themselves or are
    rejected naming the range; any float, even 2.0, is not an integer."""
    text = f"seed: {_yaml_number(value)}\n"
    if isinstance(value, float):
        message = f"seed: expected an integer, got {shown(value)}"
    elif 0 <= value < 2**32:
        assert scenario_from_yaml(text).seed == value
        return
    else:
        message = f"seed: must be in [0, 2^32), got {shown(value)}"
    with pytest.raises(ScenarioError) as info:
        scenario_from_yaml(text)
    assert str(info.value) == message
