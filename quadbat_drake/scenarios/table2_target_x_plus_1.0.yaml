# Table 2 of the paper: the throw of Section 5.3 (paper_experiment.yaml),
# batted towards x* = 1.0 m on the plane z = 0.6. Unlisted keys take the
# defaults of quadbat_drake/scenario.py, which are the paper's experiment.
batting:
  height: 0.6
  target: [1.0, 0.0, 0.6]
