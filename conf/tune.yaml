# `make tune` = python -m agents.tune --multirun: reward weights chosen by the human-likeness
# score (agents/tune.py). Everything of `make train` (conf/config.yaml) with a budget per
# trial that lets the whole search (16 trials, 2 at a time) finish in about 30 minutes on
# this project's 2-core machine. Overrides as for `make train`, e.g.
#   make tune ARGS="env.pulse=gamma4 reward.duration=movement"
defaults:
  - config
  - override hydra/sweeper: tune      # conf/hydra/sweeper/tune.yaml (Optuna)
  - _self_

train:                  # the budget measured for ~30 min (docs/tune.md), pinned here whatever the
                        # learner defaults of `make train` (conf/config.yaml) become
  episodes: 30000       # training saccades per trial
  updates_per_saccade: 0.5    # gradient updates per collected saccade
  progress: false
eval:
  n_chained: 500        # the standard chained test set, shortened (make train: 1000)
  n_mild: 0             # the milder set is not scored
record:
  enabled: false

hydra:
  sweep:
    dir: multirun/tune/${hydra.sweeper.study_name}   # fixed: the same command resumes
    subdir: ${hydra.job.num}                         # = the trial number
  callbacks:
    sweep_checks:
      _target_: agents.tune.TuneChecks   # error.txt per failed trial, env.nthread per trial
