"""scripts/juggle.py as a subprocess: its outputs, their reproducibility,
its figures and 3D replay, and bad input (exit 2, one stderr line)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_user_error, run_script

from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH
from quadbat_drake.signals import Impact

CONFIG = DEFAULT_SCENARIO_PATH.with_name("juggling.yaml")
BATS = 2
SEED = 5
BAT_KEYS = {"time", "batting_point", "racket_offset", "apex", "apex_error",
            "landing_error"}
WALL_CLOCK = ("sim_wall_time", "real_time_factor", "planner_compute")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _juggle(*args, cwd):
    return run_script("juggle.py", *args, cwd=cwd)


def _without_wall_clock(path):
    metrics = json.loads(path.read_text())
    for key in WALL_CLOCK:
        del metrics[key]
    return metrics


@pytest.fixture(scope="module")
def explicit_run(tmp_path_factory):
    """BATS bats of juggling.yaml, --no-plots, into an explicit
    directory."""
    cwd = tmp_path_factory.mktemp("explicit")
    out = cwd / "out"
    proc = _juggle("--output-dir", str(out), "--seed", str(SEED),
                   "--bats", str(BATS), "--no-plots", cwd=cwd)
    return proc, out


@pytest.fixture(scope="module")
def default_dir_run(tmp_path_factory):
    """The same run again, with figures, into the default directory."""
    cwd = tmp_path_factory.mktemp("default_dir")
    proc = _juggle("--config", str(CONFIG), "--seed", str(SEED),
                   "--bats", str(BATS), cwd=cwd)
    return proc, cwd / "outputs" / "juggling"


def test_juggle_writes_metrics_and_log(explicit_run):
    """Exit 0; every requested bat made, each with its record; the flown
    scenario holds the seed, the bats and juggle()'s duration; the bats'
    times count from the release (ball.release_time; sim_time, and
    log.npz's times, from the start of the run, the hover included);
    log.npz covers the run; the summary on stdout."""
    proc, out = explicit_run
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["consecutive_bats"] == metrics["requested_bats"] == BATS
    assert metrics["failure"] is None
    assert len(metrics["bats"]) == BATS
    scenario = metrics["scenario"]
    juggling = scenario["juggling"]
    assert scenario["seed"] == SEED and juggling["bats"] == BATS
    assert scenario["duration"] == (BATS + 1) * juggling["max_bat_interval"]
    times = [bat["time"] for bat in metrics["bats"]]
    release = scenario["ball"]["release_time"]
    assert release > 0.0  # the default hover before the throw
    assert 0 < times[0] < times[1] <= metrics["sim_time"] - release
    for bat in metrics["bats"]:
        assert BAT_KEYS <= set(bat)
        # The ball's centre on the batting plane, within the racket.
        assert abs(bat["batting_point"][2] - scenario["batting"]["height"]) \
            < 0.05
        assert 0 <= bat["racket_offset"] < scenario["racket"]["radius"]
        assert bat["apex_error"] == pytest.approx(
            bat["apex"] - juggling["apex_height"])
        assert bat["landing_error"] == pytest.approx(np.linalg.norm(
            np.subtract(bat["landing_point"], juggling["batting_point"])))
    with np.load(out / "log.npz") as log:
        assert log["time"][-1] == pytest.approx(metrics["sim_time"])
        assert log["ball_state"].shape == (len(log["time"]), 6)
        impacts = Impact(log["impact"].T)
        bat_times = [float(impacts.time[np.argmax(impacts.count >= n)])
                     for n in range(1, BATS + 1)]
    assert times == pytest.approx([t - release for t in bat_times],
                                  abs=1e-12)
    assert f"consecutive bats {BATS} / {BATS}" in proc.stdout
    assert proc.stdout.rstrip().endswith(f"outputs in {out}/")
    assert not list(out.glob("*.png"))


def test_same_seed_same_metrics(explicit_run, default_dir_run):
    """Without --output-dir the outputs go to outputs/<config stem>/; the
    same seed gives the same metrics.json but for the wall-clock fields."""
    (proc_a, out_a), (proc_b, out_b) = explicit_run, default_dir_run
    assert proc_a.returncode == 0 and proc_b.returncode == 0, proc_b.stderr
    assert _without_wall_clock(out_a / "metrics.json") \
        == _without_wall_clock(out_b / "metrics.json")


def test_figures_and_replay(default_dir_run):
    """The juggling figures are PNG images; replay_3d.py turns the output
    directory into replay.html."""
    proc, out = default_dir_run
    assert proc.returncode == 0, proc.stderr
    for name in ("bat_errors.png", "paths_3d.png"):
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE, name
    replay = run_script("replay_3d.py", str(out), cwd=out)
    assert replay.returncode == 0, replay.stderr
    assert (out / "replay.html").stat().st_size > 100_000


@pytest.mark.parametrize("case", [
    "zero_bats", "non_integer_bats", "missing_file", "batting_scenario",
    "unwritable_output_dir"])
def test_bad_input_exits_2_with_one_line(tmp_path, case):
    """Each bad input exits 2 with one line on stderr naming the culprit,
    no traceback, and writes nothing."""
    out = tmp_path / "out"
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    args, expected = {
        "zero_bats": (["--bats", "0"],
                      ["juggling.bats: must be at least 1, got 0"]),
        "non_integer_bats": (["--bats", "abc"], ["--bats", "'abc'"]),
        "missing_file": (["--config", str(tmp_path / "nowhere.yaml")],
                         ["nowhere.yaml", "cannot read"]),
        "batting_scenario": (["--config", str(DEFAULT_SCENARIO_PATH)],
                             ["juggling.enabled"]),
        "unwritable_output_dir": (["--output-dir", str(blocker / "sub")],
                                  ["--output-dir", str(blocker / "sub")]),
    }[case]
    if "--output-dir" not in args:
        args = [*args, "--output-dir", str(out)]
    proc = _juggle(*args, "--no-plots", cwd=tmp_path)
    assert_user_error(proc, "juggle.py", expected, out, tmp_path)


# --- evaluate_juggling.py: juggling over seeds on the campaign machinery ---

def _evaluate(*args, cwd):
    """evaluate_juggling.py on the development seeds from 0."""
    return run_script("evaluate_juggling.py", "--bats", "1", "--workers",
                      "2", "--learning", "on", "--first-seed", "0", *args,
                      cwd=cwd)


def test_evaluation_streams_one_record_per_run_and_resumes(tmp_path):
    """Two seeds on one worker: runs.jsonl has a record per run with its
    seed, learning, bats and the world flown and the model believed, and
    the table is printed; --resume with a third seed runs only that one
    and keeps the first two records as they were; --resume with other
    --bats is refused naming the option (exit 2)."""
    out = tmp_path / "eval"
    proc = _evaluate("--seeds", "2", "--workers", "1", "--output-dir",
                     str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    first = (out / "runs.jsonl").read_text().splitlines()
    records = sorted(map(json.loads, first), key=lambda r: r["case"])
    assert [(r["case"], r["seed"], r["learning"]) for r in records] == [
        (0, 0, True), (1, 1, True)]
    for r in records:
        assert r["error"] is None and r["consecutive_bats"] == 1
        assert len(r["apex_error"]) == 1
        assert r["model"]["racket"]["restitution"] == 0.7  # juggling.yaml
        assert r["world"]["racket"]["restitution"] != 0.7  # drawn
    assert "| on | 2 of 2 |" in proc.stdout
    assert (out / "juggling_learning.png").read_bytes().startswith(
        PNG_SIGNATURE)

    proc = _evaluate("--seeds", "3", "--resume", "--workers", "1",
                     "--output-dir", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert lines[:2] == first and len(lines) == 3
    assert json.loads(lines[2])["seed"] == 2

    proc = run_script("evaluate_juggling.py", "--bats", "2", "--seeds", "3",
                      "--learning", "on", "--first-seed", "0", "--resume",
                      "--output-dir", str(out), cwd=tmp_path)
    assert proc.returncode == 2
    assert "--bats 2 differs" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_table_without_a_measured_bat_says_so():
    """Runs that made no bat (no apex or landing error measured) give a
    row with dashes for the errors, not an error."""
    spec = importlib.util.spec_from_file_location(
        "evaluate_juggling", SCRIPTS / "evaluate_juggling.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    runs = [dict(seed=seed, learning=True, consecutive_bats=0,
                 apex_error=[], landing_error=[None]) for seed in (0, 1)]
    assert module.table(runs, 5).splitlines()[-1] == (
        "| on | 0 of 2 | 0 | 0 | - / - | - / - |")
