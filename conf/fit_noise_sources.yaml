# `make fit ARGS="--config-name fit_noise_sources"`: conf/fit.yaml's fit, with the cost of motor
# noise split by source (eyesim/noise.py `source_noise`) and by tolerance: a weight on the
# endpoint variance the signal-dependent noise causes alone (`endpoint_variance_signal`, deg^2),
# one on the constant noise's (`endpoint_variance_constant`), and the same two relative to the
# squared amplitude (`relative_endpoint_variance_signal`, `..._constant`, 1). The variance of the
# two independent sources adds up, and each part is its level squared times a function of the
# saccade, so the weights fit the two noise levels and the tolerance's form as well
# (docs/ioc.md, "Fitting the noise levels"). Its noise: the defaults of conf/reward/noise.yaml
# (the levels the weights multiply), estimated by the static gain. Its ranges also bound the
# weights for `python -m bench.ioc` (its BOUND_FILES).
defaults:
  - fit
  - override /reward: human
  - _self_

reward:
  noise_method: static
  extra:
    endpoint_variance_signal: 0.0001             # per deg^2
    endpoint_variance_constant: 0.0001
    relative_endpoint_variance_signal: 0.001     # per unit of (SD / amplitude)^2
    relative_endpoint_variance_constant: 0.001

hydra:
  sweeper:
    study_name: eyesim-fit-noise-sources
    n_trials: 24
    params:
      reward.extra.endpoint_variance_signal: tag(log, interval(0.0001, 10.0))
      reward.extra.endpoint_variance_constant: tag(log, interval(0.0001, 10.0))
      reward.extra.relative_endpoint_variance_signal: tag(log, interval(0.001, 1000.0))
      reward.extra.relative_endpoint_variance_constant: tag(log, interval(0.001, 1000.0))
    baseline:             # trial 0: conf/reward/human.yaml, the costs at their smallest
      reward.lambda_e: 3.388e-07
      reward.lambda_d: 0.2516
      reward.lambda_f: 0.7379
      reward.lambda_o: 1.647
      reward.beta: 2.905
      env.pulse: gamma3
      reward.extra.endpoint_variance_signal: 0.0001
      reward.extra.endpoint_variance_constant: 0.0001
      reward.extra.relative_endpoint_variance_signal: 0.001
      reward.extra.relative_endpoint_variance_constant: 0.001
