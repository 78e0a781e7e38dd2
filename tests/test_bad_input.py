"""Bad input to scripts/simulate_batting.py, and atomic outputs.

tests/test_scripts.py already runs the script on an unknown key (top level
and nested), a missing file, invalid YAML, a negative and a non-integer
seed, an output directory under a file and an unknown option;
tests/test_scenario.py checks many messages of scenario_from_yaml itself
and that any float mass or radius is accepted or rejected by its sign.
Here: the remaining kinds of bad scenario files (wrong types, non-finite
numbers, non-positive quantities, restitution out of (0, 1], bad delays,
a negative or infinite uncertainty, a non-positive model mass, a model
COR out of (0, 1], text that is not UTF-8, unknown names for
quadrotor.mixer and controller.{lqr_model, feedforward, planner},
malformed batting.flight_time_range and planner.segment_two_range, a
controller.thrust_margin out of [0, 0.5), a key given twice, a juggling
scenario, a centre-of-mass offset or a disturbance force the rotors
cannot hover with) and arguments, each
given to the script's main() in-process (fast) and one of each kind also
run as a subprocess, checked for exit code 2, the exact one-line
message, no traceback and no output; that an unwritable output
directory fails before any simulation; and that an interrupted write
leaves neither the file nor its temporary. Properties of scenario
loading over generated values are tests/test_scenario_properties.py's;
runs that go wrong are tests/test_faults.py's; a corpus of bad input to
every script is tests/test_input_corpus.py's."""

import errno
import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import HUGE
from quadbat_drake import outputs
from quadbat_drake.outputs import write_log, write_metrics
from quadbat_drake.scenario import MAX_DURATION, MAX_MOCAP_RATE, MAX_RATE
from quadbat_drake.scenario.loading import (
    MAX_SCENARIO_BYTES,
    MAX_YAML_VALUES,
)


SCRIPT = (Path(__file__).resolve().parents[1] / "scripts"
          / "simulate_batting.py")
PREFIX = "simulate_batting.py: "


def _simulate(*args, cwd):
    return subprocess.run([sys.executable, str(SCRIPT), *args], check=False,
                          cwd=cwd, capture_output=True, text=True,
                          timeout=120)


def _assert_rejected(proc, message):
    """Exit 2, nothing on stdout, and exactly `message` on one stderr line
    (no traceback)."""
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == [PREFIX + message], proc.stderr


