# Passing (quadbat_drake/passing.py, docs/passing.md): two quadrotors 2 m
# apart along x, the paper's racket on each, real conditions, bat the
# ball to each other. The juggling scenario's vehicle, ball, link, mocap
# and controller (juggling.yaml); vehicle b flies from 2 m further along
# +x with a world drawn from a seed of its own. Keys left out take the
# defaults of quadbat_drake/scenario/.
seed: 0
quadrotor:
  initial_position: [0.0, 0.0, 0.4]
  home_position: [0.0, 0.0, 0.4]
  mass: 0.68
ball:
  initial_position: [1.0, -1.0, 1.0]
  # Crosses z = 0.6 descending at (0, 0), over vehicle a, 1.0 s after the
  # throw: juggling.yaml's throw mirrored in x, so that it comes to a
  # from b's side (a vehicle takes a ball flying towards it from the
  # other).
  initial_velocity: [-1.0278, 1.0278, 4.5497]
  radius: 0.010
racket:
  radius: 0.065
  restitution: 0.7
  rim_restitution: 0.5
batting:
  height: 0.6
  target: [0.0, 0.0, 0.6]
juggling:
  enabled: true
  # m above the batting plane: on development seeds 0 to 9, 1.0 m made
  # at most 2 passes and 2.0 m none (docs/passing.md), 1.5 m 50 in 9 runs
  apex_height: 1.5
passing:
  enabled: true
  separation: 2.0
  # Each vehicle bats 0.1 m beyond its home, away from the other: on
  # development seeds 0 to 9, 0 and 0.1 m made the 50 passes in 9 runs,
  # 0.2 m in 8 (docs/passing.md).
  batting_offset: 0.1
  min_separation: 1.0
  passes: 50
planner:
  # A return home after a bat may use 0.9 of the rotors' range (0.6
  # alone): it is flown only when the next bat cannot be. On development
  # seeds 0 to 9, 0.6 left most bats without a return and the runs made
  # a median of 1 pass; 0.9, 50 passes in 9 of 10 (docs/passing.md).
  return_effort: 0.9
link:
  delay: 0.03
mocap:
  position_noise: 0.0005
controller:
  smith_predictor: true
  feedforward_lead: 0.025
smith:
  hold_disturbance_while_maneuvering: [true, true, true]
