# The Q2 rows alone (the Q1 rows held out and predicted), as paper_q2.yaml for the car's unknowns.
extends: paper_penalties.yaml
name: paper_penalties_q2
description: The paper-form penalties fit on the Q2 rows alone; the Q1 rows predicted.
targets:
  holdout: {tuning: [Q1]}
optimiser: {evaluations: 40}
