# Which missing input moves which number: the paper's scenarios 2 and 3 with the steering level
# (the workbench's default: the steady lateral acceleration 0.6 mu g) swept, SDRE Q1 and Q2.
name: paper_sensitivity
description: Scenarios 2 and 3 of the paper with the steering amplitude swept (0.5 / 0.6 / 0.7 mu g).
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
      Q1: {preset: Q1}
      Q2: {preset: Q2}
sweep:
  axes:
    scenario.steering.lateral_accel_fraction: [0.5, 0.6, 0.7]
