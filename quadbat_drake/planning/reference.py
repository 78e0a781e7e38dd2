"""Reference trajectories of Section 4.1.

A reference is a piecewise polynomial position (m) against time (s) whose
acceleration, jerk and snap are continuous where the quadrotor must fly
them: segment one (and the return home) is the degree-9 polynomial that
matches position, velocity, acceleration, jerk and snap at both ends, so
the attitude, the body rates and the angular accelerations of the
reference are continuous at the start of a plan, across replans and into
segment two. The thrust, attitude,
Euler-angle rates and accelerations follow from the position by
differential flatness (`quadrotor_model.flat_outputs`), except on the
paper's Eq. 19 segment, whose constant attitude and thrust are not those
of its own acceleration (paper-notes item 4).
"""

import dataclasses
from dataclasses import dataclass, field
from functools import cache
from math import factorial

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.trajectories import PiecewisePolynomial

from quadbat_drake.planning.terminal_state import TerminalState
from quadbat_drake.quadrotor_model import flat_output, flat_outputs
from quadbat_drake.scenario import GRAVITY
from quadbat_drake.signals import COMMAND_ATTITUDE, COMMAND_INPUTS

_HOLD = 100.0  # s, how long the last value of a reference is held
DERIVATIVES = 5  # position, velocity, acceleration, jerk, snap


def _powers(x, n: int) -> np.ndarray:
    """x^0 ... x^(n-1) along a new last axis, by repeated products (the
    planner's batches: three times faster than numpy's pow)."""
    x = np.asarray(x, dtype=float)
    out = np.empty(x.shape + (n,))
    out[..., 0] = 1.0
    for k in range(1, n):
        out[..., k] = out[..., k - 1] * x
    return out


@cache
def _boundary_inverse(start_order: int, end_order: int) -> np.ndarray:
    """Inverse of the map from the start_order + end_order coefficients of
    a polynomial on s in [0, 1] to its first start_order derivatives at
    s = 0 and its first end_order derivatives at s = 1."""
    n = start_order + end_order
    M = np.zeros((n, n))
    for j in range(start_order):
        M[j, j] = factorial(j)
    for j in range(end_order):
        for k in range(j, n):
            M[start_order + j, k] = factorial(k) / factorial(k - j)
    return np.linalg.inv(M)


def boundary_coefficients(start, end, duration) -> np.ndarray:
    """Coefficients (..., r0 + r1, dim), lowest order first, in local time
    t, of the degree r0 + r1 - 1 polynomial over `duration` s (shape (...))
    whose first r0 derivatives are `start` at 0 and first r1 derivatives
    are `end` at `duration`; `start` (..., r0, dim) and `end` (..., r1,
    dim) list [p, v, a, ...]."""
    local, r0, r1 = _local_boundary(start, end, duration)
    c = _boundary_inverse(r0, r1) @ local
    return c / _powers(duration, r0 + r1)[..., None]


def _local_boundary(start, end, duration):
    """(values (..., r0 + r1, dim), r0, r1): `start` (..., r0, dim) and
    `end` (..., r1, dim), [p, v, a, ...], in local time s = t / duration
    (the k-th derivative times duration^k), stacked."""
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    r0, r1 = start.shape[-2], end.shape[-2]
    h = _powers(duration, max(r0, r1))[..., None]
    return np.concatenate([start * h[..., :r0, :], end * h[..., :r1, :]],
                          axis=-2), r0, r1


@cache
def _boundary_sampler(start_order: int, end_order: int,
                      samples: int) -> np.ndarray:
    """(DERIVATIVES * samples, start_order + end_order): the map from the
    boundary values of boundary_coefficients, in local time s in [0, 1],
    to the polynomial's derivatives (in s) at `samples` equally spaced s."""
    n = start_order + end_order
    s = np.linspace(0.0, 1.0, samples)[:, None]
    k = np.arange(n)
    rows = []
    for i in range(DERIVATIVES):
        falling = np.array([factorial(j) / factorial(j - i) if j >= i else 0.0
                            for j in k])
        rows.append(falling * s ** np.maximum(k - i, 0))
    return np.concatenate(rows) @ _boundary_inverse(start_order, end_order)


