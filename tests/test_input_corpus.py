"""Every case of tests/input_corpus.py, a malformed input to one of the
scripts, given to the script's main() in-process: exit code 2, one stderr
line "<script>: ..." naming the offending option, field or value, nothing
on stdout, and nothing written or removed. A case that is not refused
within DEADLINE s fails (it would have started a run)."""

import contextlib
import functools
import importlib.util
import signal
from pathlib import Path

import pytest
from helpers import SCRIPT_NAMES, SCRIPTS
from input_corpus import corpus

CASES = corpus()
DEADLINE = 30  # s; a refusal takes milliseconds


@functools.cache
def _script(name: str):
    """scripts/`name` as a module (its main() callable in-process)."""
    spec = importlib.util.spec_from_file_location(
        f"script_{Path(name).stem}", SCRIPTS / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@contextlib.contextmanager
def _deadline(seconds: float):
    """TimeoutError in the main thread after `seconds`."""
    def expire(signum, frame):
        raise TimeoutError(f"not refused within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _exit_code(main, argv) -> int:
    """main(argv)'s exit code: its return value, or its SystemExit's."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


def _tree(directory: Path) -> dict:
    """Every path under `directory` and, for a file, its bytes."""
    return {str(p): p.read_bytes() if p.is_file() else None
            for p in sorted(directory.rglob("*"))}


def _write(directory: Path, files: dict) -> None:
    for name, content in files.items():
        path = directory / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def test_the_corpus_covers_every_script():
    """At least 150 cases, and a case for each script."""
    assert len(CASES) >= 150
    assert {case[0] for case in CASES.values()} == set(SCRIPT_NAMES)


@pytest.mark.parametrize("case", CASES)
def test_a_malformed_input_is_refused_in_one_line(case, tmp_path,
                                                   monkeypatch, capsys):
    script, args, files, fragment = CASES[case]
    main = _script(script).main
    monkeypatch.chdir(tmp_path)
    inputs = tmp_path / "in"
    inputs.mkdir()
    _write(inputs, files)
    before = _tree(tmp_path)
    argv = [a.replace("{in}", str(inputs)) for a in args]
    with _deadline(DEADLINE):
        code = _exit_code(main, argv)
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert (code, captured.out) == (2, ""), captured
    assert len(lines) == 1 and lines[0].startswith(f"{script}: "), lines
    assert fragment in lines[0]
    assert _tree(tmp_path) == before
