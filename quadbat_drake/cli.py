"""The scripts' command line: their argument parser, whose errors are one
line and exit code 2, and the options several scripts share (the
scenario file, its variant and overrides; a study's seeds), and the
benchmarks' one pinned core."""

import argparse
import os
import sys
from pathlib import Path

from quadbat_drake.seeds import (
    EVALUATION_CAMPAIGN,
    EVALUATION_FIRST_SEED,
    development_seeds,
    is_development_campaign,
)


class ScriptParser(argparse.ArgumentParser):
    """The scripts' argument parser: a bad argument is one line on stderr,
    "<prog>: message", and exit code 2, like every user error of theirs
    (pass `prog`: the script's file name)."""

    def error(self, message):
        print(f"{self.prog}: {message}", file=sys.stderr)
        sys.exit(2)


# A campaign's most cases (or a study's runs): a million flights are
# weeks on one machine; more is a typo, refused before anything is written.
MAX_RUNS = 1_000_000
SEEDS_END = 2**32  # a seed is in [0, 2^32) (the scenario's `seed`)
# A study's most worker processes (--workers): each holds a
# diagram of about 100 MB; more is a typo.
MAX_WORKERS = 256


def check_count(parser, option: str, value: int, least: int = 1,
                most: int = MAX_RUNS) -> None:
    """parser.error unless `option`'s `value` is from `least` to `most`."""
    if value < least:
        parser.error(f"{option}: must be at least {least}, got {value}")
    if value > most:
        parser.error(f"{option}: must be at most {most}, got {value}")


def add_seed_options(parser, *, seeds: int,
                     first: int = EVALUATION_FIRST_SEED) -> None:
    """A study's --seeds (default `seeds`) from --first-seed (default
    `first`, its evaluation seeds in seeds.py)."""
    parser.add_argument("--seeds", type=int, default=seeds)
    parser.add_argument("--first-seed", type=int, default=first,
                        help=f"the first seed (default the evaluation "
                             f"seeds, {first} on; the development seeds "
                             "are in quadbat_drake/seeds.py)")


def check_seed_options(parser, args) -> None:
    """parser.error unless add_seed_options' values are in range (every
    seed flown below 2^32)."""
    check_count(parser, "--seeds", args.seeds)
    check_count(parser, "--first-seed", args.first_seed, least=0,
                most=SEEDS_END - args.seeds)
    if getattr(args, "update_docs", False):
        development = development_seeds(args.first_seed, args.seeds)
        if development:
            parser.error(
                f"--update-docs publishes: seed {development[0]} is a "
                "development seed (quadbat_drake/seeds.py); fly the "
                "evaluation seeds (the default --first-seed)")


def check_publishable_campaign(parser, args) -> None:
    """parser.error when --update-docs would publish a development
    campaign (--seed, seeds.DEVELOPMENT_CAMPAIGNS)."""
    if args.update_docs and is_development_campaign(args.seed):
        parser.error(
            f"--update-docs publishes: campaign seed {args.seed} is a "
            "development campaign (quadbat_drake/seeds.py); fly the "
            f"evaluation campaign (the default --seed, "
            f"{EVALUATION_CAMPAIGN})")


def add_scenario_options(parser, *, default: Path | None,
                         multiple: bool = False,
                         help: str = "the scenario file") -> None:
    """--config FILE (default `default`; with `multiple`, repeatable),
    --variant NAME of a file of named variants, and --set KEY=VALUE
    (repeatable) over the file's values (load_scenario's)."""
    if multiple:
        parser.add_argument("--config", type=Path, action="append",
                            help=f"{help} (repeatable)")
    else:
        parser.add_argument("--config", type=Path, default=default,
                            help=help)
    parser.add_argument("--variant", metavar="NAME",
                        help="a named variant of the scenario file (such "
                             "as table2.yaml's target_x_minus_1.0)")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append",
                        default=[], dest="overrides",
                        help="a scenario value over the file's, KEY a "
                             "dotted path, VALUE YAML (repeatable): "
                             "--set batting.target=[-1,0,0.6]")


def scenario_options(args) -> dict:
    """load_scenario's variant and overrides from add_scenario_options."""
    return dict(variant=args.variant, overrides=tuple(args.overrides))


def directory_argument(text: str) -> Path:
    """An --output-dir argument (argparse type): a path, not empty (which
    would be the current directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return Path(text)


def add_run_options(parser, count: str | None = None,
                    key: str | None = None) -> None:
    """The options of a script of one run (simulate_batting.py,
    juggle.py, pass_ball.py): --output-dir, --seed, --no-plots, and the
    --`count` that overrides the scenario's `key` (at least 1)."""
    parser.add_argument("--output-dir", type=directory_argument,
                        help="default: outputs/<config file stem>"
                             "[_<variant>]/")
    parser.add_argument("--seed", type=int, help="overrides the scenario's")
    if count is not None:
        parser.add_argument(f"--{count}", type=int,
                            help=f"overrides {key} (at least 1)")
    parser.add_argument("--no-plots", action="store_true")


def default_output_dir(args) -> Path:
    """outputs/<scenario file stem>[_<variant>]/, a run's default output
    directory."""
    variant = f"_{args.variant}" if args.variant else ""
    return Path("outputs") / f"{args.config.stem}{variant}"


def pin_to_one_core() -> None:
    """This process, and those it starts, on one CPU core (the lowest it
    may use): the condition of every speed figure."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
