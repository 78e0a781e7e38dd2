"""The finite-horizon LQR's Riccati recursion (control/finite_horizon_lqr.py,
Section 4.2), constant and time-varying: shapes and cost-to-go, against
Drake's FiniteHorizonLinearQuadraticRegulator (along a plan too) and
scipy's DARE over a long horizon; riccati_gains as exported from
quadbat_drake.control."""

import numpy as np
import pytest
import scipy.linalg
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
)
from pydrake.systems.primitives import LinearSystem

from helpers.finite_horizon_lqr import (
    DT,
    MASS,
    _batting_plan,
    _drake_along,
    _eq25_by_hand,
    _rel_error,
)
from quadbat_drake.control.finite_horizon_lqr import (
    drake_gains,
    drake_reference_gains,
    infinite_horizon_gain,
    riccati_gains,
    translational_model,
)
from quadbat_drake.control.subspace_lqr import PRESETS


def _weights(preset):
    p = PRESETS[preset]
    return np.diag(p["q_diagonal"]), np.diag(p["r_diagonal"])


def test_riccati_shapes_and_cost_to_go():
    """K is (N, m, n), P is (N + 1, n, n) with P[N] = Qf; every P[k] is
    symmetric positive definite and at least Q (cost-to-go never below the
    stage cost)."""
    A, B = _eq25_by_hand(DT, MASS)
    Q, R = _weights("default")
    Qf = 10.0 * Q
    K, P = riccati_gains(A, B, Q, R, Qf, 60)
    assert K.shape == (60, 3, 6)
    assert P.shape == (61, 6, 6)
    np.testing.assert_array_equal(P[60], Qf)
    for Pk in P:
        np.testing.assert_allclose(Pk, Pk.T, rtol=0,
                                   atol=1e-12 * np.abs(Pk).max())
        assert np.linalg.eigvalsh(Pk).min() > 0
        assert np.linalg.eigvalsh(Pk - Q).min() > -1e-9 * np.abs(Pk).max()
    # The gains really change over the horizon (Qf != stationary P).
    assert _rel_error(K[-1], K[0]) > 0.05


def _drake_by_hand(A, B, Q, R, Qf, N, dt):
    """Drake's finite-horizon LQR on the discrete LinearSystem of Eq. 25,
    built here independently of the module; returns K (N, m, n) and the
    cost-to-go S (N, n, n) at the sample times."""
    n, m = B.shape
    system = LinearSystem(A, B, np.eye(n), np.zeros((n, m)), dt)
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, np.zeros(m))
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.Qf = Qf
    result = FiniteHorizonLinearQuadraticRegulator(
        system, context, 0.0, N * dt, Q, R, options)
    K = np.array([result.K.value(k * dt) for k in range(N)])
    S = np.array([result.S.value(k * dt) for k in range(N)])
    return K, S


@pytest.mark.parametrize("preset", ["paper", "default"])
@pytest.mark.parametrize("terminal_weight", [1.0, 10.0])
def test_riccati_matches_drake_finite_horizon_lqr(preset, terminal_weight):
    """The hand-written recursion (K_k from P_{k+1}) equals Drake's
    discrete FiniteHorizonLinearQuadraticRegulator at every one of N = 60
    steps, both through the module's drake_gains and through a Drake call
    built here; the cost-to-go matches too. Same algebra, different code:
    relative error 1e-9."""
    A, B = _eq25_by_hand(DT, MASS)
    Q, R = _weights(preset)
    Qf = terminal_weight * Q
    N = 60
    K, P = riccati_gains(A, B, Q, R, Qf, N)
    K_drake, S_drake = _drake_by_hand(A, B, Q, R, Qf, N, DT)
    for k in range(N):
        assert _rel_error(K[k], K_drake[k]) < 1e-9, k
        assert _rel_error(P[k], S_drake[k]) < 1e-9, k
    K_module = drake_gains(A, B, Q, R, Qf, N, DT)
    assert K_module.shape == K.shape
    for k in range(N):
        assert _rel_error(K[k], K_module[k]) < 1e-9, k


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_long_horizon_converges_to_dare_gain(preset):
    """With N = 1000 steps (20 s) the first gain is the stationary one from
    scipy.linalg.solve_discrete_are (the closed loop contracts the
    terminal-weight transient by far more than 1e-9 over 1000 steps), and
    infinite_horizon_gain returns that same gain; relative error 1e-9."""
    A, B = _eq25_by_hand(DT, MASS)
    Q, R = _weights(preset)
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K_dare = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    K, _ = riccati_gains(A, B, Q, R, 10.0 * Q, 1000)
    assert _rel_error(K[0], K_dare) < 1e-9
    assert _rel_error(infinite_horizon_gain(A, B, Q, R), K_dare) < 1e-9


