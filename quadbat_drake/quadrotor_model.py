"""The quadrotor model, written once: Eq. 1 mixing (with torque-priority
allocation), the Eq. 2 translation, its linearisation in the inputs
v = [U1, phi, theta], and the differential-flatness map from a position
reference to thrust, attitude, Euler-angle rates and accelerations.

Frames: inertial, z up; body z along the thrust; Z-Y-X Euler angles
[phi, theta, psi] (roll, pitch, yaw), yaw zero wherever a function does
not take it. The plant, the stabiliser, the Smith predictor, the racket,
the LQR's model and the planner all use these functions.
"""

import math

import numpy as np

from quadbat_drake.scenario import GRAVITY, QuadrotorParams
from quadbat_drake.signals import QUADROTOR_ATTITUDE, QUADROTOR_EULER_RATES

# Rotor i sits on body axis: 1 at +X, 2 at -Y, 3 at -X, 4 at +Y (Eq. 1).
# Rotors 1 and 3 (X axis) spin one way, 2 and 4 the other; Omega_R of Eq. 2
# is their signed sum Omega_1 - Omega_2 + Omega_3 - Omega_4, with the signs
# of U4 = M1 - M2 + M3 - M4.


def mixer_matrix(params: QuadrotorParams) -> np.ndarray:
    """M with [U1, U2, U3, U4] = M @ [F1, F2, F3, F4] (Eq. 1), using
    M_i = yaw_moment_coefficient * F_i for the rotor drag torques."""
    L = params.arm_length
    k = params.yaw_moment_coefficient
    return np.array([
        [1.0, 1.0, 1.0, 1.0],
        [0.0, -L, 0.0, L],
        [-L, 0.0, L, 0.0],
        [k, -k, k, -k],
    ])


def _clamp(value, low, high):
    """min(max(value, low), high), keeping AutoDiff derivatives inside."""
    if value < low:
        return 0.0 * value + low
    if value > high:
        return 0.0 * value + high
    return value


def _scale_into(base, parts, low, high):
    """The largest s in [0, 1] with low <= base_i + s parts_i <= high."""
    s = 1.0
    for b, p in zip(base, parts):
        if p > 0 and b + p > high:
            s = min(s, (high - b) / p)
        elif p < 0 and b + p < low:
            s = min(s, (low - b) / p)
    return _clamp(s, 0.0, 1.0)


def allocate_rotor_thrusts(control, params: QuadrotorParams):
    """Rotor thrusts [F1..F4] (N, each in [0, max_rotor_thrust]) for
    `control` = [U1 (N), U2, U3, U4 (N m)].

    `params.mixer` "clip": Eq. 1 inverted, each thrust clipped. "torque_
    priority": when the rotors cannot give all four, the roll and pitch
    torques are kept first (scaled down only if even zero collective
    thrust cannot hold them), then the collective thrust is moved as
    little as possible into the range they leave, and the yaw torque gets
    what room is left."""
    U1, U2, U3, U4 = control
    top = params.max_rotor_thrust
    quarter = U1 / 4
    roll, pitch = U2 / (2 * params.arm_length), U3 / (2 * params.arm_length)
    yaw = U4 / (4 * params.yaw_moment_coefficient)
    tilt = [-pitch, -roll, pitch, roll]
    spin = [yaw, -yaw, yaw, -yaw]
    plain = [quarter + t + s for t, s in zip(tilt, spin)]
    if params.mixer == "clip":
        return [_clamp(f, 0.0, top) for f in plain]
    if min(plain) >= 0 and max(plain) <= top:  # all four fit: Eq. 1
        return plain
    span = max(tilt) - min(tilt)
    if span > top:  # even the torques alone do not fit: keep their ratio
        tilt = [t * (top / span) for t in tilt]
    collective = _clamp(quarter, -min(tilt), top - max(tilt))
    base = [collective + t for t in tilt]
    s = _scale_into(base, spin, 0.0, top)
    return [_clamp(b + s * y, 0.0, top) for b, y in zip(base, spin)]


def body_rotation(phi, theta, psi=0.0) -> np.ndarray:
    """R_WB for Z-Y-X Euler angles: R = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def angular_velocity(quadrotor_state) -> np.ndarray:
    """Angular velocity (rad/s, inertial frame) from Euler angle rates."""
    _, theta, psi = quadrotor_state[QUADROTOR_ATTITUDE]
    phi_dot, theta_dot, psi_dot = quadrotor_state[QUADROTOR_EULER_RATES]
    return np.array([
        np.cos(psi) * np.cos(theta) * phi_dot - np.sin(psi) * theta_dot,
        np.sin(psi) * np.cos(theta) * phi_dot + np.cos(psi) * theta_dot,
        -np.sin(theta) * phi_dot + psi_dot,
    ])


def translational_acceleration(thrust, phi, theta, psi, mass, trig=math):
    """[x_ddot, y_ddot, z_ddot] (m/s^2) of Eq. 2 under collective thrust
    `thrust` (N): the thrust along body z, minus gravity. `trig` is the
    module with sin and cos for the scalar type (math for floats)."""
    a = thrust / mass
    cf, sf, ct, st = trig.cos(phi), trig.sin(phi), trig.cos(theta), \
        trig.sin(theta)
    cp, sp = trig.cos(psi), trig.sin(psi)
    return [a * (cf * st * cp + sf * sp), a * (cf * st * sp - sf * cp),
            a * cf * ct - GRAVITY]


def translational_input_jacobian(thrust, phi, theta, mass) -> np.ndarray:
    """d[x_ddot, y_ddot, z_ddot]/d[U1, phi, theta] of Eq. 2 at yaw zero
    (3x3); at hover it is Eq. 3's [[0, 0, g], [0, -g, 0], [1/m, 0, 0]]."""
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    a = thrust / mass
    return np.array([
        [cf * st / mass, -a * sf * st, a * cf * ct],
        [-sf / mass, -a * cf, 0.0 * a],
        [cf * ct / mass, -a * sf * ct, -a * cf * st],
    ])


