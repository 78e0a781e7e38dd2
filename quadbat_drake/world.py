"""The world drawn around its nominal values: the quadrotor, ball and
racket a run flies, from the scenario's uncertainty section and seed.

Every deviation is drawn, in a fixed order, from one generator seeded
with (seed, WORLD_STREAM), whether its standard deviation is zero or
not: changing one deviation leaves the others' draws alone. A relative
deviation multiplies its nominal value by 1 + sigma z (z standard
normal), clipped to at least MIN_FACTOR: a mass, an inertia, a thrust
coefficient or a time constant stays positive. A principal moment of
inertia is clipped to at most the sum of the other two (a rigid body's
triangle inequality); a COR to (0, 1], the rim's to at most the
centre's; the centre-of-mass offset and the wind to the norms the
rotors can hover with (scenario.max_center_of_mass_offset and
max_disturbance_force, of the drawn quadrotor), along their drawn
directions. A drawn world thus keeps every range rule and those bounds
(not that the rotors lift it: a heavy draw is flown as drawn).
"""

import dataclasses
import math

import numpy as np

from quadbat_drake.scenario import (
    Scenario,
    max_center_of_mass_offset,
    max_disturbance_force,
)

WORLD_STREAM = 4  # beside the mocap's noise streams 0 to 3
MIN_FACTOR = 0.1  # the smallest factor a relative draw applies
MIN_RESTITUTION = 0.01


def draw_world(scenario: Scenario) -> Scenario:
    """`scenario` with its quadrotor, ball and racket drawn around their
    nominal values (the scenario itself when uncertainty.scale is 0)."""
    u = scenario.uncertainty
    if u.scale == 0:
        return scenario
    z = iter(np.random.default_rng([scenario.seed, WORLD_STREAM])
             .standard_normal(17).tolist())

    def factors(sigma, count=1):
        return [max(1.0 + u.scale * sigma * next(z), MIN_FACTOR)
                for _ in range(count)]

    def deviations(sigma, count):
        return [u.scale * sigma * next(z) for _ in range(count)]

    q, ball, racket = scenario.quadrotor, scenario.ball, scenario.racket
    (mass,) = factors(u.quadrotor_mass)
    inertia = factors(u.quadrotor_inertia, 3)
    gains = factors(u.rotor_thrust, 4)
    (lag,) = factors(u.motor_time_constant)  # up and down alike
    offset = deviations(u.center_of_mass_offset, 3)
    if q.dynamics != "rigid_body":
        offset = [0.0, 0.0, 0.0]
    wind = deviations(u.wind_force, 2) + [0.0]
    (drag,) = factors(u.ball_drag_coefficient)
    (ball_mass,) = factors(u.ball_mass)
    (cor,) = factors(u.restitution)
    inertia = [i * f for i, f in zip(q.inertia, inertia)]
    inertia = [min(moment, sum(inertia) - moment) for moment in inertia]
    quadrotor = dataclasses.replace(
        q, mass=q.mass * mass, inertia=inertia,
        rotor_thrust_gains=[g * f for g, f in
                            zip(q.rotor_thrust_gains, gains)],
        motor_time_constant_up=q.motor_time_constant_up * lag,
        motor_time_constant_down=q.motor_time_constant_down * lag,
        center_of_mass_offset=[c + d for c, d in
                               zip(q.center_of_mass_offset, offset)],
        disturbance_force=[f + d for f, d in
                           zip(q.disturbance_force, wind)])
    quadrotor.center_of_mass_offset = _within(
        quadrotor.center_of_mass_offset,
        max_center_of_mass_offset(quadrotor))
    quadrotor.disturbance_force = _within(quadrotor.disturbance_force,
                                          max_disturbance_force(quadrotor))
    restitution = min(max(racket.restitution * cor, MIN_RESTITUTION), 1.0)
    return dataclasses.replace(
        scenario, quadrotor=quadrotor,
        ball=dataclasses.replace(
            ball, drag_coefficient=ball.drag_coefficient * drag,
            mass=ball.mass * ball_mass),
        racket=dataclasses.replace(
            racket, restitution=restitution,
            rim_restitution=min(max(racket.rim_restitution * cor,
                                    MIN_RESTITUTION), restitution)))


def _within(vector: list[float], most: float) -> list[float]:
    """`vector` shortened to the norm `most` if longer."""
    norm = math.hypot(*vector)
    return (vector if norm <= most
            else [v * (most / norm) for v in vector])


# The values a world draws: section -> fields.
DRAWN_FIELDS = {
    "quadrotor": ("mass", "inertia", "rotor_thrust_gains",
                  "motor_time_constant_up", "motor_time_constant_down",
                  "center_of_mass_offset", "disturbance_force"),
    "ball": ("drag_coefficient", "mass"),
    "racket": ("restitution", "rim_restitution"),
}


def world_values(world: Scenario) -> dict:
    """The drawn values of a world (for metrics.json's `world`). A case
    flies again exactly with them in its quadrotor, ball and racket
    sections, uncertainty.scale 0, and the model's values set (model.*:
    the nominal ones it believed, else it would believe the drawn)."""
    return {section: {name: getattr(getattr(world, section), name)
                      for name in names}
            for section, names in DRAWN_FIELDS.items()}
