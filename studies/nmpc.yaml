# NMPC with ipopt to convergence (and RTI beside it) on the paper's three scenarios; the
# controller runs at 20 Hz because one ipopt solve of the horizon-20 problem takes ~0.12 s.
name: nmpc
description: Paper scenarios 1-3 with the NMPC (ipopt and RTI, energy and stability) at 20 Hz.
simulation:
  controller_rate_hz: 20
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
  - name: phased_regen
  - name: nmpc
    tunings:
      energy_ipopt: {solver: ipopt, horizon: 20, w_energy: 1.0, w_yaw: 10.0}
      stability_ipopt: {solver: ipopt, horizon: 20, w_energy: 0.1, w_yaw: 1000.0}
      energy_rti: {solver: rti, horizon: 20, w_energy: 1.0, w_yaw: 10.0}
      stability_rti: {solver: rti, horizon: 20, w_energy: 0.1, w_yaw: 1000.0}
