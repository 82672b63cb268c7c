# The paper's three scenarios with every controller family: the baselines, the paper's SDRE
# (Q1, Q2) and the two-stage LQR + QP controller it positions itself against (Han et al. 2011),
# with an "energy" and a "stability" tuning, each with OSQP and with Clarabel.
name: compare
description: Paper scenarios 1-3 x {friction_only, phased_regen, SDRE Q1/Q2, two-stage energy/stability x osqp/clarabel, NMPC (RTI) energy/stability}.
scenarios:
  - name: s1_decel_0.58
    steering: {t_start: 3.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 14.0, ramp_s: 0.5, decel: 0.58}
  - name: s2_decel_1.18
    steering: {t_start: 3.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 14.0, ramp_s: 0.5, decel: 1.18}
  - name: s3_decel_1.72
    steering: {t_start: 3.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 14.0, ramp_s: 0.5, decel: 1.72}
controllers:
  - name: friction_only
  - name: phased_regen
  - name: sdre
    tunings:
      Q1: {Q: [1.0, 0.0, 0.0, 0.0, 0.0]}
      Q2: {Q: [1.0, 0.01, 0.01, 0.001, 0.0]}
  - name: two_stage
    tunings:
      # LQR weights on [beta (rad), r (rad/s)], R on M_z (kN m); allocation weights per kN^2
      # of force error and per (kN m)^2 of yaw-moment error. Energy: the yaw moment is cheap
      # to give up; stability: it is tracked hard. Mirrors Q1 / Q2.
      energy_osqp: {Q_beta: 0.1, Q_r: 1.0, w_M: 0.1, solver: osqp}
      stability_osqp: {Q_beta: 10.0, Q_r: 100.0, w_M: 10.0, solver: osqp}
      energy_clarabel: {Q_beta: 0.1, Q_r: 1.0, w_M: 0.1, solver: clarabel}
      stability_clarabel: {Q_beta: 10.0, Q_r: 100.0, w_M: 10.0, solver: clarabel}
      # CasADi's qrqp inside the step Function: the code `workbench codegen two_stage` emits
      energy_qrqp: {Q_beta: 0.1, Q_r: 1.0, w_M: 0.1, solver: qrqp}
  - name: nmpc
    tunings:
      # SQP real-time iteration (Gauss-Newton, qrqp) at the study's 100 Hz, ~5 ms a step in
      # Python; ipopt to convergence takes ~0.12 s a step and runs at 20 Hz in studies/nmpc.yaml.
      energy_rti: {solver: rti, horizon: 20, w_energy: 1.0, w_yaw: 10.0}
      stability_rti: {solver: rti, horizon: 20, w_energy: 0.1, w_yaw: 1000.0}
