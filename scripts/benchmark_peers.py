#!/usr/bin/env python3
"""Our default batting flight beside closed-loop flights in two peer
simulators, each flown in its own environment (--peer-python, default
.venv-peers/bin/python; `make peers` makes it): RotorPy (pure Python,
scipy's RK45 over each step) at its example's 100 Hz and at our 500 Hz
loop, and PyFlyt (Bullet physics in C++, a Python PID) at its default
240 Hz, physics and control. Each flight is a process of its own, pinned
with this one to one CPU core, timed over its flight alone after a
warm-up (ours: one flight of the same diagram first), for the simulated
time of our default run; the flights take turns, round after round
(--rounds), so each ratio is of two flights minutes apart at most.
Prints a markdown table: what each flight simulates, its real-time
factor (median over the rounds) and ours over it (the median of the
rounds' ratios); --update-docs writes it into docs/results.md's "peers"
block. Exit codes: 0, 2 for a bad argument or a peer environment that
cannot fly (one line on stderr)."""

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from quadbat_drake.cli import ScriptParser, check_count, pin_to_one_core

from docs_blocks import CHECKOUT, machine, replace_docs_block

SCRIPT = Path(__file__).name  # the writer of its blocks in docs/results.md
PEERS = Path(__file__).resolve().parent / "peers"
DEFAULT_PEER_PYTHON = CHECKOUT / ".venv-peers" / "bin" / "python"
FLIGHT_TIMEOUT = 600  # s, one flight of any of them

# name -> (program, its arguments after the duration, what it simulates:
# physics and control rates, integrator, sensing and delays, aerodynamics)
FLIGHTS = {
    "quadbat-drake, default batting flight": (
        None, (),
        "rigid body, rotors with lag and gyroscopic torque, RK3 at 2 ms; "
        "500 Hz stabiliser, 50 Hz LQR and planner",
        "200 Hz mocap with noise, stray points and dropouts, two EKFs and "
        "the COR estimator, 30 ms link and Smith predictor",
        "a ball with drag and its impact on the racket; the drawn world's "
        "wind"),
    "RotorPy 3.0, 100 Hz": (
        "rotorpy_flight.py", ("100",),
        "rigid body, rotors with lag, solve_ivp RK45 over each 10 ms step; "
        "100 Hz SE(3) controller",
        "its motion capture's noise, no delay",
        "parasitic and rotor drag, induced inflow, translational lift; "
        "0.5 m/s wind"),
    "RotorPy 3.0, 500 Hz": (
        "rotorpy_flight.py", ("500",),
        "the same over 2 ms steps; 500 Hz SE(3) controller",
        "its motion capture's noise, no delay", "the same"),
    "PyFlyt 0.29, 240 Hz": (
        "pyflyt_flight.py", ("240",),
        "Bullet rigid body, motors with lag, 240 Hz steps; 240 Hz cascaded "
        "PID (position mode)",
        "the true state, no delay",
        "body drag, motor noise; 0.5 m/s wind"),
}
OURS = next(iter(FLIGHTS))


def _arguments(argv):
    parser = ScriptParser(prog="benchmark_peers.py",
                          description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--peer-python", type=Path,
                        default=DEFAULT_PEER_PYTHON,
                        help="the interpreter of the environment with "
                             "RotorPy and PyFlyt (default "
                             ".venv-peers/bin/python)")
    parser.add_argument("--update-docs", action="store_true")
    # the script's own child process: our flight, as JSON
    parser.add_argument("--ours", action="store_true",
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    check_count(parser, "--rounds", args.rounds, most=100)
    if not args.ours and not os.access(args.peer_python, os.X_OK):
        parser.error(f"--peer-python {args.peer_python}: no interpreter "
                     "there (make peers)")
    return args


def fly_ours() -> dict:
    """Our default flight: simulated and wall time (s) of its
    Simulator run, after a warm-up flight of the same diagram."""
    from quadbat_drake.scenario import load_scenario
    from quadbat_drake.simulation import BattingSimulation, end_time
    scenario = load_scenario()
    simulation = BattingSimulation(scenario)
    simulation.fly()  # warm-up
    return {"simulated": end_time(scenario),
            "wall": simulation.fly().sim_wall_time}


def _fly(name: str, duration: float | None, peer_python: Path) -> dict:
    """One flight of FLIGHTS[name] in its own process, a peer's for
    `duration` s: {"simulated", "wall"} (s). RuntimeError with the
    process's last stderr line when it fails."""
    program, arguments = FLIGHTS[name][:2]
    if program is None:
        command = [sys.executable, __file__, "--ours"]
    else:
        command = [str(peer_python), str(PEERS / program), *arguments,
                   f"{duration:g}"]
    proc = subprocess.run(command, capture_output=True, text=True,
                          timeout=FLIGHT_TIMEOUT, cwd=PEERS)
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"{name}: {last}")
    try:
        flight = json.loads(lines[-1])
        return {key: float(flight[key]) for key in ("simulated", "wall")}
    except (ValueError, TypeError, KeyError):
        raise RuntimeError(f"{name}: its last line is not a flight's "
                           f"times: {lines[-1][:80]}") from None


def measure(rounds: int, peer_python: Path) -> dict:
    """name -> the real-time factor of each round's flight."""
    factors = {name: [] for name in FLIGHTS}
    for _ in range(rounds):
        duration = None  # ours flies first: the peers fly its time
        for name in FLIGHTS:
            flight = _fly(name, duration, peer_python)
            duration = duration or flight["simulated"]
            factors[name].append(flight["simulated"] / flight["wall"])
    return factors


def table(factors: dict, rounds: int) -> str:
    """The markdown table of `factors` (measure's)."""
    lines = [f"Real-time factors on one pinned core, median of {rounds} "
             "rounds; each flight is timed over its flight alone, for "
             "the simulated time of our default run; \"ours over it\" is "
             "the median of the rounds' ratios.", "",
             "| flight | dynamics, rates | sensing and delays | "
             "aerodynamics and the rest | real-time factor | ours over it |",
             "|---|---|---|---|---|---|"]
    ours = factors[OURS]
    for name, (_, _, dynamics, sensing, rest) in FLIGHTS.items():
        ratio = "-"
        if name != OURS:
            ratios = [o / p for o, p in zip(ours, factors[name])]
            ratio = f"{statistics.median(ratios):.2f}"
        lines.append(f"| {name} | {dynamics} | {sensing} | {rest} | "
                     f"{statistics.median(factors[name]):.1f}x | {ratio} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    args = _arguments(argv)
    if args.ours:
        print(json.dumps(fly_ours()))
        return 0
    pin_to_one_core()  # the flights inherit it
    try:
        factors = measure(args.rounds, args.peer_python)
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as e:
        print(f"benchmark_peers.py: {e}", file=sys.stderr)
        return 2
    text = table(factors, args.rounds)
    print(f"machine: {machine()}\n\n{text}")
    if args.update_docs:
        replace_docs_block("peers", text, script=SCRIPT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
