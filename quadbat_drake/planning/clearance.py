"""Passing: each of the two vehicles' plans keeps clear of the other's.

Both planners run on one ground station, so each reads the other's
current plan (its Reference) and refuses a plan of its own that comes
within passing.min_separation plus passing.tracking_margin of it at the
same instant, and flies a return home that keeps clear of it where one
does (batting_plan.plan_return). The two planners tick
half a link period apart (planner.tick_offset), so each plan is checked
against the other's latest. The bats' drift-free candidates
(candidate_search.sideways_velocity) need the direction towards the
other vehicle.

The plans keep clear of each other, not the vehicles flying them: a
vehicle at its rotors' limits falls behind its plan. The separation guard
(passing.guard; juggling_bats.PassingBats.evasion) watches both vehicles'
measured states: the other's plan as this vehicle will meet it
(TrackedPlan) is the other's plan shifted by the two measured tracking
errors, extrapolated at their measured rates for passing.guard_horizon s."""

from dataclasses import dataclass

import numpy as np

from quadbat_drake.planning.reference import Reference
from quadbat_drake.planning.view import PlanningView


@dataclass(frozen=True)
class TrackedPlan:
    """The other vehicle's plan as this one's plan meets it: its Reference
    shifted by `offset` (m: the other's measured position error from its
    plan less this vehicle's, at `time` s), which grows at `rate` (m/s:
    the same difference of the velocity errors) for `horizon` s and then
    holds."""
    reference: Reference
    time: float
    offset: np.ndarray
    rate: np.ndarray
    horizon: float

    def positions_at(self, times) -> np.ndarray:
        """Positions (n, 3) m at `times` (n) s."""
        times = np.asarray(times, dtype=float)
        ahead = np.clip(times - self.time, 0.0, self.horizon)[:, None]
        return (self.reference.positions_at(times) + self.offset
                + self.rate * ahead)


@dataclass(frozen=True)
class Clearance:
    """The other vehicle's plan (its Reference, or the TrackedPlan of the
    separation guard) and the least distance (m) a plan keeps from it,
    centre of mass to centre of mass, at every instant."""
    other: Reference | TrackedPlan
    distance: float

    @classmethod
    def of(cls, scenario: PlanningView, other: Reference) -> "Clearance":
        """The clearance of passing.min_separation and
        passing.tracking_margin (room for both vehicles' tracking errors
        around their plans) from the `other` vehicle's plan."""
        passing = scenario.passing
        return cls(other, passing.min_separation + passing.tracking_margin)

    def violated(self, positions, times) -> np.ndarray:
        """Whether each of `positions` (..., 3) m, at `times` (...) s,
        lies within `distance` of the other's plan at that time."""
        return self._squared_gaps(positions, times) < self.distance ** 2

    def arc_violated(self, state, begin, duration,
                     samples: int) -> np.ndarray:
        """Whether each constant-acceleration arc from `state` [p, v, a]
        (..., 3, 3) at `begin` s over `duration` s (arrays (...)) comes
        within `distance` of the other's plan, at `samples` instants: a
        plan's segment two, the racket run on past the bat."""
        s = np.linspace(0.0, 1.0, samples) \
            * np.asarray(duration, dtype=float)[..., None]
        p, v, a = (np.asarray(state, dtype=float)[..., None, k, :]
                   for k in range(3))
        positions = p + v * s[..., None] + 0.5 * a * s[..., None] ** 2
        return self.violated(positions, np.asarray(begin)[..., None]
                             + s).any(axis=-1)

    def breach(self, what: str, when: str = "") -> str:
        """Why a plan is refused: `what` of it comes within `distance` of
        the other's plan (`when`: at what time, as words)."""
        return (f"{what} comes within {self.distance:.2f} m of the other "
                f"vehicle's plan{when} (passing.min_separation + "
                f"passing.tracking_margin)")

    def gaps(self, positions, times) -> np.ndarray:
        """The distance (m) of each of `positions` (..., 3) m, at `times`
        (...) s, from the other's plan at that time."""
        return np.sqrt(self._squared_gaps(positions, times))

    def _squared_gaps(self, positions, times) -> np.ndarray:
        positions = np.asarray(positions, dtype=float)
        times = np.broadcast_to(times, positions.shape[:-1])
        other = self.other.positions_at(times.ravel())
        gap = positions - other.reshape(positions.shape)
        return np.einsum("...i,...i->...", gap, gap)


def towards_other(scenario: PlanningView) -> np.ndarray:
    """The horizontal unit vector from this vehicle's home towards the
    other's batting point (juggling.batting_point, where its bats aim)."""
    home = np.asarray(scenario.quadrotor.home_position, dtype=float)
    towards = np.array([*(np.asarray(scenario.juggling.batting_point)
                          - home[:2]), 0.0])
    return towards / np.linalg.norm(towards)


def own_batting_point(scenario: PlanningView) -> np.ndarray:
    """This vehicle's batting point (m), where the other's bats aim:
    passing.batting_offset beyond its home, away from the other, at the
    batting height."""
    home = np.asarray(scenario.quadrotor.home_position, dtype=float)
    point = home - scenario.passing.batting_offset * towards_other(scenario)
    point[2] = scenario.batting.height
    return point
