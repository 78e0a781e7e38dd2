"""quadbat-drake: quadrotor ball batting by subspace stabilisation and a
finite-horizon LQR, on Drake's systems framework.

Start with `quadbat_drake.simulation.simulate(scenario=...)` and
`quadbat_drake.scenario.load_scenario()`; the subpackages follow the block
diagram: plants, sensors, estimators, planning, control; `signals` holds
the layouts of the vectors that pass between their systems.
"""
