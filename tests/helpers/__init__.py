"""Helpers shared by several test files (independent of the package's
own implementations, where they serve as references), and one closed-loop
fixture of the package's own systems."""

import subprocess
import sys
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from scipy.integrate import solve_ivp

from quadbat_drake.control.attitude_stabilizer import PdAttitudeStabilizer
from quadbat_drake.plants.quadrotor_plant import QuadrotorPlant
from quadbat_drake.scenario import GRAVITY, BallParams

GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY])
SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
# The entry points: every file of scripts/ but the docs writer they share.
SCRIPT_NAMES = sorted(path.name for path in SCRIPTS.glob("*.py")
                      if path.name != "docs_blocks.py")
# solve_ivp settings of the reference ball flights.
REFERENCE = dict(method="DOP853", rtol=1e-12, atol=1e-13)
HUGE = 10**400  # an integer no float can hold


def eq31(ball: BallParams):
    """Eq. 31 written out independently of the package, as a solve_ivp
    right-hand side of [p, v]:
    a = -g z - C_d rho pi r^2 / (2 m) * (|v| v or |v_i| v_i)."""
    k = ball.drag_coefficient * ball.air_density * np.pi * ball.radius**2 \
        / (2.0 * ball.mass)

    def rhs(_, x):
        v = x[3:]
        if ball.drag_law == "elementwise":
            drag = -k * np.abs(v) * v
        else:
            drag = -k * np.linalg.norm(v) * v
        return np.concatenate([v, drag + GRAVITY_VECTOR])
    return rhs


def reference_flight(ball, position, velocity, duration):
    """Position (m) and velocity (m/s) after `duration` s of eq31 flight."""
    x0 = np.concatenate([position, velocity])
    x = solve_ivp(eq31(ball), (0.0, duration), x0, **REFERENCE).y[:, -1]
    return x[:3], x[3:]


def reference_event(ball, position, velocity, event, horizon=5.0):
    """First zero of event(x) with event decreasing on the eq31 flight:
    (t, state), or None."""
    def fn(_, x):
        return event(x)
    fn.direction = -1
    fn.terminal = True
    x0 = np.concatenate([position, velocity])
    sol = solve_ivp(eq31(ball), (0.0, horizon), x0, events=fn, **REFERENCE)
    if sol.t_events[0].size == 0:
        return None
    return sol.t_events[0][0], sol.y_events[0][0]


def get_path(scenario, path: str):
    """The value at a dotted key path such as "ball.radius"."""
    value = scenario
    for part in path.split("."):
        value = getattr(value, part)
    return value


def set_path(scenario, path: str, value) -> None:
    """Sets the value at a dotted key path."""
    *parents, leaf = path.split(".")
    target = scenario
    for part in parents:
        target = getattr(target, part)
    setattr(target, leaf, value)


def flatten(data: dict, prefix: str = "") -> dict:
    """A nested mapping (scenario_to_dict, world_values) as {key path:
    value}."""
    flat = {}
    for key, value in data.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[prefix + key] = value
    return flat


def fly_stabilized(quadrotor, controller, command, duration, plant=None):
    """PdAttitudeStabilizer on the QuadrotorPlant (or `plant`, a system
    with its ports) from hover, holding the constant `command` (the
    Command layout) for `duration` s (2 ms steps at most); returns
    (times, 12-state log every 2 ms)."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem(
        "quadrotor", plant if plant is not None else QuadrotorPlant(quadrotor))
    stabilizer = builder.AddNamedSystem(
        "stabilizer", PdAttitudeStabilizer(
            quadrotor, controller.attitude_gains(),
            rate=controller.stabilizer_rate))
    source = builder.AddSystem(ConstantVectorSource(command))
    builder.Connect(source.get_output_port(),
                    stabilizer.GetInputPort("command"))
    builder.Connect(plant.GetOutputPort("state"),
                    stabilizer.GetInputPort("quadrotor_state"))
    builder.Connect(stabilizer.GetOutputPort("control"),
                    plant.GetInputPort("control"))
    logger = LogVectorOutput(plant.GetOutputPort("state"), builder, 0.002)
    simulator = Simulator(builder.Build())
    simulator.get_mutable_integrator().set_maximum_step_size(0.002)
    simulator.AdvanceTo(duration)
    log = logger.FindLog(simulator.get_context())
    return log.sample_times(), log.data().T


def assert_user_error(proc, script: str, expected, out, cwd) -> None:
    """A script's bad-input exit: code 2, nothing on stdout, one line on
    stderr starting "`script`: " and holding each of `expected`, no
    traceback, and no output written (neither `out` nor cwd/outputs)."""
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{script}: ")
    for word in expected:
        assert word in lines[0], (word, lines[0])
    assert not out.exists()
    assert not (cwd / "outputs").exists()


def run_script(name, *args, cwd):
    """Runs scripts/<name> with this interpreter in `cwd`."""
    return subprocess.run([sys.executable, str(SCRIPTS / name), *args],
                          cwd=cwd, capture_output=True, text=True,
                          timeout=120)


def segment_two_start(reference) -> float:
    """t1 (s) of a single throw's batting reference: the start of segment
    two, its last segment of constant acceleration (three coefficients)."""
    return [segment for segment in reference.segments
            if len(segment.coefficients) == 3][-1].start_time
