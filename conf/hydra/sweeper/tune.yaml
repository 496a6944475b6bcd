# The tuning search of `make tune` (agents/tune.py, TuneSweeper): hydra-optuna-sweeper's
# OptunaSweeper with the search-space checks, resume, the paper's weights as trial 0 and the
# table of every trial. Every key but `baseline` is the plugin's (hydra/sweeper/optuna):
#   python -m agents.tune --multirun --cfg hydra -p hydra.sweeper
defaults:
  - sampler: tune_tpe     # conf/hydra/sweeper/sampler/tune_tpe.yaml; or the plugin's tpe,
                          # random, cmaes, grid, ...
  - _self_

_target_: hydra_plugins.eyesim_tune.tune_sweeper.TuneSweeper
direction: minimize       # the human-likeness score S (docs/score.md)
study_name: eyesim-tune   # the study in `storage`; the same name again resumes it
storage: sqlite:///${hydra.sweep.dir}/optuna.db   # the search's own storage (resume)
n_trials: 16              # trials of the whole study, the paper's weights included
n_jobs: 2                 # trials at once (one batch); 2 = one per core here
max_failure_rate: 0.5     # a batch with more failed trials than this fraction stops the search
search_space: null
custom_search_space: null
# the search space: Hydra sweep syntax, numbers >= 0 (a negative bound stops the search).
# lambda_a stays 100 (the paper's): it sets the scale the other weights are relative to.
params:
  reward.lambda_e: tag(log, interval(1e-8, 1e-4))  # energy, per deg^2/s (paper 1e-6)
  reward.lambda_d: tag(log, interval(0.1, 10.0))   # duration (paper 1)
  reward.lambda_f: tag(log, interval(0.01, 20.0))  # force, per N^2 (paper 2)
  reward.lambda_o: interval(0.0, 4.0)              # overshoot (paper 1)
  reward.beta: tag(log, interval(0.1, 10.0))       # duration discount, 1/s (paper 0.6)
# the first trial of a new study: the paper's weights (keys not searched are left out)
baseline:
  reward.lambda_e: 1.0e-6
  reward.lambda_d: 1.0
  reward.lambda_f: 2.0
  reward.lambda_o: 1.0
  reward.beta: 0.6
