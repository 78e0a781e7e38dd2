# The experiment of Section 5.3: hover at (0, 0, 0.4), ball thrown from
# (-1.5, -1.5, 1.0), batted on the plane z = 0.6 towards (0, 0, 0.6).
# Keys left out take the defaults of quadbat_drake/scenario/.
seed: 0
duration: 4.0
quadrotor:
  initial_position: [0.0, 0.0, 0.4]
  home_position: [0.0, 0.0, 0.4]
  mass: 0.68
ball:
  initial_position: [-1.5, -1.5, 1.0]
  # Makes the ball, with drag, descend through z = 0.6 at (0.20, 0.52)
  # 1.18 s after the throw (the paper's batting point and t_r). Computed by
  # shooting with the drag model: quadbat_drake.planning.ball_flight.
  # velocity_to_reach([-1.5, -1.5, 1.0], [0.20, 0.52, 0.6], 1.18, ball),
  # rounded to 0.1 mm/s; tests/test_scenario.py checks the crossing.
  initial_velocity: [1.5038, 1.7869, 5.5368]
  radius: 0.010
racket:
  radius: 0.065
  restitution: 0.7
batting:
  height: 0.6
  target: [0.0, 0.0, 0.6]
link:
  delay: 0.03
mocap:
  position_noise: 0.0005
controller:
  smith_predictor: true
