"""Shared by the juggling tests (test_juggling*.py,
test_ball_tracker_learn_drag.py, test_batting_plan_apex.py): the
juggling scenario (scenarios/juggling.yaml), its batting height, the
apex it asks for and the learner's aim gain."""

from quadbat_drake.scenario import DEFAULT_SCENARIO_PATH, load_scenario


JUGGLING_PATH = DEFAULT_SCENARIO_PATH.with_name("juggling.yaml")
SCENARIO = load_scenario(JUGGLING_PATH)
HEIGHT = SCENARIO.batting.height  # m, 0.6
APEX = SCENARIO.juggling.apex_height  # m, 1.0
GAIN = SCENARIO.juggling.aim_gain  # 0.3
