# The paper's penalties (paper_penalties.yaml) with the motor's boundary the smaller of its map
# and the front axle's friction: "dependent on the available tire road friction coefficient at
# the front wheels" (section 3). The other categorical reading, fitted on its own.
extends: paper_penalties.yaml
name: paper_penalties_front
description: The paper-form penalties fit with the motor's boundary within the front axle's friction.
fixed:
  tuning.motor_boundary: front_friction
