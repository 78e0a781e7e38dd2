"""Figures like the paper's Fig. 8 (3D paths), 9 (position history) and 10
(speed and attitude), from one run's logs; and a juggling run's per-bat
errors and 3D paths, and a passing run's paths and pass errors."""

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from quadbat_drake.outputs import (  # noqa: E402
    BAT_FIGURES,
    JUGGLING_FIGURES,
    PASSING_FIGURES,
    write_figure,
)
from quadbat_drake.signals import (  # noqa: E402
    BALL_POSITION,
    BallState,
    Impact,
    QuadrotorState,
    ReferenceState,
)
from quadbat_drake.simulation import SimulationResult  # noqa: E402


def _impact_time(result: SimulationResult):
    impact = Impact(result.impact)
    return float(impact.time) if impact.count >= 1 else None


def _finish_paths_3d(fig, ax, ball: BallState, path: Path) -> None:
    """Labels and limits of a 3D path figure; writes it to `path`."""
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_zlim(0.0, max(2.0, float(ball.z.max())))
    ax.legend()
    write_figure(fig, path)


def plot_paths_3d(result: SimulationResult, path: Path) -> None:
    """Fig. 8: quadrotor and ball paths, target and impact point."""
    logs = result.logs
    q, b = QuadrotorState(logs["quadrotor_state"].T), BallState(
        logs["ball_state"].T)
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(q.x, q.y, q.z, label="quadrotor")
    ax.plot(b.x, b.y, b.z, label="ball")
    target = result.scenario.batting.target
    ax.scatter(*target, marker="*", s=120, color="tab:red", label="target")
    t_hit = _impact_time(result)
    if t_hit is not None:
        i = (abs(logs["time"] - t_hit)).argmin()
        ax.scatter(*logs["ball_state"][i, BALL_POSITION], marker="o", s=60,
                   color="k", label="impact")
    _finish_paths_3d(fig, ax, b, path)


def plot_position_history(result: SimulationResult, path: Path) -> None:
    """Fig. 9: quadrotor position and its reference against time."""
    logs = result.logs
    t = logs["time"]
    q = QuadrotorState(logs["quadrotor_state"].T)
    ref = ReferenceState(logs["reference"].T)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    for axis, name in zip(axes, ["x", "y", "z"]):
        axis.plot(t, getattr(q, name), label="quadrotor")
        axis.plot(t, getattr(ref, name), "--", label="reference")
        axis.set_ylabel(f"{name} (m)")
        _mark_impact(axis, result)
    axes[0].legend()
    axes[-1].set_xlabel("time since the throw (s)")
    fig.tight_layout()
    write_figure(fig, path)


def plot_speed_attitude(result: SimulationResult, path: Path) -> None:
    """Fig. 10: velocity and attitude; "+" marks the desired value at the
    impact (Eq. 32)."""
    logs = result.logs
    t, q = logs["time"], QuadrotorState(logs["quadrotor_state"].T)
    terminal = result.planner.terminal
    t_hit = _impact_time(result)
    rows = [("vx (m/s)", "x_dot"), ("vy (m/s)", "y_dot"),
            ("vz (m/s)", "z_dot"), ("phi (rad)", "phi"),
            ("theta (rad)", "theta")]
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(7, 9))
    for axis, (label, name) in zip(axes, rows):
        axis.plot(t, getattr(q, name))
        axis.set_ylabel(label)
        _mark_impact(axis, result)
        if terminal is not None and t_hit is not None:
            desired = {"x_dot": terminal.racket_velocity[0],
                       "y_dot": terminal.racket_velocity[1],
                       "z_dot": terminal.racket_velocity[2],
                       "phi": terminal.phi, "theta": terminal.theta}[name]
            axis.plot([terminal.time], [desired], "r+", markersize=14,
                      markeredgewidth=2)
    axes[-1].set_xlabel("time since the throw (s)")
    fig.tight_layout()
    write_figure(fig, path)


def _mark_impact(axis, result: SimulationResult) -> None:
    t_hit = _impact_time(result)
    if t_hit is not None:
        axis.axvline(t_hit, color="gray", linewidth=0.8, linestyle=":")


def save_figures(result: SimulationResult, directory: Path) -> list[Path]:
    """Writes the three figures into `directory`; returns their paths
    (none for a run that stopped before its first log sample: nothing to
    draw)."""
    if len(result.logs["time"]) == 0:
        return []
    paths = [directory / name for name in BAT_FIGURES]
    for plot, path in zip(
            (plot_paths_3d, plot_position_history, plot_speed_attitude),
            paths):
        plot(result, path)
    return paths


def _per_bat(values) -> np.ndarray:
    """A per-bat series with None (not measured) as NaN."""
    return np.array([np.nan if v is None else v for v in values], float)


