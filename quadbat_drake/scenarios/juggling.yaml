# Juggling (scripts/juggle.py): the paper's test bed, racket and real
# conditions, with the default model uncertainty; the ball is thrown once
# and batted again and again, each bat sending it 1 m above the batting plane and
# back down through it above home. Keys left out take the defaults of
# quadbat_drake/scenario/; juggle.py sets duration from --bats.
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
  # The paper's racket (Fig. 6). Each bat must give back the (1 - COR)
  # of the ball's energy it loses: the racket meets the ball moving up at
  # about 0.8 m/s (planning/juggling_stroke.py; juggling_lively.yaml
  # flies a livelier racket).
  restitution: 0.7
  rim_restitution: 0.5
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
  # The reference's thrust and attitude are sent one rotor time constant
  # ahead (quadrotor.motor_time_constant_down, 25 ms by default), so that
  # rotors lagging them fly the stroke's push and its bat on time: without
  # it the racket met the ball up to 0.16 m/s off its planned speed and
  # 5 cm off its planned height after the first, slanted, bat (docs/juggling.md).
  feedforward_lead: 0.025
smith:
  # Juggling's reference never rests between bats: the disturbance is
  # estimated in the hover before the throw and held on every axis. Made
  # throughout along the thrust, juggling's vertical strokes read as a
  # thrust error of 10 to 16 % (motor lag and the attitude loop, not
  # mass), which left the racket 0.17 m/s slow at some bats (docs/juggling.md).
  hold_disturbance_while_maneuvering: [true, true, true]
