# The paper's experiment (paper_experiment.yaml) with the true state fed
# back: no motion capture, no radio delay, no Smith predictor. The
# controller's checks of the batting maneuver use it.
mocap:
  enabled: false
link:
  delay: 0.0
controller:
  smith_predictor: false
