"""A PyFlyt closed-loop flight, run by scripts/benchmark_peers.py in
PyFlyt's own environment: PyFlyt's QuadX (Bullet physics in C++, its
Python cascaded PID in position mode) tracking a 0.5 m circle at 0.5 Hz
in a 0.5 m/s wind, physics and control at `rate` Hz, the true state fed
back. Prints {"simulated": s, "wall": s} of the timed flight, after one
simulated second of warm-up (numba compiles PyFlyt's kernels on their
first call).

Usage: python pyflyt_flight.py RATE DURATION"""

import json
import sys
import time

import numpy as np
from PyFlyt.core import Aviary


def wind(time: float, position: np.ndarray) -> np.ndarray:
    """m/s at each of `position`'s (n, 3) points: 0.5 m/s along x."""
    velocity = np.zeros_like(position)
    velocity[:, 0] = 0.5
    return velocity


def flight(rate: int, duration: float) -> dict:
    aviary = Aviary(start_pos=np.array([[0.5, 0.0, 1.0]]),
                    start_orn=np.zeros((1, 3)), drone_type="quadx",
                    drone_options=dict(control_hz=rate), physics_hz=rate,
                    render=False)
    aviary.register_wind_field_function(wind)
    aviary.set_mode(7)  # x, y, yaw, z set-points
    warm, steps = rate, int(round(duration * rate))
    for k in range(warm + steps):
        if k == warm:
            start = time.perf_counter()
        angle = np.pi * k / rate
        aviary.set_setpoint(0, np.array([0.5 * np.cos(angle),
                                         0.5 * np.sin(angle), 0.0, 1.0]))
        aviary.step()
    return {"simulated": steps / rate, "wall": time.perf_counter() - start}


if __name__ == "__main__":
    print(json.dumps(flight(int(sys.argv[1]), float(sys.argv[2]))))
