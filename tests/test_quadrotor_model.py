"""quadrotor_model: rotor allocation under both mixers (unsaturated = Eq. 1
inverted; under saturation torque priority keeps roll and pitch, gives up
collective thrust, then yaw), the Eq. 2 translation's input Jacobian, and
the differential-flatness map from a position reference to thrust,
attitude and its rates and accelerations."""

import dataclasses

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from quadbat_drake.quadrotor_model import (
    allocate_rotor_thrusts,
    flat_outputs,
    hover_thrust,
    mixer_matrix,
    rotor_extremes,
    rotor_thrusts_for,
    translational_acceleration,
    translational_input_jacobian,
)
from quadbat_drake.scenario import GRAVITY, QuadrotorParams

DEFAULT = QuadrotorParams()
CLIP = dataclasses.replace(DEFAULT, mixer="clip")
PRIORITY = dataclasses.replace(DEFAULT, mixer="torque_priority")
MIXERS = {"clip": CLIP, "torque_priority": PRIORITY}
TOP = DEFAULT.max_rotor_thrust  # 6 N
L, K = DEFAULT.arm_length, DEFAULT.yaw_moment_coefficient
MASS = DEFAULT.mass


def _control(quarter, roll, pitch, yaw):
    """[U1..U4] from per-rotor parts (N): the collective quarter, the roll
    part (+ on rotor 4, - on 2), the pitch part (+ on 3, - on 1) and the
    yaw part (+ on 1 and 3, - on 2 and 4)."""
    return np.array([4 * quarter, 2 * L * roll, 2 * L * pitch, 4 * K * yaw])


def _realised(control, params):
    """The rotor thrusts the mixer gives and the [U1..U4] they make."""
    F = np.array(allocate_rotor_thrusts(control, params), dtype=float)
    return F, mixer_matrix(params) @ F


# --- Allocation ------------------------------------------------------------

def test_mixer_matrix_is_eq1():
    """U1 = sum F, U2 = L (F4 - F2), U3 = L (F3 - F1), U4 = k (F1 - F2 +
    F3 - F4) for rotors 1 +X, 2 -Y, 3 -X, 4 +Y (Eq. 1), and hover_thrust
    is m g."""
    F = np.array([1.0, 2.0, 4.0, 8.0])
    np.testing.assert_allclose(
        mixer_matrix(DEFAULT) @ F,
        [15.0, L * 6.0, L * 3.0, K * (1.0 - 2.0 + 4.0 - 8.0)], rtol=1e-15)
    assert hover_thrust(DEFAULT) == pytest.approx(MASS * GRAVITY, rel=1e-15)


