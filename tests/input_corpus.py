"""A corpus of malformed inputs to every script: each must be refused
with exit code 2, one stderr line naming the offending option, field or
value, nothing on stdout and nothing written (tests/test_input_corpus.py
runs them).

A case is (script, arguments, files, fragment): `files` (name -> text or
bytes) are written into the run's input directory before the run, and
"{in}" in an argument is that directory; `fragment` must appear in the
one line, which starts with "<script>: ". The bad scenario files and
--set and --variant values are given to every script that reads a
scenario; the rest are each script's own options and files."""

import io
import json
from pathlib import Path

import numpy as np
from helpers import SCRIPT_NAMES

from quadbat_drake.cli import MAX_RUNS
from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario
from quadbat_drake.seeds import EVALUATION_CAMPAIGN
from quadbat_drake.studies.campaign import campaign_identity

SCENARIOS = DEFAULT_SCENARIO_PATH.parent
BATTING = str(DEFAULT_SCENARIO_PATH)
JUGGLING = str(SCENARIOS / "juggling.yaml")
PASSING = str(SCENARIOS / "passing.yaml")

# script -> the scenario it reads by default ("batting" or "juggling")
SCENARIO_SCRIPTS = {
    "simulate_batting.py": "batting", "monte_carlo.py": "batting",
    "benchmark.py": "batting", "cascade_analysis.py": "batting",
    "render_diagram.py": "batting", "sensitivity.py": "batting",
    "smith_ablation.py": "batting", "tracker_convergence.py": "batting",
    "juggle.py": "juggling", "evaluate_juggling.py": "juggling",
    "juggling_limit.py": "juggling", "benchmark_juggling.py": "juggling",
    "pass_ball.py": "passing", "evaluate_passing.py": "passing",
}

# id -> (file content, fragment): a bad scenario file, for every script
BAD_FILES = {
    "string_for_number": ("quadrotor:\n  mass: heavy\n",
                          "quadrotor.mass: expected a number, got 'heavy'"),
    "unknown_key": ("quadrotor:\n  colour: red\n", "quadrotor.colour"),
    "nan": ("ball:\n  radius: .nan\n", "ball.radius"),
    "negative_delay": ("link:\n  delay: -0.01\n", "link.delay"),
    "python_tag": ("seed: !!python/object:os.system ls\n", "tag"),
    "two_documents": ("seed: 1\n---\nseed: 2\n", "document"),
    "not_utf8": (b"seed: \xff\xfe\n", "UTF-8"),
    "list_at_top": ("- 1\n- 2\n", "mapping"),
}

# id -> (arguments, fragment): bad --set and --variant, for every script
BAD_SCENARIO_ARGUMENTS = {
    "set_negative_mass": (["--set", "quadrotor.mass=-1"], "quadrotor.mass"),
    "set_unknown_key": (["--set", "quadrotor.colour=red"],
                        "quadrotor.colour"),
    "set_without_value": (["--set", "quadrotor.mass"], "quadrotor.mass"),
    "set_bad_yaml": (["--set", "batting.target=[1, 2"], "batting.target"),
    "unknown_variant": (["--variant", "no_such_variant"], "no_such_variant"),
    "config_missing": (["--config", "{in}/missing.yaml"], "missing.yaml"),
    "config_is_a_directory": (["--config", "{in}"], "not a regular file"),
    "config_is_a_device": (["--config", "/dev/zero"], "/dev/zero"),
}

# The scenario of the other task, for every script of one task (the
# diagram and the cascade analysis take either).
WRONG_TASK = {"batting": (JUGGLING, "juggling.enabled is true"),
              "juggling": (PASSING, "passing.enabled is true"),
              "passing": (JUGGLING, "passing.enabled is false")}
EITHER_TASK = {"render_diagram.py", "cascade_analysis.py"}

# The campaign.json of `monte_carlo.py --cases 2`.
CAMPAIGN = json.dumps(campaign_identity(
    load_scenario(DEFAULT_SCENARIO_PATH), EVALUATION_CAMPAIGN, 2,
    DEFAULT_SCENARIO_PATH))


# The metrics.json of a run of the default scenario, as far as
# replay_3d.py reads it.
SCENARIO_ONLY = "{\"scenario\": {}}"


def _npz(**arrays) -> bytes:
    """The bytes of a log.npz of `arrays`."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _npy(array) -> bytes:
    """The bytes of one array's .npy file."""
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(array))
    return buffer.getvalue()


