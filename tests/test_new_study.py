"""A new study is one script on the studies' runner (studies/runner.py):
a toy study, written here into a temporary file and touching no other
file, flies the paper's throw over a few development seeds on a
LocalCluster, streams a record per seed and resumes."""

import json
import subprocess
import sys

# The study, as a newcomer would write it in scripts/aim_over_seeds.py:
# its task, its failed record, its options, the runner, its table.
STUDY = '''
"""The paper's throw over --seeds seeds from 0 (development seeds): how
many succeed, and the median aim."""
from pathlib import Path
from statistics import median

from quadbat_drake.cli import ScriptParser, check_count
from quadbat_drake.metrics import compute_metrics
from quadbat_drake.scenario import load_scenario
from quadbat_drake.simulation import simulate
from quadbat_drake.studies.runner import (
    CampaignError, add_campaign_options, check_workers, error_failure,
    open_client, run_records)


def fly(case):
    metrics = compute_metrics(simulate(scenario=load_scenario(
        overrides=(f"seed={case}",))))
    return {"case": case, "seed": case, "success": metrics["success"],
            "aim": (metrics["aiming_error"] or {}).get("norm"),
            "error": None}


def failed(case, error):
    return {"case": case, "seed": case, "success": False, "aim": None,
            "error": error_failure(error)[0]}


def main():
    parser = ScriptParser(prog="aim_over_seeds.py")
    parser.add_argument("--seeds", type=int, default=2)
    add_campaign_options(parser, output_dir=Path("outputs/aim"),
                         kept="the runs already in runs.jsonl")
    args = parser.parse_args()
    check_count(parser, "--seeds", args.seeds)
    check_workers(parser, args)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    try:
        with open_client(args.workers, args.scheduler) as client:
            records, flown = run_records(
                client, fly, args.seeds, directory=args.output_dir,
                identity={"study": "aim_over_seeds", "seeds": args.seeds},
                resume=args.resume, failed=failed, extendable="seeds",
                records_file="runs.jsonl", unit="run")
    except CampaignError as e:
        parser.error(str(e))
    aims = [r["aim"] for r in records if r["aim"] is not None]
    print(f"{sum(r['success'] for r in records)} of {len(records)} "
          f"succeed, median aim {median(aims):.3f} m; {flown} flown")


if __name__ == "__main__":
    main()
'''


def _run(script, *args):
    return subprocess.run([sys.executable, str(script), "--workers", "1",
                           *args], capture_output=True, text=True,
                          timeout=120, cwd=script.parent)


def test_a_study_is_one_script_on_the_runner(tmp_path):
    script = tmp_path / "aim_over_seeds.py"
    script.write_text(STUDY)
    out = tmp_path / "aim"
    proc = _run(script, "--seeds", "1", "--output-dir", str(out))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("1 of 1 succeed, median aim 0.0")
    assert proc.stdout.endswith("; 1 flown\n")
    first = (out / "runs.jsonl").read_text().splitlines()
    assert [json.loads(line)["seed"] for line in first] == [0]

    proc = _run(script, "--seeds", "2", "--resume", "--output-dir",
                str(out))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("2 of 2 succeed")
    assert proc.stdout.endswith("; 1 flown\n")
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert lines[:1] == first and json.loads(lines[1])["seed"] == 1
