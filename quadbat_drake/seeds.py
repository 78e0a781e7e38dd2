"""The development and the evaluation seeds, declared once.

Development seeds are for the tests, tuning and diagnosis; evaluation
seeds are for the published figures: a script writes its block of
docs/results.md (``--update-docs``) only from evaluation seeds
(cli.check_seed_options, cli.check_publishable_campaign). The evaluation
seeds below were drawn with ``secrets.randbelow`` and no run was flown
on them before the figures they give were written. A seed a case was
fixed or tuned on, or whose flights were looked at before a change, is a
development seed from then on: add it to the development seeds and draw
a new evaluation seed.
"""

# monte_carlo.py --seed. 0 was the campaign published until 2026-12-24,
# whose cases 12, 18, 76, 114 and 197 were fixed on it; 1 the declared
# development campaign; 77 issue 31's held-out campaign, on which the
# replan gate (planner.replan_effort) was then found and tuned; 6070 the
# first draw of an evaluation campaign, whose first 4 cases a smoke test
# of monte_carlo.py showed; 4216 the evaluation campaign published at
# commit bd365a8, seen before the motor-lag lead (controller.
# feedforward_lead) was chosen on campaign 77, then flown to check the
# in-time return (batting_plan.plan_return). 4897 was drawn after.
DEVELOPMENT_CAMPAIGNS = frozenset({0, 1, 77, 4216, 6070})
EVALUATION_CAMPAIGN = 4897

# The single-throw studies' seeds (evaluate_accuracy.py, smith_ablation.py,
# sensitivity.py): --seeds of them from --first-seed on. 0 to 19 were the
# development seeds and 100 to 119 those published until 2026-12-24, of
# which 102 was used in development: all below 1000 are development seeds
# (the scenario files' own seeds among them). 74608 to 74627 are those
# published at commit bd365a8, seen before the motor-lag lead. 71510 was
# drawn after.
DEVELOPMENT_SEEDS = (range(0, 1000), range(74608, 74628))
EVALUATION_FIRST_SEED = 71510

# The juggling studies' seeds (evaluate_juggling.py, juggling_limit.py,
# benchmark_juggling.py): from 0 until 2026-12-24, of which 0 and 2 were
# used in development; all are among the development seeds above. 3504
# was drawn after, for juggling alone.
JUGGLING_EVALUATION_FIRST_SEED = 3504

# The passing study's seeds (evaluate_passing.py): passing.yaml's seeds 0
# to 9 are the development seeds its batting offset, apex and return
# effort were chosen on; 14239 to 14248 were the first evaluation's, seen
# before the learner was made to learn from its own vehicle's bats only;
# 92188 to 92197 those published at commit 987139a, seen before the
# vehicles planned their next bat at once and kept clear of each other's
# plans; 14312 to 14321 those published at commit cc4230e, seen before
# the geometric controller passed and the farthest return flew when none
# keeps clear; 64116 to 64125 those published at commit 90859c5, seen
# before segment two was kept clear of the other's plan (64121's breach
# was diagnosed on it); 38874 to 38883 those published at commits 6ade2dd
# and 898c695, seen before the separation guard (passing.guard); 64002
# to 64011 those published at commit 561d7fc, seen before the guard's
# margin was set to 0 (64011 was flown again with the guard off, 64002
# alone on one core). 83205 was drawn after.
DEVELOPMENT_SEEDS = (*DEVELOPMENT_SEEDS, range(14239, 14249),
                     range(92188, 92198), range(14312, 14322),
                     range(64116, 64126), range(38874, 38884),
                     range(64002, 64012))
PASSING_EVALUATION_FIRST_SEED = 83205


def is_development_campaign(seed: int) -> bool:
    """Whether campaign `seed` is a development campaign."""
    return seed in DEVELOPMENT_CAMPAIGNS


def development_seeds(first: int, count: int) -> list[int]:
    """The development seeds among `count` seeds from `first` on."""
    return [s for s in range(first, first + count)
            if any(s in seeds for seeds in DEVELOPMENT_SEEDS)]
