# @package _global_
# The reward fitted through its optimum (`make fit`, agents/fit.py; docs/fit.md):
# trial 18 of 40 (search at commit 5a38dbc, 300 CMA-ES evaluations per saccade, warm-started),
# confirmed at 1500 evaluations per saccade (commit 44efe8a); 2-core AMD EPYC, MuJoCo 4.0.1:
# S of the optimum 4.65 (search budget 2.34); terms outside their bands: c_deg, d_ms_per_deg, skewness_small, skewness_large, cross_coupling, transient_torsion_deg.
# S of the paper's weights' optimum, confirmed the same way: 6.67. Held out (Hopf et al. 2018):
# 4 of 6 peak velocities within 2 SD, as the paper's weights.
# Reproduce: make fit ARGS="hydra.sweeper.n_trials=40 fit.budget=300"
#   then python -m agents.fit confirm=multirun/fit/eyesim-fit
reward:
  lambda_a: 100.0   # accuracy, per rad^2
  lambda_e: 3.388e-07   # energy, per deg^2/s
  lambda_d: 0.2516   # duration, dimensionless
  lambda_f: 0.7379   # force, per N^2
  lambda_o: 1.647   # overshoot, dimensionless
  beta: 2.905   # duration discount, 1/s
  duration: settling   # t_d of eqs. 9-10
  duration_threshold_deg_s: 30.0   # movement-duration threshold, deg/s
env:
  pulse: gamma3   # pulse shape (eq. 3) of the fitted optimum
train:   # how make train learns this reward (agents.fit.FITTED_LEARNER, docs/fit.md)
  episodes: 90000   # saccades: three times the default (the small saccades need them)
  small_goal_fraction: 0.8   # training goals with log-uniform amplitude (eyesim.goals)
  reward_eps: 0.002   # offset of the critic's log target, cost units of eq. 7
agent:   # how make train learns this reward (agents.fit.FITTED_LEARNER, docs/fit.md)
  batch_size: 256   # minibatch (the default's 128 learns small saccades worse)
  actor_delay: 1   # the actor steps on every update (docs/fit.md)
  critic_heads: costs   # each critic predicts the weighted costs, Q from their sum (docs/fit.md: 3 seeds on each plant)
  sil_weight: 50.0   # self-imitation of replayed actions that beat the policy (docs/fit.md: 3 seeds, eye3 only; not in FITTED_LEARNER)
