# The paper's experiment (paper_experiment.yaml) with the true state fed
# back: no motion capture and no radio delay; the ball tracker's
# prediction is the true ball's. The Smith predictor stays, at the
# stabiliser's own 2 ms sampling, for its disturbance estimate (the wind
# the model does not know). The controller's checks of the batting
# maneuver use it.
mocap:
  enabled: false
link:
  delay: 0.0
controller:
  smith_predictor: true