def boundary_samples(start, end, duration, samples: int,
                     which=slice(None)) -> np.ndarray:
    """Position and its derivatives up to snap, (..., n, DERIVATIVES,
    dim), at the times `which` (a slice or indices) of `samples` equally
    spaced times over `duration` s (shape (...)) of the
    boundary_coefficients polynomial from `start` (..., r0, dim) to `end`
    (..., r1, dim): one matrix product for every polynomial at once (the
    planner's candidates)."""
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    r0, r1 = start.shape[-2], end.shape[-2]
    batch, dim = end.shape[:-2], end.shape[-1]
    # _local_boundary's values, the boundary axis first: one copy, not a
    # stack and a transpose of it (the planner's lower bounds).
    h = np.moveaxis(_powers(np.broadcast_to(duration, batch), max(r0, r1)),
                    -1, 0)[..., None]
    flat = np.empty((r0 + r1,) + batch + (dim,))
    np.multiply(np.moveaxis(start, -2, 0), h[:r0], out=flat[:r0])
    np.multiply(np.moveaxis(end, -2, 0), h[:r1], out=flat[r0:])
    flat = flat.reshape(r0 + r1, -1)
    sampler = _boundary_sampler(r0, r1, samples).reshape(
        DERIVATIVES, samples, r0 + r1)[:, which]
    n = sampler.shape[1]
    d = (sampler.reshape(-1, r0 + r1) @ flat).reshape(
        (DERIVATIVES, n) + batch + (dim,))
    # d/dt = d/ds / duration: (DERIVATIVES, 1, ..., 1) factors
    rate = 1.0 / np.broadcast_to(duration, batch)
    d *= np.moveaxis(_powers(rate, DERIVATIVES), -1, 0)[:, None, ..., None]
    return np.moveaxis(d, (0, 1), (-2, -3))


def evaluate(coefficients: np.ndarray, t) -> np.ndarray:
    """Position and its derivatives up to snap, (..., DERIVATIVES, dim),
    of a polynomial (coefficients (..., K, dim), lowest order first) at
    local times t (...)."""
    c = np.asarray(coefficients)
    K = c.shape[-2]
    t = np.asarray(t, dtype=float)[..., None]
    powers = t ** np.arange(K)
    out = []
    for i in range(DERIVATIVES):
        if i:
            c = c[..., 1:, :] * np.arange(1, c.shape[-2])[:, None]
        if c.shape[-2] == 0:
            out.append(np.zeros(t.shape[:-1] + (coefficients.shape[-1],)))
            continue
        out.append((powers[..., None, :c.shape[-2]] @ c)[..., 0, :])
    return np.stack(out, axis=-2)


@dataclass(frozen=True)
class Segment:
    """One piece of a reference: a position polynomial in local time and,
    for Eq. 19, the constant thrust and attitude that replace the flat
    ones."""
    start_time: float  # s
    duration: float  # s
    coefficients: np.ndarray  # (K, 3), lowest order first
    thrust: float | None = None  # N
    attitude: np.ndarray | None = None  # [phi, theta] (rad)

    def __post_init__(self):
        # (DERIVATIVES, K, 3): the coefficients of each derivative, so that
        # evaluating at a time is one product with its powers.
        c = np.asarray(self.coefficients, dtype=float)
        K = c.shape[0]
        table = np.zeros((DERIVATIVES, K, 3))
        table[0] = c
        for i in range(1, DERIVATIVES):
            table[i, :K - 1] = table[i - 1, 1:] * np.arange(1, K)[:, None]
        object.__setattr__(self, "table", table)

    def at(self, local) -> np.ndarray:
        """(len(local), DERIVATIVES, 3) at local times (s), clamped to the
        segment (past its end: at rest there)."""
        local = np.maximum(local, 0.0)
        held = local > self.duration
        powers = np.minimum(local, self.duration)[:, None] ** np.arange(
            self.table.shape[1])
        d = np.einsum("nk,dkc->ndc", powers, self.table)
        d[held, 1:] = 0.0
        return d

    def at_time(self, local: float) -> np.ndarray:
        """(DERIVATIVES, 3): `at` for one local time (s)."""
        d = min(max(local, 0.0), self.duration) ** np.arange(
            self.table.shape[1]) @ self.table
        if local > self.duration:
            d[1:] = 0.0
        return d


