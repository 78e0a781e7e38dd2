"""The controller interface (control/controllers.py): a third strategy,
a hover controller written here (its section, its systems), registered
and flown through it, without a change to any other file."""

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.systems.framework import BasicVector, LeafSystem

from quadbat_drake.control.attitude_stabilizer import (
    AttitudeGains,
    PdAttitudeStabilizer,
)
from quadbat_drake.control.controllers import (
    ControllerParams,
    controller_kinds,
    register_controller,
)
from quadbat_drake.diagram import connections, subsystem
from quadbat_drake.quadrotor_model import hover_thrust
from quadbat_drake.scenario import kinds
from quadbat_drake.scenario import (
    GRAVITY,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_from_yaml,
    validate,
    with_controller,
)
from quadbat_drake.scenario.rules import POSITIVE, checked
from quadbat_drake.signals import Command, QuadrotorState, size, zeros
from quadbat_drake.simulation import BattingSimulation


class HoverController(LeafSystem):
    """Holds the estimated quadrotor at its home position: a PID law on
    the position error, as thrust and attitude set-point, sampled at the
    link's rate (the least a ground-station controller does; the integral
    takes out the drawn world's thrust and wind biases).

    .. pydrake_system::

        name: HoverController
        input_ports:
        - quadrotor_state
        output_ports:
        - command
    """

    def __init__(self, scenario, kp, kd, ki):
        """PID gains `kp`, `kd`, `ki` (1/s^2, 1/s, 1/s^3) per unit mass."""
        super().__init__()
        self._gains = kp, kd, ki
        self._mass = scenario.quadrotor.mass
        self._home = np.asarray(scenario.quadrotor.home_position)
        self._state = self.DeclareVectorInputPort("quadrotor_state",
                                                  size(QuadrotorState))
        hover = zeros(Command)
        hover.U1 = hover_thrust(scenario.quadrotor)
        self._period = 1.0 / scenario.link.rate
        command = self.DeclareDiscreteState(BasicVector(hover[:]))
        self._integral = self.DeclareDiscreteState(3)  # m s
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("command", command)

    def _update(self, context, state):
        x = QuadrotorState(self._state.Eval(context))
        error = self._home - [x.x, x.y, x.z]
        integral = (context.get_discrete_state(self._integral).value()
                    + error * self._period)
        state.set_value(self._integral, integral)
        kp, kd, ki = self._gains
        a = (kp * error + ki * integral
             - kd * np.array([x.x_dot, x.y_dot, x.z_dot]))
        command = zeros(Command)
        command.U1 = self._mass * (GRAVITY + a[2])
        command.phi = -a[1] / GRAVITY  # Z-Y-X angles, small, yaw zero
        command.theta = a[0] / GRAVITY
        state.set_value(0, command[:])


@dataclass
class HoverParams(ControllerParams):
    """The hover controller's section: its position gains, and the paper's
    stabiliser on board with gains of its own."""
    kp: float = checked(9.0, POSITIVE)  # 1/s^2
    kd: float = 5.0  # 1/s
    ki: float = 6.0  # 1/s^3
    attitude_kp: float = 20.0  # 1/s
    attitude_kd: float = 40.0  # 1/s

    def add_ground(self, builder, scenario, estimates):
        hover = builder.AddNamedSystem("hover", HoverController(
            scenario, self.kp, self.kd, self.ki))
        builder.Connect(estimates.quadrotor_state,
                        hover.GetInputPort("quadrotor_state"))
        return {"command": hover.GetOutputPort("command")}

    def add_on_board(self, builder, scenario):
        gains = AttitudeGains(kp=(self.attitude_kp,) * 3,
                              kd=(self.attitude_kd,) * 3)
        stabilizer = builder.AddNamedSystem(
            "stabilizer", PdAttitudeStabilizer(scenario.quadrotor, gains,
                                               rate=self.stabilizer_rate))
        return (stabilizer.GetInputPort("command"),
                stabilizer.GetInputPort("quadrotor_state"),
                stabilizer.GetOutputPort("control"))


@pytest.fixture
def hover_kind(monkeypatch):
    """The kind "hover", registered for the test only."""
    monkeypatch.setattr(kinds, "_REGISTERED", dict(kinds._REGISTERED))
    register_controller("hover")(HoverParams)
    return "hover"


