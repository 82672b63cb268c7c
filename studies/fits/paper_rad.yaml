# The paper fit with the other reading of Q's units: Q2's r and phi weights in rad(/s) (the study's
# tuning Q2_SI plays the paper's Q2). A categorical choice, fitted once per choice and compared.
extends: paper.yaml
name: paper_rad
description: The paper fit with Q2 read in rad (tuning Q2_SI).
targets:
  tuning_for: {Q2: Q2_SI}
