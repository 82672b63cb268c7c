# Weight sweeps for the Pareto fronts (issue 8): the paper tuned its weights "by simulating
# different braking scenarios"; here each family's tunings span energy-first to line-first on
# the paper's scenario 2, the paper's Q1 and Q2 among them.
name: tuning
description: Scenario 2 (1.18 m/s^2 in the mu 0.3 turn) x weight sweeps of SDRE, two-stage and NMPC, with the clairvoyant bound.
# every run also gets the most energy any controller could recover at its deviation
bound: true
scenarios:
  - name: s2_decel_1.18
    steering: {t_start: 3.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 14.0, ramp_s: 0.5, decel: 1.18}
controllers:
  - name: phased_regen
  - name: sdre
    tunings:
      Q1: {preset: Q1}
      Q2: {preset: Q2}
      # the yaw-rate weight (deg/s units, docs/modelling.md) from a tenth to a hundred times Q2's
      Q_r_0.001: {Q: [1.0, 0.01, 0.001, 0.001, 0.0]}
      Q_r_0.1: {Q: [1.0, 0.01, 0.1, 0.001, 0.0]}
      Q_r_1: {Q: [1.0, 0.01, 1.0, 0.001, 0.0]}
      Q_r_10: {Q: [1.0, 0.01, 10.0, 0.001, 0.0]}
  - name: two_stage
    tunings:
      Q_r_1: {Q_beta: 0.1, Q_r: 1.0, w_M: 0.1}
      Q_r_10: {Q_beta: 1.0, Q_r: 10.0, w_M: 1.0}
      Q_r_100: {preset: stability}
      Q_r_1000: {Q_beta: 100.0, Q_r: 1000.0, w_M: 100.0}
  - name: nmpc
    tunings:
      w_yaw_1: {solver: rti, w_yaw: 1.0}
      w_yaw_10: {solver: rti, w_yaw: 10.0}
      w_yaw_100: {solver: rti, w_yaw: 100.0}
      w_yaw_1000: {solver: rti, w_yaw: 1000.0}
