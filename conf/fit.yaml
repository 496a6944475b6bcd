# `make fit` = python -m agents.fit --multirun: reward weights chosen by the human-likeness
# score of the reward's OPTIMUM (agents/fit.py, eyesim/fit.py; docs/fit.md). No agent is
# trained: each trial optimises the saccades of the figure set (eyesim.fit.figure_set) by
# CMA-ES under its weights and scores those optimal saccades. The search is make tune's
# (Optuna TPE, resume, the paper's weights as trial 0, failed trials recorded); a trial takes
# about 1-2 min on this project's 2-core machine, so the default 48 trials about 1.5 h.
# Then: python -m agents.fit confirm=multirun/fit/eyesim-fit  (the winner at the full budget, best of 3 searches,
# held-out check, fit.md / fit.png, conf/reward/human.yaml).
defaults:
  - config
  - override hydra/sweeper: tune      # conf/hydra/sweeper/tune.yaml (Optuna), params below
  - _self_

fit:                    # the inner optimum of one trial (agents.fit.FitConfig)
  horizon_s: 1.6        # simulated time per saccade, s (2x the task's, as make optimal)
  budget: 400           # CMA-ES evaluations per saccade while searching (confirm: 4000)
  popsize: 12           # CMA-ES population of the first run
  sigma0: 0.4           # step size of a cold start, action units (the box is 2 wide)
  restarts: 1           # IPOP restarts while budget is left
  warm_sigma0: 0.15     # step size of a search warm-started from earlier trials' optima
  warm_trials: 3        # optima of the last this many finished trials start each search
  seed: 0               # CMA-ES seed
  warm_dir: ""          # another fit's sweep directory: its last warm_trials optima start searches too
  noise_sigma: 0.0      # > 0: the optimum of R_sigma, the reward over the learner's action noise
  #                       (pre-tanh SD; the SAC floor exp(-5) = 0.0067; eyesim/smoothing.py, docs/fit.md)
  noise_copies: 8       # antithetic noise draws of every R_sigma: a search simulates copies an evaluation
  noise_seed: 0         # seed of those draws
record:
  enabled: false

hydra:
  sweep:
    dir: multirun/fit/${hydra.sweeper.study_name}   # fixed: the same command resumes
    subdir: ${hydra.job.num}                         # = the trial number
  sweeper:
    study_name: eyesim-fit
    n_trials: 48
    n_jobs: 2
    validate: agents.fit.validate   # a trial's config, fit section included
    objective: "the human-likeness score S of the reward's CMA-ES optimum on the figure set (no policy)"
    params:
      reward.lambda_e: tag(log, interval(1e-8, 1e-4))  # energy, per deg^2/s (paper 1e-6)
      reward.lambda_d: tag(log, interval(0.1, 10.0))   # duration (paper 1)
      reward.lambda_f: tag(log, interval(0.01, 20.0))  # force, per N^2 (paper 2)
      reward.lambda_o: interval(0.0, 4.0)              # overshoot (paper 1)
      reward.beta: tag(log, interval(0.1, 10.0))       # duration discount, 1/s (paper 0.6)
      env.pulse: choice(paper, gamma3, gamma4)          # pulse shape (eq. 3)
    baseline:             # trial 0: the paper's weights and pulse
      reward.lambda_e: 1.0e-6
      reward.lambda_d: 1.0
      reward.lambda_f: 2.0
      reward.lambda_o: 1.0
      reward.beta: 0.6
      env.pulse: paper
  callbacks:
    sweep_checks:
      _target_: agents.tune.TuneChecks
