# `make fit ARGS="--config-name fit_relative_noise"`: conf/fit.yaml's fit, with the cost of
# motor noise relative to the amplitude (`relative_endpoint_variance`: the endpoint variance
# over the squared intended amplitude, eyesim/reward.py; docs/ioc.md) as a seventh searched
# weight beside the five of eq. 7 and the pulse shape. Its noise: the defaults of
# conf/reward/noise.yaml, estimated by the static gain, as conf/fit_noise.yaml's. Its range
# also bounds the weight for `python -m bench.ioc` (its BOUND_FILES).
defaults:
  - fit
  - override /reward: human
  - _self_

reward:
  noise_method: static
  extra:
    relative_endpoint_variance: 0.1   # per unit of (SD / amplitude)^2

hydra:
  sweeper:
    study_name: eyesim-fit-relative-noise
    n_trials: 24
    params:
      reward.extra.relative_endpoint_variance: tag(log, interval(0.1, 1000.0))
    baseline:             # trial 0: conf/reward/human.yaml, the cost at its smallest
      reward.lambda_e: 3.388e-07
      reward.lambda_d: 0.2516
      reward.lambda_f: 0.7379
      reward.lambda_o: 1.647
      reward.beta: 2.905
      env.pulse: gamma3
      reward.extra.relative_endpoint_variance: 0.1
