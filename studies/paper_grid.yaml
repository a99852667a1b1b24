# The paper's Experiment 1 grid, re-run as a baseline study (every point, all seeds, no pruning).
# Table I itself is lost; this grid is a RECONSTRUCTION from the text: Experiment 1 varied bins,
# alpha, gamma and epsilon decay, 0.35 was the largest decay tried, and bins 10, alpha 0.2,
# gamma 0.95, decay 0.35 did best ("smaller bins, larger alpha, gamma and decay" helped), and
# the paper's code used 25 bins. The values below bracket those statements; they are not
# the paper's own table.
description: Reconstructed Experiment 1 grid (bins x alpha x gamma x epsilon_decay), 24 points.
n_trials: null            # null: the grid's size
seeds: 5
objective:
  statistic: mean
  unsolved_penalty: 1000
  metric: episodes_to_solve
sampler:
  _target_: grid          # every point enqueued once, when the study is created
pruner:
  _target_: none
space:
  discretizer:
    bins: {kind: categorical, choices: [10, 25]}
  agent:
    alpha: {kind: categorical, choices: [0.1, 0.2]}
    gamma: {kind: categorical, choices: [0.9, 0.95]}
    epsilon_decay: {kind: categorical, choices: [0.15, 0.25, 0.35]}
baseline: {}
