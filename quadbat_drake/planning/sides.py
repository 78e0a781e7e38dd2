"""Passing: each of the two vehicles keeps to its own side of the pass,
so that they keep passing.min_separation apart whatever the other does
(the planner refuses a batting point or a return past it; the bats'
drift-free candidates: candidate_search.sideways_velocity)."""

import numpy as np

from quadbat_drake.planning.view import PlanningView


def side_limit(scenario: PlanningView):
    """Passing (passing.enabled): (the horizontal unit vector from this
    vehicle's home towards the other's batting point, the farthest (m)
    its plans may take it along that vector: (passing.separation -
    passing.min_separation) / 2 less passing.tracking_margin, so that two
    vehicles each on its own side, within the margin of their plans, keep
    passing.min_separation apart whatever the other does);
    None for one vehicle."""
    passing = scenario.passing
    if not passing.enabled:
        return None
    home = np.asarray(scenario.quadrotor.home_position, dtype=float)
    towards = np.array([*(np.asarray(scenario.juggling.batting_point)
                          - home[:2]), 0.0])
    return (towards / np.linalg.norm(towards),
            (passing.separation - passing.min_separation) / 2
            - passing.tracking_margin)


def beyond_side(scenario: PlanningView, positions) -> np.ndarray:
    """Whether each of `positions` (..., 3) m lies past this vehicle's
    side (side_limit; never for one vehicle)."""
    side = side_limit(scenario)
    positions = np.asarray(positions, dtype=float)
    if side is None:
        return np.zeros(positions.shape[:-1], dtype=bool)
    towards, farthest = side
    home = np.asarray(scenario.quadrotor.home_position, dtype=float)
    return (positions - home) @ towards > farthest
