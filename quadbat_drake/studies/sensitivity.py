"""The sensitivity study: the world moved off the model one parameter at a
time (the model pinned at the nominal values, the uncertainty draw off),
then every parameter drawn together (and all but the COR, which one bat
cannot learn), and what one run of it measured: run i of the study and
its record, for the runner (runner.run_records)."""

import dataclasses
from typing import Iterator

import numpy as np

from quadbat_drake.metrics import compute_metrics
from quadbat_drake.scenario import (
    Scenario, believed, model_values, with_model_pinned)
from quadbat_drake.signals import Prediction
from quadbat_drake.simulation import fly_shared
from quadbat_drake.studies.runner import error_failure
from quadbat_drake.world import draw_world, world_values

FACTORS = (0.8, 0.9, 1.1, 1.2)  # world value over the model's
EXTRA = {"ball drag coefficient": (1.3,)}  # drag 30 % above the model
SPREAD_TIME = 0.4  # s after the release (the paper: about 5 cm then)
DRAWN_SCALES = (1.0, 2.0)  # uncertainty.scale of the "all (drawn)" rows


def _scaled(section, name, factor):
    value = getattr(section, name)
    if isinstance(value, list):
        return dataclasses.replace(section, **{name: [v * factor
                                                      for v in value]})
    return dataclasses.replace(section, **{name: value * factor})


def _motor_lag(q, factor):
    return dataclasses.replace(
        q, motor_time_constant_up=q.motor_time_constant_up * factor,
        motor_time_constant_down=q.motor_time_constant_down * factor)


def _rotor_one(q, factor):
    return dataclasses.replace(
        q, rotor_thrust_gains=[factor] + q.rotor_thrust_gains[1:])


def _restitution(r, factor):
    e = min(r.restitution * factor, 1.0)
    return dataclasses.replace(r, restitution=e,
                               rim_restitution=min(r.rim_restitution
                                                   * factor, e))


# name -> (world section, function(section, factor) -> moved section)
PARAMETERS = {
    "quadrotor mass": ("quadrotor", lambda q, f: _scaled(q, "mass", f)),
    "quadrotor inertia": ("quadrotor",
                          lambda q, f: _scaled(q, "inertia", f)),
    "rotor 1 thrust coefficient": ("quadrotor", _rotor_one),
    "motor time constants": ("quadrotor", _motor_lag),
    "ball drag coefficient": ("ball",
                              lambda b, f: _scaled(b, "drag_coefficient",
                                                   f)),
    "ball mass": ("ball", lambda b, f: _scaled(b, "mass", f)),
    "COR": ("racket", _restitution),
}
# Perturbations of values whose nominal is zero: name -> (world section,
# field, value per unit of (factor - 1), unit).
ABSOLUTE = {
    "wind (x force)": ("quadrotor", "disturbance_force", [1.0, 0.0, 0.0],
                       "N"),
    "centre of mass (x)": ("quadrotor", "center_of_mass_offset",
                           [0.1, 0.0, 0.0], "m"),
}


def perturbations(base: Scenario) -> Iterator[tuple[str, str, Scenario]]:
    """(parameter, by, scenario) of every row of the study over `base`.
    Every scenario's model is `base`'s nominal one, pinned before its
    world is moved (model_values of each is that of the first)."""
    nominal = with_model_pinned(dataclasses.replace(
        base, uncertainty=dataclasses.replace(base.uncertainty, scale=0.0)))
    yield "none", "matched", nominal
    for name, (section, change) in PARAMETERS.items():
        for f in FACTORS + EXTRA.get(name, ()):
            yield name, f"{f - 1:+.0%}", dataclasses.replace(
                nominal, **{section: change(getattr(nominal, section), f)})
    for name, (section, field, unit_value, unit) in ABSOLUTE.items():
        for f in FACTORS:
            value = [v * (f - 1) for v in unit_value]
            yield name, f"{value[0]:+.2f} {unit}", dataclasses.replace(
                nominal, **{section: dataclasses.replace(
                    getattr(nominal, section), **{field: value})})
    for scale in DRAWN_SCALES:
        yield "all (drawn)", f"{scale:g}x default uncertainty", \
            dataclasses.replace(nominal, uncertainty=dataclasses.replace(
                base.uncertainty, scale=scale))
    # What one bat cannot learn: the same draws but the COR's.
    yield "all but the COR (drawn)", "1x default uncertainty", \
        dataclasses.replace(nominal, uncertainty=dataclasses.replace(
            base.uncertainty, scale=1.0, restitution=0.0))


def measure(scenario: Scenario) -> dict:
    """One run of the study: its metrics' `success`, `hit`, `failure`,
    aiming error norm (m), `world` and `model`, and the tracker's
    prediction spread (m, horizontal standard deviation of the batting
    point) SPREAD_TIME s after the release, the drag coefficient's
    relative identification error at the bat, the final z error at the
    bat (m) and the hover bias norm (m)."""
    result = fly_shared(scenario)
    metrics = compute_metrics(result)
    times = result.logs["prediction_time"]
    sample = np.searchsorted(times, metrics["release_time"] + SPREAD_TIME
                             - 1e-9)
    # (a run stopped before then has no spread)
    prediction = (Prediction(result.logs["prediction"][sample])
                  if sample < times.size else None)
    # The tracker identifies the drag constant C_d rho S / 2 m; reported
    # as the model ball's C_d, the world's constant means this C_d:
    world = result.world["ball"]
    true_drag = (world["drag_coefficient"] * believed(scenario).ball.mass
                 / world["mass"])
    drag = metrics["identified"]["ball_drag_coefficient"]
    final = metrics["final_state_error"] or {}
    bias = metrics["hover_bias"]
    return dict(
        success=metrics["success"], hit=metrics["hit"],
        failure=metrics.get("failure"),
        aim=metrics["aiming_error"]["norm"],
        spread=(float(prediction.position_std)
                if prediction is not None and prediction.valid == 1.0
                else None),
        drag_error=None if drag is None else abs(drag / true_drag - 1),
        z_error=None if "z" not in final else abs(final["z"]),
        hover_bias=None if bias is None else bias["norm"],
        world=metrics["world"], model=metrics["model"])


def sensitivity_case(base: Scenario, index: int) -> tuple[str, str,
                                                          Scenario]:
    """(parameter, by, scenario) of run `index` of the study over `base`:
    row index % the row count (perturbations), seed base.seed (the first)
    + index // the row count (so that more seeds extend the runs)."""
    rows = list(perturbations(base))
    seed, row = divmod(index, len(rows))
    name, by, scenario = rows[row]
    return name, by, dataclasses.replace(scenario, seed=base.seed + seed)


def sensitivity_run(base: Scenario, index: int) -> dict:
    """The record of run `index` (sensitivity_case): its index as "case",
    row, by, seed, what measure measured, and no error."""
    name, by, scenario = sensitivity_case(base, index)
    return {"case": index, "row": name, "by": by, "seed": scenario.seed,
            **measure(scenario), "error": None}


def failed_sensitivity_run(base: Scenario, index: int,
                           error: Exception) -> dict:
    """The record of run `index` when it raised `error` (or its worker
    died): not a success, no measurement, the error as its failure."""
    name, by, scenario = sensitivity_case(base, index)
    failure, message = error_failure(error)
    return {"case": index, "row": name, "by": by, "seed": scenario.seed,
            "success": False, "hit": False,
            "failure": failure,
            "aim": None, "spread": None, "drag_error": None,
            "z_error": None, "hover_bias": None,
            "world": world_values(draw_world(scenario)),
            "model": model_values(scenario), "error": message}
