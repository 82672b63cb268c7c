# The paper's penalties (paper_penalties.yaml) with the torque penalties' scale free as well: the
# paper's w = 1 / (h^2 + sigma^2) has no scale, but it leaves its torque unit unstated, and the
# unit is a scale: read with torques in N m, 1 / (h^2 + sigma^2) is 1e-6 / (h^2 + sigma^2) with h
# and sigma in kN m (R's unit here). rho = 1 (kN m) gives up regeneration in every row
# (docs/fitting.md), the workbench's 1e-5 is a barrier at the bound only; this fit asks whether a
# scale between them gives the paper's Q1 and Q2 rows at once. The state penalties keep rho = 1
# (their units, rad/s and m/s, are the paper's SI).
extends: paper_penalties.yaml
name: paper_penalties_rho
description: The paper-form penalties with the motor's and the tyres' scale rho free too; the motor's boundary its map.
fixed:
  tuning.motor_penalty.rho: null
  tuning.tyre_penalty.rho: null
parameters:
  motor_rho:
    path: tuning.motor_penalty.rho
    bounds: [1.0e-6, 1.0]
    scale: log
    why: 1 is the paper's form with torques in kN m (R's unit), 1e-6 the same form read with torques in N m; the workbench's default 1e-5 lies between
  tyre_rho:
    path: tuning.tyre_penalty.rho
    bounds: [1.0e-6, 1.0]
    scale: log
    why: as the motor's; the tyre penalty's margin is a torque too
optimiser: {evaluations: 64}
