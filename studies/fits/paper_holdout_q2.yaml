# Holdout: fit on the Q1 rows, predict the Q2 rows. Q1 weights only u_f, so this fit learns nothing
# about the unit of Q's r and phi weights: it tests the car, not the Q2 reading.
extends: paper.yaml
name: paper_holdout_q2
description: The paper fit on the Q1 rows; the Q2 rows predicted.
targets:
  holdout: {tuning: [Q2]}