@dataclass(frozen=True)
class Reference:
    """Desired position against time (s), with the thrust and attitude
    that fly it in a world that adds the constant acceleration
    `disturbance` (m/s^2, inertial frame: wind, as the Smith predictor
    estimates it) to Eq. 2's; the last segment's end is held."""
    segments: tuple[Segment, ...]
    mass: float  # kg, for the thrust
    position: PiecewisePolynomial  # m, the same polynomials, for users
    disturbance: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __deepcopy__(self, memo):
        return self  # immutable: the Context's copies can share it

    @property
    def velocity(self) -> PiecewisePolynomial:
        return self.position.derivative(1)

    @property
    def breaks(self) -> list[float]:
        """Segment start times, then the end of the last segment."""
        last = self.segments[-1]
        return [s.start_time for s in self.segments] + [
            last.start_time + last.duration]

    def derivatives_at(self, times) -> tuple[np.ndarray, np.ndarray]:
        """(len(times), DERIVATIVES, 3): position, velocity, acceleration,
        jerk and snap at each time (before the first segment: its start;
        after the last: its end, at rest), and whether each time lies on
        a segment with a fixed (Eq. 19) attitude."""
        times = np.asarray(times, dtype=float)
        out = np.zeros((len(times), DERIVATIVES, 3))
        fixed = np.zeros(len(times), dtype=bool)
        for segment, on, local in self._pieces(times):
            out[on] = segment.at(local)
            fixed[on] = (segment.attitude is not None) & (
                local <= segment.duration)
        return out, fixed

    def positions_at(self, times) -> np.ndarray:
        """(len(times), 3): the position (m) of derivatives_at alone."""
        times = np.asarray(times, dtype=float)
        out = np.empty((len(times), 3))
        for segment, on, local in self._pieces(times):
            out[on] = _powers(np.clip(local, 0.0, segment.duration),
                              segment.table.shape[1]) @ segment.table[0]
        return out

    def _pieces(self, times: np.ndarray):
        """(segment, which of `times` lie on it, their local times (s)) of
        each segment any of `times` lies on: those before the first on
        the first, after the last on the last."""
        starts = [s.start_time for s in self.segments]
        index = np.maximum(np.searchsorted(starts, times, side="right") - 1,
                           0)
        for i, segment in enumerate(self.segments):
            on = index == i
            if on.any():
                yield segment, on, times[on] - segment.start_time

    def _at_time(self, t: float) -> tuple[np.ndarray, Segment, bool]:
        """derivatives_at for one time t, with the segment t lies on and
        whether its attitude is fixed there."""
        segment = self.segments[0]
        for candidate in reversed(self.segments):
            if t >= candidate.start_time:
                segment = candidate
                break
        local = t - segment.start_time
        return (segment.at_time(local), segment,
                segment.attitude is not None and local <= segment.duration)

    def derivatives(self, t: float) -> np.ndarray:
        """(DERIVATIVES, 3) of derivatives_at, at one time t."""
        return self._at_time(t)[0]

    def state_at(self, t: float) -> np.ndarray:
        """(5, 3): [p, v, a, jerk, snap] at t, the start of a plan from
        here."""
        return self.derivatives(t)

    def output_vector(self, t: float) -> np.ndarray:
        """The ReferenceState (signals.py) at time t: [x, x_dot, y, y_dot,
        z, z_dot, phi, theta]."""
        d, segment, fixed = self._at_time(t)
        phi, theta = (segment.attitude if fixed else
                      self._flat_at(d)[COMMAND_ATTITUDE])
        return np.array([d[0, 0], d[1, 0], d[0, 1], d[1, 1], d[0, 2],
                         d[1, 2], phi, theta])

    def feedforward(self, t: float) -> np.ndarray:
        """The feedforward at time t, in the Command layout (signals.py):
        [U1 (N), phi, theta (rad), phi_dot, theta_dot (rad/s), phi_ddot,
        theta_ddot (rad/s^2)]."""
        d, segment, fixed = self._at_time(t)
        if fixed:
            return np.array([segment.thrust, *segment.attitude,
                             0.0, 0.0, 0.0, 0.0])
        return np.array(self._flat_at(d))

    def _flat_at(self, d) -> list:
        """flat_output of derivatives d (DERIVATIVES, 3), the thrust
        flying the acceleration the disturbance does not give."""
        return flat_output((d[2] - self.disturbance).tolist(),
                           d[3].tolist(), d[4].tolist(), self.mass)

    def feedforwards(self, times) -> np.ndarray:
        """(len(times), 7): feedforward at each time."""
        times = np.asarray(times, dtype=float)
        d, fixed = self.derivatives_at(times)
        # The thrust flies the acceleration the disturbance does not give.
        thrust, attitude, rates, accelerations = flat_outputs(
            d[:, 2] - self.disturbance, d[:, 3], d[:, 4], self.mass)
        out = np.column_stack([thrust, attitude, rates, accelerations])
        if fixed.any():  # Eq. 19's constant attitude and thrust
            for segment in self.segments:
                if segment.attitude is None:
                    continue
                on = fixed & (times >= segment.start_time) & (
                    times <= segment.start_time + segment.duration)
                out[on] = [segment.thrust, *segment.attitude, 0, 0, 0, 0]
        return out

    def followed_by(self, later: "Reference") -> "Reference":
        """This reference until `later` begins, then `later`."""
        begin = later.segments[0].start_time
        kept = [dataclasses.replace(
            s, duration=min(s.duration, begin - s.start_time))
            for s in self.segments if s.start_time < begin]
        return assemble(kept + list(later.segments), later.mass,
                        later.disturbance)

    def nominal_inputs(self, times) -> np.ndarray:
        """(len(times), 3): [U1, phi, theta] along the reference, the
        inputs the LQR's reference model is linearised at."""
        return self.feedforwards(times)[:, COMMAND_INPUTS]