# (script, arguments, files, fragment): each script's own options and files
OWN = [
    # simulate_batting.py and juggle.py: one run
    ("simulate_batting.py", ["--seed", "-1"], {}, "seed"),
    ("simulate_batting.py", ["--seed", str(2**32)], {}, "seed"),
    ("simulate_batting.py", ["--seed", "1.5"], {}, "--seed"),
    ("simulate_batting.py", ["--output-dir", ""], {}, "--output-dir"),
    ("simulate_batting.py", ["--output-dir", "{in}/file"], {"file": ""},
     "--output-dir"),
    ("simulate_batting.py", ["--output-dir", "{in}/run"],
     {"run/metrics.json/x": ""}, "metrics.json"),
    ("simulate_batting.py", ["--no-such-option"], {}, "--no-such-option"),
    ("juggle.py", ["--config", BATTING], {}, "juggling.enabled is false"),
    ("juggle.py", ["--bats", "0"], {}, "juggling.bats"),
    ("juggle.py", ["--bats", "-3"], {}, "juggling.bats"),
    ("juggle.py", ["--bats", str(10**9)], {}, "juggling.bats"),
    ("juggle.py", ["--seed", "-1"], {}, "seed"),
    ("juggle.py", ["--output-dir", ""], {}, "--output-dir"),
    ("juggle.py", ["--set", "juggling.apex_height=-1"], {},
     "juggling.apex_height"),
    ("juggle.py", ["--set", "juggling.bats=0"], {}, "juggling.bats"),
    ("juggle.py", ["--set", "juggling.batting_point=[0]"], {},
     "juggling.batting_point"),
    # pass_ball.py: one passing run
    ("pass_ball.py", ["--passes", "0"], {}, "passing.passes"),
    ("pass_ball.py", ["--seed", "-1"], {}, "seed"),
    ("pass_ball.py", ["--output-dir", ""], {}, "--output-dir"),
    ("pass_ball.py", ["--config", BATTING], {}, "juggling.enabled is false"),
    ("pass_ball.py", ["--set", "passing.min_separation=3"], {},
     "passing.min_separation"),
    # monte_carlo.py: campaigns
    ("monte_carlo.py", ["--cases", "0"], {}, "--cases"),
    ("monte_carlo.py", ["--cases", "-1"], {}, "--cases"),
    ("monte_carlo.py", ["--cases", str(10**12)], {}, "--cases"),
    ("monte_carlo.py", ["--cases", "ten"], {}, "--cases"),
    ("monte_carlo.py", ["--workers", "0"], {}, "--workers"),
    ("monte_carlo.py", ["--workers", "-2"], {}, "--workers"),
    ("monte_carlo.py", ["--seed", "-1"], {}, "--seed"),
    ("monte_carlo.py", ["--compare", "subspace_lqr,no_such_kind"], {},
     "no_such_kind"),
    ("monte_carlo.py", ["--compare", ""], {}, "--compare"),
    ("monte_carlo.py", ["--ablation", "--compare", "subspace_lqr,geometric"],
     {}, "--ablation"),
    ("monte_carlo.py", ["--update-docs", "--seed", "0"], {}, "seed 0"),
    ("monte_carlo.py", ["--output-dir", ""], {}, "--output-dir"),
    ("monte_carlo.py", ["--output-dir", "{in}/file"], {"file": ""},
     "--output-dir"),
    ("monte_carlo.py", ["--output-dir", "{in}/mc", "--resume"],
     {"mc/campaign.json": "[1, 2]\n", "mc/cases.jsonl": ""}, "campaign.json"),
    ("monte_carlo.py", ["--output-dir", "{in}/mc", "--resume"],
     {"mc/campaign.json": "{\"seed\": \n", "mc/cases.jsonl": ""},
     "campaign.json"),
    ("monte_carlo.py", ["--output-dir", "{in}/mc", "--resume", "--cases",
                        "2"],
     {"mc/campaign.json": CAMPAIGN, "mc/cases.jsonl": "[1, 2]\n"},
     "line 1"),
    ("monte_carlo.py", ["--output-dir", "{in}/mc", "--resume", "--cases",
                        "2"],
     {"mc/campaign.json": CAMPAIGN,
      "mc/cases.jsonl": "{\"case\": 7}\n"}, "case 7"),
    ("monte_carlo.py", ["--output-dir", "{in}/mc", "--resume", "--cases",
                        "2"],
     {"mc/campaign.json": CAMPAIGN,
      "mc/cases.jsonl": "{\"case\": 0}\n{\"case\": 0}\n{\"ca"}, "line"),
    ("monte_carlo.py", ["--output-dir", "{in}/mc", "--resume", "--cases",
                        "2", "--seed", "5"],
     {"mc/campaign.json": CAMPAIGN, "mc/cases.jsonl": ""}, "--seed"),
    ("monte_carlo.py", ["--output-dir", "{in}/mc", "--resume", "--cases",
                        "2"],
     {"mc/campaign.json": CAMPAIGN,
      "mc/cases.jsonl": b"\xff\xfe\n{\"case\": 0}\n"}, "line 1"),
    # evaluate_juggling.py and juggling_limit.py: juggling studies
    ("evaluate_juggling.py", ["--config", BATTING], {},
     "juggling.enabled is false"),
    ("evaluate_juggling.py", ["--seeds", "0"], {},
     "--seeds: must be at least 1, got 0"),
    ("evaluate_juggling.py", ["--seeds", str(10**12)], {},
     "--seeds: must be at most 1000000"),
    ("evaluate_juggling.py", ["--workers", "0"], {},
     "--workers: must be at least 1, got 0"),
    # juggle.py's own check of a bat count
    ("evaluate_juggling.py", ["--bats", "40000"], {},
     "juggling.bats: must be at most 28799"),
    ("evaluate_juggling.py", ["--config", "elsewhere.yaml", "--update-docs"],
     {}, "--update-docs: docs/results.md has no 'juggling elsewhere' block"),
    ("evaluate_juggling.py", ["--seeds", str(MAX_RUNS + 1)], {}, "--seeds"),
    ("evaluate_juggling.py", ["--bats", "0"], {}, "--bats"),
    ("evaluate_juggling.py", ["--bats", str(10**9)], {}, "--bats"),
    ("evaluate_juggling.py", ["--learning", "sometimes"], {}, "--learning"),
    ("evaluate_juggling.py", ["--output-dir", ""], {}, "--output-dir"),
    ("evaluate_juggling.py", ["--output-dir", "{in}/ev", "--resume"],
     {"ev/campaign.json": "\"a string\"\n", "ev/runs.jsonl": ""},
     "campaign.json"),
    ("evaluate_juggling.py", ["--first-seed", "-1"], {}, "--first-seed"),
    ("evaluate_juggling.py", ["--update-docs", "--first-seed", "0"], {},
     "seed 0"),
    ("juggling_limit.py", ["--first-seed", str(2**32)], {}, "--first-seed"),
    ("juggling_limit.py", ["--update-docs", "--first-seed", "2"], {},
     "seed 2"),
    ("juggling_limit.py", ["--apexes", "-0.1"], {}, "--apexes"),
    ("juggling_limit.py", ["--apexes", "0"], {}, "--apexes"),
    ("juggling_limit.py", ["--apexes", "nan"], {}, "--apexes"),
    ("juggling_limit.py", ["--seeds", "0"], {}, "--seeds"),
    ("juggling_limit.py", ["--min-made", "0"], {}, "--min-made"),
    ("juggling_limit.py", ["--min-made", "6", "--seeds", "5"], {},
     "--min-made"),
    ("juggling_limit.py", ["--bats", "0"], {}, "--bats"),
    ("juggling_limit.py", ["--high", "-1"], {}, "--high"),
    ("juggling_limit.py", ["--resolution", "0"], {}, "--resolution"),
    ("juggling_limit.py", ["--resolution", "-0.05"], {}, "--resolution"),
    ("juggling_limit.py", ["--learning", "maybe"], {}, "--learning"),
    ("juggling_limit.py", ["--workers", "0"], {}, "--workers"),
    # the benchmarks
    ("benchmark.py", ["--runs", "0"], {}, "--runs"),
    ("benchmark.py", ["--runs", "-1"], {}, "--runs"),
    ("benchmark.py", ["--plans", "0"], {}, "--plans"),
    ("benchmark.py", ["--cases", "0"], {}, "--cases"),
    ("benchmark.py", ["--runs", "1e3"], {}, "--runs"),
    ("benchmark_juggling.py", ["--bats", "0"], {}, "juggling.bats"),
    ("benchmark_juggling.py", ["--bats", str(10**9)], {}, "juggling.bats"),
    ("benchmark_juggling.py", ["--seed", "-1"], {}, "seed"),
    ("benchmark_juggling.py", ["--every", "0"], {},
     "--every: must be positive, got 0"),
    ("speed_floor.py", ["--runs", "0"], {}, "--runs"),
    ("speed_floor.py", ["--runs", "-1"], {}, "--runs"),
    ("speed_floor.py", ["--runs", "x"], {}, "--runs"),
    ("speed_floor.py", ["--profile"], {}, "--profile"),
    # the seed studies
    ("evaluate_accuracy.py", ["--seeds", "0"], {}, "--seeds"),
    ("evaluate_accuracy.py", ["--seeds", str(MAX_RUNS + 1)], {}, "--seeds"),
    ("evaluate_accuracy.py", ["--workers", "0"], {}, "--workers"),
    ("evaluate_accuracy.py", ["--output-dir", ""], {}, "--output-dir"),
    ("evaluate_accuracy.py", ["--first-seed", "-1"], {}, "--first-seed"),
    ("evaluate_accuracy.py", ["--first-seed", str(2**32)], {},
     "--first-seed"),
    ("evaluate_accuracy.py", ["--controllers", "no_such_kind"], {},
     "no_such_kind"),
    ("evaluate_accuracy.py", ["--controllers", ""], {}, "--controllers"),
    ("evaluate_accuracy.py", ["--update-docs", "--first-seed", "0"], {},
     "seed 0"),
    ("sensitivity.py", ["--seeds", "0"], {}, "--seeds"),
    ("sensitivity.py", ["--workers", "0"], {}, "--workers"),
    ("sensitivity.py", ["--first-seed", "-5"], {}, "--first-seed"),
    ("sensitivity.py", ["--update-docs", "--first-seed", "0"], {}, "seed 0"),
    ("sensitivity.py", ["--output-dir", ""], {}, "--output-dir"),
    ("smith_ablation.py", ["--controllers", "no_such_kind"], {},
     "no_such_kind"),
    ("smith_ablation.py", ["--seeds", "0"], {}, "--seeds"),
    ("smith_ablation.py", ["--workers", "0"], {}, "--workers"),
    ("smith_ablation.py", ["--output-dir", ""], {}, "--output-dir"),
    ("smith_ablation.py", ["--update-docs", "--first-seed", "0"], {},
     "seed 0"),
    # the figures and tables
    ("tracker_convergence.py", ["--output-dir", ""], {}, "--output-dir"),
    ("tracker_convergence.py", ["--output-dir", "{in}/file"], {"file": ""},
     "--output-dir"),
    ("render_diagram.py", ["--output-dir", ""], {}, "--output-dir"),
    ("render_diagram.py", ["--output-dir", "{in}/file"], {"file": ""},
     "--output-dir"),
    ("cascade_analysis.py", ["--no-such-option"], {}, "--no-such-option"),
    # --update-docs: a block docs/results.md lacks, before anything is
    # flown (the scenario file need not even exist: the check comes first)
    ("monte_carlo.py", ["--config", "elsewhere.yaml", "--cases", "1",
                        "--update-docs"], {},
     "--update-docs: docs/results.md has no 'envelope elsewhere' block of "
     "scripts/monte_carlo.py for this run"),
    ("benchmark_juggling.py", ["--bats", "3", "--update-docs"], {},
     "--update-docs: docs/results.md has no 'juggling speed 3' block of "
     "scripts/benchmark_juggling.py for this run"),
    # --update-docs publishes, so it refuses a development seed (a campaign
    # of seeds.DEVELOPMENT_CAMPAIGNS, or a study whose seeds reach one of
    # seeds.DEVELOPMENT_SEEDS)
    ("monte_carlo.py", ["--seed", "77", "--update-docs"], {},
     "--update-docs publishes: campaign seed 77 is a development campaign "
     "(quadbat_drake/seeds.py); fly the evaluation campaign (the default "
     f"--seed, {EVALUATION_CAMPAIGN})"),
    ("evaluate_accuracy.py", ["--first-seed", "100", "--update-docs"], {},
     "--update-docs publishes: seed 100 is a development seed "
     "(quadbat_drake/seeds.py); fly the evaluation seeds (the default "
     "--first-seed)"),
    ("monte_carlo.py", ["--seed", "4216", "--update-docs"], {},
     "--update-docs publishes: campaign seed 4216 is a development "
     "campaign (quadbat_drake/seeds.py)"),
    # 10 seeds from 74600 reach 74608, the first seed published before
    ("sensitivity.py", ["--first-seed", "74600", "--update-docs"], {},
     "--update-docs publishes: seed 74608 is a development seed "
     "(quadbat_drake/seeds.py)"),
    # benchmark_peers.py: the peers' interpreter
    ("benchmark_peers.py", ["--peer-python", "{in}/none"], {},
     "--peer-python"),
    ("benchmark_peers.py", ["--rounds", "0"], {},
     "--rounds: must be at least 1, got 0"),
    # replay_3d.py: a run directory
    ("replay_3d.py", ["{in}/missing"], {}, "missing"),
    ("replay_3d.py", ["{in}/file"], {"file": ""}, "file"),
    ("replay_3d.py", ["{in}/run"], {"run/log.npz": b""}, "metrics.json"),
    ("replay_3d.py", ["{in}/run"], {"run/metrics.json": "{\"hit\": "},
     "metrics.json"),
    ("replay_3d.py", ["{in}/run"], {"run/metrics.json": "[1, 2]\n"},
     "metrics.json"),
    ("replay_3d.py", ["{in}/run"], {"run/metrics.json": "{}\n"},
     "no scenario"),
    ("replay_3d.py", ["{in}/run"], {"run/metrics.json": SCENARIO_ONLY,
                                    "run/log.npz": b"not a zip file"},
     "log.npz"),
    ("replay_3d.py", ["{in}/run"], {"run/metrics.json": SCENARIO_ONLY,
                                    "run/log.npz": _npz(x=[1.0])}, "time"),
    ("replay_3d.py", ["{in}/run"], {
        "run/metrics.json": SCENARIO_ONLY,
        "run/log.npz": _npz(time=[1.0, 0.0], quadrotor_state=np.zeros(
            (2, 12)), ball_state=np.zeros((2, 6)))}, "time"),
    ("replay_3d.py", ["{in}/run"], {
        "run/metrics.json": SCENARIO_ONLY,
        "run/log.npz": _npz(time=[0.0, 1.0], quadrotor_state=np.zeros(
            (3, 12)), ball_state=np.zeros((2, 6)))}, "quadrotor_state"),
    ("replay_3d.py", ["{in}/run"], {
        "run/metrics.json": SCENARIO_ONLY,
        "run/log.npz": _npz(time=[0.0, 1.0], quadrotor_state=np.zeros(
            (2, 12)), ball_state=np.full((2, 6), np.nan))}, "ball_state"),
    ("replay_3d.py", ["{in}/run"], {"run/metrics.json": SCENARIO_ONLY,
                                    "run/log.npz": _npy([1.0, 2.0])},
     "one array"),
    ("replay_3d.py", ["{in}/run"], {
        "run/metrics.json": "{\"scenario\": {\"ball\": {\"radius\": -1}}}",
        "run/log.npz": b""}, "ball.radius"),
    ("replay_3d.py", ["{in}/run"], {
        "run/metrics.json": SCENARIO_ONLY, "run/replay.html/x": "",
        "run/log.npz": _npz(time=[0.0, 1.0], quadrotor_state=np.zeros(
            (2, 12)), ball_state=np.zeros((2, 6)))}, "replay.html"),
    ("replay_3d.py", [], {}, "run_dir"),
]


