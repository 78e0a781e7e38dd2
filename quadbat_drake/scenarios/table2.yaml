# Table 2 of the paper: the throw of Section 5.3 (paper_experiment.yaml)
# batted towards four targets x* on the plane z = 0.6. Each key is a named
# variant (load_scenario(..., variant=NAME); the scripts' --variant NAME):
# a scenario whose unlisted keys take the defaults of quadbat_drake/scenario/,
# which are the paper's experiment.
target_x_minus_1.0:
  batting: {height: 0.6, target: [-1.0, 0.0, 0.6]}
target_x_minus_0.5:
  batting: {height: 0.6, target: [-0.5, 0.0, 0.6]}
target_x_plus_0.5:
  batting: {height: 0.6, target: [0.5, 0.0, 0.6]}
target_x_plus_1.0:
  batting: {height: 0.6, target: [1.0, 0.0, 0.6]}
