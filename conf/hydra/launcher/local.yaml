# Multirun on one machine (the default launcher, conf/config.yaml): Hydra's joblib launcher runs
# the sweep's jobs in parallel worker processes. Each job simulates on env.nthread=1 rollout
# thread unless the command line sets env.nthread (agents/sweep_checks.py), so n_jobs jobs use
# n_jobs cores. `hydra.launcher.n_jobs=2` to leave cores free.
defaults:
  - joblib
  - _self_

n_jobs: -1      # jobs at once; -1 = one per core
