"""What a scenario value must be: ScenarioError, the range rules and the
field that carries them (`checked`); checks.py applies them."""

from dataclasses import field


class ScenarioError(ValueError):
    """A scenario file or value that cannot be used; the message names the
    key path and the offending value."""


MAX_SHOWN = 80  # characters of an offending value a message echoes


def cut_short(text: str, most: int) -> str:
    """`text`, cut to `most` characters, its last three "..." when cut."""
    return text if len(text) <= most else text[:most - 3] + "..."


def shown(value) -> str:
    """repr(value) for a message, cut to MAX_SHOWN characters (a value of
    megabytes is not echoed whole)."""
    text = repr(value)
    if len(text) <= MAX_SHOWN:
        return text
    return f"{cut_short(text, MAX_SHOWN)} ({len(text)} characters)"


# Range rules: (predicate, what the value must be), kept in the metadata
# of the field they check (see checked).
MAX_DURATION = 600.0  # s, a batting run lasts seconds
MAX_JUGGLING_DURATION = 86400.0  # s, a day: juggling takes about 1 s a bat
MAX_RATE = 10000.0  # Hz, for any sampled component
MAX_MOCAP_RATE = 1000.0  # Hz (its noise is drawn up front for the run)
POSITIVE = (lambda v: v > 0, "must be positive")
NON_NEGATIVE = (lambda v: v >= 0, "must be non-negative")
RATE = (lambda v: 1 <= v <= MAX_RATE, f"must be in [1, {MAX_RATE:g}] Hz")
PROBABILITY = (lambda v: 0 <= v <= 1, "must be in [0, 1]")
COR = (lambda v: 0 < v <= 1, "must be in (0, 1]")
VECTOR3 = (lambda v: len(v) == 3, "expected 3 numbers")
POSITIVE_VECTOR3 = (lambda v: len(v) == 3 and min(v) > 0,
                    "must be 3 positive numbers")
POSITIVE_LIST = (lambda v: len(v) > 0 and min(v) > 0,
                 "must be one or more positive numbers")
NON_NEGATIVE_LIST = (lambda v: len(v) > 0 and min(v) >= 0,
                     "must be one or more non-negative numbers")
ASCENDING = (lambda v: all(a < b for a, b in zip(v, v[1:])),
             "must be in ascending order")


# Principal moments of inertia of a rigid body: each at most the sum of
# the other two (to rounding: a clipped draw meets it with equality).
TRIANGLE = (lambda v: 2 * max(v) <= sum(v) * (1 + 1e-12),
            "must each be at most the sum of the other two")


def optional(rule):
    """`rule`, or unset (None)."""
    ok, requirement = rule
    return (lambda v: v is None or ok(v), requirement)


def one_of(*choices):
    """One of `choices`."""
    return (lambda v: v in choices,
            "must be " + " or ".join(map(repr, choices)))


def duration_range(longest: float):
    """[shortest, longest] s, within (0, longest]."""
    return (lambda v: len(v) == 2 and 0 < v[0] <= v[1] <= longest,
            f"must be [shortest, longest] with 0 < shortest <= longest <= "
            f"{longest:g} s")


def checked(default, *rules):
    """A dataclass field with `default` (a factory when callable) whose
    value must pass each rule, in order."""
    if callable(default):
        return field(default_factory=default, metadata={"rules": rules})
    return field(default=default, metadata={"rules": rules})
