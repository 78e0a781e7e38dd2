"""The control strategies a batting diagram can fly (controller.kind), and
what a strategy must give the diagram.

A strategy is the dataclass of its controller: section, a
ControllerParams (scenario/control.py) holding its own parameters,
registered under its kind with `@register_controller(kind)`
(scenario/kinds.py). Its two methods build its part on the ground
station and its part on board, with the radio link between them:

- `add_ground(builder, scenario, estimates)` adds its ground-station
  systems to the ground station's `builder`, acting on `estimates` (an
  Estimates of output ports), and returns a dict of the output ports the
  station exports under those names: "command" (the Command layout,
  signals.py, sampled at link.rate: what crosses the radio link), and
  any of the monitored signals of diagram.LOGGED ("reference",
  "feedforward", "desired_state", "predicted_state", "disturbance") it
  has, which the diagram logs. A system named "planner" whose
  `planner_state(context)` gives a PlannerState
  (planning/batting_planner.py) makes the run's metrics (the planned
  bat, planning failures and compute).
- `add_on_board(builder, scenario)` adds its on-board systems to the
  on-board station's `builder` and returns the (command input port,
  quadrotor_state input port, control output port): the Command as the
  link delivers it, the vehicle's own QuadrotorState (its IMU and
  attitude estimate, taken as exact), and [U1, U2, U3, U4] (N, N m) to
  the rotors' mixer.

The built-in strategies are "subspace_lqr" (the paper's,
control/subspace_lqr.py) and "geometric" (control/geometric.py);
docs/controllers.md shows adding one.
"""

import dataclasses

from pydrake.systems.framework import OutputPort

from quadbat_drake.scenario import ControllerParams
from quadbat_drake.scenario.kinds import controller_kinds, register_controller

# The names a strategy's module needs, handed on from the scenario's.
__all__ = ["ControllerParams", "Estimates", "controller_kinds", "kinds_from",
           "register_controller"]


@dataclasses.dataclass(frozen=True)
class Estimates:
    """The ground station's estimates a strategy acts on: output ports."""
    quadrotor_state: OutputPort  # QuadrotorState: estimated (perfect: true)
    # s, capture time of the mocap frame behind quadrotor_state (None with
    # perfect sensing)
    measurement_time: OutputPort | None
    ball_estimate: OutputPort  # BallEstimate
    prediction: OutputPort  # Prediction: the ball through the batting plane
    restitution: OutputPort  # RestitutionEstimate: the racket's COR


def kinds_from(text: str, option: str) -> list[str]:
    """The controller kinds of a script's comma-separated `text`; raises
    ValueError naming `option` for an unknown or repeated kind."""
    kinds = text.split(",")
    for kind in kinds:
        if kind not in controller_kinds():
            raise ValueError(f"{option}: {kind!r} is not a controller kind "
                             f"({', '.join(controller_kinds())})")
    if len(set(kinds)) != len(kinds):
        raise ValueError(f"{option}: a kind is given twice")
    return kinds
