"""The lab bench's docs writer, beside the scripts that use it and outside
the library: the blocks of docs/results.md that the evaluation scripts
write with --update-docs, each with its provenance (command, commit,
machine), and the check made before a study runs that its blocks
exist."""

import os
import platform
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

from quadbat_drake.outputs import write_atomically

CHECKOUT = Path(__file__).resolve().parents[1]
RESULTS = CHECKOUT / "docs" / "results.md"  # every generated block
FIGURES = CHECKOUT / "docs" / "figures"  # the figures the docs show
DIAGRAMS = CHECKOUT / "diagrams"  # the rendered diagram graphs


def config_block(base: str, config: Path, default: Path) -> str:
    """The docs block `base` of a script's `default` scenario file; of
    another `config`, `base` and that file's stem."""
    if config.resolve() == default.resolve():
        return base
    return f"{base} {config.stem}"


def _markers(name: str, script: str) -> tuple[str, str]:
    return (f"<!-- BEGIN {name}: written by scripts/{script} -->",
            f"<!-- END {name} -->")


def docs_has_block(name: str, script: str, page: Path = RESULTS) -> bool:
    """Whether `page` has the block `name` that `script` (a file name in
    scripts/) writes with replace_docs_block."""
    begin, end = _markers(name, script)
    content = page.read_text() if page.exists() else ""
    return begin in content and end in content


def provenance(script: str) -> str:
    """How a block was measured: the command (this process's arguments
    when it runs `script`), the commit of the checkout (marked when its
    code differs from it) and the machine."""
    command = f"scripts/{script}"
    if Path(sys.argv[0]).name == script:
        command = " ".join([command, *sys.argv[1:]])

    def git(*args) -> str:
        try:
            return subprocess.run(["git", "-C", str(CHECKOUT), *args],
                                  capture_output=True, text=True,
                                  timeout=30).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    if git("status", "--porcelain", "--", "quadbat_drake", "scripts"):
        commit += " with uncommitted changes"
    return f"Measured by `{command}` at commit {commit} on {machine()}."


def replace_docs_block(name: str, text: str, *, script: str,
                       page: Path = RESULTS) -> None:
    """Replaces the lines of block `name` in `page` (docs/results.md)
    with its provenance and `text`: the lines between `<!-- BEGIN name:
    written by scripts/SCRIPT -->` and `<!-- END name -->` (the
    evaluation scripts' --update-docs). A block is written by one
    script: ValueError when `page` has no such block, or the block is
    another script's."""
    begin, end = _markers(name, script)
    content = page.read_text() if page.exists() else ""
    if begin not in content or end not in content:
        owner = f"<!-- BEGIN {name}: written by "
        if owner in content:
            raise ValueError(f"{page}: block '{name}' is written by "
                             f"another script, not scripts/{script}")
        raise ValueError(f"{page}: no '{name}' block of scripts/{script}")
    head, rest = content.split(begin, 1)
    _, tail = rest.split(end, 1)
    write_atomically(page, f"{head}{begin}\n{provenance(script)}\n\n"
                           f"{text.strip()}\n{end}{tail}".encode())


def cpu_name() -> str:
    """The CPU model from /proc/cpuinfo, or what platform knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    """The CPU, its core count and the Python and drake versions."""
    return (f"{cpu_name()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, drake {version('drake')}")


def check_docs_blocks(parser, args, script: str, *blocks: str) -> None:
    """With --update-docs, parser.error before any run unless
    docs/results.md has each of `blocks` of `script` to write."""
    for block in blocks if args.update_docs else ():
        if not docs_has_block(block, script):
            parser.error(f"--update-docs: docs/results.md has no '{block}' "
                         f"block of scripts/{script} for this run")
