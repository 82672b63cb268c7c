# The Q2-only fit with Q2 read in rad (tuning Q2_SI plays the paper's Q2).
extends: paper_q2.yaml
name: paper_q2_rad
description: The paper fit on the Q2 rows alone, Q2 read in rad (tuning Q2_SI); the Q1 rows predicted.
targets:
  tuning_for: {Q2: Q2_SI}