def _plan_weights(preset):
    Q, R = _weights(preset)
    return Q, R, PRESETS[preset]["terminal_weight"] * Q


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_time_varying_riccati_matches_drake_along_batting_reference(preset):
    """riccati_gains with A (N, 6, 6) and B (N, 6, 3) from
    translational_model along the batting plan's nominal inputs (one per
    link step up to the batting time, N = 59) equals Drake's discrete
    FiniteHorizonLinearQuadraticRegulator linearising the independent
    Eq2Translation_ about the same reference (options.x0, options.u0) at
    every step: gains and cost-to-go within 1e-9 relative (measured 3e-14:
    the same algebra). Not a hover problem in disguise: the hover gains
    differ from these by more than 10 %."""
    batting_time, reference = _batting_plan()
    times = np.arange(0.0, batting_time, DT)
    N = len(times)
    Q, R, Qf = _plan_weights(preset)
    A, B = translational_model(DT, MASS, reference.nominal_inputs(times))
    K, P = riccati_gains(A, B, Q, R, Qf, N)
    assert K.shape == (N, 3, 6) and P.shape == (N + 1, 6, 6)
    np.testing.assert_array_equal(P[N], Qf)
    K_drake, S_drake = _drake_along(reference, times, Q, R, Qf)
    for k in range(N):
        assert _rel_error(K[k], K_drake[k]) < 1e-9, k
        assert _rel_error(P[k], S_drake[k]) < 1e-9, k
    A0, B0 = _eq25_by_hand(DT, MASS)
    K_hover, _ = riccati_gains(A0, B0, Q, R, Qf, N)
    assert max(_rel_error(K_hover[k], K[k]) for k in range(N)) > 0.1


def test_time_varying_riccati_with_constant_stack_is_constant_riccati():
    """A and B stacked N times (the same system at every step) give the
    constant recursion's K and P bit for bit."""
    A, B = _eq25_by_hand(DT, MASS)
    Q, R = _weights("default")
    N = 30
    K, P = riccati_gains(A, B, Q, R, 10.0 * Q, N)
    K_stack, P_stack = riccati_gains(np.repeat(A[None], N, axis=0),
                                     np.repeat(B[None], N, axis=0),
                                     Q, R, 10.0 * Q, N)
    np.testing.assert_array_equal(K_stack, K)
    np.testing.assert_array_equal(P_stack, P)


@pytest.mark.parametrize("preset", ["paper", "default"])
@pytest.mark.parametrize("start", [
    pytest.param(0.0, id="from-0"),
    pytest.param(0.53, id="from-0.53")])
def test_drake_reference_gains_match_riccati_along_batting_reference(
        preset, start):
    """The module's drake_reference_gains (Drake's LQR on
    TranslationalDynamics with options.x0, options.u0 along the
    Reference) gives the time-varying Riccati gains of the test above at
    every step, from the plan's start or from between two link samples,
    relative error 1e-9."""
    batting_time, reference = _batting_plan()
    times = np.arange(start, batting_time, DT)
    Q, R, Qf = _plan_weights(preset)
    A, B = translational_model(DT, MASS, reference.nominal_inputs(times))
    K, _ = riccati_gains(A, B, Q, R, Qf, len(times))
    K_module = drake_reference_gains(reference, times, DT, MASS, Q, R, Qf)
    assert K_module.shape == K.shape
    for k in range(len(times)):
        assert _rel_error(K_module[k], K[k]) < 1e-9, k


def test_riccati_gains_is_exported_from_control():
    """The documented entry point quadbat_drake.control.riccati_gains."""
    import quadbat_drake.control as control
    assert control.riccati_gains is riccati_gains