# id -> (file content, the exact message after "simulate_batting.py: ";
# "{path}" is the config file's path).
BAD_FILES = {
    "string_for_number": ("quadrotor:\n  mass: heavy\n",
                          "quadrotor.mass: expected a number, got 'heavy'"),
    "number_for_list": ("batting:\n  target: 0.6\n",
                        "batting.target: expected a list, got 0.6"),
    "bool_for_integer": ("seed: true\n",
                         "seed: expected an integer, got True"),
    "nan": ("ball:\n  radius: .nan\n", "ball.radius: must be finite, got nan"),
    "inf_in_list": ("ball:\n  initial_velocity: [1.5, .inf, 5.5]\n",
                    "ball.initial_velocity[1]: must be finite, got inf"),
    "integer_beyond_float_range": (
        f"duration: {HUGE}\n",
        f"duration: must be finite, got {str(HUGE)[:77]}... (401 characters)"),
    "zero_mass": ("quadrotor:\n  mass: 0\n",
                  "quadrotor.mass: must be positive, got 0.0"),
    "negative_ball_mass": ("ball:\n  mass: -0.0046\n",
                           "ball.mass: must be positive, got -0.0046"),
    "zero_radius": ("racket:\n  radius: 0.0\n",
                    "racket.radius: must be positive, got 0.0"),
    "negative_rate": (
        "link:\n  rate: -50.0\n",
        f"link.rate: must be in [1, {MAX_RATE:g}] Hz, got -50.0"),
    "zero_mocap_rate": (
        "mocap:\n  rate: 0\n",
        f"mocap.rate: must be in [1, {MAX_MOCAP_RATE:g}] Hz, got 0.0"),
    "zero_duration": (
        "duration: 0\n",
        f"duration: must be in (0, {MAX_DURATION:g}] s, got 0.0"),
    "duration_of_days": (
        "duration: 1.0e6\n",
        f"duration: must be in (0, {MAX_DURATION:g}] s, got 1000000.0"),
    "zero_restitution": ("racket:\n  restitution: 0.0\n",
                         "racket.restitution: must be in (0, 1], got 0.0"),
    "restitution_above_1": (
        "racket:\n  restitution: 1.01\n",
        "racket.restitution: must be in (0, 1], got 1.01"),
    "negative_delay": ("link:\n  delay: -0.002\n",
                       "link.delay: must be non-negative, got -0.002"),
    "delay_beyond_duration": (
        "duration: 1.0\nlink:\n  delay: 1.5\n",
        "link.delay: must be shorter than duration (1.0 s), got 1.5"),
    "latency_equal_to_duration": (
        "duration: 1.0\nmocap:\n  latency: 1.0\n",
        "mocap.latency: must be shorter than duration (1.0 s), got 1.0"),
    "delay_not_whole_samples": (
        "link:\n  delay: 0.031\n",
        ("link.delay: must be a whole number of 1/controller.stabilizer_rate"
         " = 0.002 s samples, got 0.031")),
    "latency_not_whole_frames": (
        "mocap:\n  latency: 0.0075\n",
        ("mocap.latency: must be a whole number of 1/mocap.rate = 0.005 s "
         "samples, got 0.0075")),
    "not_utf8": (b"\xff\xfeseed: 1\n",
                 "{path}: invalid YAML (not UTF-8 text at byte 0)"),
    # What PyYAML refuses keeps its reason and line.
    "yaml_tag": ("seed: !seed 1\n", "{path}: invalid YAML at line 1: could "
                 "not determine a constructor for the tag '!seed'"),
    "python_tag": ("seed: !!python/object:os.system x\n",
                   "{path}: invalid YAML at line 1: could not determine a "
                   "constructor for the tag "
                   "'tag:yaml.org,2002:python/object:os.system'"),
    "two_documents": ("seed: 1\n---\nseed: 2\n",
                      "{path}: invalid YAML at line 2: expected a single "
                      "document in the stream, but found another document"),
    "control_character": ("seed: \"\x07\"\n", "{path}: invalid YAML at "
                          "byte 7: character #x0007 is not allowed"),
    # 400 bytes of nested aliases standing for 9^9 values: refused from
    # its node graph, before anything walks the values.
    "alias_bomb": (
        "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
            f"{b}: &{b} [{', '.join(['*' + a] * 9)}]\n"
            for a, b in zip("abcdefgh", "bcdefghi"))
        + "batting: {target: *i}\n",
        f"{{path}}: invalid YAML: its aliases expand it to more than "
        f"{MAX_YAML_VALUES} values"),
    # What would run for hours: a step of the integrator or of a
    # planner search too fine.
    "integrator_step_too_fine": (
        "simulation:\n  simulator: {max_step_size: 1.0e-7}\n",
        "simulation.simulator.max_step_size: must be at least 1e-05 s, got "
        "1e-07"),
    "search_step_too_fine": (
        "planner:\n  flight_time_step: 1.0e-4\n",
        "planner.flight_time_step: must be at least 0.01 s, got 0.0001"),
    # A value of kilobytes is echoed cut short.
    "long_value": ('ball: {drag_law: "' + "x" * 5000 + '"}\n',
                   "ball.drag_law: must be 'norm' or 'elementwise', got '"
                   + "x" * 76 + "... (5002 characters)"),
    "too_large": ("#" * MAX_SCENARIO_BYTES + "\n",
                  f"{{path}}: {MAX_SCENARIO_BYTES + 1} bytes, more than a "
                  f"scenario file may have ({MAX_SCENARIO_BYTES})"),
    # The keys of the mixer, the LQR's model, the feed-forward and the
    # planner: a choice among names, two ranges and the thrust margin.
    "unknown_mixer": (
        "quadrotor:\n  mixer: priority\n",
        "quadrotor.mixer: must be 'torque_priority' or 'clip', got "
        "'priority'"),
    "number_for_mixer": ("quadrotor:\n  mixer: 3\n",
                         "quadrotor.mixer: expected a string, got 3"),
    "unknown_lqr_model": (
        "controller:\n  lqr_model: linear\n",
        "controller.lqr_model: must be 'hover' or 'reference', got "
        "'linear'"),
    "unknown_feedforward": (
        "controller:\n  feedforward: none\n",
        "controller.feedforward: must be 'flatness' or 'lead', got 'none'"),
    "moved_key": (
        "controller:\n  planner: fixed\n",
        "controller.planner: is now planner.kind"),
    "unknown_planner": (
        "planner:\n  kind: greedy\n",
        "planner.kind: must be 'optimal' or 'fixed', got 'greedy'"),
    "segment_two_range_reversed": (
        "planner:\n  segment_two_range: [0.5, 0.1]\n",
        "planner.segment_two_range: must be [shortest, longest] with "
        "0 < shortest <= longest <= 5 s, got [0.5, 0.1]"),
    "segment_two_range_of_one": (
        "planner:\n  segment_two_range: [0.1]\n",
        "planner.segment_two_range: must be [shortest, longest] with "
        "0 < shortest <= longest <= 5 s, got [0.1]"),
    "segment_two_range_from_zero": (
        "planner:\n  segment_two_range: [0.0, 0.3]\n",
        "planner.segment_two_range: must be [shortest, longest] with "
        "0 < shortest <= longest <= 5 s, got [0.0, 0.3]"),
    "flight_time_range_too_long": (
        "batting:\n  flight_time_range: [0.5, 11]\n",
        "batting.flight_time_range: must be [shortest, longest] with "
        "0 < shortest <= longest <= 10 s, got [0.5, 11.0]"),
    "negative_flight_time_range": (
        "batting:\n  flight_time_range: [-0.5, 1.0]\n",
        "batting.flight_time_range: must be [shortest, longest] with "
        "0 < shortest <= longest <= 10 s, got [-0.5, 1.0]"),
    "number_for_flight_time_range": (
        "batting:\n  flight_time_range: 0.8\n",
        "batting.flight_time_range: expected a list, got 0.8"),
    "thrust_margin_of_half": (
        "controller:\n  thrust_margin: 0.5\n",
        "controller.thrust_margin: must be in [0, 0.5), got 0.5"),
    "negative_thrust_margin": (
        "controller:\n  thrust_margin: -0.01\n",
        "controller.thrust_margin: must be in [0, 0.5), got -0.01"),
    # The uncertainty: and model: sections (the world drawn, the values
    # the controller believes).
    "negative_uncertainty": (
        "uncertainty:\n  quadrotor_mass: -0.1\n",
        "uncertainty.quadrotor_mass: must be non-negative, got -0.1"),
    "infinite_uncertainty_scale": (
        "uncertainty:\n  scale: .inf\n",
        "uncertainty.scale: must be finite, got inf"),
    "zero_model_mass": (
        "model:\n  quadrotor:\n    mass: 0\n",
        "model.quadrotor.mass: must be positive, got 0.0"),
    "negative_model_mass": (
        "model:\n  quadrotor:\n    mass: -0.68\n",
        "model.quadrotor.mass: must be positive, got -0.68"),
    "zero_model_restitution": (
        "model:\n  racket:\n    restitution: 0\n",
        "model.racket.restitution: must be in (0, 1], got 0.0"),
    "model_restitution_above_1": (
        "model:\n  racket:\n    restitution: 1.5\n",
        "model.racket.restitution: must be in (0, 1], got 1.5"),
    "model_rim_above_its_centre": (
        "model:\n  racket:\n    restitution: 0.6\n    rim_restitution: "
        "0.65\n",
        "model.racket.rim_restitution: must not exceed the model's COR at "
        "the centre (0.6), got 0.65"),
    # A key given twice, at the top and further down.
    "duplicate_section": ("ball:\n  radius: 0.01\nseed: 1\nball:\n"
                          "  mass: 0.004\n",
                          "ball: duplicate key (lines 1 and 4)"),
    "duplicate_key": ("seed: 0\nball:\n  radius: 0.01\n  mass: 0.004\n"
                      "  radius: 0.02\n",
                      "ball.radius: duplicate key (lines 3 and 5)"),
    # A juggling scenario is juggle.py's.
    "juggling_scenario": (
        "juggling:\n  enabled: true\n",
        "{path}: juggling.enabled is true (a juggling scenario: fly it "
        "with juggle.py)"),
    # Loads the rotors cannot hover against, and absurd draws.
    "center_of_mass_beyond_half_an_arm": (
        "quadrotor:\n  center_of_mass_offset: [0.06, 0.0, -0.07]\n",
        "quadrotor.center_of_mass_offset: its norm must be at most "
        "quadrotor.arm_length / 2 = 0.085 m (the far rotor idles there in "
        "hover), got [0.06, 0.0, -0.07]"),
    "disturbance_beyond_the_rotors": (
        "quadrotor:\n  disturbance_force: [5.0, 0.0, 5.0]\n",
        "quadrotor.disturbance_force: its magnitude must be at most "
        "min(m g, 4 quadrotor.max_rotor_thrust - m g) = 6.67 N (what the "
        "rotors can hover against in any direction), got [5.0, 0.0, 5.0]"),
}