def corpus() -> dict:
    """id -> (script, arguments, files, fragment): every case."""
    cases = {}
    for script, task in SCENARIO_SCRIPTS.items():
        name = Path(script).stem
        for kind, (content, fragment) in BAD_FILES.items():
            cases[f"{name}-{kind}"] = (script, ["--config", "{in}/bad.yaml"],
                                       {"bad.yaml": content}, fragment)
        for kind, (args, fragment) in BAD_SCENARIO_ARGUMENTS.items():
            cases[f"{name}-{kind}"] = (script, args, {}, fragment)
        if script not in EITHER_TASK:
            config, fragment = WRONG_TASK[task]
            cases[f"{name}-other_task"] = (script, ["--config", config], {},
                                           fragment)
    for number, (script, args, files, fragment) in enumerate(OWN):
        cases[f"{Path(script).stem}-{number}"] = (script, args, files,
                                                  fragment)
    # Every script parses with ScriptParser: an unknown option is one line.
    for script in SCRIPT_NAMES:
        if not any(c[:2] == (script, ["--no-such-option"])
                   for c in cases.values()):
            positional = ["{in}"] if script == "replay_3d.py" else []
            cases[f"{Path(script).stem}-unknown_option"] = (
                script, [*positional, "--no-such-option"], {},
                "--no-such-option")
    return cases