def plot_bat_errors(result: SimulationResult, metrics: dict,
                    path: Path) -> None:
    """Per bat: the apex (signed) and landing errors (m), the aim
    correction the planner held (m, from juggling.batting_point and
    juggling.apex_height), and the COR it assumed beside the applied and
    the world's."""
    juggling = result.scenario.juggling
    bats = metrics["bats"]
    index = np.arange(1, len(bats) + 1)
    aims = [b["aim"] for b in bats]
    target = np.array([[np.nan] * 2 if a is None else a["target"][:2]
                       for a in aims]).reshape(-1, 2) - juggling.batting_point
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 8))
    axes[0].plot(index, _per_bat(b["apex_error"] for b in bats), ".-",
                 label="apex error")
    axes[0].plot(index, _per_bat(b["landing_error"] for b in bats), ".-",
                 label="landing error")
    axes[0].axhline(0.0, color="gray", linewidth=0.8)
    axes[0].set_ylabel("error (m)")
    axes[1].plot(index, target[:, 0], ".-", label="aim x")
    axes[1].plot(index, target[:, 1], ".-", label="aim y")
    axes[1].plot(index, _per_bat(None if a is None else a["apex_height"]
                                 for a in aims) - juggling.apex_height,
                 ".-", label="aim apex")
    axes[1].axhline(0.0, color="gray", linewidth=0.8)
    axes[1].set_ylabel("aim correction (m)")
    axes[2].plot(index, _per_bat(None if a is None else a["restitution"]
                                 for a in aims), ".-", label="assumed")
    axes[2].plot(index, _per_bat(b["restitution"] for b in bats), ".",
                 label="applied (at the contact point)")
    axes[2].axhline(metrics["world"]["racket"]["restitution"],
                    color="tab:red", linewidth=0.8, linestyle="--",
                    label="world (racket centre)")
    axes[2].set_ylabel("COR")
    for axis in axes:
        axis.legend(fontsize="small")
    axes[-1].set_xlabel("bat")
    axes[-1].set_xlim(0.5, max(len(bats), 1) + 0.5)
    axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.tight_layout()
    write_figure(fig, path)


def plot_juggling_paths_3d(result: SimulationResult, metrics: dict,
                           path: Path) -> None:
    """Quadrotor and ball paths over the whole run, each bat's batting
    point and the one aimed at."""
    logs = result.logs
    q, b = QuadrotorState(logs["quadrotor_state"].T), BallState(
        logs["ball_state"].T)
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(q.x, q.y, q.z, linewidth=0.6, label="quadrotor")
    ax.plot(b.x, b.y, b.z, linewidth=0.6, label="ball")
    if metrics["bats"]:
        points = np.array([bat["batting_point"] for bat in metrics["bats"]])
        ax.scatter(*points.T, marker="o", s=12, color="k", label="bats")
    scenario = result.scenario
    ax.scatter(*scenario.juggling.batting_point, scenario.batting.height,
               marker="*", s=120, color="tab:red", label="batting point")
    _finish_paths_3d(fig, ax, b, path)


def save_juggling_figures(result: SimulationResult, metrics: dict,
                          directory: Path) -> list[Path]:
    """Writes a juggling run's figures (`metrics`: juggling_metrics) into
    `directory`; returns their paths."""
    paths = [directory / name for name in JUGGLING_FIGURES]
    for plot, path in zip((plot_bat_errors, plot_juggling_paths_3d), paths):
        plot(result, metrics, path)
    return paths


def plot_passing_paths_3d(logs: dict, metrics: dict, path: Path) -> None:
    """Both quadrotors' paths and the ball's over a passing run (`logs`:
    PassingRun.logs), and each bat's landing point."""
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    for name in ("quadrotor_a", "quadrotor_b"):
        q = QuadrotorState(logs[f"{name}_state"].T)
        ax.plot(q.x, q.y, q.z, linewidth=0.6, label=name)
    b = BallState(logs["ball_state"].T)
    ax.plot(b.x, b.y, b.z, linewidth=0.6, label="ball")
    landings = [p["landing_point"] for p in metrics["passes"]
                if p["landing_point"] is not None]
    if landings:
        points = np.array(landings)
        height = metrics["scenario"]["batting"]["height"]
        ax.scatter(points[:, 0], points[:, 1], np.full(len(points), height),
                   marker="o", s=12, color="k", label="landing points")
    _finish_paths_3d(fig, ax, b, path)


def plot_pass_errors(logs: dict, metrics: dict, path: Path) -> None:
    """Each pass's aim error at the receiver (m) against its time."""
    passes = [p for p in metrics["passes"] if p["aim_error"] is not None]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, marker in (("quadrotor_a", "o"), ("quadrotor_b", "s")):
        mine = [p for p in passes if p["passer"] == name]
        ax.plot([p["time"] for p in mine], [p["aim_error"] for p in mine],
                marker, markersize=4, label=f"passed by {name}")
    ax.set_xlabel("time from the release (s)")
    ax.set_ylabel("aim error at the receiver (m)")
    ax.set_ylim(bottom=0.0)
    ax.legend()
    fig.tight_layout()
    write_figure(fig, path)


def save_passing_figures(logs: dict, metrics: dict,
                         directory: Path) -> list[Path]:
    """Writes a passing run's figures (`metrics`: passing_metrics) into
    `directory`; returns their paths."""
    paths = [directory / name for name in PASSING_FIGURES]
    for plot, path in zip((plot_passing_paths_3d, plot_pass_errors), paths):
        plot(logs, metrics, path)
    return paths
