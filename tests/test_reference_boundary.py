"""The boundary-value polynomials of Section 4.1's references
(planning/reference.py): boundary_coefficients matches every derivative
at both ends (one by one and in batches), evaluate gives the derivatives
up to the snap, and boundary_samples the boundary polynomial's samples."""

from math import factorial

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from quadbat_drake.planning.reference import (
    DERIVATIVES,
    boundary_coefficients,
    boundary_samples,
    evaluate,
)


def _numpy_derivatives(c, t, orders):
    """Derivatives 0 .. orders-1 at t of the polynomial with coefficients
    c (K, dim), lowest order first, by numpy.polynomial (independent of
    the package)."""
    return np.array([[P.polyval(t, P.polyder(c[:, i], k))
                      for i in range(c.shape[1])] for k in range(orders)])


@pytest.mark.parametrize("orders", [(3, 3), (4, 4), (5, 5), (5, 4), (5, 6)],
                         ids=["quintic", "degree7", "degree9", "5to4",
                              "5to6"])
def test_boundary_coefficients_match_every_derivative_at_both_ends(orders):
    """The degree r0 + r1 - 1 polynomial (r0 + r1 coefficients) has the
    requested first r0 derivatives at local time 0 and first r1 at the
    duration (seeded random 3-D boundary states: r = 3, 4, 5 at both
    ends, and the unequal counts a full start state [p .. snap] against a
    shorter or longer end condition needs); checked with numpy.polynomial.
    Round-off: the solve loses about its condition number times eps (the
    boundary matrix on [0, 1], written out here: 8e2 for the quintic, 4e6
    for degree 9, 1.5e8 for 5 to 6), so 100 eps cond on values of order
    one. Measured over 50 seeds: at most 3.7 eps cond (7e-8 for 5 to 6,
    3.6e-9 for degree 9)."""
    r0, r1 = orders
    M = np.zeros((r0 + r1, r0 + r1))
    for j in range(r0):
        M[j, j] = factorial(j)
    for j in range(r1):
        for k in range(j, r0 + r1):
            M[r0 + j, k] = factorial(k) / factorial(k - j)
    tolerance = 100 * np.finfo(float).eps * np.linalg.cond(M)
    rng = np.random.default_rng(11 + 7 * r0 + r1)
    h = 0.73
    start = rng.normal(size=(r0, 3))
    end = rng.normal(size=(r1, 3))
    c = boundary_coefficients(start, end, h)
    assert c.shape == (r0 + r1, 3)
    np.testing.assert_allclose(_numpy_derivatives(c, 0.0, r0), start,
                               rtol=0, atol=tolerance)
    np.testing.assert_allclose(_numpy_derivatives(c, h, r1), end,
                               rtol=0, atol=tolerance)


def test_boundary_coefficients_in_batches():
    """Batches of boundary states (2, 4, r, 3) and durations (2, 4) give
    coefficients (2, 4, 2r, 3), each the single problem's (1e-12, the same
    arithmetic); a duration broadcast over the batch is the same as
    repeating it."""
    rng = np.random.default_rng(5)
    start = rng.normal(size=(2, 4, 5, 3))
    end = rng.normal(size=(2, 4, 5, 3))
    durations = rng.uniform(0.2, 1.5, size=(2, 4))
    c = boundary_coefficients(start, end, durations)
    assert c.shape == (2, 4, 10, 3)
    for i in range(2):
        for j in range(4):
            np.testing.assert_allclose(
                c[i, j], boundary_coefficients(start[i, j], end[i, j],
                                               durations[i, j]),
                rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        boundary_coefficients(start, end, 0.6),
        boundary_coefficients(start, end, np.full((2, 4), 0.6)),
        rtol=0, atol=0)


def test_evaluate_gives_the_derivatives_up_to_snap():
    """evaluate returns position .. snap (DERIVATIVES = 5 rows) of a
    polynomial, also of one of lower degree than the snap needs (a
    quadratic's jerk and snap are 0), and broadcasts over batches of
    coefficients and times; against numpy.polynomial, 1e-12."""
    rng = np.random.default_rng(2)
    c = rng.normal(size=(8, 3))
    for t in (0.0, 0.37, 1.2):
        np.testing.assert_allclose(evaluate(c, t),
                                   _numpy_derivatives(c, t, DERIVATIVES),
                                   rtol=1e-12, atol=1e-12)
    quadratic = rng.normal(size=(3, 3))
    got = evaluate(quadratic, 0.4)
    np.testing.assert_allclose(got, _numpy_derivatives(quadratic, 0.4, 5),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(got[3:], 0.0)
    batch = rng.normal(size=(4, 8, 3))
    times = np.array([0.1, 0.2, 0.3, 0.4])
    got = evaluate(batch, times)
    assert got.shape == (4, DERIVATIVES, 3)
    for k in range(4):
        np.testing.assert_allclose(got[k], evaluate(batch[k], times[k]),
                                   rtol=1e-12, atol=1e-12)


def test_boundary_samples_are_the_boundary_polynomial_sampled():
    """boundary_samples (the planner's candidates, one matrix product) is
    boundary_coefficients evaluated at equally spaced times, all, every
    5th or two picked of them, for a batch of boundary values and
    durations, or one duration for all (relative 1e-10 of the largest
    value: snaps reach 1e5 over short segments)."""
    rng = np.random.default_rng(5)
    start = rng.normal(size=(6, 5, 3))
    end = rng.normal(size=(6, 5, 3))
    duration = rng.uniform(0.3, 1.5, 6)
    coefficients = boundary_coefficients(start, end, duration)
    times = duration[:, None] * np.linspace(0.0, 1.0, 16)
    expected = evaluate(coefficients[:, None], times)
    for which in (slice(None), slice(None, None, 5), [5, 10]):
        got = boundary_samples(start, end, duration, 16, which)
        assert got.shape == (6, len(np.arange(16)[which]), DERIVATIVES, 3)
        np.testing.assert_allclose(got, expected[:, which], rtol=0,
                                   atol=1e-10 * np.abs(expected).max())
    one = boundary_samples(start, end, duration[0], 16)  # one duration
    np.testing.assert_allclose(
        one[0], expected[0], rtol=0, atol=1e-10 * np.abs(expected).max())
