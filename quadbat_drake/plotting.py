"""Figures like the paper's Fig. 8 (3D paths), 9 (position history) and 10
(speed and attitude), from one run's logs."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from quadbat_drake.plants.ball_plant import IMPACT_COUNT, IMPACT_TIME  # noqa: E402
from quadbat_drake.simulation import SimulationResult  # noqa: E402


def _impact_time(result: SimulationResult):
    impact = result.impact
    return float(impact[IMPACT_TIME]) if impact[IMPACT_COUNT] >= 1 else None


def plot_paths_3d(result: SimulationResult, path: Path) -> None:
    """Fig. 8: quadrotor and ball paths, target and impact point."""
    logs = result.logs
    q, b = logs["quadrotor_state"], logs["ball_state"]
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(q[:, 0], q[:, 1], q[:, 2], label="quadrotor")
    ax.plot(b[:, 0], b[:, 1], b[:, 2], label="ball")
    target = result.scenario.batting.target
    ax.scatter(*target, marker="*", s=120, color="tab:red", label="target")
    t_hit = _impact_time(result)
    if t_hit is not None:
        i = (abs(logs["time"] - t_hit)).argmin()
        ax.scatter(*b[i, :3], marker="o", s=60, color="k", label="impact")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_zlim(0.0, max(2.0, float(b[:, 2].max())))
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_position_history(result: SimulationResult, path: Path) -> None:
    """Fig. 9: quadrotor position and its reference against time."""
    logs = result.logs
    t, q, ref = logs["time"], logs["quadrotor_state"], logs["reference"]
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    for axis, (name, i_state, i_ref) in zip(
            axes, [("x", 0, 0), ("y", 1, 2), ("z", 2, 4)]):
        axis.plot(t, q[:, i_state], label="quadrotor")
        axis.plot(t, ref[:, i_ref], "--", label="reference")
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
    t, q = logs["time"], logs["quadrotor_state"]
    terminal = result.planner.terminal
    t_hit = _impact_time(result)
    rows = [("vx (m/s)", 6), ("vy (m/s)", 7), ("vz (m/s)", 8),
            ("phi (rad)", 3), ("theta (rad)", 4)]
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(7, 9))
    for axis, (label, i) in zip(axes, rows):
        axis.plot(t, q[:, i])
        axis.set_ylabel(label)
        _mark_impact(axis, result)
        if terminal is not None and t_hit is not None:
            desired = {6: terminal.racket_velocity[0],
                       7: terminal.racket_velocity[1],
                       8: terminal.racket_velocity[2],
                       3: terminal.phi, 4: terminal.theta}[i]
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
