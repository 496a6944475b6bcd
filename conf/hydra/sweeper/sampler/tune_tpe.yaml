# The sampler of `make tune`: the plugin's TPE (hydra/sweeper/sampler/tpe), seeded, with fewer
# random start-up trials than its 10 (the budget is 16 trials). Another sampler:
# hydra/sweeper/sampler=random (or cmaes, grid, ...).
defaults:
  - tpe
  - _self_

seed: 0                 # reproducible proposals (a resumed search reseeds: no repeats)
n_startup_trials: 6     # random trials before TPE models the scores
