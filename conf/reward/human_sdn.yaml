# @package _global_
# The five costs of eq. 7 plus the endpoint variance of signal-dependent motor noise, twice:
# relative to the squared amplitude and absolute (eyesim/noise.py, eyesim/reward.py). Its
# weights come from inverse optimal control, not from a search of S (docs/ioc.md, "Signal-
# dependent noise, relative and absolute"): the five costs and the relative part are the least-
# loss weighting of `python -m bench.ioc --least-loss` (beta 0.1, R's refreshed human saccades
# against 40 rounds' optima; the programme sets the constant noise and the absolute part to
# their floors), and the absolute part's weight 0.03 is the better of two tried (0.01, 0.03;
# 1500 CMA-ES evaluations a saccade, warm), the one that puts the large saccades' durations on
# the main sequence. Confirmed on the fit's figure set at 4000 evaluations a saccade, best of a
# cold and a warm search (commit 69bf0df, 2-core AMD EPYC, MuJoCo 4.2.0): S of the optimum
# 2.78; terms outside: d0_ms 0.02, d_ms_per_deg 1.29, skewness_small 0.26, skewness_large
# 0.03, cross_coupling 0.12, transient_torsion_deg 1.06. The same way, reward=human with
# env.pulse=gamma8 scores 3.79 (one search).
# Reproduce: python -m bench.optimum_budget --preset human_sdn --budget 4000 --seeds 0
# Learned (make train ARGS="reward=human_sdn", seeds 0-2, commit caa95b9): gap to the optimum
# of one cold search (S 2.54) 0.070 / 0.008 / 0.029 on the figure set, 0.174 / 0.052 / 0.126
# on bench.learning's yardstick; the policies score S 4.76-9.76 (docs/ioc.md, "Learning it").
reward:
  lambda_a: 100.0   # accuracy, per rad^2
  lambda_e: 1.0e-08   # energy, per deg^2/s (the floor of make fit's box)
  lambda_d: 1.05   # duration, dimensionless
  lambda_f: 2.19   # force, per N^2
  lambda_o: 0.1   # overshoot, dimensionless (the programme's 0, raised to the box's 0.1)
  beta: 0.1   # duration discount, 1/s (the floor of make fit's box)
  duration: settling   # t_d of eqs. 9-10
  duration_threshold_deg_s: 30.0   # movement-duration threshold, deg/s
  extra:
    relative_endpoint_variance_signal: 12.7   # per unit of (SD / amplitude)^2
    endpoint_variance_signal: 0.03   # per deg^2
  noise_signal_fraction: 0.075   # the level the weights multiply (docs/noise.md)
  noise_constant_deg: 0.6   # unused: no cost here weighs the constant noise
  noise_bin_s: 0.005   # correlation time of the noise, s
  noise_method: static   # the variance through the static gain at the final command
  noise_copies: 16   # unused by noise_method=static
  noise_seed: 0   # unused by noise_method=static
env:
  pulse: gamma8   # pulse shape (eq. 3): the narrower burst, whose small saccades are skewed as human ones
train:   # how make train learns this reward (agents.fit.FITTED_LEARNER, docs/fit.md)
  episodes: 90000   # saccades: three times the default (the small saccades need them)
  small_goal_fraction: 0.8   # training goals with log-uniform amplitude (eyesim.goals)
  reward_eps: 0.002   # offset of the critic's log target, cost units of eq. 7
agent:   # how make train learns this reward (agents.fit.FITTED_LEARNER, docs/fit.md)
  batch_size: 256   # minibatch (the default's 128 learns small saccades worse)
  actor_delay: 1   # the actor steps on every update (docs/fit.md)
  critic_heads: costs   # each critic predicts the weighted costs, Q from their sum (docs/fit.md)
  sil_weight: 50.0   # self-imitation of replayed actions that beat the policy (docs/fit.md), as reward=human
