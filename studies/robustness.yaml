# What the controllers know, and what it costs them: the paper's scenarios 2 and 3 with SDRE Q2,
# two-stage stability and NMPC stability (RTI) under seven information conditions. The conditions
# with a Vehicle State Estimator run with three sensor-noise seeds; the others do not depend on
# the seed and run once. The estimator's tuning is the
# default of controllers/vse.py (VSETuning), fixed before this study was first run.
name: robustness
description: Paper scenarios 2-3 x {SDRE Q2, two-stage stability, NMPC stability RTI} x {truth, estimated state, estimated state and mu, mu believed 1.2x and 0.8x, ECU model mass +10 % and cornering stiffness -15 % (true and estimated state and mu)} x 3 noise seeds.
scenarios:
  - name: s2_decel_1.18
    steering: {t_start: 3.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 14.0, ramp_s: 0.5, decel: 1.18}
  - name: s3_decel_1.72
    steering: {t_start: 3.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 14.0, ramp_s: 0.5, decel: 1.72}
controllers:
  - name: sdre
    tunings:
      Q2: {preset: Q2}
  - name: two_stage
    tunings:
      stability_osqp: {preset: stability}
  - name: nmpc
    tunings:
      stability_rti: {preset: stability_rti}
information:
  truth: {}
  estimated_state: {state: estimated}
  estimated_state_mu: {state: estimated, mu: estimated}
  mu_believed_1.2: {mu: believed, mu_believed_factor: 1.2}
  mu_believed_0.8: {mu: believed, mu_believed_factor: 0.8}
  mismatch: {controller_params: params/ecu_mismatch.yaml}
  # the realistic case: the ECU estimates everything, on its own (wrong) model
  mismatch_estimated: {state: estimated, mu: estimated, controller_params: params/ecu_mismatch.yaml}
sweep:
  axes:
    seed: [1, 2, 3]
