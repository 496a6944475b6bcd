# @package _global_
# The reward fitted through its optimum ON THE PLANT eye3v (eye3 with viscous horizontal strings,
# models/eye3v/; docs/fit.md): use it as `make train ARGS="plant=eye3v reward=human_eye3v"`.
# Trial 4 of 24 (search at 300 CMA-ES evaluations per saccade, warm-started from eye3's fit),
# commit fe65926; confirmed at 1500 evaluations per saccade; 2-core AMD EPYC, MuJoCo 4.1.0:
# S of the optimum 3.41 (search budget 3.66); terms outside their bands: d0_ms, d_ms_per_deg, skewness_small, skewness_large, transient_torsion_deg.
# S of the paper's weights' optimum on eye3v, confirmed the same way: 4.36. Held out (Hopf et
# al. 2018): 3 of 6 peak velocities within 2 SD (the paper's weights: 0 of 6).
# NOT FIRM: the per-saccade best of 3 searches scores this reward's optimum S 9.01 and the
# paper's weights' 6.04 on eye3v (docs/fit.md, "A firmer optimum withdraws the eye3v result").
# Reproduce: make fit ARGS="plant=eye3v hydra.sweeper.study_name=eyesim-fit-eye3v
#   hydra.sweeper.n_trials=24 fit.budget=300 fit.warm_dir=multirun/fit/eyesim-fit"
#   then python -m agents.fit confirm=multirun/fit/eyesim-fit-eye3v preset=conf/reward/human_eye3v.yaml
reward:
  lambda_a: 100.0   # accuracy, per rad^2
  lambda_e: 2.972e-08   # energy, per deg^2/s
  lambda_d: 1.905   # duration, dimensionless
  lambda_f: 0.02973   # force, per N^2
  lambda_o: 3.779   # overshoot, dimensionless
  beta: 1.106   # duration discount, 1/s
  duration: settling   # t_d of eqs. 9-10
  duration_threshold_deg_s: 30.0   # movement-duration threshold, deg/s
env:
  pulse: gamma4   # pulse shape (eq. 3) of the fitted optimum
train:   # how make train learns this reward (agents.fit.FITTED_LEARNER, docs/fit.md)
  episodes: 90000   # saccades: three times the default (the small saccades need them)
  small_goal_fraction: 0.8   # training goals with log-uniform amplitude (eyesim.goals)
  reward_eps: 0.002   # offset of the critic's log target, cost units of eq. 7
agent:   # how make train learns this reward (agents.fit.FITTED_LEARNER, docs/fit.md)
  batch_size: 256   # minibatch (the default's 128 learns small saccades worse)
  actor_delay: 1   # the actor steps on every update (docs/fit.md)
  critic_heads: costs   # each critic predicts the weighted costs, Q from their sum (docs/fit.md: 3 seeds on each plant)
