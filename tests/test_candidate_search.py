"""The planner's candidate search (planning/candidate_search.py): the
bound-ordered search finds every choice an exhaustive search would, and
reports when no candidate is feasible."""

import numpy as np
import pytest

from helpers.batting_planner import PLANNER
from quadbat_drake.planning.candidate_search import _REFINE_BATCH, refine


@pytest.mark.parametrize("seed", range(6))
def test_bound_ordered_search_finds_every_choosable_candidate(seed):
    """refine, given lower bounds of the candidates' peak efforts,
    evaluates every candidate that select could choose (peak within 1
    and within planner.effort_tolerance of the least such peak) with its exact
    peak, so the choice is the exhaustive one's; the others it evaluates
    (or not) are beyond that band. The bounds are drawn below the peaks
    (some equal, some far below), the peaks around the band's edge."""
    rng = np.random.default_rng(seed)
    n = 20 * _REFINE_BATCH + 7  # enough that a bound too tight shows
    peaks = rng.uniform(0.2, 1.4, n)
    lower = peaks - rng.choice([0.0, 0.02, 0.3], n) * rng.uniform(0, 1, n)
    calls = []

    def evaluate(index):
        calls.append(len(index))
        return peaks[index]
    found = refine(lower, evaluate,
                   lambda best: min(best + PLANNER.effort_tolerance, 1.0))
    least = peaks[peaks <= 1.0].min()
    band = (peaks <= 1.0) & (peaks <= least + PLANNER.effort_tolerance)
    np.testing.assert_array_equal(found[band], peaks[band])
    evaluated = ~np.isnan(found)
    np.testing.assert_array_equal(found[evaluated], peaks[evaluated])
    assert np.nanmin(np.where(found <= 1.0, found, np.nan)) == least
    assert evaluated.sum() < n  # the bounds did spare some
    assert max(calls) <= _REFINE_BATCH


def test_bound_ordered_search_without_a_feasible_candidate():
    """With no peak within 1, every candidate whose bound is within 1 is
    evaluated (the planner then explains the least one's excess)."""
    peaks = np.array([1.2, 1.5, 1.1, 3.0])
    lower = np.array([0.9, 1.6, 1.05, 0.5])
    found = refine(lower, lambda index: peaks[index], lambda best: 1.0)
    np.testing.assert_array_equal(found[[0, 3]], peaks[[0, 3]])
    assert np.isnan(found[[1, 2]]).all()
