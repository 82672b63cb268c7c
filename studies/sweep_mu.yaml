# Friction sweep (issue 8): the paper's turn (0.6 mu g) and three decelerations on mu from 0.1
# to 0.8, every controller family. Where the demand plus the turn exceed what the road gives,
# runs spin out and are recorded as failed.
name: sweep_mu
description: mu 0.1-0.8 x decelerations 0.58 / 1.18 / 1.72 m/s^2 x phased_regen, SDRE Q2, two-stage, NMPC.
scenarios:
  - name: turn
    steering: {t_start: 3.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 14.0, ramp_s: 0.5, decel: 0.58}
controllers:
  - name: phased_regen
  - name: sdre
    tunings: {Q2: {preset: Q2}}
  - name: two_stage
    tunings: {stability: {preset: stability}}
  - name: nmpc
    tunings: {stability_rti: {preset: stability_rti}}
sweep:
  mode: product
  axes:
    scenario.mu: [0.1, 0.2, 0.3, 0.5, 0.8]
    scenario.braking.decel: [0.58, 1.18, 1.72]
