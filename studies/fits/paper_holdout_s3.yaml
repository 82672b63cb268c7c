# Holdout: fit on scenarios 1 and 2, predict scenario 3 (its two rows are not in the objective).
extends: paper.yaml
name: paper_holdout_s3
description: The paper fit on scenarios 1-2; scenario 3 predicted.
targets:
  holdout: {scenario: [s3_decel_1.72]}