def _polynomial_matrix(coefficients) -> np.ndarray:
    """A column of Polynomials from coefficients (order, dim)."""
    return np.array([[Polynomial(coefficients[:, i])]
                     for i in range(coefficients.shape[1])])


def assemble(segments: list[Segment], mass: float,
             disturbance=(0.0, 0.0, 0.0)) -> Reference:
    """A Reference from consecutive segments, flown under `disturbance`
    (m/s^2); the end position is held."""
    last = segments[-1]
    end = last.start_time + last.duration
    p_end = evaluate(last.coefficients, last.duration)[0]
    breaks = [s.start_time for s in segments] + [end, end + _HOLD]
    pieces = [_polynomial_matrix(s.coefficients) for s in segments]
    pieces.append(_polynomial_matrix(p_end[None, :]))
    return Reference(tuple(segments), mass,
                     PiecewisePolynomial(pieces, breaks),
                     np.asarray(disturbance, dtype=float))


def hold(position, start_time: float, duration: float) -> Segment:
    """A segment resting at `position` (m)."""
    return Segment(start_time, duration,
                   np.asarray(position, dtype=float)[None, :])


def hover_reference(position, start_time: float, mass: float,
                    disturbance=(0.0, 0.0, 0.0)) -> Reference:
    """Hold `position` (m) from `start_time` s on, at hover thrust (tilted
    against a `disturbance`, m/s^2)."""
    return assemble([hold(position, start_time, 1.0)], mass, disturbance)


def segment_two_start_state(terminal: TerminalState, duration, *,
                            mass: float, variant: str, thrust=None,
                            sideways=None, disturbance=(0.0, 0.0, 0.0)):
    """Segment two over its last `duration` s before T (arrays broadcast):
    returns (p1, v1, a) at t1 = T - duration, the racket's tangential
    velocity at T, and, for "paper", its constant (thrust, [phi, theta]),
    else (None, None).

    "consistent" (paper-notes item 4): constant attitude = the racket
    normal and constant `thrust` (N; None or NaN: the thrust for which
    segment two starts at rest along the normal); the acceleration follows
    Eq. 2. The velocity at T has Eq. 32's normal component; its tangential
    part, which the frictionless impact does not see, is whatever makes
    segment two start with the tangential velocity `sideways` (m/s, its
    part across the normal; default zero: no sideways U-turn to make up
    for the tilted thrust's sideways pull); the `disturbance` (m/s^2, a
    constant acceleration the world adds: wind) is in the acceleration,
    so that the attitude held is the racket's. "paper": Eq. 19 as printed,
    starting at rest, with U10 such that z_dot(T) is the z component of
    Eq. 32's velocity, no tangential velocity."""
    tau = np.asarray(duration, dtype=float)[..., None]
    gravity = np.array([0.0, 0.0, GRAVITY])
    normal_speed = terminal.normal_speed * terminal.normal @ terminal.body_z
    if variant == "consistent":
        b3 = terminal.body_z
        disturbance = np.asarray(disturbance, dtype=float)
        at_rest = mass * (normal_speed / tau[..., 0] + GRAVITY * b3[2]
                          - disturbance @ b3)
        thrust = at_rest if thrust is None else np.where(
            np.isnan(thrust), at_rest, thrust)
        accel = ((np.asarray(thrust)[..., None] / mass) * b3 - gravity
                 + disturbance)
        along = accel @ b3
        drift = np.zeros(3) if sideways is None else np.asarray(sideways)
        drift = drift - (drift @ b3)[..., None] * b3
        v1 = (normal_speed - along[..., None] * tau) * b3 + drift
        tangential = drift + (accel - along[..., None] * b3) * tau
        fixed = (None, None)
    else:
        u10 = mass * terminal.racket_velocity[2] / tau
        v1 = np.zeros(tau.shape[:-1] + (3,))
        tangential = np.zeros(tau.shape[:-1] + (3,))
        accel = u10 / mass * np.array([terminal.theta, -terminal.phi, 1.0])
        fixed = (mass * GRAVITY + u10[..., 0],
                 np.array([terminal.phi, terminal.theta]))
    p1 = terminal.position - v1 * tau - 0.5 * accel * tau**2
    return p1, v1, accel, tangential, fixed


