# A fast study of the paper's shape for CI: scenario 3's braking, steering and braking earlier,
# 6 s in all (seconds of wall time).
name: smoke
description: Paper scenario 3 compressed to 6 s (steer at 0.5 s, brake at 3 s), baselines, SDRE and the two-stage controller.
scenarios:
  - name: s3_short
    speed_kmh: 100
    mu: 0.3
    steering: {t_start: 0.5, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 3.0, ramp_s: 0.5, decel: 1.72}
    duration: 6
controllers:
  - name: friction_only
  - name: phased_regen
  - name: sdre
    tunings:
      Q1: {preset: Q1}
      Q2: {preset: Q2}
  - name: two_stage
    tunings:
      energy_osqp: {preset: energy}
      stability_clarabel: {preset: stability, solver: clarabel}
