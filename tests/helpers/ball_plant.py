"""Shared by the tests of BallPlant (test_ball_plant*.py): balls with and
without drag, quadrotor states, a BallPlant beside a still racket, and
simulating it."""

from dataclasses import dataclass

import numpy as np
from helpers import GRAVITY_VECTOR
from pydrake.systems.analysis import Simulator

from quadbat_drake.plants.ball_plant import BallPlant
from quadbat_drake.scenario import BallParams
from quadbat_drake.signals import BALL_POSITION, BALL_VELOCITY, Impact


ACCURACY = 1e-8  # Simulator accuracy for the physics checks
HOVER = np.array([0.0, 0.0, 0.4])  # m, quadrotor CoM in the impact tests


def _ball(**kwargs) -> BallParams:
    """BallParams thrown at t = 0: released at once, not held at rest."""
    return BallParams(**{"release_time": 0.0, **kwargs})


def _no_drag(**kwargs) -> BallParams:
    return _ball(drag_coefficient=0.0, **kwargs)


def _quadrotor_state(position=HOVER, angles=(0.0, 0.0, 0.0),
                     velocity=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    return np.array([*position, *angles, *velocity, *rates], dtype=float)


@dataclass
class _Rig:
    """The system to simulate, the BallPlant in it, the plant's context and
    the root context."""
    system: object
    plant: BallPlant
    context: object
    root: object


def _still(ball, racket, quadrotor_state):
    """BallPlant alone, the racket held still by FixValue."""
    plant = BallPlant(ball, racket)
    context = plant.CreateDefaultContext()
    plant.GetInputPort("quadrotor_state").FixValue(context, quadrotor_state)
    return _Rig(plant, plant, context, context)


def _simulate(system, root_context, t_final, accuracy=ACCURACY):
    """Runs a Simulator to t_final. Drake needs the accuracy in the context:
    without it the first witness trigger raises ("accuracy is not set in
    the context"), since the isolation window is derived from it."""
    simulator = Simulator(system, root_context)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    root_context.SetAccuracy(accuracy)
    simulator.AdvanceTo(t_final)
    return simulator


def _run(rig, position, velocity, t_final, accuracy=ACCURACY):
    """Throws the ball from `position` with `velocity` at t = 0; returns its
    position, velocity and impact record at t_final."""
    rig.plant.set_initial_state(rig.context, position, velocity)
    _simulate(rig.system, rig.root, t_final, accuracy)
    state = rig.plant.state_port.Eval(rig.context)
    return (state[BALL_POSITION], state[BALL_VELOCITY],
            Impact(rig.plant.impact_port.Eval(rig.context)))


def _parabola(position, velocity, t):
    p0, v0 = np.asarray(position, float), np.asarray(velocity, float)
    return p0 + v0 * t + 0.5 * GRAVITY_VECTOR * t**2, v0 + GRAVITY_VECTOR * t
