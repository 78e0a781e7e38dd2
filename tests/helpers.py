"""Helpers shared by several test files (independent of the package's
own implementations, where they serve as references)."""

import numpy as np

from quadbat_drake.scenario import GRAVITY, BallParams

GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY])


def eq31(ball: BallParams):
    """Eq. 31 written out independently of the package, as a solve_ivp
    right-hand side of [p, v]:
    a = -g z - C_d rho pi r^2 / (2 m) * (|v| v or |v_i| v_i)."""
    k = ball.drag_coefficient * ball.air_density * np.pi * ball.radius**2 \
        / (2.0 * ball.mass)

    def rhs(_, x):
        v = x[3:]
        if ball.drag_law == "elementwise":
            drag = -k * np.abs(v) * v
        else:
            drag = -k * np.linalg.norm(v) * v
        return np.concatenate([v, drag + GRAVITY_VECTOR])
    return rhs


def get_path(scenario, path: str):
    """The value at a dotted key path such as "ball.radius"."""
    value = scenario
    for part in path.split("."):
        value = getattr(value, part)
    return value


def set_path(scenario, path: str, value) -> None:
    """Sets the value at a dotted key path."""
    *parents, leaf = path.split(".")
    target = scenario
    for part in parents:
        target = getattr(target, part)
    setattr(target, leaf, value)
