"""Writing a run's outputs: metrics.json, log.npz, figures, and the summary
table against the paper. Files are written under a temporary name and
renamed, so an interrupted run leaves no half-written file."""

import argparse
import io
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np

from quadbat_drake.metrics import PAPER_TABLE_1


class OutputError(OSError):
    """The output directory cannot be used."""


class ScriptParser(argparse.ArgumentParser):
    """The scripts' argument parser: a bad argument is one line on stderr,
    "<prog>: message", and exit code 2, like every user error of theirs
    (pass `prog`: the script's file name)."""

    def error(self, message):
        print(f"{self.prog}: {message}", file=sys.stderr)
        sys.exit(2)


def add_seed_options(parser, *, seeds: int) -> None:
    """A study's --seeds (default `seeds`) draws from --first-seed (100:
    0 to 19 were the development seeds), on --jobs processes."""
    parser.add_argument("--seeds", type=int, default=seeds)
    parser.add_argument("--first-seed", type=int, default=100,
                        help="the first seed (0 to 19 were the "
                             "development seeds)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)


def check_seed_options(parser, args) -> None:
    """parser.error unless add_seed_options' values are in range."""
    if args.seeds < 1 or args.jobs < 1 or args.first_seed < 0:
        parser.error("--seeds and --jobs must be positive, --first-seed "
                     "non-negative")


def prepare_directory(directory: Path) -> Path:
    """Creates `directory` and checks that it is writable."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory):
            pass
    except OSError as e:
        raise OutputError(
            f"--output-dir {directory}: cannot write there ({e.strerror})"
        ) from None
    return directory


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
    lines.append(f"{'hit':<24}{str(metrics['hit']):>10}")
    if "failure" in metrics:
        lines.append(f"failure: {metrics['failure']}")
    return "\n".join(lines)


README = Path(__file__).resolve().parents[1] / "README.md"  # the checkout's


def readme_has_block(name: str, readme: Path = README) -> bool:
    """Whether `readme` has the `<!-- BEGIN name -->` ... `<!-- END name
    -->` block that replace_readme_block fills."""
    content = readme.read_text()
    return (f"<!-- BEGIN {name} -->" in content
            and f"<!-- END {name} -->" in content)


def replace_readme_block(name: str, text: str, readme: Path = README) -> None:
    """Replaces the lines between `<!-- BEGIN name -->` and
    `<!-- END name -->` in `readme` with `text` (the evaluation scripts'
    --update-readme)."""
    begin, end = f"<!-- BEGIN {name} -->", f"<!-- END {name} -->"
    content = readme.read_text()
    if begin not in content or end not in content:
        raise ValueError(f"{readme}: no {begin} ... {end} block")
    head, rest = content.split(begin, 1)
    _, tail = rest.split(end, 1)
    write_atomically(readme, f"{head}{begin}\n{text.strip()}\n{end}{tail}"
                     .encode())


def cpu_name() -> str:
    """The CPU model from /proc/cpuinfo, or what platform knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