def flat_outputs(acceleration, jerk, snap, mass: float):
    """Thrust and attitude that fly a position reference with yaw zero
    (differential flatness of Eq. 2), for arrays of shape (..., 3):
    returns U1 (N), [phi, theta], their rates and their accelerations
    (rad, rad/s, rad/s^2), each of shape (..., 2) but U1 (...).

    The thrust vector is f = m (a + g z_I); theta = atan2(f_x, f_z) and
    phi = atan2(-f_y, sqrt(f_x^2 + f_z^2)), differentiated exactly with
    f' = m jerk and f'' = m snap."""
    thrust, phi, theta, phi_dot, theta_dot, phi_ddot, theta_ddot = \
        flat_components(acceleration, jerk, snap, mass)
    stack = np.stack
    return (thrust, stack([phi, theta], axis=-1),
            stack([phi_dot, theta_dot], axis=-1),
            stack([phi_ddot, theta_ddot], axis=-1))


def flat_components(acceleration, jerk, snap, mass: float):
    """flat_outputs unstacked, each of shape (...): U1, phi, theta,
    phi_dot, theta_dot, phi_ddot, theta_ddot (the planner's effort needs
    no stacks)."""
    f = mass * (np.asarray(acceleration, dtype=float)
                + np.array([0.0, 0.0, GRAVITY]))
    df = mass * np.asarray(jerk, dtype=float)
    ddf = mass * np.asarray(snap, dtype=float)
    return _flat(*np.moveaxis(f, -1, 0), *np.moveaxis(df, -1, 0),
                 *np.moveaxis(ddf, -1, 0), np.arctan2, np.sqrt)


def flat_output(acceleration, jerk, snap, mass: float) -> list[float]:
    """flat_outputs at one instant, in plain floats (several times faster
    there): [U1, phi, theta, phi_dot, theta_dot, phi_ddot, theta_ddot]."""
    ax, ay, az = acceleration
    jx, jy, jz = jerk
    sx, sy, sz = snap
    return list(_flat(mass * ax, mass * ay, mass * (az + GRAVITY),
                      mass * jx, mass * jy, mass * jz,
                      mass * sx, mass * sy, mass * sz, math.atan2,
                      math.sqrt))


def _flat(fx, fy, fz, dfx, dfy, dfz, ddfx, ddfy, ddfz, atan2, sqrt):
    """The flatness formulas on the thrust vector's components and their
    first two derivatives (scalars or arrays; `atan2` and `sqrt` of the
    matching library): U1, phi, theta and their rates and accelerations."""
    # theta = atan2(fx, fz): D = fx^2 + fz^2, N = fz fx' - fx fz'.
    D = fx * fx + fz * fz
    dD = 2 * (fx * dfx + fz * dfz)
    N = fz * dfx - fx * dfz
    dN = fz * ddfx - fx * ddfz
    theta_dot = N / D
    theta_ddot = (dN * D - N * dD) / (D * D)
    # phi = atan2(-fy, r), r = sqrt(D): E = |f|^2, M = fy r' - r fy'.
    r = sqrt(D)
    dr = dD / (2 * r)
    ddr = ((dfx * dfx + fx * ddfx + dfz * dfz + fz * ddfz) - dr * dr) / r
    E = D + fy * fy
    dE = dD + 2 * fy * dfy
    M = fy * dr - r * dfy
    dM = fy * ddr - r * ddfy
    return (sqrt(E), atan2(-fy, r), atan2(fx, fz), M / E, theta_dot,
            (dM * E - M * dE) / (E * E), theta_ddot)


def rotor_thrusts_for(thrust, angular_acceleration,
                      params: QuadrotorParams) -> np.ndarray:
    """Rotor thrusts (N, shape (..., 4)) that give collective `thrust`
    (...) and roll and pitch accelerations `angular_acceleration`
    (..., 2) under Eq. 20, with no yaw torque; unclipped."""
    quarter = np.asarray(thrust)[..., None] / 4
    alpha = np.asarray(angular_acceleration)
    roll, pitch = _differentials(alpha[..., 0], alpha[..., 1], params)
    return quarter + np.stack([-pitch, -roll, pitch, roll], axis=-1)


def rotor_extremes(thrust, roll_acceleration, pitch_acceleration,
                   params: QuadrotorParams):
    """(highest, lowest) of rotor_thrusts_for's four (N, shape (...)),
    the same numbers without the four: U1 / 4 plus and minus the larger
    differential."""
    quarter = np.asarray(thrust) / 4
    roll, pitch = _differentials(roll_acceleration, pitch_acceleration,
                                 params)
    spread = np.maximum(np.abs(roll), np.abs(pitch))
    return quarter + spread, quarter - spread


def _differentials(roll_acceleration, pitch_acceleration,
                   params: QuadrotorParams):
    """The rotor thrust differences (N) of Eq. 20 for roll and pitch
    accelerations (rad/s^2): I_xx alpha / (2 l) and I_yy alpha / (2 l)."""
    return (params.inertia[0] * roll_acceleration / (2 * params.arm_length),
            params.inertia[1] * pitch_acceleration
            / (2 * params.arm_length))


def hover_thrust(params: QuadrotorParams) -> float:
    """m g (N)."""
    return params.mass * GRAVITY
