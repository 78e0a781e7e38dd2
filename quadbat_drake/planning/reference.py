"""Reference trajectories of Section 4.1 as Drake PiecewisePolynomials.

A reference holds position (3, m), its derivative velocity (3, m/s),
attitude [phi, theta] (2, rad) and collective thrust U1 (1, N). Attitude
and thrust are trajectories of their own because the paper's Eq. 19 does
not derive them from the acceleration (paper-notes item 4).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.planning.terminal_state import TerminalState
from quadbat_drake.scenario import GRAVITY

_FEEDFORWARD_SAMPLE = 0.005  # s, sampling of attitude/thrust on quintics
_HOLD = 100.0  # s, how long the last value of a reference is held


@dataclass(frozen=True)
class Reference:
    """Desired position, velocity, attitude and thrust against time (s)."""
    position: PiecewisePolynomial
    velocity: PiecewisePolynomial
    attitude: PiecewisePolynomial
    thrust: PiecewisePolynomial

    def output_vector(self, t: float) -> np.ndarray:
        """[x, x_dot, y, y_dot, z, z_dot, phi, theta] at time t."""
        p = self.position.value(t).ravel()
        v = self.velocity.value(t).ravel()
        phi, theta = self.attitude.value(t).ravel()
        return np.array([p[0], v[0], p[1], v[1], p[2], v[2], phi, theta])

    def feedforward(self, t: float) -> np.ndarray:
        """[U1 (N), phi, theta (rad)] at time t."""
        return np.concatenate([self.thrust.value(t).ravel(),
                               self.attitude.value(t).ravel()])

    def acceleration_at(self, t: float) -> np.ndarray:
        """Second derivative of the position reference (m/s^2)."""
        return self.position.EvalDerivative(t, 2).ravel()


def thrust_and_attitude(acceleration, mass: float):
    """U1 (N) and [phi, theta] (rad, yaw zero) that produce `acceleration`
    under Eq. 2: the thrust vector is m (a + g z_I)."""
    f = mass * (np.asarray(acceleration) + np.array([0.0, 0.0, GRAVITY]))
    thrust = np.linalg.norm(f)
    return thrust, np.array([np.arcsin(-f[1] / thrust),
                             np.arctan2(f[0], f[2])])


def quintic_coefficients(start, end, duration: float) -> np.ndarray:
    """Coefficients c (6, dim), lowest order first, of the quintic in local
    time from `start` = (p, v, a) to `end` = (p, v, a) over `duration` s."""
    p0, v0, a0 = (np.asarray(x, dtype=float) for x in start)
    p1, v1, a1 = (np.asarray(x, dtype=float) for x in end)
    h = duration
    c3 = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * h
          - (3 * a0 - a1) * h**2) / (2 * h**3)
    c4 = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * h
          + (3 * a0 - 2 * a1) * h**2) / (2 * h**4)
    c5 = (12 * (p1 - p0) - 6 * (v1 + v0) * h
          - (a0 - a1) * h**2) / (2 * h**5)
    return np.array([p0, v0, a0 / 2, c3, c4, c5])


def _polynomial_matrix(coefficients) -> np.ndarray:
    """A column of Polynomials from coefficients (order, dim)."""
    return np.array([[Polynomial(coefficients[:, i])]
                     for i in range(coefficients.shape[1])])


@dataclass(frozen=True)
class _Segment:
    """One piece: its position polynomial (local time) and, for Eq. 19, the
    constant attitude and thrust that replace the consistent ones."""
    start_time: float
    duration: float
    position: np.ndarray  # (order, 3) coefficients, lowest order first
    attitude: np.ndarray | None = None  # constant [phi, theta]
    thrust: float | None = None


def _feedforward_samples(segment: _Segment, mass: float):
    """(times, attitudes, thrusts) sampled along one segment."""
    count = max(1, int(np.ceil(segment.duration / _FEEDFORWARD_SAMPLE)))
    local = np.arange(count + 1) * segment.duration / count
    attitudes, thrusts = [], []
    for t in local:
        if segment.attitude is not None:
            thrust, attitude = segment.thrust, segment.attitude
        else:
            accel = sum(k * (k - 1) * segment.position[k] * t**(k - 2)
                        for k in range(2, segment.position.shape[0]))
            thrust, attitude = thrust_and_attitude(accel, mass)
        attitudes.append(attitude)
        thrusts.append([thrust])
    return segment.start_time + local, attitudes, thrusts


def _assemble(segments: list[_Segment], mass: float) -> Reference:
    """A Reference from consecutive segments; the end position is held."""
    end = segments[-1].start_time + segments[-1].duration
    breaks = [s.start_time for s in segments] + [end, end + _HOLD]
    pieces = [_polynomial_matrix(s.position) for s in segments]
    last = segments[-1]
    p_end = sum(c * last.duration**k for k, c in enumerate(last.position))
    pieces.append(_polynomial_matrix(np.array([p_end])))
    position = PiecewisePolynomial(pieces, breaks)
    times, attitudes, thrusts = [], [], []
    for s in segments:
        t, a, f = _feedforward_samples(s, mass)
        if times:
            # Both sides of a break: switch exactly there.
            t = t.copy()
            t[0] += 1e-9
        times.extend(t)
        attitudes.extend(a)
        thrusts.extend(f)
    times.append(end + _HOLD)
    attitudes.append(attitudes[-1])
    thrusts.append(thrusts[-1])
    return Reference(
        position=position, velocity=position.derivative(1),
        attitude=PiecewisePolynomial.FirstOrderHold(
            times, np.array(attitudes).T),
        thrust=PiecewisePolynomial.FirstOrderHold(
            times, np.array(thrusts).T))


def hover_reference(position, start_time: float, mass: float) -> Reference:
    """Hold `position` (m) at hover thrust from `start_time` s on."""
    p = np.asarray(position, dtype=float)
    return _assemble([_Segment(start_time, 1.0, np.array([p]))], mass)


def batting_reference(*, start_time: float, start,
                      terminal: TerminalState, mass: float,
                      segment_two_duration: float, variant: str,
                      extension: float) -> Reference:
    """The two segments of Section 4.1, then `extension` s more of segment
    two (the bat may come a little late).

    Segment two, [t1, T], has constant attitude and thrust.
    "consistent" (paper-notes item 4): attitude = the racket normal; the
    velocity at T is Eq. 32's vector (normal speed times n) and the thrust
    is the one for which segment two starts with no velocity along the
    normal; the acceleration follows Eq. 2.
    "paper": Eq. 19 as printed, starting at rest, with U10 such that
    z_dot(T) is the z component of Eq. 32's velocity.
    Segment one is a quintic from `start` = (position, velocity,
    acceleration) to the start of segment two (the same three).
    """
    tau = segment_two_duration
    t1 = terminal.time - tau
    gravity = np.array([0.0, 0.0, GRAVITY])
    if variant == "consistent":
        b3 = terminal.body_z
        c = terminal.racket_velocity + tau * gravity
        thrust = mass * float(c @ b3) / tau
        v1 = c - (c @ b3) * b3
        accel = thrust / mass * b3 - gravity
        attitude = None
    else:
        u10 = mass * terminal.racket_velocity[2] / tau
        v1 = np.zeros(3)
        accel = u10 / mass * np.array([terminal.theta, -terminal.phi, 1.0])
        attitude = np.array([terminal.phi, terminal.theta])
        thrust = mass * GRAVITY + u10
    p1 = terminal.position - v1 * tau - 0.5 * accel * tau**2
    two = _Segment(t1, tau + extension, np.array([p1, v1, 0.5 * accel]),
                   attitude=attitude, thrust=thrust)
    one = _Segment(start_time, t1 - start_time, quintic_coefficients(
        start, (p1, v1, accel), t1 - start_time))
    return _assemble([one, two], mass)


def return_reference(*, start_time: float, start, home, duration: float,
                     mass: float) -> Reference:
    """A quintic from `start` = (position, velocity, acceleration) to rest
    at `home` in `duration` s."""
    one = _Segment(start_time, duration, quintic_coefficients(
        start,
        (home, np.zeros(3), np.zeros(3)), duration))
    return _assemble([one], mass)
