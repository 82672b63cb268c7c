# The two-stage controller with the design change its front asks for (issue 23, part 6): the
# allocation's tyre utilisation limit (a fifth knob, 0.5-1) keeps lateral headroom at every
# wheel, which the controller as built spends on braking. Same training set, budgets, effort
# and seed as studies/tune/paper.yaml, so its front stands beside the others'.
name: paper_utilisation
description: The paper's scenarios 1-3; the two-stage controller tuned with its tyre utilisation limit free, at deviation budgets 0.5 / 1 / 2 m, beside the clairvoyant frontier.
study: ../compare.yaml
budgets: [0.5, 1.0, 2.0]
families:
  two_stage:
    start: {preset: stability}
baselines: [friction_only, phased_regen]
search: {population: 8, generations: 3, sigma0: 0.3, bisections: 3, seed: 1}
hand_picked: ../compare.yaml
held_out:
  - study: ../standard.yaml
  - study: ../robustness.yaml
    seeds: [1]
