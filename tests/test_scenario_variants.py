"""Named variants of a scenario file (Drake's child_name), --set KEY=VALUE
overrides, and the renamed Table 2 files (quadbat_drake/scenario/loading.py,
quadbat_drake/cli.py)."""

import json

import pytest
from helpers import run_script

from quadbat_drake.scenario import (
    DEFAULT_SCENARIO_PATH,
    ScenarioError,
    load_scenario,
    scenario_from_yaml,
    scenario_to_dict,
    variants,
)

SCENARIOS = DEFAULT_SCENARIO_PATH.parent
TABLE_2 = SCENARIOS / "table2.yaml"

VARIANTS = """
slow: {ball: {radius: 0.02}}
fast: {ball: {radius: 0.03}, seed: 4}
"""


def test_a_variant_is_a_scenario_of_its_own():
    """Each child of the root is a whole scenario over the defaults: its
    keys set, the others the defaults'."""
    fast = scenario_from_yaml(VARIANTS, variant="fast")
    assert (fast.ball.radius, fast.seed) == (0.03, 4)
    slow = scenario_from_yaml(VARIANTS, variant="slow")
    assert (slow.ball.radius, slow.seed) == (0.02, 0)


def test_variants_lists_them_in_file_order():
    assert variants(TABLE_2) == ["target_x_minus_1.0", "target_x_minus_0.5",
                                 "target_x_plus_0.5", "target_x_plus_1.0"]
    assert variants(DEFAULT_SCENARIO_PATH) == []


@pytest.mark.parametrize("text, variant, message", [
    (VARIANTS, "medium", "<string>: no variant 'medium' (its variants: "
     "slow, fast)"),
    (VARIANTS, None, "<string>: a file of named variants (slow, fast): "
     "choose one (--variant)"),
    ("seed: 1\n", "slow", "<string>: no variant 'slow' (its variants: "
     "none)"),
    ("slow: {ball: {radius: -1}}\n", "slow",
     "ball.radius: must be positive, got -1.0"),
])
def test_a_wrong_variant_is_one_line_naming_it(text, variant, message):
    with pytest.raises(ScenarioError) as error:
        scenario_from_yaml(text, variant=variant)
    assert str(error.value) == message


def test_a_misspelt_section_is_not_a_variant():
    """A scenario whose one section is misspelt reads as a scenario with
    an unknown key, not as a file of variants."""
    with pytest.raises(ScenarioError) as error:
        scenario_from_yaml("qadrotor: {mass: 0.7}\n")
    assert str(error.value).startswith("qadrotor: unknown key (known keys: "
                                       "seed, duration, quadrotor,")


def test_an_override_sets_one_value_over_the_file():
    scenario = load_scenario(overrides=("batting.target=[-1.0, 0.0, 0.6]",
                                        "seed=7", "ball.release_time=0"))
    assert scenario.batting.target == [-1.0, 0.0, 0.6]
    assert (scenario.seed, scenario.ball.release_time) == (7, 0)
    assert scenario.ball.radius == load_scenario().ball.radius


def test_an_override_applies_to_the_variant():
    scenario = scenario_from_yaml(VARIANTS, variant="fast",
                                  overrides=("ball.mass=0.01",))
    assert (scenario.ball.radius, scenario.ball.mass) == (0.03, 0.01)


def test_an_override_makes_a_new_section():
    scenario = scenario_from_yaml("seed: 1\n",
                                  overrides=("model.ball.mass=0.005",))
    assert scenario.model.ball.mass == 0.005


@pytest.mark.parametrize("setting, message", [
    ("ball.radius", "--set ball.radius: expected KEY=VALUE, KEY a dotted "
     "path such as ball.radius"),
    ("=1", "--set =1: expected KEY=VALUE, KEY a dotted path such as "
     "ball.radius"),
    ("ball..radius=1", "--set ball..radius=1: expected KEY=VALUE, KEY a "
     "dotted path such as ball.radius"),
    ("ball.radius.x=1", "--set ball.radius.x=1: ball.radius is not a "
     "section"),
    ("ball.radius=big", "ball.radius: expected a number, got 'big'"),
    ("ball.size=1", "ball.size: unknown key (known keys: initial_position, "
     "initial_velocity, release_time, radius, mass, drag_coefficient, "
     "air_density, drag_law)"),
    ("ball.radius=[1", "--set ball.radius=[1: invalid YAML at line 1: "
     "while parsing a flow sequence, expected ',' or ']', but got "
     "'<stream end>'"),
    ("ball.radius=-0.01", "ball.radius: must be positive, got -0.01"),
])
def test_a_bad_override_is_one_line_naming_it(setting, message):
    with pytest.raises(ScenarioError) as error:
        load_scenario(overrides=(setting,))
    assert str(error.value) == message


@pytest.mark.parametrize("variant", variants(TABLE_2))
def test_a_renamed_file_still_loads_with_a_notice(variant, capsys):
    """The Table 2 files of before load as table2.yaml's variants, with a
    one-line notice on stderr."""
    old = SCENARIOS / variant.replace("target", "table2_target")
    old = old.with_name(old.name + ".yaml")
    assert not old.exists()
    loaded = load_scenario(old)
    notice = capsys.readouterr().err
    assert notice == f"notice: {old} is now table2.yaml --variant {variant}\n"
    assert scenario_to_dict(loaded) == scenario_to_dict(
        load_scenario(TABLE_2, variant=variant))


def test_scripts_take_variant_and_set(tmp_path):
    """simulate_batting.py flies a variant with an override; its outputs
    go to outputs/<file>_<variant>/ unless told, and metrics.json holds
    the values flown."""
    run = run_script("simulate_batting.py", "--config", str(TABLE_2),
                     "--variant", "target_x_plus_1.0", "--set",
                     "duration=0.5", "--set", "ball.release_time=0",
                     "--no-plots", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    metrics = json.loads((tmp_path / "outputs" / "table2_target_x_plus_1.0"
                          / "metrics.json").read_text())
    assert metrics["scenario"]["batting"]["target"] == [1.0, 0.0, 0.6]
    assert metrics["scenario"]["duration"] == 0.5


@pytest.mark.parametrize("args, message", [
    (("--variant", "nope"), "simulate_batting.py: {config}: no variant "
     "'nope' (its variants: none)"),
    (("--set", "ball.radius"), "simulate_batting.py: --set ball.radius: "
     "expected KEY=VALUE, KEY a dotted path such as ball.radius"),
])
def test_a_bad_variant_or_override_is_exit_2(tmp_path, args, message):
    run = run_script("simulate_batting.py", *args, cwd=tmp_path)
    assert run.returncode == 2
    assert run.stderr == message.format(config=DEFAULT_SCENARIO_PATH) + "\n"
