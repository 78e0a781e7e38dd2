"""Monte Carlo campaigns on Dask (quadbat_drake/studies/campaign.py and
scripts/monte_carlo.py): the same per-case records on one worker as on
two, --resume, failed cases (raised or worker died), bad input, and the
summary's statistics. The campaigns fly 2 s scenarios (the ball is batted
within them), thrown at the start of the run (ball.release_time 0: the
hover before the throw is the same in every case, and tests of the
records need not pay for it), on a shared two-worker LocalCluster, or as
a subprocess."""

import importlib.util
import functools
import http.server
import json
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from quadbat_drake.aim_budget import GROUPS
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    Scenario,
    load_scenario,
)
from quadbat_drake.studies import campaign, runner
from quadbat_drake.studies.campaign import (
    case_scenario,
    fly_case,
    run_campaign,
    summarise,
)
from quadbat_drake.studies.runner import CampaignError, open_client, read_records

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "monte_carlo.py"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JUGGLING_CONFIG = DEFAULT_SCENARIO_PATH.with_name("juggling.yaml")
Z95 = 1.959963984540054  # the normal distribution's 97.5 % quantile
TOLERANCE = Scenario().batting.aim_tolerance  # m


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    """The paper's conditions, 2 s of flight from a throw at t = 0."""
    path = tmp_path_factory.mktemp("config") / "short.yaml"
    path.write_text("duration: 2.0\nball: {release_time: 0.0}\n")
    return path


@pytest.fixture(scope="module")
def client():
    """A LocalCluster of two worker processes."""
    with open_client(2) as client:
        yield client


