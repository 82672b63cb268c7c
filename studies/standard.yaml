# The standard manoeuvres (workbench/sim/manoeuvres.py) with five controllers: ISO 7975 braking in a
# turn at two decelerations on high friction and one "-style" run on the paper's road; FMVSS 126's
# sine with dwell at 5A and 6.5A with lift-off regeneration, and a "-style" run on mu = 0.3 (A at
# 0.6 mu g); split-mu braking (0.8 left / 0.2 right) with the preview driver holding the lane; the
# paper's turn with the friction falling from 0.5 to 0.2 during braking. Verdicts only where the
# run follows the standard's conditions (FMVSS 126 at mu = 1.0); the rest report the metrics.
name: standard
description: ISO 7975, FMVSS 126 sine with dwell, split-mu braking and a friction drop x {friction_only, phased_regen, SDRE Q2, two-stage stability, NMPC stability (RTI)}.
scenarios:
  - name: iso7975_d2
    manoeuvre: {kind: iso7975, radius_m: 100.0, lateral_accel: 5.0, decel: 2.0}
  - name: iso7975_d4
    manoeuvre: {kind: iso7975, radius_m: 100.0, lateral_accel: 5.0, decel: 4.0}
  - name: iso7975_style_mu0.3
    manoeuvre: {kind: iso7975, radius_m: 100.0, mu: 0.3, lateral_accel_fraction: 0.6, decel: 1.18}
  - name: swd_5A
    manoeuvre: {kind: sine_with_dwell, amplitude_A: 5.0}
  - name: swd_6.5A
    manoeuvre: {kind: sine_with_dwell, amplitude_A: 6.5}
  - name: swd_style_mu0.3_5A
    manoeuvre: {kind: sine_with_dwell, amplitude_A: 5.0, mu: 0.3, A_lateral_accel_fraction: 0.6}
  - name: split_mu_d2
    manoeuvre: {kind: split_mu, mu_left: 0.8, mu_right: 0.2, decel: 2.0}
  - name: split_mu_d3
    manoeuvre: {kind: split_mu, mu_left: 0.8, mu_right: 0.2, decel: 3.0}
  - name: friction_drop_d0.58
    manoeuvre: {kind: friction_drop, mu_before: 0.5, mu_after: 0.2, drop_at_m: 400.0, decel: 0.58}
  - name: friction_drop_d1.18
    manoeuvre: {kind: friction_drop, mu_before: 0.5, mu_after: 0.2, drop_at_m: 400.0, decel: 1.18}
controllers:
  - name: friction_only
  - name: phased_regen
  - name: sdre
    tunings:
      Q2: {preset: Q2}
  - name: two_stage
    tunings:
      stability_osqp: {preset: stability}
  - name: nmpc
    tunings:
      stability_rti: {preset: stability_rti}
