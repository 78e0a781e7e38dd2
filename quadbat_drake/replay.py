"""A 3D replay of one run (one vehicle, or the two of a passing run) in
Meshcat, saved as a standalone HTML file."""

from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    Cylinder,
    Meshcat,
    MeshcatAnimation,
    Rgba,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw

from quadbat_drake.outputs import write_atomically
from quadbat_drake.passing_diagram import VEHICLES
from quadbat_drake.scenario import Scenario
from quadbat_drake.signals import (
    BALL_POSITION,
    QUADROTOR_ATTITUDE,
    QUADROTOR_POSE,
    QUADROTOR_POSITION,
)

FRAMES_PER_SECOND = 30


def replayed_vehicles(logs: dict) -> tuple[str, ...]:
    """The vehicles of a run's logs: the passing vehicles when it has
    their states (pass_ball.py's), else the one "quadrotor"."""
    return (VEHICLES if f"{VEHICLES[0]}_state" in logs
            else ("quadrotor",))


def _add_scene(meshcat: Meshcat, scenario: Scenario, vehicles) -> None:
    """Each of `vehicles` (two arms and the racket disc), the ball, and
    the target of one vehicle."""
    arm = scenario.quadrotor.arm_length
    grey = Rgba(0.3, 0.3, 0.3, 1.0)
    racket = scenario.racket
    for vehicle in vehicles:
        meshcat.SetObject(f"{vehicle}/arm_x", Box(2 * arm, 0.02, 0.02), grey)
        meshcat.SetObject(f"{vehicle}/arm_y", Box(0.02, 2 * arm, 0.02), grey)
        meshcat.SetObject(f"{vehicle}/racket",
                          Cylinder(racket.radius, 0.005),
                          Rgba(0.2, 0.4, 0.9, 0.8))
        meshcat.SetTransform(f"{vehicle}/racket",
                             RigidTransform([0.0, 0.0, racket.offset]))
    meshcat.SetObject("ball", Sphere(scenario.ball.radius),
                      Rgba(0.95, 0.5, 0.1, 1.0))
    if len(vehicles) == 1:
        meshcat.SetObject("target", Sphere(0.02), Rgba(0.9, 0.1, 0.1, 1.0))
        meshcat.SetTransform("target", RigidTransform(scenario.batting.target))


# The values each logged sample needs: a vehicle's state, the ball's.
VEHICLE_VALUES = QUADROTOR_POSE.stop
BALL_VALUES = BALL_POSITION.stop


def check_replayable(logs: dict) -> None:
    """ValueError naming the first of the logs replay_html reads that is
    missing or malformed: "time", a rising row of finite times, and each
    vehicle's state (replayed_vehicles) and the ball's, a finite row of
    values per time."""
    times = logs.get("time")
    if (not isinstance(times, np.ndarray) or times.ndim != 1
            or times.size == 0 or not np.issubdtype(times.dtype, np.number)
            or not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0)):
        raise ValueError("time: not a rising row of finite times")
    replayed = {f"{vehicle}_state": VEHICLE_VALUES
                for vehicle in replayed_vehicles(logs)}
    replayed["ball_state"] = BALL_VALUES
    for name, width in replayed.items():
        values = logs.get(name)
        if (not isinstance(values, np.ndarray) or values.ndim != 2
                or values.shape[0] != times.size or values.shape[1] < width
                or not np.issubdtype(values.dtype, np.number)
                or not np.all(np.isfinite(values[:, :width]))):
            raise ValueError(f"{name}: not {width} finite values at each "
                             "of the times")


def replay_html(logs: dict, scenario: Scenario) -> str:
    """A standalone HTML page that animates the logged vehicles and ball
    at FRAMES_PER_SECOND (play it with the page's animation controls)."""
    meshcat = Meshcat()
    vehicles = replayed_vehicles(logs)
    _add_scene(meshcat, scenario, vehicles)
    times = logs["time"]
    poses = {v: logs[f"{v}_state"][:, QUADROTOR_POSE] for v in vehicles}
    positions = logs["ball_state"][:, BALL_POSITION]
    animation = MeshcatAnimation(FRAMES_PER_SECOND)
    frames = np.arange(0.0, times[-1], 1.0 / FRAMES_PER_SECOND)
    for frame, t in enumerate(frames):
        for vehicle, pose in poses.items():
            q = np.array([np.interp(t, times, x) for x in pose.T])
            animation.SetTransform(frame, vehicle, RigidTransform(
                RollPitchYaw(q[QUADROTOR_ATTITUDE]), q[QUADROTOR_POSITION]))
        p = [np.interp(t, times, x) for x in positions.T]
        animation.SetTransform(frame, "ball", RigidTransform(p))
    meshcat.SetAnimation(animation)
    return meshcat.StaticHtml()


def write_replay(logs: dict, scenario: Scenario, path: Path) -> None:
    """Writes replay_html to `path`."""
    write_atomically(path, replay_html(logs, scenario).encode())
