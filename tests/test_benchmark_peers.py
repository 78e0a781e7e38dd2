"""scripts/benchmark_peers.py without the peers: the rounds it flies
(each peer for our flight's simulated time, in turn), its ratios (pair
by pair within a round, not of the medians), and a peer environment
that cannot fly, or prints no times, as one line and exit code 2."""

import stat

import benchmark_peers
import pytest

PEER = "RotorPy 3.0, 100 Hz"


def test_each_round_flies_ours_then_each_peer_for_our_time(monkeypatch):
    flown = []

    def fly(name, duration, peer_python):
        flown.append((name, duration))
        return {"simulated": 6.0 if name == benchmark_peers.OURS
                else duration, "wall": 1.0}
    monkeypatch.setattr(benchmark_peers, "_fly", fly)
    factors = benchmark_peers.measure(2, peer_python=None)
    names = list(benchmark_peers.FLIGHTS)
    assert flown == [(names[0], None), *((n, 6.0) for n in names[1:])] * 2
    assert all(f == [6.0, 6.0] for f in factors.values())


def test_the_ratio_is_the_median_of_the_rounds_ratios():
    """Ours 4, 8, 6 and the peer 2, 8, 2 (a drifting machine): the
    rounds' ratios 2, 1, 3 have median 2.00, while the medians' ratio
    would be 3."""
    factors = {name: [1.0, 1.0, 1.0] for name in benchmark_peers.FLIGHTS}
    factors[benchmark_peers.OURS] = [4.0, 8.0, 6.0]
    factors[PEER] = [2.0, 8.0, 2.0]
    rows = {line.split(" | ")[0].lstrip("| "): line
            for line in benchmark_peers.table(factors, 3).splitlines()
            if line.startswith("| ") and " | " in line}
    assert rows[PEER].endswith("| 2.0x | 2.00 |")
    assert rows[benchmark_peers.OURS].endswith("| 6.0x | - |")


@pytest.fixture
def broken_peer(tmp_path):
    """An interpreter without the peers: it fails as Python would."""
    python = tmp_path / "python"
    python.write_text("#!/bin/sh\necho \"ModuleNotFoundError: No module "
                      "named 'rotorpy'\" >&2\nexit 1\n")
    python.chmod(python.stat().st_mode | stat.S_IEXEC)
    return python


def test_a_peer_that_cannot_fly_is_named(broken_peer):
    with pytest.raises(RuntimeError) as error:
        benchmark_peers._fly(PEER, 6.0, broken_peer)
    assert str(error.value) == (
        f"{PEER}: ModuleNotFoundError: No module named 'rotorpy'")


def test_a_peer_that_prints_no_times_is_named(tmp_path):
    python = tmp_path / "python"
    python.write_text("#!/bin/sh\necho 'argv[0]='\n")
    python.chmod(python.stat().st_mode | stat.S_IEXEC)
    with pytest.raises(RuntimeError) as error:
        benchmark_peers._fly(PEER, 6.0, python)
    assert str(error.value) == (
        f"{PEER}: its last line is not a flight's times: argv[0]=")


def test_the_script_stops_in_one_line_when_a_peer_cannot_fly(
        broken_peer, monkeypatch, capsys):
    def ours_then_peers(name, duration, peer_python):
        if name == benchmark_peers.OURS:
            return {"simulated": 6.0, "wall": 1.0}
        return real(name, duration, peer_python)
    real = benchmark_peers._fly
    monkeypatch.setattr(benchmark_peers, "_fly", ours_then_peers)
    # the test's process keeps its cores
    monkeypatch.setattr(benchmark_peers.os, "sched_setaffinity",
                        lambda *args: None)
    assert benchmark_peers.main(
        ["--rounds", "1", "--peer-python", str(broken_peer)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == (f"benchmark_peers.py: {PEER}: "
                            "ModuleNotFoundError: No module named "
                            "'rotorpy'\n")
