# Fit on the Q1 rows, predict the Q2 rows (as paper_penalties_holdout_q2.yaml), with the torque
# penalties' scale free: do the constants that fit Q1 carry over to Q2?
extends: paper_penalties_rho.yaml
name: paper_penalties_rho_holdout_q2
description: The rho-free paper-form penalties fit on the Q1 rows; the Q2 rows predicted.
targets:
  holdout: {tuning: [Q2]}
