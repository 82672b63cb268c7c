# The rho-free fit (paper_penalties_rho.yaml) with the motor's boundary within the front axle's
# friction: with the scale free the motor regenerates, so the boundary's reading can bind.
extends: paper_penalties_rho.yaml
name: paper_penalties_rho_front
description: The paper-form penalties with the torque penalties' scale free; the motor's boundary within the front axle's friction.
fixed:
  tuning.motor_boundary: front_friction
