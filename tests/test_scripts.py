"""Tests of the command-line entry points, run as subprocesses."""

import json
import os
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
from docs_blocks import DIAGRAMS
from helpers import assert_user_error, run_script

from quadbat_drake.diagram import LOGGED, log_rate
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    load_scenario,
    variants,
)
from quadbat_drake.seeds import (
    EVALUATION_CAMPAIGN,
    EVALUATION_FIRST_SEED,
    development_seeds,
    is_development_campaign,
)

SCENARIOS = DEFAULT_SCENARIO_PATH.parent

METRICS_KEYS = {"success", "hit", "aiming_error", "final_state_error",
                "batting_time", "planning_latency", "return_start_latency",
                "return_time", "racket_offset", "sim_time", "sim_wall_time",
                "scenario", "max_tilt", "home_error", "release_time",
                "planner_compute"}
FINAL_KEYS = {"x", "y", "z", "vx", "vy", "vz", "theta", "phi"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SEED = 3


def _simulate(*args, cwd):
    return run_script("simulate_batting.py", *args, cwd=cwd)


def _without_wall_time(path):
    metrics = json.loads(path.read_text())
    del metrics["sim_wall_time"], metrics["planner_compute"]
    return metrics


@pytest.fixture(scope="module")
def explicit_run(tmp_path_factory):
    """The paper's experiment, --no-plots, into an explicit directory."""
    cwd = tmp_path_factory.mktemp("explicit")
    out = cwd / "out"
    proc = _simulate("--config", str(DEFAULT_SCENARIO_PATH), "--output-dir",
                     str(out), "--seed", str(SEED), "--no-plots", cwd=cwd)
    return proc, out


@pytest.fixture(scope="module")
def default_dir_run(tmp_path_factory):
    """The same run again, into the default output directory."""
    cwd = tmp_path_factory.mktemp("default_dir")
    proc = _simulate("--config", str(DEFAULT_SCENARIO_PATH), "--seed",
                     str(SEED), "--no-plots", cwd=cwd)
    return proc, cwd


# --- simulate_batting.py ----------------------------------------------------

def test_simulate_writes_metrics_and_log(explicit_run):
    """Exit 0; metrics.json has the documented keys, log.npz the logged
    signals with their shapes over the whole run (the hover before the
    release, ball.release_time, then `duration`: sim_time); no figures
    with --no-plots."""
    proc, out = explicit_run
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert METRICS_KEYS <= set(metrics)
    assert set(metrics["final_state_error"]) == FINAL_KEYS
    assert set(metrics["aiming_error"]) == {"x", "y", "z", "norm"}
    assert metrics["hit"] is True
    assert metrics["scenario"]["seed"] == SEED

    scenario = metrics["scenario"]
    release = scenario["ball"]["release_time"]
    assert metrics["release_time"] == release > 0.0  # the default hover
    run = release + scenario["duration"]  # s of simulated time
    assert metrics["sim_time"] == pytest.approx(run, abs=1e-9)
    assert 0.0 < metrics["batting_time"] < scenario["duration"]
    n = round(run * scenario["simulation"]["log_rate"]) + 1
    with np.load(out / "log.npz") as log:
        assert log["time"].shape == (n,)
        assert log["quadrotor_state"].shape == (n, 12)
        assert log["ball_state"].shape == (n, 6)
        assert log["reference"].shape == (n, 8)
        held = log["time"] < release  # the ball at rest until the throw
        assert held.sum() == round(release * scenario["simulation"]
                                   ["log_rate"])
        np.testing.assert_array_equal(
            log["ball_state"][held, :3],
            np.tile(scenario["ball"]["initial_position"], (held.sum(), 1)))
        np.testing.assert_array_equal(log["ball_state"][held, 3:], 0.0)
        # The default scenario is in real conditions: every LOGGED signal
        # but the juggling learner's is there, those with their own rate
        # with their own times.
        own = {name for name, (_, _, rate) in LOGGED.items() if rate}
        assert set(log.files) == ({"time", *LOGGED} - {"aim"}
                                  | {f"{name}_time" for name in own})
        loaded = load_scenario(DEFAULT_SCENARIO_PATH)
        for name in LOGGED.keys() - {"aim"}:
            rows = round(run * log_rate(name, loaded)) + 1
            assert log[name].shape[0] == rows, name
        assert log["estimated_state"].shape == (n, 12)
    assert not list(out.glob("*.png"))


def test_simulate_prints_the_summary_table(explicit_run):
    """stdout is the table against the paper, with the measured values of
    metrics.json, and where the outputs went."""
    proc, out = explicit_run
    metrics = json.loads((out / "metrics.json").read_text())
    lines = proc.stdout.splitlines()
    assert lines[0].split() == ["quantity", "measured", "paper"]
    final_z = abs(metrics["final_state_error"]["z"])
    assert [line.split()[2:] for line in lines
            if line.startswith("final z ")] == [[f"{final_z:.3f}", "0.120"]]
    assert lines[-1] == f"outputs in {out}/"
    assert proc.stderr == ""


def test_output_files_are_not_private(explicit_run):
    """metrics.json and log.npz get the usual umask mode, not mkstemp's
    0600."""
    _, out = explicit_run
    umask = os.umask(0)
    os.umask(umask)
    for name in ("metrics.json", "log.npz"):
        assert (out / name).stat().st_mode & 0o777 == 0o666 & ~umask, name
    assert not list(out.glob(".*")), "a temporary file was left behind"


def test_default_output_directory_and_reproducibility(explicit_run,
                                                      default_dir_run):
    """Without --output-dir the outputs go to outputs/<config stem>/ under
    the cwd; the same scenario and seed give the same log.npz bytes and
    the same metrics apart from the wall time."""
    proc, cwd = default_dir_run
    assert proc.returncode == 0, proc.stderr
    out = cwd / "outputs" / DEFAULT_SCENARIO_PATH.stem
    relative = out.relative_to(cwd)
    assert proc.stdout.splitlines()[-1] == f"outputs in {relative}/"
    _, first = explicit_run
    assert (out / "log.npz").read_bytes() == (first / "log.npz").read_bytes()
    assert (_without_wall_time(out / "metrics.json")
            == _without_wall_time(first / "metrics.json"))


def test_simulate_with_plots(tmp_path):
    """Without --no-plots the three figures are written as real PNGs."""
    proc = _simulate("--output-dir", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for name in ("paths_3d.png", "position_history.png",
                 "speed_attitude.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE), name
        assert len(data) > 20_000, name
        # IHDR: width and height of the 120 dpi figures.
        width = int.from_bytes(data[16:20], "big")
        height = int.from_bytes(data[20:24], "big")
        assert width >= 600 and height >= 600, name


def _write(path, text):
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("case", [
    "unknown_key", "unknown_nested_key", "missing_file", "invalid_yaml",
    "negative_seed", "non_integer_seed", "unwritable_output_dir",
    "unknown_option"])
def test_bad_input_exits_2_with_one_line(tmp_path, case):
    """Each bad input exits 2 with one line on stderr naming the culprit,
    no traceback, and writes nothing."""
    out = tmp_path / "out"
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    args, expected = {
        "unknown_key": (
            ["--config", _write(tmp_path / "unknown.yaml",
                                "seed: 1\nbogus: 2\n")],
            ["bogus", "unknown key"]),
        "unknown_nested_key": (
            ["--config", _write(tmp_path / "nested.yaml",
                                "controller:\n  kp_typo: 3\n")],
            ["controller.kp_typo", "unknown key"]),
        "missing_file": (
            ["--config", str(tmp_path / "nowhere.yaml")],
            ["nowhere.yaml", "cannot read"]),
        "invalid_yaml": (
            ["--config", _write(tmp_path / "invalid.yaml", "seed: [1\n")],
            ["invalid.yaml", "invalid YAML at line 2"]),
        "negative_seed": (["--seed", "-1"], ["seed", "-1"]),
        "non_integer_seed": (["--seed", "abc"], ["--seed", "'abc'"]),
        "unwritable_output_dir": (
            ["--output-dir", str(blocker / "sub")],
            ["--output-dir", str(blocker / "sub")]),
        "unknown_option": (["--frobnicate"], ["--frobnicate"]),
    }[case]
    if "--output-dir" not in args:
        args = [*args, "--output-dir", str(out)]
    proc = _simulate(*args, "--no-plots", cwd=tmp_path)
    assert_user_error(proc, "simulate_batting.py", expected, out, tmp_path)


# --- render_diagram.py and benchmark.py -------------------------------------

def test_a_script_refuses_an_unknown_option_in_one_line(tmp_path):
    """As a process: exit code 2, one stderr line naming the script, no
    traceback (every script's unknown option is a case of the input
    corpus, run in-process)."""
    proc = run_script("simulate_batting.py", "--no-such-option",
                      cwd=tmp_path)
    assert_user_error(proc, "simulate_batting.py", ["--no-such-option"],
                      tmp_path / "outputs", tmp_path)


def test_render_diagram(tmp_path):
    """Writes the Graphviz source of the batting diagram and an SVG of
    it; the source is the one committed in diagrams/."""
    proc = run_script("render_diagram.py", "--output-dir", str(tmp_path / "d"),
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    dot = (tmp_path / "d" / "batting_diagram.dot").read_text()
    assert dot == (DIAGRAMS / "batting_diagram.dot").read_text()
    assert dot.lstrip().startswith("digraph")
    assert "name=batting" in dot
    svg_path = tmp_path / "d" / "batting_diagram.svg"
    svg = svg_path.read_text()
    assert svg.startswith("<?xml")
    root = ElementTree.parse(svg_path).getroot()
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    for name in ("quadrotor", "ball", "stabilizer", "lqr", "planner",
                 "quadrotor_state_logger", "mocap", "estimator",
                 "ball_tracker", "smith_predictor", "radio_link"):
        assert f"name={name}" in dot, name
        assert name in svg, name


def test_benchmark_rejects_zero_runs(tmp_path):
    """--runs 0 is a usage error (exit 2), before any simulation."""
    proc = run_script("benchmark.py", "--runs", "0", cwd=tmp_path)
    assert proc.returncode == 2
    assert "--runs" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_speed_floor_times_its_three_diagrams(tmp_path):
    """speed_floor.py prints the machine and a real-time factor for each
    of its diagrams, Drake's alone first; --runs 0 is a usage error."""
    proc = run_script("speed_floor.py", "--runs", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("machine: ")
    assert [line.split(":")[0] for line in lines[1:]] == [
        "Drake", "+ Python events", "+ Python on the integrator's path"]
    assert all("faster than real time" in line for line in lines[1:])
    proc = run_script("speed_floor.py", "--runs", "0", cwd=tmp_path)
    assert proc.returncode == 2
    assert "--runs" in proc.stderr and "Traceback" not in proc.stderr


def test_cascade_analysis_tabulates_each_preset(tmp_path):
    """cascade_analysis.py prints a row per preset with the spectral
    radius of each axis, as control/cascade_analysis.py computes it: the
    paper's horizontal loops unstable, the default's stable."""
    proc = run_script("cascade_analysis.py", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = {line.split("|")[1].strip(): line.split("|")[2:-1]
            for line in proc.stdout.splitlines()[2:]}
    assert set(rows) == {"paper", "default"}
    assert rows["paper"][0].strip() == "1.045 (unstable)"
    assert all("unstable" not in cell for cell in rows["default"])
    proc = run_script("cascade_analysis.py", "--set", "link.rate=0",
                      cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr == ("cascade_analysis.py: link.rate: must be in "
                           "[1, 10000] Hz, got 0.0\n")


def test_evaluation_seeds_are_not_development_seeds():
    """The defaults the scripts publish from are evaluation seeds, and
    every shipped scenario file's own seed is a development seed."""
    assert not is_development_campaign(EVALUATION_CAMPAIGN)
    assert development_seeds(EVALUATION_FIRST_SEED, 100) == []
    for path in sorted(SCENARIOS.glob("*.yaml")):
        for name in variants(path) or [None]:
            seed = load_scenario(path, variant=name).seed
            assert development_seeds(seed, 1) == [seed], path.name
