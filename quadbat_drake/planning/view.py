"""What the planners read of a scenario, and nothing more: the sections
of the vehicle, ball and racket the ground station believes, the task,
the planner's and the controller's settings, the link's rate, the
juggling task and the passing one. A Scenario (its believed view,
schema.believed) is one; a scenario of several vehicles gives each
vehicle's planner its own (passing_diagram.vehicle_scenarios)."""

from typing import Protocol

from quadbat_drake.scenario import (
    BallParams,
    BattingParams,
    ControllerParams,
    JugglingParams,
    LinkParams,
    PassingParams,
    PlannerParams,
    QuadrotorParams,
    RacketParams,
)


class PlanningView(Protocol):
    """The sections a planner reads (structural: any object with them)."""
    quadrotor: QuadrotorParams  # the model's vehicle
    ball: BallParams  # the model's ball
    racket: RacketParams  # the model's racket
    batting: BattingParams  # the task: batting plane, target, apex
    juggling: JugglingParams  # the juggling task (enabled or not)
    passing: PassingParams  # two vehicles passing the ball (or not)
    planner: PlannerParams  # the planner's choices and tuning
    controller: ControllerParams  # the limits its plans must keep
    link: LinkParams  # the ground station's rate (link.rate)
