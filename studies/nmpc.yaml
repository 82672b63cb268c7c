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
      energy_ipopt: {preset: energy_rti, solver: ipopt}
      stability_ipopt: {preset: stability_rti, solver: ipopt}
      energy_rti: {preset: energy_rti}
      stability_rti: {preset: stability_rti}