def segment_one_end(p1, v1, accel) -> np.ndarray:
    """What segment one must match at t1 (arrays (..., 3) broadcast):
    segment two's position, velocity and acceleration, and zero jerk and
    snap, so the attitude, body rates and angular accelerations are
    continuous there. (Leaving the snap free, a torque step at t1, made
    more throws infeasible, not fewer: 73 against 88 of 100 envelope
    throws; zero crackle too: 82.)"""
    p1 = np.asarray(p1, dtype=float)
    zeros = np.zeros_like(p1)
    return np.stack([p1, np.broadcast_to(v1, p1.shape),
                     np.broadcast_to(accel, p1.shape), zeros, zeros],
                    axis=-2)


def batting_reference(*, start_time: float, start, terminal: TerminalState,
                      mass: float, segment_two_duration: float,
                      variant: str, extension: float,
                      start_delay: float = 0.0,
                      segment_two_thrust: float | None = None,
                      sideways=None,
                      disturbance=(0.0, 0.0, 0.0)) -> Reference:
    """The two segments of Section 4.1, then `extension` s more of segment
    two (the bat may come a little late). `start` = [p, v, a, jerk, snap]
    (5, 3) at `start_time`; a reference at rest may hold there
    `start_delay` s before segment one. Segment one is the degree-9
    polynomial from there to the start of segment two (segment_one_end);
    segment two is
    segment_two_start_state's, with `segment_two_thrust` (N) for
    "consistent"; all of it flown under `disturbance` (m/s^2)."""
    tau = segment_two_duration
    t1 = terminal.time - tau
    p1, v1, accel, _, (thrust, attitude) = (
        np.reshape(x, 3) if i < 4 else x for i, x in enumerate(
            segment_two_start_state(terminal, tau, mass=mass,
                                    variant=variant,
                                    thrust=segment_two_thrust,
                                    sideways=sideways,
                                    disturbance=disturbance)))
    segments = []
    begin = start_time
    start = np.asarray(start, dtype=float)
    if start_delay > 0:
        segments.append(hold(start[0], start_time, start_delay))
        begin += start_delay
    segments.append(Segment(begin, t1 - begin, boundary_coefficients(
        start, segment_one_end(p1, v1, accel), t1 - begin)))
    segments.append(Segment(
        t1, tau + extension, np.array([p1, v1, 0.5 * accel]),
        thrust=None if thrust is None else float(np.reshape(thrust, -1)[0]),
        attitude=attitude))
    return assemble(segments, mass, disturbance)


def return_reference(*, start_time: float, start, home, duration: float,
                     mass: float, disturbance=(0.0, 0.0, 0.0)) -> Reference:
    """The degree-9 polynomial from `start` = [p, v, a, jerk, snap] to rest at
    `home` in `duration` s, flown under `disturbance` (m/s^2)."""
    end = np.zeros((5, 3))
    end[0] = home
    return assemble([Segment(start_time, duration, boundary_coefficients(
        start, end, duration))], mass, disturbance)