def test_an_unknown_kind_is_refused_naming_the_registered_ones(hover_kind):
    assert controller_kinds() == ("subspace_lqr", "geometric", "hover")
    with pytest.raises(ScenarioError, match=(
            r"^controller.kind: must be one of subspace_lqr, geometric, "
            r"hover, got 'lqr'$")):
        scenario_from_yaml("controller:\n  kind: lqr\n")


def test_a_registered_section_is_read_and_checked(hover_kind):
    """Its keys, its defaults, its rules and every kind's keys; another
    kind's keys are refused naming the kind."""
    scenario = scenario_from_yaml(
        "controller:\n  kind: hover\n  kp: 4\n  smith_predictor: false\n")
    assert type(scenario.controller) is HoverParams
    assert (scenario.controller.kp, scenario.controller.kd) == (4.0, 5.0)
    assert scenario.controller.smith_predictor is False
    assert scenario.controller.max_tilt == Scenario().controller.max_tilt
    with pytest.raises(ScenarioError, match=(
            r"^controller.kp: must be positive, got -1.0$")):
        scenario_from_yaml("controller:\n  kind: hover\n  kp: -1.0\n")
    with pytest.raises(ScenarioError, match=(
            r"^controller.q_diagonal: unknown key for controller.kind hover, "
            r"a key of subspace_lqr \(its keys: kind, ")):
        scenario_from_yaml("controller:\n  kind: hover\n"
                           "  q_diagonal: [1, 1, 1, 1, 1, 1]\n")


def test_a_section_in_code_is_checked_as_in_yaml(hover_kind):
    scenario = with_controller(load_scenario(), "hover", kp=-1.0)
    with pytest.raises(ScenarioError, match=(
            r"^controller.kp: must be positive, got -1.0$")):
        validate(scenario)
    wrong = dataclasses.replace(load_scenario().controller, kind="hover")
    with pytest.raises(ScenarioError, match=(
            r"^controller.kind: 'hover' is not the kind of its section, a "
            r"SubspaceLqrParams \('subspace_lqr'\)")):
        validate(dataclasses.replace(load_scenario(), controller=wrong))


def test_another_packages_kind_is_found_through_its_entry_point(monkeypatch):
    """A kind no module here registers is loaded through the entry point
    of ENTRY_POINTS named after it (an installed package's)."""

    class EntryPoint:  # importlib.metadata.EntryPoint's part used
        name = "hover"

        def load(self):
            register_controller("hover")(HoverParams)

    monkeypatch.setattr(kinds, "_REGISTERED", dict(kinds._REGISTERED))
    monkeypatch.setattr(kinds, "_plugins", lambda: {"hover": EntryPoint()})
    assert "hover" in controller_kinds()
    scenario = scenario_from_yaml("controller:\n  kind: hover\n")
    assert type(scenario.controller) is HoverParams


def test_a_registered_controller_flies_in_the_stations(hover_kind):
    """Under the default conditions (real sensing, the 30 ms link, a
    drawn world) the hover controller's command crosses the link to the
    paper's stabiliser, and it holds the quadrotor within 5 cm of home
    over the hover before the release (2 s; measured 0.037 m at most,
    the drawn rotors' extra thrust lifting it before the integral takes
    it out). Its ground part sees the
    estimator's state, as the paper's planner does."""
    scenario = with_controller(load_scenario(), hover_kind)
    simulation = BattingSimulation(scenario)
    wiring = connections(simulation.diagram)
    assert wiring[("ground_station::hover", "quadrotor_state")] == (
        "ground_station::estimator", "estimated_state")
    assert wiring[("radio_link", "u")] == ("ground_station::hover",
                                           "command")
    assert wiring[("on_board::stabilizer", "command")] == (
        "radio_link", "delayed_u")
    assert isinstance(subsystem(simulation.diagram,
                                "ground_station::hover"), HoverController)
    simulation.start()
    assert simulation.advance(scenario.ball.release_time) is None
    logs = simulation.drain_logs()
    assert "reference" not in logs  # the hover controller has none
    offset = (logs["quadrotor_state"][:, :3]
              - scenario.quadrotor.home_position)
    assert np.abs(offset).max() <= 0.05
    # Its commands, as the log sampled them, are its PID law's.
    assert np.ptp(logs["command"][:, 0]) > 0.0
