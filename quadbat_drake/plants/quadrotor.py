"""The world's quadrotor: the plant that `QuadrotorParams.dynamics` asks
for. Both have the ports `control` -> `state`, `rotor_thrusts` and a
`set_initial_state(context, state)`; both default to hover at
`initial_position` with the rotors at hover thrust."""

from pydrake.systems.framework import System

from quadbat_drake.plants.quadrotor_plant import QuadrotorPlant
from quadbat_drake.plants.rigid_body_quadrotor import RigidBodyQuadrotor
from quadbat_drake.scenario import QuadrotorParams, RacketParams


def make_quadrotor(params: QuadrotorParams,
                   racket: RacketParams | None = None) -> System:
    """RigidBodyQuadrotor (with the frame of `racket`, if given) for
    dynamics "rigid_body", QuadrotorPlant (Eq. 2) for "paper"."""
    if params.dynamics == "rigid_body":
        return RigidBodyQuadrotor(params, racket)
    if params.dynamics == "paper":
        return QuadrotorPlant(params)
    raise ValueError(f"quadrotor.dynamics: unknown {params.dynamics!r}")
