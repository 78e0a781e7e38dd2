"""How low a COR the rotors can juggle (juggling_limits.py) and the
script that measures the lowest juggled (scripts/juggling_limit.py)."""

import json

import numpy as np
import pytest
from helpers import assert_user_error, run_script

from quadbat_drake.planning.effort import EffortLimits
from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    GRAVITY,
    load_scenario,
    model_values,
)
from quadbat_drake.studies.juggling_limits import (
    RIM_RATIO,
    band_bound,
    periodic_bat,
    periodic_effort,
    stroke_bound,
    with_racket,
)

SCENARIO = load_scenario(DEFAULT_SCENARIO_PATH.with_name("juggling.yaml"))


def test_the_band_bound_is_the_bang_bang_racket_speed():
    """At the band's bound the racket must move up at the bang-bang
    stroke's top speed, a_down a_up P / (2 (a_down + a_up)), with the
    band's -8.0 and +23.7 m/s^2 (1e-6 relative); for a 1 m apex that is
    a COR of about 0.25 (the issue's estimate)."""
    bound = band_bound(SCENARIO, 1.0)
    terminal, period = periodic_bat(SCENARIO, 1.0, bound)
    q = SCENARIO.quadrotor
    limits = EffortLimits.of(q, SCENARIO.controller)
    down = GRAVITY - 4 * limits.low / q.mass
    up = 4 * limits.high / q.mass - GRAVITY
    assert (down, up) == pytest.approx((8.0, 23.7), abs=0.1)
    fastest = down * up * period / (2 * (down + up))
    assert terminal.racket_velocity[2] == pytest.approx(fastest, rel=1e-6)
    assert bound == pytest.approx(0.25, abs=0.01)


@pytest.mark.parametrize("apex", [0.5, 1.0, 1.5])
def test_the_stroke_bound_is_where_the_periodic_stroke_leaves_the_band(apex):
    """The periodic stroke's effort is at most 1 at the stroke family's
    bound and above 1 just below it; the smoother family needs a livelier
    racket than the band's bang-bang one, and reaches below the paper's
    rim (0.5)."""
    bound = stroke_bound(SCENARIO, apex)
    assert periodic_effort(SCENARIO, apex, bound) <= 1.0
    assert periodic_effort(SCENARIO, apex, bound - 0.005) > 1.0
    assert band_bound(SCENARIO, apex) < bound < 0.5


def test_a_studied_racket_is_the_world_and_the_model():
    """with_racket sets the centre's COR and RIM_RATIO times it at the rim
    in the world and in the model (a racket measured before it is
    flown): the model believes it, not the default one."""
    flown = with_racket(SCENARIO, 0.42)
    assert (flown.racket.restitution, flown.racket.rim_restitution) == (
        0.42, pytest.approx(0.42 * RIM_RATIO))
    believed = model_values(flown)["racket"]
    assert believed == {"restitution": 0.42,
                        "rim_restitution": pytest.approx(0.42 * RIM_RATIO)}


def test_the_limit_script_flies_the_high_cor_and_writes_its_table(tmp_path):
    """One seed, one bat, a resolution wider than the interval: the script
    flies only --high, learning on and off, streams each run (learning as
    asked, the world drawn around the racket flown, the model believing
    it) and prints each limit row with the stroke's bound below, not
    flown."""
    out = tmp_path / "limit"
    proc = run_script("juggling_limit.py", "--apexes", "1", "--seeds", "1",
                      "--first-seed", "0", "--min-made", "1", "--bats", "1",
                      "--resolution",
                      "0.45", "--workers", "1", "--output-dir", str(out),
                      cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    bound = stroke_bound(SCENARIO, 1.0)
    band = band_bound(SCENARIO, 1.0)
    for mode, learning in (("on", True), ("off", False)):
        runs = (out / "apex_1" / f"learning_{mode}" / "cor_0.700"
                / "runs.jsonl").read_text()
        records = [json.loads(line) for line in runs.splitlines()]
        assert len(records) == 1 and records[0]["consecutive_bats"] == 1
        assert records[0]["learning"] is learning
        assert records[0]["model"]["racket"]["restitution"] == 0.7
        assert records[0]["world"]["racket"]["restitution"] != 0.7
        assert (f"| 1 | {mode} | 0.700 | {bound:.3f} (the stroke's bound, "
                f"not flown) | {bound:.3f} | {band:.3f} |") in proc.stdout
        assert f"| 1 | {mode} | 0.700 | 1 of 1 | 1 |" in proc.stdout
        assert [p.name for p in (out / "apex_1" / f"learning_{mode}")
                .iterdir()] == ["cor_0.700"]
    assert np.isfinite(bound)


@pytest.mark.parametrize("args, expected", [
    (("--config", str(DEFAULT_SCENARIO_PATH)),
     ("juggling.enabled is false",)),
    (("--apexes", "0.2"), ("--apexes: must exceed the toss's height "
                            "(0.3 m), got 0.2",)),
    (("--min-made", "6"), ("--min-made: must be from 1 to --seeds (5), "
                           "got 6",)),
    (("--high", "1.5"), ("--high: must be in (0, 1], got 1.5",)),
    (("--resolution", "0.001"), ("--resolution: must be at least",)),
    (("--seeds", "0"), ("--seeds: must be at least 1, got 0",)),
    (("--learning", "maybe"), ("--learning: invalid choice: 'maybe'",)),
])
def test_the_limit_script_bad_input(tmp_path, args, expected):
    out = tmp_path / "out"
    proc = run_script("juggling_limit.py", *args, "--output-dir", str(out),
                      cwd=tmp_path)
    assert_user_error(proc, "juggling_limit.py", expected, out, tmp_path)
