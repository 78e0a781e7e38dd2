# juggling.yaml with a livelier racket than the paper's (COR 0.85 at the
# centre, 0.7 at the rim): the racket meets the ball moving up at about
# 0.4 m/s (docs/juggling.md). juggle.py sets duration from --bats.
seed: 0
quadrotor:
  initial_position: [0.0, 0.0, 0.4]
  home_position: [0.0, 0.0, 0.4]
  mass: 0.68
ball:
  initial_position: [-1.0, -1.0, 1.0]
  # Crosses z = 0.6 descending at (0, 0) 1.0 s after the throw, 1.43 m
  # above the plane at its apex: velocity_to_reach([-1, -1, 1], [0, 0,
  # 0.6], 1.0, ball), rounded to 0.1 mm/s.
  initial_velocity: [1.0278, 1.0278, 4.5497]
  radius: 0.010
racket:
  radius: 0.065
  restitution: 0.85
  rim_restitution: 0.7
batting:
  height: 0.6
  target: [0.0, 0.0, 0.6]
juggling:
  enabled: true
  apex_height: 1.0
  batting_point: [0.0, 0.0]
link:
  delay: 0.03
mocap:
  position_noise: 0.0005
controller:
  smith_predictor: true
  # The feedforward one rotor time constant ahead, as in juggling.yaml.
  feedforward_lead: 0.025
smith:
  # Juggling's reference never rests between bats: the disturbance is
  # estimated in the hover before the throw and held on every axis. Made
  # throughout along the thrust, juggling's vertical strokes read as a
  # thrust error of 10 to 16 % (motor lag and the attitude loop, not
  # mass), which left the racket 0.17 m/s slow at some bats (docs/juggling.md).
  hold_disturbance_while_maneuvering: [true, true, true]