@pytest.fixture(scope="module")
def script():
    """scripts/simulate_batting.py as a module, to call main() in-process
    (the same code path as a run, without the interpreter start-up)."""
    spec = importlib.util.spec_from_file_location("simulate_batting", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _main(script, argv):
    """main()'s exit code: its return value, or argparse's SystemExit."""
    try:
        return script.main(argv)
    except SystemExit as e:
        return e.code


def _write_config(directory, content):
    config = directory / "bad.yaml"
    if isinstance(content, bytes):
        config.write_bytes(content)
    else:
        config.write_text(content)
    return config


# Every case runs in-process (test_bad_scenario_file_is_rejected); these
# also run as a subprocess (each costs the ~2 s of starting Python and
# importing Drake), one per layer that refuses: the file's bytes and YAML,
# a type, a range rule, a check across fields, the model's section, the task.
SUBPROCESS_FILES = ["not_utf8", "duplicate_key", "alias_bomb",
                    "string_for_number", "zero_mass",
                    "delay_not_whole_samples", "negative_model_mass",
                    "juggling_scenario"]


@pytest.mark.parametrize("case", BAD_FILES)
def test_bad_scenario_file_is_rejected(script, tmp_path, monkeypatch,
                                       capsys, case):
    """Each bad file makes main() return 2 with one stderr line naming the
    key path and the value, before writing anything: no output directory,
    no default outputs/ directory."""
    monkeypatch.chdir(tmp_path)
    content, message = BAD_FILES[case]
    config = _write_config(tmp_path, content)
    code = _main(script, ["--config", str(config), "--output-dir",
                          str(tmp_path / "out"), "--no-plots"])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    assert captured.err.splitlines() == [
        PREFIX + message.format(path=config)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


@pytest.mark.parametrize("case", SUBPROCESS_FILES)
def test_bad_scenario_file_exits_2_with_one_line(tmp_path, case):
    """As a real run: exit code 2, the one line, no traceback, nothing
    written."""
    content, message = BAD_FILES[case]
    config = _write_config(tmp_path, content)
    proc = _simulate("--config", str(config), "--output-dir",
                     str(tmp_path / "out"), "--no-plots", cwd=tmp_path)
    _assert_rejected(proc, message.format(path=config))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


def _bad_arguments(tmp_path):
    """id -> (arguments, exact message); tmp_path/a_file exists."""
    blocker = tmp_path / "a_file"
    return {
        "seed_too_large": (["--seed", str(2**32)],
                           f"seed: must be in [0, 2^32), got {2**32}"),
        "seed_without_value": (["--seed"],
                               "argument --seed: expected one argument"),
        "float_seed": (["--seed", "1.5"],
                       "argument --seed: invalid int value: '1.5'"),
        "config_is_a_device": (
            ["--config", "/dev/zero"], "/dev/zero: not a regular file"),
        "config_is_a_directory": (
            ["--config", str(tmp_path)],
            f"{tmp_path}: not a regular file"),
        "output_dir_is_a_file": (
            ["--output-dir", str(blocker)],
            f"--output-dir {blocker}: cannot write there (File exists)"),
        # '' would be the current directory
        "output_dir_empty": (["--output-dir", ""],
                             "argument --output-dir: must not be empty"),
    }


BAD_ARGUMENTS = list(_bad_arguments(Path("/")))


def _argv(args, tmp_path):
    if "--output-dir" not in args:
        args = [*args, "--output-dir", str(tmp_path / "out")]
    return [*args, "--no-plots"]


@pytest.mark.parametrize("case", BAD_ARGUMENTS)
def test_bad_argument_is_rejected(script, tmp_path, monkeypatch, capsys,
                                  case):
    """Arguments tests/test_scripts.py does not try: exit code 2, the exact
    one-line message, and nothing written."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("")
    args, message = _bad_arguments(tmp_path)[case]
    code = _main(script, _argv(args, tmp_path))
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    assert captured.err.splitlines() == [PREFIX + message]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
    assert (tmp_path / "a_file").read_text() == ""


@pytest.mark.parametrize("name", ["metrics.json", "speed_attitude.png"])
def test_an_output_that_is_a_directory_is_refused_before_the_flight(
        script, tmp_path, capsys, name):
    """A directory where the run would write one of its outputs (a
    figure too, with --no-plots): exit code 2 and one line before the
    flight; the directory is left as it was."""
    (tmp_path / "out" / name).mkdir(parents=True)
    code = _main(script, ["--output-dir", str(tmp_path / "out"),
                          "--no-plots"])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    assert captured.err.splitlines() == [
        f"{PREFIX}--output-dir {tmp_path / 'out'}: {name} is there and is "
        "not a regular file (this run writes it)"]
    assert [p.name for p in (tmp_path / "out").iterdir()] == [name]


def test_a_run_removes_an_earlier_runs_outputs_and_says_so(script, tmp_path,
                                                          capsys):
    """A run into the directory of an earlier one removes that run's
    outputs first, figures included when it draws none, and says so in
    one line: only its own outputs are left there, and any other file is
    kept."""
    out = tmp_path / "out"
    out.mkdir()
    for name in ("metrics.json", "paths_3d.png", "notes.txt"):
        (out / name).write_text("an earlier run's")
    argv = ["--output-dir", str(out), "--no-plots", "--set", "duration=0.3"]
    assert _main(script, argv) == 0
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [
        f"notice: removed an earlier run's metrics.json, paths_3d.png from "
        f"{out}/"]
    assert sorted(p.name for p in out.iterdir()) == [
        "log.npz", "metrics.json", "notes.txt"]
    assert (out / "notes.txt").read_text() == "an earlier run's"
    assert json.loads((out / "metrics.json").read_text())["sim_time"] > 0
    assert _main(script, argv) == 0
    assert capsys.readouterr().err.splitlines() == [
        f"notice: removed an earlier run's metrics.json, log.npz from {out}/"]


def test_seed_too_large_exits_2_with_one_line(tmp_path):
    """The --seed override is validated like the file's seed, in a real
    run too."""
    args, message = _bad_arguments(tmp_path)["seed_too_large"]
    proc = _simulate(*_argv(args, tmp_path), cwd=tmp_path)
    _assert_rejected(proc, message)
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output_dir_fails_before_the_simulation(tmp_path):
    """A valid scenario of 120 s of flight (minutes of computing) with an
    output directory that cannot be created exits 2 within seconds: the
    directory is checked before the diagram is even built."""
    config = tmp_path / "long.yaml"
    config.write_text("duration: 120.0\n")
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    out = blocker / "out"
    start = time.perf_counter()
    proc = _simulate("--config", str(config), "--output-dir", str(out),
                     "--no-plots", cwd=tmp_path)
    elapsed = time.perf_counter() - start
    _assert_rejected(
        proc, f"--output-dir {out}: cannot write there (Not a directory)")
    assert elapsed < 15.0  # measured: about 1 s, the imports
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file",
                                                          "long.yaml"]




def _fail_replace(error):
    def replace(src, dst):
        raise error
    return replace


class _FailingFile:
    """Wraps a binary file; its write raises `error` after writing half
    the data (a write cut short)."""

    def __init__(self, f, error):
        self._f, self._error = f, error

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()
        return False

    def fileno(self):
        return self._f.fileno()

    def write(self, data):
        self._f.write(data[:len(data) // 2])
        self._f.flush()
        raise self._error


@pytest.mark.parametrize("error", [OSError(errno.ENOSPC, "No space left"),
                                   KeyboardInterrupt()],
                         ids=["ENOSPC", "KeyboardInterrupt"])
def test_failed_rename_leaves_no_file(tmp_path, monkeypatch, error):
    """os.replace failing (a full disk, or Ctrl-C at that moment): the
    error reaches the caller, and neither metrics.json nor its temporary
    file is left."""
    monkeypatch.setattr(outputs.os, "replace", _fail_replace(error))
    with pytest.raises(type(error)):
        write_metrics({"hit": False}, tmp_path / "metrics.json")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("error", [OSError(errno.EIO, "I/O error"),
                                   KeyboardInterrupt()],
                         ids=["EIO", "KeyboardInterrupt"])
def test_interrupted_write_keeps_the_old_file(tmp_path, monkeypatch, error):
    """The write itself cut short after half the bytes: the previous
    metrics.json is untouched and no temporary file is left. Likewise for
    log.npz, which did not exist before: it still does not."""
    real_fdopen = os.fdopen
    monkeypatch.setattr(outputs.os, "fdopen",
                        lambda fd, mode: _FailingFile(real_fdopen(fd, mode),
                                                      error))
    old = tmp_path / "metrics.json"
    old.write_text('{"hit": true}\n')
    with pytest.raises(type(error)):
        write_metrics({"hit": False, "failure": "x"}, old)
    with pytest.raises(type(error)):
        write_log({"time": [0.0, 1.0]}, tmp_path / "log.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
    assert old.read_text() == '{"hit": true}\n'


def test_interrupted_run_leaves_no_outputs(script, tmp_path, monkeypatch):
    """The script's main() flies a short run, and the rename of
    metrics.json fails: the error propagates (exit 1 as a script) and the
    output directory holds nothing, neither metrics.json, nor log.npz
    (never reached), nor a temporary file."""
    config = tmp_path / "short.yaml"
    config.write_text("duration: 0.2\n")
    out = tmp_path / "out"
    monkeypatch.setattr(outputs.os, "replace", _fail_replace(
        OSError(errno.ENOSPC, "No space left on device")))
    with pytest.raises(OSError, match="No space left"):
        script.main(["--config", str(config), "--output-dir", str(out),
                     "--no-plots"])
    assert out.is_dir()
    assert list(out.iterdir()) == []
