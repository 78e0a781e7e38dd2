"""A RotorPy closed-loop flight, run by scripts/benchmark_peers.py in
RotorPy's own environment: the Hummingbird model under RotorPy's SE(3)
controller, a 0.5 m circle at 0.5 Hz in a 0.5 m/s wind, the controller
on RotorPy's noisy motion capture; `rate` Hz steps, each integrated by
scipy's solve_ivp (RK45). Prints {"simulated": s, "wall": s} of the
timed flight, after a 0.2 s warm-up flight.

Usage: python rotorpy_flight.py RATE DURATION"""

import json
import sys
import time

import numpy as np
from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.environments import Environment
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
from rotorpy.vehicles.hummingbird_params import quad_params
from rotorpy.vehicles.multirotor import Multirotor
from rotorpy.wind.default_winds import ConstantWind


def flight(rate: int, duration: float) -> dict:
    environment = Environment(
        vehicle=Multirotor(quad_params), controller=SE3Control(quad_params),
        trajectory=ThreeDCircularTraj(radius=np.array([0.5, 0.5, 0.0]),
                                      freq=np.array([0.5, 0.5, 0.0])),
        wind_profile=ConstantWind(0.5, 0.0, 0.0), sim_rate=rate)
    environment.vehicle.initial_state = {
        "x": np.array([0.5, 0.0, 0.0]), "v": np.zeros(3),
        "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
        "wind": np.zeros(3), "rotor_speeds": np.full(4, 1788.53)}
    start = time.perf_counter()
    result = environment.run(t_final=duration, use_mocap=True,
                             terminate=False, plot=False,
                             animate_bool=False, verbose=False)
    return {"simulated": float(result["time"][-1]),
            "wall": time.perf_counter() - start}


if __name__ == "__main__":
    rate, duration = int(sys.argv[1]), float(sys.argv[2])
    flight(rate, 0.2)  # warm-up
    print(json.dumps(flight(rate, duration)))
