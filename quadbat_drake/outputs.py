"""Writing outputs: a run's metrics.json, log.npz, figures and summary
table against the paper. Files are written under a temporary name and
renamed, so an interrupted run leaves no half-written file. (The docs'
generated blocks are scripts/docs_blocks.py's.)"""

import io
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from quadbat_drake.metrics import PAPER_TABLE_1


class OutputError(OSError):
    """The output directory cannot be used."""


def prepare_directory(directory: Path, option: str = "--output-dir") -> Path:
    """Creates `directory` and checks that it is writable (an OutputError
    naming `option`, the argument that gave it, if not)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory):
            pass
    except OSError as e:
        raise OutputError(
            f"{option} {directory}: cannot write there ({e.strerror})"
        ) from None
    return directory


# What one flight writes into its directory (simulate_batting.py,
# juggle.py, pass_ball.py): its metrics, its log and its figures.
RUN_FILES = ("metrics.json", "log.npz")
BAT_FIGURES = ("paths_3d.png", "position_history.png", "speed_attitude.png")
JUGGLING_FIGURES = ("bat_errors.png", "paths_3d.png")
PASSING_FIGURES = ("paths_3d.png", "pass_errors.png")


def prepare_outputs(directory: Path, outputs,
                    option: str = "--output-dir") -> list[str]:
    """prepare_directory for a run that writes the files `outputs` (names)
    into `directory`: refused when one of them is there as anything but a
    regular file. Returns those that are there."""
    prepare_directory(directory, option)
    present = [name for name in outputs
               if os.path.lexists(directory / name)]
    for name in present:
        if not (directory / name).is_file() or (directory / name).is_symlink():
            raise OutputError(f"{option} {directory}: {name} is there "
                              "and is not a regular file (this run writes "
                              "it)")
    return present


def prepare_run_directory(directory: Path, outputs) -> list[str]:
    """prepare_outputs for one flight; the `outputs` an earlier run left
    are removed before the flight, so that none of its files stays beside
    the new ones, and a notice on stderr names them. Returns the names
    removed."""
    present = prepare_outputs(directory, outputs)
    for name in present:
        try:
            (directory / name).unlink()
        except OSError as e:
            raise OutputError(f"--output-dir {directory}: cannot remove an "
                              f"earlier run's {name} ({e.strerror})") from None
    if present:
        print(f"notice: removed an earlier run's {', '.join(present)} from "
              f"{directory}/", file=sys.stderr)
    return present


def write_atomically(path: Path, data: bytes) -> None:
    """Writes `data` to `path` through a temporary file and a rename."""
    handle, temporary = tempfile.mkstemp(dir=path.parent,
                                         prefix=f".{path.name}.")
    try:
        with os.fdopen(handle, "wb") as f:
            # mkstemp makes the file 0600; give it the mode open() would.
            umask = os.umask(0)
            os.umask(umask)
            os.fchmod(f.fileno(), 0o666 & ~umask)
            f.write(data)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def write_figure(figure, path: Path, dpi: int = 120) -> None:
    """A matplotlib figure as a PNG at `path`, written atomically; closes
    it."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    import matplotlib.pyplot as plt  # matplotlib only where figures are
    plt.close(figure)
    write_atomically(path, buffer.getvalue())


def write_metrics(metrics: dict, path: Path) -> None:
    """metrics.json, keys sorted, so equal runs give equal bytes."""
    text = json.dumps(metrics, indent=2, sort_keys=True) + "\n"
    write_atomically(path, text.encode())


def write_log(logs: dict[str, np.ndarray], path: Path) -> None:
    """log.npz with every logged signal."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **logs)
    write_atomically(path, buffer.getvalue())


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.3f}"


def summary_table(metrics: dict) -> str:
    """Measured metrics beside the paper's Table 1, as plain text."""
    lines = [f"{'quantity':<24}{'measured':>10}{'paper':>10}"]
    final = metrics["final_state_error"] or {}
    for key, paper in PAPER_TABLE_1["final_state_error"].items():
        value = final.get(key)
        lines.append(f"{'final ' + key:<24}"
                     f"{_fmt(None if value is None else abs(value)):>10}"
                     f"{paper:>10.3f}")
    aiming = metrics["aiming_error"]
    for key in ("x", "y", "z", "norm"):
        paper = PAPER_TABLE_1["aiming_error"].get(key)
        value = aiming[key]
        lines.append(f"{'aiming ' + key:<24}"
                     f"{_fmt(None if value is None else abs(value)):>10}"
                     f"{_fmt(paper):>10}")
    for key in ("batting_time", "planning_latency", "return_start_latency",
                "return_time"):
        lines.append(f"{key:<24}{_fmt(metrics[key]):>10}"
                     f"{PAPER_TABLE_1[key]:>10.3f}")
    lines.append(f"{'success':<24}{str(metrics['success']):>10}")
    lines.append(f"{'hit':<24}{str(metrics['hit']):>10}")
    if "failure" in metrics:
        lines.append(f"failure: {metrics['failure']}")
    return "\n".join(lines)
