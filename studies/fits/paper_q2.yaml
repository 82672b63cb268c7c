# What it takes for Q2 alone: the fit on the three Q2 rows only (the Q1 rows held out and
# predicted). If even this fit cannot bring Q2 within the reading tolerances in scenarios 2
# and 3 (efficiency within 15 points of 23 %, deviation within a factor 2 of 2.8 m), the
# paper's Q2 behaviour is out of reach of these four parameters in their plausible ranges.
extends: paper.yaml
name: paper_q2
description: The paper fit on the Q2 rows alone (Q in deg); the Q1 rows predicted.
targets:
  holdout: {tuning: [Q1]}
optimiser: {evaluations: 40}
