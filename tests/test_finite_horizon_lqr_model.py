"""The finite-horizon LQR's model (control/finite_horizon_lqr.py,
Section 4.2): translational_model, the Eq. 25 model and its linearisation
along a reference (Eq. 2 with a zero-order hold) at hover, along tilted
nominals and stacked along a plan, and the TranslationalDynamics system's
update against it."""

import numpy as np
import pytest
import scipy.linalg

from helpers.finite_horizon_lqr import (
    DT,
    HOVER,
    MASS,
    TILTED,
    _batting_plan,
    _eq25_by_hand,
    _eq2_acceleration,
)
from quadbat_drake.control.finite_horizon_lqr import (
    TranslationalDynamics,
    translational_model,
)
from quadbat_drake.quadrotor_model import translational_input_jacobian
from quadbat_drake.scenario import GRAVITY


@pytest.mark.parametrize("dt, m", [(0.02, 0.68), (0.005, 1.3)])
def test_translational_model_is_eq25_and_exact_zoh(dt, m):
    """A, B equal Eq. 25 (x rows driven by +g theta in column 2, y rows by
    -g phi in column 1, z by 1/m in column 0) and the exact zero-order-hold
    discretisation of Eq. 3's continuous model (expm of the augmented
    matrix); both are the same polynomial in dt, so 1e-12."""
    A, B = translational_model(dt, m)
    A_hand, B_hand = _eq25_by_hand(dt, m)
    np.testing.assert_allclose(A, A_hand, rtol=0, atol=1e-12)
    np.testing.assert_allclose(B, B_hand, rtol=0, atol=1e-12)

    # Eq. 3: x_ddot = g theta, y_ddot = -g phi, z_ddot = (U1 - m g)/m.
    Ac = np.zeros((6, 6))
    Ac[0, 1] = Ac[2, 3] = Ac[4, 5] = 1.0
    Bc = np.zeros((6, 3))
    Bc[1, 2], Bc[3, 1], Bc[5, 0] = GRAVITY, -GRAVITY, 1.0 / m
    augmented = np.zeros((9, 9))
    augmented[:6, :6], augmented[:6, 6:] = Ac, Bc
    zoh = scipy.linalg.expm(augmented * dt)
    np.testing.assert_allclose(A, zoh[:6, :6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(B, zoh[:6, 6:], rtol=0, atol=1e-12)


def _zoh(dt, jacobian):
    """The exact zero-order hold of the double integrators driven by
    `jacobian` (d accel / d v, 3x3): expm of the augmented matrix, in the
    w_perp order."""
    Ac = np.zeros((6, 6))
    Ac[0, 1] = Ac[2, 3] = Ac[4, 5] = 1.0
    Bc = np.zeros((6, 3))
    Bc[[1, 3, 5]] = jacobian
    augmented = np.zeros((9, 9))
    augmented[:6, :6], augmented[:6, 6:] = Ac, Bc
    zoh = scipy.linalg.expm(augmented * dt)
    return zoh[:6, :6], zoh[:6, 6:]


@pytest.mark.parametrize("dt, m", [(0.02, 0.68), (0.005, 1.3), (0.02, 0.1)])
def test_translational_model_at_hover_nominal_is_eq25(dt, m):
    """The hover nominal [m g, 0, 0] given explicitly is the unset (hover)
    model bit for bit, and both are Eq. 25 up to the order of one
    multiplication (dt (1/m) against dt/m: 1e-15 relative; A and every
    zero of Eq. 25 exact)."""
    A, B = translational_model(dt, m, [m * GRAVITY, 0.0, 0.0])
    A_unset, B_unset = translational_model(dt, m)
    np.testing.assert_array_equal(A, A_unset)
    np.testing.assert_array_equal(B, B_unset)
    A_hand, B_hand = _eq25_by_hand(dt, m)
    np.testing.assert_array_equal(A, A_hand)
    np.testing.assert_allclose(B, B_hand, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(B == 0, B_hand == 0)


@pytest.mark.parametrize("nominal", TILTED)
def test_translational_model_along_tilted_nominal_is_zoh_of_jacobian(
        nominal):
    """Along a tilted nominal, A is still Eq. 25's (the translation is a
    double integrator whatever the input) and B is the exact zero-order
    hold of translational_input_jacobian (expm, 1e-12), which is the
    derivative of the independent _eq2_acceleration (central differences,
    h = 1e-6: truncation ~h^2 |a| ~ 1e-11, rounding 1e-16 |a| / h ~ 1e-9;
    bound 1e-8). B is not Eq. 25's: tilt couples the channels."""
    A, B = translational_model(DT, MASS, nominal)
    J = translational_input_jacobian(*nominal, MASS)
    A_zoh, B_zoh = _zoh(DT, J)
    np.testing.assert_allclose(A, A_zoh, rtol=0, atol=1e-12)
    np.testing.assert_allclose(B, B_zoh, rtol=0, atol=1e-12)
    h = 1e-6
    nominal = np.asarray(nominal, dtype=float)
    numeric = np.column_stack([
        (_eq2_acceleration(nominal + h * e, MASS)
         - _eq2_acceleration(nominal - h * e, MASS)) / (2 * h)
        for e in np.eye(3)])
    np.testing.assert_allclose(J, numeric, rtol=0, atol=1e-8)
    assert np.abs(B - _eq25_by_hand(DT, MASS)[1]).max() > 1e-3


def test_translational_model_stacks_nominal_inputs():
    """Nominal inputs of shape (N, 3) (the batting plan's, one per link
    step) give A (N, 6, 6) and B (N, 6, 3) whose every slice is the model
    for that one nominal, bit for bit."""
    batting_time, reference = _batting_plan()
    times = np.arange(0.0, batting_time, DT)
    nominal = reference.nominal_inputs(times)
    A, B = translational_model(DT, MASS, nominal)
    assert A.shape == (len(times), 6, 6) and B.shape == (len(times), 6, 3)
    for k in range(len(times)):
        A_k, B_k = translational_model(DT, MASS, nominal[k])
        np.testing.assert_array_equal(A[k], A_k)
        np.testing.assert_array_equal(B[k], B_k)


def _update(system, context, w, v):
    """One discrete update of a TranslationalDynamics-like system."""
    context.SetDiscreteState(w)
    system.get_input_port().FixValue(context, v)
    return system.EvalUniquePeriodicDiscreteUpdate(context).get_vector(
        0).CopyToVector()


@pytest.mark.parametrize("nominal", [[HOVER, 0.0, 0.0]] + TILTED)
def test_translational_dynamics_update_matches_model(nominal):
    """TranslationalDynamics (float) steps w_perp exactly as a constant
    acceleration held over dt, the acceleration being the independent
    _eq2_acceleration (1e-12); and its finite-difference Jacobians at the
    nominal are translational_model's A (the update is linear in w: 1e-9,
    rounding over h = 1e-4) and B (central differences in v, h = 1e-6:
    truncation ~1e-13, rounding 1e-16 |w| / h ~ 1e-10; bound 1e-8)."""
    system = TranslationalDynamics(DT, MASS)
    context = system.CreateDefaultContext()
    timing = system.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == DT
    nominal = np.asarray(nominal, dtype=float)
    w = np.array([0.3, -1.2, 0.1, 0.8, 0.4, 2.5])
    a = _eq2_acceleration(nominal, MASS)
    expected = w.copy()
    expected[[0, 2, 4]] += w[[1, 3, 5]] * DT + a * DT**2 / 2
    expected[[1, 3, 5]] += a * DT
    np.testing.assert_allclose(_update(system, context, w, nominal),
                               expected, rtol=0, atol=1e-12)
    A, B = translational_model(DT, MASS, nominal)
    h = 1e-4
    A_fd = np.column_stack([
        (_update(system, context, w + h * e, nominal)
         - _update(system, context, w - h * e, nominal)) / (2 * h)
        for e in np.eye(6)])
    np.testing.assert_allclose(A_fd, A, rtol=0, atol=1e-9)
    h = 1e-6
    B_fd = np.column_stack([
        (_update(system, context, w, nominal + h * e)
         - _update(system, context, w, nominal - h * e)) / (2 * h)
        for e in np.eye(3)])
    np.testing.assert_allclose(B_fd, B, rtol=0, atol=1e-8)
