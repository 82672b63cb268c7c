# Each family at its best (issue 23): the paper's three scenarios (a turn at 0.6 mu g on
# mu 0.3 from 100 km/h, braking at 0.58, 1.18 and 1.72 m/s^2) as the training set; for every
# family the most energy with the max deviation within 0.5, 1 and 2 m in all three. Equal
# effort: every family gets 1 + 3 budgets x (3 generations x 8 candidates + 3 bisections, the
# default) = 82 evaluations of 3 runs each. The tuned tunings then run untouched on the
# standard manoeuvres and the robustness conditions (one noise seed of three: the stated
# subset).
name: paper
description: The paper's scenarios 1-3 as the training set; SDRE, two-stage and NMPC (RTI) tuned at deviation budgets 0.5 / 1 / 2 m, beside the clairvoyant frontier; held out on the standard manoeuvres and the robustness conditions (seed 1).
study: ../compare.yaml
budgets: [0.5, 1.0, 2.0]
families:
  sdre:
    start: {preset: Q2}
  two_stage:
    start: {preset: stability}
    # the two-stage controller as first built (the allocation brakes to the friction circle);
    # studies/tune/paper_utilisation.yaml adds its tyre utilisation limit
    free: [Q_beta, Q_r, max_yaw_moment, w_M]
  nmpc:
    start: {preset: stability_rti}
baselines: [friction_only, phased_regen]
search: {population: 8, generations: 3, sigma0: 0.3, seed: 1}
hand_picked: ../compare.yaml
held_out:
  - study: ../standard.yaml
  - study: ../robustness.yaml
    seeds: [1]
