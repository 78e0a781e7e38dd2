"""Figures like the paper's Fig. 8 (3D paths), 9 (position history) and 10
(speed and attitude), from one run's logs."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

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
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_zlim(0.0, max(2.0, float(b.z.max())))
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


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
    fig.savefig(path, dpi=120)
    plt.close(fig)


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
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _mark_impact(axis, result: SimulationResult) -> None:
    t_hit = _impact_time(result)
    if t_hit is not None:
        axis.axvline(t_hit, color="gray", linewidth=0.8, linestyle=":")


def save_figures(result: SimulationResult, directory: Path) -> list[Path]:
    """Writes the three figures into `directory`; returns their paths."""
    paths = [directory / "paths_3d.png", directory / "position_history.png",
             directory / "speed_attitude.png"]
    for plot, path in zip(
            (plot_paths_3d, plot_position_history, plot_speed_attitude),
            paths):
        plot(result, path)
    return paths
