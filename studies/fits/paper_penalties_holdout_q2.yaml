# Fit on the Q1 rows, predict the Q2 rows (as paper_holdout_q2.yaml): the penalties act on Q1
# too (the motor's and the tyres' on R), so this tests whether they carry over to Q2.
extends: paper_penalties.yaml
name: paper_penalties_holdout_q2
description: The paper-form penalties fit on the Q1 rows; the Q2 rows predicted.
targets:
  holdout: {tuning: [Q2]}
