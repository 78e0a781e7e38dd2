# Named variants of passing.yaml (--config
# quadbat_drake/scenarios/passing_variants.yaml --variant NAME; docs/
# passing.md): paper_racket is passing.yaml's scenario (its comments say
# why each value), each other variant moves one thing of it. A variant
# restates whole each section it changes: a YAML merge key (<<) replaces
# a section, not its keys. tests/test_passing_world.py checks that
# paper_racket is passing.yaml.
paper_racket: &passing
  seed: 0
  quadrotor:
    initial_position: [0.0, 0.0, 0.4]
    home_position: [0.0, 0.0, 0.4]
    mass: 0.68
  ball:
    initial_position: [1.0, -1.0, 1.0]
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
    apex_height: 1.5
  passing:
    enabled: true
    separation: 2.0
    batting_offset: 0.1
    min_separation: 1.0
    passes: 50
  planner:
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
separation_1.5:
  <<: *passing
  passing: {enabled: true, separation: 1.5, batting_offset: 0.1,
            min_separation: 1.0, passes: 50}
separation_3.0:
  <<: *passing
  passing: {enabled: true, separation: 3.0, batting_offset: 0.1,
            min_separation: 1.0, passes: 50}
apex_1.0:
  <<: *passing
  juggling: {enabled: true, apex_height: 1.0}
apex_2.0:
  <<: *passing
  juggling: {enabled: true, apex_height: 2.0}
lively_racket:
  <<: *passing
  racket: {radius: 0.065, restitution: 0.85, rim_restitution: 0.8}
geometric:
  <<: *passing
  controller: {kind: geometric, smith_predictor: true,
               feedforward_lead: 0.025}
