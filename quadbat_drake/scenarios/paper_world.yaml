# The paper's experiment (paper_experiment.yaml) in the world the
# controller believes: Eq. 2's quadrotor (Euler rates taken as body rates)
# and every parameter at its nominal value, the model's (no uncertainty
# draw). The comparison for the rigid-body world under model error.
quadrotor:
  dynamics: paper
uncertainty:
  scale: 0.0