@pytest.fixture(scope="module")
def script():
    """scripts/monte_carlo.py as a module, to call main() in-process."""
    spec = importlib.util.spec_from_file_location("monte_carlo", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(*args):
    """monte_carlo.py with `args`, on the development campaign seed 0."""
    return subprocess.run([sys.executable, str(SCRIPT), "--seed", "0", *args],
                          capture_output=True, text=True, timeout=120)


def _campaign(client, config, directory, cases, **options):
    """run_campaign over `config` with seed 0 into `directory`."""
    directory.mkdir(exist_ok=True)
    return run_campaign(client, load_scenario(config), seed=0, cases=cases,
                        directory=directory, config=config, **options)


def _by_case(records):
    """The records in case order, without their wall times ("timing")."""
    return [json.dumps({k: v for k, v in r.items() if k != "timing"})
            for r in sorted(records, key=lambda r: r["case"])]


def test_two_workers_give_the_records_of_one(tmp_path, client, config):
    """The script on one worker and a campaign on two fly the same cases
    to the same records; the script writes summary.json, campaign.json and
    envelope.png and prints the summary and the speed."""
    proc = _run("--cases", "3", "--workers", "1", "--config", str(config),
                "--output-dir", str(tmp_path / "one"))
    assert proc.returncode == 0, proc.stderr
    one = read_records(tmp_path / "one" / "cases.jsonl")
    two, flown = _campaign(client, config, tmp_path / "two", 3)
    assert flown == 3
    assert _by_case(one) == _by_case(two)
    assert sorted(r["case"] for r in one) == [0, 1, 2]
    assert any(r["hit"] for r in one)
    assert all(r["error"] is None for r in one)
    assert all(r["aim_tolerance"] == TOLERANCE for r in one)

    lines = proc.stdout.splitlines()
    assert lines[0].startswith(f"- 3 cases (seed 0) from `{config.name}`: ")
    assert lines[-1].startswith("3 cases flown in ")
    assert lines[-1].endswith(" cases/s") and " on 1 workers: " in lines[-1]
    summary = json.loads((tmp_path / "one" / "summary.json").read_text())
    other = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert summary.pop("timing").keys() == other.pop("timing").keys()
    assert summary == other
    assert summary["cases"] == 3
    assert summary["success"] == sum(r["success"] for r in one)
    written = json.loads((tmp_path / "one" / "campaign.json").read_text())
    assert (written["seed"], written["cases"]) == (0, 3)
    assert written["scenario"]["duration"] == 2.0
    assert (tmp_path / "one" / "envelope.png").read_bytes().startswith(
        PNG_SIGNATURE)


def test_compare_flies_the_same_cases_with_each_controller(tmp_path,
                                                          config):
    """--compare: each kind's campaign in its own directory (its records
    flown by that kind, the same throws, none failed), an envelope map
    each, and one table row per kind, in the order given."""
    out = tmp_path / "compare"
    proc = _run("--cases", "2", "--workers", "1", "--config", str(config),
                "--compare", "geometric,subspace_lqr", "--output-dir",
                str(out))
    assert proc.returncode == 0, proc.stderr
    throws = []
    for kind in ("geometric", "subspace_lqr"):
        identity = json.loads((out / kind / "campaign.json").read_text())
        assert identity["scenario"]["controller"]["kind"] == kind
        records = read_records(out / kind / "cases.jsonl")
        assert [r["error"] for r in records] == [None, None]  # all flown
        throws.append([r["throw"] for r in records])
        assert (out / kind / "envelope.png").read_bytes().startswith(
            PNG_SIGNATURE)
    assert throws[0] == throws[1]
    rows = [line for line in proc.stdout.splitlines()
            if line.startswith("| geometric |")
            or line.startswith("| subspace_lqr |")]
    assert [row.split(" | ")[0] for row in rows] == ["| geometric",
                                                    "| subspace_lqr"]
    assert not (out / "envelope.png").exists()


def test_failure_kinds_count_each_kind_once(script):
    records = [_miss("no primitive (least peak effort 1.2)"),
               _miss("no primitive (least peak effort 1.5)"),
               _miss("the racket missed the ball"),
               {**_hit(0.1, 0.0, 0.0), "failure": "tumbled after the bat at "
                "t = 1.2 s (1.3 rad)"}, _hit(0.0, 0.1, 0.0)]
    assert script.failure_kinds(records) == (
        "misses: 2 no primitive, 1 the racket missed the ball; bats whose "
        "return failed: 1 tumbled after the bat")
    assert script.failure_kinds([_hit(0.0, 0.0, 0.1)]) == (
        "misses: none; bats whose return failed: none")


def _lines(directory):
    return (directory / "cases.jsonl").read_text().splitlines()


def test_resume_flies_only_the_missing_cases(tmp_path, client, config):
    """--resume extends a campaign without writing a case twice; a final
    line cut short is dropped and its case flown again; a campaign
    started afresh replaces the file."""
    _campaign(client, config, tmp_path, 2)
    first = _lines(tmp_path)
    records, flown = _campaign(client, config, tmp_path, 3, resume=True)
    lines = _lines(tmp_path)
    assert flown == 1 and len(lines) == 3 and lines[:2] == first
    assert sorted(json.loads(line)["case"] for line in lines) == [0, 1, 2]
    assert [json.dumps(r) for r in records] == lines
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["cases"] == 3

    (tmp_path / "cases.jsonl").write_text(
        "".join(line + "\n" for line in lines[:2]) + lines[2][:40])
    _, flown = _campaign(client, config, tmp_path, 3, resume=True)
    assert flown == 1
    assert _by_case(map(json.loads, _lines(tmp_path))) == _by_case(
        map(json.loads, lines))  # the case flown again: its wall times

    _, flown = _campaign(client, config, tmp_path, 1)
    assert flown == 1 and len(_lines(tmp_path)) == 1


def test_resume_of_another_campaign_is_refused(tmp_path, config):
    """--resume with another seed or another scenario names the option."""
    base = load_scenario(config)
    path = tmp_path / "cases.jsonl"

    def start(seed, cases, resume):
        runner._start(tmp_path, campaign.campaign_identity(
            base, seed, cases, config), path, resume, "cases", count=cases,
            failed=_failed(base))
    start(0, 2, resume=False)
    start(0, 3, resume=True)  # more cases: the campaign extended
    with pytest.raises(CampaignError, match="--seed 1 differs"):
        start(1, 3, resume=True)
    base.duration = 2.5
    with pytest.raises(CampaignError, match="--config .* differs"):
        start(0, 3, resume=True)


def _failed(base):
    """The campaign's failed(i, error) over `base`, campaign seed 0."""
    return functools.partial(campaign.failed_case, base, 0)


@pytest.mark.parametrize("change, message", [
    (lambda rs: rs.__setitem__(1, [1, 2]),
     "line 2 is not a record (no case index)"),
    (lambda rs: rs[1].pop("hit"), "line 2: no key 'hit'"),
    (lambda rs: rs[1].update(colour="red"), "line 2: an unknown key 'colour'"),
    (lambda rs: rs[1].update(hit="yes"), "line 2: hit is 'yes', not a bool"),
    (lambda rs: rs[1].update(case=0), "line 2: case 0 again (line 1)"),
    (lambda rs: rs[1].update(case=5),
     "line 2: case 5 is beyond the campaign's 3 (--cases)"),
    (lambda rs: rs[1].update(case=True),
     "line 2 is not a record (no case index)"),
    (lambda rs: rs[1].update(seed=rs[1]["seed"] + 1),
     "another campaign's record"),
])
def test_resume_refuses_a_record_the_campaign_did_not_write(config, change,
                                                            message):
    """Each record kept to resume is checked against the one the campaign
    writes for its index: a mapping, its index in range and once, the
    same keys, their types, its seed; the first that is not is one line
    naming the file and line."""
    base = load_scenario(config)
    failed = _failed(base)
    records = [failed(i, RuntimeError("flown")) for i in range(3)]
    path = Path("cases.jsonl")
    runner._check_records(path, records, 3, failed, "cases")
    change(records)
    with pytest.raises(CampaignError) as error:
        runner._check_records(path, records, 3, failed, "cases")
    assert str(error.value).startswith("--resume: cases.jsonl: line 2")
    assert message in str(error.value)


def test_resume_refuses_a_campaign_file_that_is_no_mapping(tmp_path):
    (tmp_path / "campaign.json").write_text("[1, 2]\n")
    with pytest.raises(CampaignError, match="is not a campaign's"):
        runner._check_resume(tmp_path / "campaign.json", {"seed": 0},
                               "cases")


def test_read_records_drops_only_a_cut_final_line(tmp_path):
    path = tmp_path / "cases.jsonl"
    path.write_text('{"case": 0}\n{"case": 1}\n{"ca')
    assert read_records(path) == [{"case": 0}, {"case": 1}]
    path.write_text('{"case": 0}\n{"ca\n{"case": 1}\n')
    with pytest.raises(CampaignError, match="line 2"):
        read_records(path)


def test_a_case_that_raises_is_a_failed_record(monkeypatch, config):
    """The case's record says the error; the campaign goes on."""
    def boom(case):
        raise RuntimeError("boom")

    monkeypatch.setattr(campaign, "_fly", boom)
    base = load_scenario(config)
    record = fly_case(base, 7, 4)
    case = case_scenario(base, 7, 4)
    assert record["hit"] is False and record["success"] is False
    assert record["error"] == "boom"
    assert record["failure"] == "error: RuntimeError: boom"
    assert (record["case"], record["seed"]) == (4, case.seed)
    assert record["throw"] == case.ball.initial_position
    assert record["target"] == case.batting.target
    summary = summarise([record])
    assert summary["failed_cases"] == 1
    assert summary["failures"] == ["error: RuntimeError: boom"]
    json.dumps(summary, allow_nan=False)


def test_a_case_that_cannot_be_drawn_is_a_failed_record(tmp_path, config):
    """Under a ball no throw of the envelope brings to the batting plane
    (a drag coefficient of a million) each case is a failed record saying
    why, with the case's seed and no batting point; the summary and the
    envelope map are written."""
    base = load_scenario(config)
    base.ball.drag_coefficient = 1.0e6
    record = fly_case(base, 7, 4)
    assert record["failure"].startswith("error: ShootingFailure: no velocity")
    assert record["seed"] == case_scenario(load_scenario(config), 7, 4).seed
    assert record["batting_point"] is None
    assert record["model"]["ball"]["drag_coefficient"] == 1.0e6
    assert summarise([record])["failed_cases"] == 1
    campaign.envelope_figure([record], tmp_path / "envelope.png")
    assert (tmp_path / "envelope.png").stat().st_size > 0


def _die_on_case_1(base, seed, index):
    """fly_case, except that case 1 kills its worker process."""
    if index == 1:
        os._exit(1)
    return fly_case(base, seed, index)


def test_a_worker_that_dies_is_a_failed_case(tmp_path, client, config,
                                             monkeypatch):
    """A case that kills every worker it runs on is a failed record; the
    other cases are flown."""
    monkeypatch.setattr(campaign, "fly_case", _die_on_case_1)
    records, _ = _campaign(client, config, tmp_path, 2)
    records = sorted(records, key=lambda r: r["case"])
    assert records[0]["error"] is None
    assert records[1]["failure"].startswith("error: KilledWorker: ")
    assert records[1]["hit"] is False


def test_unreachable_scheduler_exits_2_with_one_line(tmp_path):
    proc = _run("--scheduler", "tcp://127.0.0.1:1", "--cases", "1",
                "--output-dir", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(
        "monte_carlo.py: --scheduler tcp://127.0.0.1:1: cannot connect (")


def test_a_scheduler_that_is_no_dask_is_refused_in_time(monkeypatch):
    """A --scheduler address that answers but speaks no Dask (an HTTP
    server on this machine) is a CampaignError within the connect timeout
    (1 s here), not a hang."""
    monkeypatch.setattr(runner, "CONNECT_TIMEOUT", 1)
    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    address = f"tcp://127.0.0.1:{server.server_address[1]}"
    try:
        with pytest.raises(CampaignError) as error:
            with runner.open_client(1, address):
                pass
    finally:
        server.shutdown()
    assert str(error.value) == (f"--scheduler {address}: no Dask scheduler "
                                "answered within 1 s")


@pytest.mark.parametrize("args, message", [
    (["--cases", "0"], "--cases: must be at least 1, got 0"),
    (["--workers", "0"], "--workers: must be at least 1, got 0"),
    (["--seed", "-1"], "--seed: must be at least 0, got -1"),
    (["--config", "nowhere.yaml"],
     "nowhere.yaml: cannot read scenario file (No such file or directory)"),
    (["--output-dir", "a_file"],
     "--output-dir a_file: cannot write there (File exists)"),
    (["--output-dir", ""], "argument --output-dir: must not be empty"),
    (["--cases", str(10**12)],
     f"--cases: must be at most 1000000, got {10**12}"),
    (["--config", str(JUGGLING_CONFIG)],
     f"{JUGGLING_CONFIG}: juggling.enabled is true (a juggling scenario: "
     "evaluate it with evaluate_juggling.py)"),
    (["--compare", "subspace_lqr,pid"], "--compare: 'pid' is not a "
     "controller kind (subspace_lqr, geometric)"),
    (["--compare", "geometric,geometric"],
     "--compare: a kind is given twice"),
    (["--compare", "geometric", "--ablation"],
     "--compare: not with --ablation"),
])
def test_bad_input_exits_2_with_one_line(script, tmp_path, monkeypatch,
                                         capsys, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("")
    try:
        code = script.main(args)
    except SystemExit as e:
        code = e.code
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    assert captured.err.splitlines() == [f"monte_carlo.py: {message}"]


def _hit(x, y, z, tilt=0.5, failure=None, racket_tilt=0.001,
         dominant=None):
    """A hit's record: a success when `failure` is None and every
    component is within TOLERANCE m; its aim budget (None unless
    `dominant` names the group that takes its whole aiming error)."""
    norm = math.sqrt(x * x + y * y + z * z)
    budget = None if dominant is None else {
        group: dict(x=0.0, y=0.0, z=0.0,
                    norm=norm if group == dominant else 0.0)
        for group in GROUPS} | {"dominant": dominant}
    return {"success": failure is None
            and max(abs(x), abs(y), abs(z)) <= TOLERANCE, "hit": True,
            "aiming_error": dict(x=x, y=y, z=z, norm=norm),
            "failure": failure, "aim_tolerance": TOLERANCE,
            "max_tilt": tilt, "longest_rotor_idle": 0.0, "error": None,
            "racket_tilt_error": racket_tilt, "aim_budget": budget}


def _miss(failure, tilt=0.7):
    return {"success": False, "hit": False, "aiming_error": None,
            "failure": failure, "aim_tolerance": TOLERANCE,
            "max_tilt": tilt, "longest_rotor_idle": 0.01, "error": None}


def _wilson(k, n, z=Z95):
    """The Wilson score interval, written out."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n
                                           + z * z / (4 * n * n))
    return [centre - half, centre + half]


def test_summary_counts_rates_and_percentiles():
    """Rates with Wilson intervals; within the limit: every component;
    percentiles over the hits only."""
    records = [_hit(0.01, 0.0, 0.0), _hit(0.1, -0.14, 0.0),
               _hit(0.0, 0.0, -0.16), _hit(0.03, 0.04, 0.0),
               _miss("the racket missed the ball", tilt=0.9),
               _miss("the racket missed the ball")]
    summary = summarise(records)
    assert (summary["cases"], summary["hits"]) == (6, 4)
    assert summary["within_limit"] == 3
    assert summary["hit_rate"] == pytest.approx(4 / 6)
    assert summary["hit_rate_ci95"] == pytest.approx(_wilson(4, 6))
    assert summary["within_limit_rate_ci95"] == pytest.approx(_wilson(3, 6))
    norms = sorted([0.01, math.hypot(0.1, 0.14), 0.16, 0.05])
    assert summary["median_aim"] == pytest.approx((norms[1] + norms[2]) / 2)
    assert summary["p90_aim"] == pytest.approx(
        norms[2] + 0.7 * (norms[3] - norms[2]))
    assert summary["largest_aim"] == pytest.approx(norms[3])
    assert summary["max_tilt"] == 0.9
    assert summary["failed_cases"] == 0
    assert summary["failures"] == ["the racket missed the ball"]


def test_summary_leads_with_the_success_rate():
    """3 successes, a hit whose return failed and a miss: 3 of 5 succeed
    (the summary's first figures, with their Wilson interval), 4 of 5
    hit, and the failed return is counted apart."""
    records = [_hit(0.01, 0.0, 0.0), _hit(0.1, -0.14, 0.0),
               _hit(0.03, 0.04, 0.0),
               _hit(0.02, 0.0, 0.0, failure="not home 2 s after the bat "
                    "(0.30 m away at t = 3.20 s)"),
               _miss("the racket missed the ball")]
    summary = summarise(records)
    assert list(summary)[:4] == ["cases", "success", "success_rate",
                                 "success_rate_ci95"]
    assert (summary["cases"], summary["success"]) == (5, 3)
    assert summary["success_rate"] == pytest.approx(3 / 5)
    assert summary["success_rate_ci95"] == pytest.approx(_wilson(3, 5))
    assert summary["aim_tolerance"] == TOLERANCE
    assert (summary["hits"], summary["within_limit"]) == (4, 4)
    assert summary["hit_rate_ci95"] == pytest.approx(_wilson(4, 5))
    assert summary["returns_failed"] == 1
    assert summary["return_failures"] == ["not home 2 s after the bat"]


def test_summary_without_hits_has_null_percentiles():
    summary = summarise([_miss("the ball was never tracked")])
    assert summary["median_aim"] is None and summary["p90_aim"] is None
    assert summary["success"] == 0
    assert summary["success_rate_ci95"] == pytest.approx(_wilson(0, 1))
    assert summary["hit_rate_ci95"] == pytest.approx(_wilson(0, 1))
    text = json.dumps(summary, allow_nan=False)
    assert '"median_aim": null' in text


def test_summary_names_what_dominates_the_aim_beyond_tolerance():
    """The racket tilt errors' median, 90th percentile and worst over the
    hits, each group's median contribution, and the groups dominating
    the hits beyond the tolerance (here two by the attitude, one by the
    COR), most first."""
    records = [_hit(0.01, 0.0, 0.0, racket_tilt=0.001, dominant="ball"),
               _hit(0.2, 0.0, 0.0, racket_tilt=0.010, dominant="attitude"),
               _hit(0.0, 0.3, 0.0, racket_tilt=0.020, dominant="attitude"),
               _hit(0.0, 0.0, 0.2, racket_tilt=0.002,
                    dominant="restitution"),
               _miss("the racket missed the ball")]
    summary = summarise(records)
    assert summary["racket_tilt_error"] == pytest.approx(
        [0.006, 0.017, 0.020])
    budget = summary["aim_budget"]
    assert budget["dominant_beyond_tolerance"] == {"attitude": 2,
                                                   "restitution": 1}
    assert list(budget["dominant_beyond_tolerance"]) == ["attitude",
                                                         "restitution"]
    assert budget["median"]["attitude"] == pytest.approx(0.1)
    assert budget["median"]["position"] == 0.0
