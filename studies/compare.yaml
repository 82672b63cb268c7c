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
      Q1: {preset: Q1}
      Q2: {preset: Q2}
  - name: two_stage
    tunings:
      # LQR weights on [beta (rad), r (rad/s)], R on M_z (kN m); allocation weights per kN^2
      # of force error and per (kN m)^2 of yaw-moment error. Energy: the yaw moment is cheap
      # to give up; stability: it is tracked hard. Mirrors Q1 / Q2.
      energy_osqp: {preset: energy}
      stability_osqp: {preset: stability}
      energy_clarabel: {preset: energy, solver: clarabel}
      stability_clarabel: {preset: stability, solver: clarabel}
      # CasADi's qrqp inside the step Function: the code `workbench codegen two_stage` emits
      energy_qrqp: {preset: energy, solver: qrqp}
  - name: nmpc
    tunings:
      # SQP real-time iteration (Gauss-Newton, qrqp) at the study's 100 Hz, ~2 ms a step in
      # Python; ipopt to convergence takes ~0.12 s a step and runs at 20 Hz in studies/nmpc.yaml.
      energy_rti: {preset: energy_rti}
      stability_rti: {preset: stability_rti}
# The paper's results (section 4; docs/modelling.md), printed beside ours.
paper_values:
  - {scenario: s1_decel_0.58, controller: sdre, tuning: Q1, deviation_20s_m: 1.5, recuperated_energy_J: 69777, regen_efficiency: 0.63}
  - {scenario: s1_decel_0.58, controller: sdre, tuning: Q2, deviation_20s_m: 1.1, recuperated_energy_J: 70000, regen_efficiency: 0.632}
  - {scenario: s2_decel_1.18, controller: sdre, tuning: Q1, deviation_20s_m: 3.8, recuperated_energy_J: 122000, regen_efficiency: 0.61}
  - {scenario: s2_decel_1.18, controller: sdre, tuning: Q2, deviation_20s_m: 1.8, recuperated_energy_J: 48000, regen_efficiency: 0.2335}
  - {scenario: s3_decel_1.72, controller: sdre, tuning: Q1, deviation_20s_m: 10.2, recuperated_energy_J: 40000, regen_efficiency: 0.142}
  - {scenario: s3_decel_1.72, controller: sdre, tuning: Q2, deviation_20s_m: 2.8, recuperated_energy_J: 47000, regen_efficiency: 0.168}