@pytest.mark.parametrize("mixer", ["clip", "torque_priority"])
def test_unsaturated_allocation_is_the_inverse_of_eq1(mixer):
    """A command the rotors can give (its Eq. 1 rotor thrusts all in
    [0, max_rotor_thrust]) is given exactly by both mixers: first the
    rotor thrusts [0.1, 1, 5, 3.5] N, where the pitch part alone (2.45 N)
    would take rotor 1 below zero at the collective 2.4 N per rotor, but
    the yaw part (+0.15 N on rotor 1) keeps it at 0.1 N; then 200 random
    (seeded) such commands. The mixer returns inv(M) U, and M of that is
    U again (rounding only, 1e-12)."""
    params = MIXERS[mixer]
    M = mixer_matrix(params)
    F = np.array([0.1, 1.0, 5.0, 3.5])
    np.testing.assert_allclose(_realised(M @ F, params)[0], F, rtol=1e-12)
    rng = np.random.default_rng(3)
    count = 0
    while count < 200:
        F = rng.uniform(-0.5, TOP + 0.5, 4)
        if np.any(F < 0) or np.any(F > TOP):
            continue
        U = M @ F
        F_mix, U_mix = _realised(U, params)
        np.testing.assert_allclose(F_mix, np.linalg.solve(M, U),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(U_mix, U, rtol=1e-12, atol=1e-12)
        count += 1


def test_torque_priority_moves_the_collective_to_keep_roll_and_pitch():
    """High collective thrust (5.5 N per rotor) with a roll part of 2 N
    and a pitch part of 0.5 N, no yaw: rotor 4 would need 7.5 N. "clip"
    cuts it to 6 N and loses 1.5 L of the 4 L N m of roll torque (and
    1.5 N of collective). "torque_priority" lowers the
    collective to 4 N per rotor, the highest at which rotor 4 fits, and
    keeps both torques exactly. Thrusts by hand; rounding only."""
    U = _control(5.5, 2.0, 0.5, 0.0)
    F_clip, U_clip = _realised(U, CLIP)
    np.testing.assert_allclose(F_clip, [5.0, 3.5, 6.0, 6.0], rtol=1e-12)
    assert U_clip[1] == pytest.approx(2.5 * L, rel=1e-12)
    F_prio, U_prio = _realised(U, PRIORITY)
    np.testing.assert_allclose(F_prio, [3.5, 2.0, 4.5, 6.0], rtol=1e-12)
    np.testing.assert_allclose(U_prio[1:], U[1:], rtol=1e-12, atol=1e-15)
    assert U_prio[0] == pytest.approx(16.0, rel=1e-12)


def test_torque_priority_gives_up_yaw_before_roll_and_pitch():
    """3.5 N per rotor with roll 2 N, pitch 0.5 N and a yaw part of -1 N:
    rotor 4 would need 6.5 N. The collective fits as it is, so
    "torque_priority" keeps it and the roll and pitch torques exactly and
    halves the yaw torque (the largest share that fits: rotor 4 at 6 N).
    "clip" instead keeps more yaw (-3.5 k of -4 k) at the cost of roll
    (3.5 L of 4 L) and collective (13.5 of 14 N). Thrusts by hand."""
    U = _control(3.5, 2.0, 0.5, -1.0)
    F_prio, U_prio = _realised(U, PRIORITY)
    np.testing.assert_allclose(F_prio, [2.5, 2.0, 3.5, 6.0], rtol=1e-12)
    np.testing.assert_allclose(U_prio[:3], U[:3], rtol=1e-12)
    assert U_prio[3] == pytest.approx(0.5 * U[3], rel=1e-12)
    F_clip, U_clip = _realised(U, CLIP)
    np.testing.assert_allclose(F_clip, [2.0, 2.5, 3.0, 6.0], rtol=1e-12)
    np.testing.assert_allclose(U_clip, [13.5, 3.5 * L, L, -3.5 * K],
                               rtol=1e-12)


def test_torque_priority_scales_torques_that_cannot_fit():
    """Roll 4 N and pitch -2 N per rotor need an 8 N spread between rotors
    2 and 4, more than 6 N: both torques are scaled by 6/8 (their ratio is
    kept), rotors 2 and 4 span the whole range (0 and 6 N), the collective
    is the only one that fits (3 N per rotor) and no yaw is left."""
    U = _control(2.0, 4.0, -2.0, 0.3)
    F, U_mix = _realised(U, PRIORITY)
    np.testing.assert_allclose(F, [4.5, 0.0, 1.5, 6.0], rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(U_mix[1:3], 0.75 * U[1:3], rtol=1e-12)
    assert U_mix[0] == pytest.approx(12.0, rel=1e-12)
    assert U_mix[3] == pytest.approx(0.0, abs=1e-12)


def test_torque_priority_properties_on_random_commands():
    """2000 random (seeded) commands the rotors cannot give exactly (their
    Eq. 1 rotor thrusts leave [0, max_rotor_thrust]; the others are the
    test above), many far outside the rotor range. Torque priority always
    returns thrusts in [0, max_rotor_thrust]. When the roll and pitch
    parts fit at some collective (spread between their largest and
    smallest rotor <= max_rotor_thrust) they are kept exactly (1e-12),
    where clip loses roll or pitch torque in nearly all of those cases
    (clipping any one rotor changes U2 or U3); otherwise they are scaled
    by one common factor in (0, 1]. The collective quarter is the point
    of the feasible interval [max(-tilt_i), min(max - tilt_i)] nearest
    U1/4, and the yaw torque is a share s in [0, 1] of the command, s < 1
    only with a rotor at a limit (the largest share that fits)."""
    rng = np.random.default_rng(7)
    M = mixer_matrix(PRIORITY)
    clip_lost = kept = count = 0
    while count < 2000:
        quarter = rng.uniform(-1.0, TOP + 1.0)
        roll, pitch = rng.uniform(-4.0, 4.0, 2)
        yaw = rng.uniform(-2.0, 2.0)
        U = _control(quarter, roll, pitch, yaw)
        exact = np.linalg.solve(M, U)
        if np.all((exact >= 0.0) & (exact <= TOP)):
            continue
        count += 1
        F, U_mix = _realised(U, PRIORITY)
        assert np.all(F >= 0.0) and np.all(F <= TOP)
        tilt = np.array([-pitch, -roll, pitch, roll])
        span = tilt.max() - tilt.min()
        if span <= TOP:
            kept += 1
            np.testing.assert_allclose(U_mix[1:3], U[1:3], rtol=1e-12,
                                       atol=1e-12)
            _, U_clip = _realised(U, CLIP)
            if not np.allclose(U_clip[1:3], U[1:3], rtol=1e-9, atol=1e-12):
                clip_lost += 1
        else:
            scale = TOP / span
            np.testing.assert_allclose(U_mix[1:3], scale * U[1:3],
                                       rtol=1e-12, atol=1e-12)
            tilt = scale * tilt
        collective = np.clip(quarter, -tilt.min(), TOP - tilt.max())
        assert U_mix[0] / 4 == pytest.approx(collective, abs=1e-12)
        share = U_mix[3] / U[3]
        assert -1e-12 <= share <= 1.0 + 1e-12
        if share < 1.0 - 1e-9:
            assert np.any(np.isclose(F, 0.0, atol=1e-12)
                          | np.isclose(F, TOP, atol=1e-12))
    assert kept > 500 and clip_lost > 0.9 * kept


def test_rotor_thrusts_for_gives_thrust_and_angular_acceleration():
    """rotor_thrusts_for(U1, alpha) is the Eq. 1 inverse of [U1,
    Ixx alpha_phi, Iyy alpha_theta, 0] (Eq. 20 without yaw), also for
    stacked inputs."""
    thrust = np.array([6.0, 7.0])
    alpha = np.array([[10.0, -5.0], [-20.0, 3.0]])
    F = rotor_thrusts_for(thrust, alpha, DEFAULT)
    assert F.shape == (2, 4)
    Ixx, Iyy, _ = DEFAULT.inertia
    expected = np.column_stack([thrust, Ixx * alpha[:, 0],
                                Iyy * alpha[:, 1], np.zeros(2)])
    np.testing.assert_allclose(F @ mixer_matrix(DEFAULT).T, expected,
                               rtol=1e-12, atol=1e-15)



def test_rotor_extremes_are_the_highest_and_lowest_rotor_exactly():
    """rotor_extremes gives max and min of rotor_thrusts_for's four to
    the last bit (the planner's effort relies on it)."""
    rng = np.random.default_rng(3)
    thrust = rng.uniform(0.0, 20.0, 500)
    alpha = rng.normal(0.0, 300.0, (500, 2))
    rotors = rotor_thrusts_for(thrust, alpha, DEFAULT)
    highest, lowest = rotor_extremes(thrust, alpha[:, 0], alpha[:, 1],
                                     DEFAULT)
    assert np.array_equal(highest, rotors.max(axis=-1))
    assert np.array_equal(lowest, rotors.min(axis=-1))

# --- Eq. 2 translation and its input Jacobian ------------------------------

def _acceleration(v):
    return np.array(translational_acceleration(v[0], v[1], v[2], 0.0, MASS))


@pytest.mark.parametrize("v", [(8.0, 0.3, -0.4), (3.0, -0.9, 0.7),
                               (20.0, 1.2, 0.1)])
def test_input_jacobian_matches_finite_differences(v):
    """translational_input_jacobian(U1, phi, theta) against central
    differences of translational_acceleration (yaw zero) in [U1, phi,
    theta], h = 1e-6: the error is h^2/6 times a third derivative of at
    most U1/m ~ 30 m/s^2, below 1e-10, plus rounding ~1e-10."""
    v = np.array(v)
    h = 1e-6
    numeric = np.column_stack([
        (_acceleration(v + h * e) - _acceleration(v - h * e)) / (2 * h)
        for e in np.eye(3)])
    np.testing.assert_allclose(translational_input_jacobian(*v, MASS),
                               numeric, rtol=0, atol=1e-8)


def test_input_jacobian_at_hover_is_eq3():
    """At hover (U1 = m g, level) the Jacobian is Eq. 3's
    [[0, 0, g], [0, -g, 0], [1/m, 0, 0]] and the acceleration is zero."""
    J = translational_input_jacobian(MASS * GRAVITY, 0.0, 0.0, MASS)
    np.testing.assert_allclose(
        J, [[0.0, 0.0, GRAVITY], [0.0, -GRAVITY, 0.0], [1 / MASS, 0.0, 0.0]],
        rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(_acceleration([MASS * GRAVITY, 0.0, 0.0]),
                               0.0, atol=1e-15)


# --- Differential flatness -------------------------------------------------

def test_flat_outputs_at_hover():
    """Zero acceleration, jerk and snap: thrust m g, level attitude, zero
    rates and accelerations, for one point and for a stack."""
    for shape in [(3,), (4, 3)]:
        zero = np.zeros(shape)
        thrust, attitude, rates, accelerations = flat_outputs(
            zero, zero, zero, MASS)
        assert np.shape(thrust) == shape[:-1]
        assert attitude.shape == shape[:-1] + (2,)
        np.testing.assert_allclose(thrust, MASS * GRAVITY, rtol=1e-15)
        for w in (attitude, rates, accelerations):
            np.testing.assert_array_equal(w, 0.0)


# A degree-6 position polynomial on [0, 1] s (tilts up to 0.49 rad, rates
# up to 2 rad/s, Euler accelerations up to 9.3 rad/s^2, thrust 6.8 to
# 14.3 N), with snap varying in time so every derivative is exercised.
POSITION = [Polynomial([0.0, 0.2, 0.0, 2.0, -3.0, 1.2, 0.3]),
            Polynomial([0.0, -0.1, 1.5, -1.0, -2.0, 1.5, 0.2]),
            Polynomial([0.4, 0.0, 1.0, 0.5, -3.0, 2.5, -0.4])]


def _flat(t):
    """flat_outputs along POSITION at times `t`."""
    def d(k):
        return np.stack([p.deriv(k)(t) for p in POSITION], axis=-1)
    return flat_outputs(d(2), d(3), d(4), MASS)


def test_flat_outputs_fly_the_polynomial():
    """The thrust and attitude give back the reference's acceleration
    through Eq. 2 (translational_acceleration, yaw zero), to rounding."""
    t = np.linspace(0.0, 1.0, 41)
    thrust, attitude, _, _ = _flat(t)
    acceleration = np.stack([p.deriv(2)(t) for p in POSITION], axis=-1)
    achieved = np.array([
        translational_acceleration(u, phi, theta, 0.0, MASS)
        for u, (phi, theta) in zip(thrust, attitude)])
    np.testing.assert_allclose(achieved, acceleration, rtol=0, atol=1e-12)
    assert np.abs(attitude).max() > 0.4  # far from the small-angle regime


def test_flat_rates_and_accelerations_match_finite_differences():
    """The Euler-angle rates and accelerations from flat_outputs against
    central differences (h = 1e-5) of its attitude and of its rates along
    the polynomial. The difference error is h^2/6 times the next
    derivative (tens of rad/s^3 or rad/s^4 here: ~1e-9) plus rounding
    eps |w| / h ~ 1e-11; bound 1e-7. Measured: 1.3e-9 rad/s and
    1.0e-8 rad/s^2. A dropped term in either derivative is of order 0.1 to
    1 rad/s or rad/s^2 (1 % off the accelerations already fails)."""
    t = np.linspace(0.02, 0.98, 25)
    h = 1e-5
    _, attitude, rates, accelerations = _flat(t)
    _, attitude_plus, rates_plus, _ = _flat(t + h)
    _, attitude_minus, rates_minus, _ = _flat(t - h)
    np.testing.assert_allclose(rates, (attitude_plus - attitude_minus)
                               / (2 * h), rtol=0, atol=1e-7)
    np.testing.assert_allclose(accelerations, (rates_plus - rates_minus)
                               / (2 * h), rtol=0, atol=1e-7)
    assert np.abs(rates).max() > 1.0 and np.abs(accelerations).max() > 5.0
