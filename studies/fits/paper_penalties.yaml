# The paper's own penalties (eqs 36-37): w = 1 / (h^2 + sigma^2), "sigma_zi, sigma_ui user
# defined constants", so rho = 1 for all four (the workbench's defaults are 1e-5 and 1e-6, a
# barrier only at the bound). The four widths sigma are free on log scales over decades, with
# the steering level (the paper shows it only in its Figure 7); the car's other unknowns stay at
# the workbench's values, so what moves the fit is the penalties alone. The motor's boundary is
# its map (the categorical reading; paper_penalties_front.yaml: the front axle's friction too).
extends: paper.yaml
name: paper_penalties
description: The paper fit with the penalties in the paper's form (rho = 1), their four widths and the steering level free; the motor's boundary its map.
fixed:
  tuning.motor_penalty.rho: 1.0
  tuning.tyre_penalty.rho: 1.0
  tuning.yaw_penalty.rho: 1.0
  tuning.sideslip_penalty.rho: 1.0
  tuning.motor_boundary: map
parameters:
  actuator_tau: null
  gear_ratio: null
  cornering_stiffness: null
  motor_sigma:
    path: tuning.motor_penalty.sigma
    bounds: [0.001, 1.0]
    scale: log
    why: the paper gives no value; 1 N m (a barrier at the bound only) to 1 kN m (about the motor's whole limit at the wheels, ~1.3 kN m at 100 km/h), in kN m as R's torque unit
  tyre_sigma:
    path: tuning.tyre_penalty.sigma
    bounds: [0.001, 1.0]
    scale: log
    why: the paper gives no value; 1 N m to 1 kN m of a front wheel's friction capacity (~0.9 kN m per front wheel on mu 0.3), in kN m
  yaw_sigma:
    path: tuning.yaw_penalty.sigma
    bounds: [0.001, 0.1]
    scale: log
    why: the paper gives no value; 0.001 rad/s up to the yaw-error bound itself (0.1 rad/s)
  sideslip_sigma:
    path: tuning.sideslip_penalty.sigma
    bounds: [0.01, 1.4]
    scale: log
    why: the paper gives no value; 0.01 m/s up to the side-slip bound itself (tan 3 deg x 27.8 m/s = 1.46 m/s lateral velocity)
