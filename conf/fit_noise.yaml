# `make fit ARGS="--config-name fit_noise"`: conf/fit.yaml's fit, with the cost of motor noise
# (`endpoint_variance`, eyesim/noise.py; docs/noise.md) as a seventh searched weight beside the
# five of eq. 7 and the pulse shape. Its noise: the defaults of conf/reward/noise.yaml,
# estimated by the static gain (the figure set's 1.6 s saccades have settled: within the
# Monte-Carlo reference's error there, 1.2x the plain simulation). Trial 0 is the fitted
# reward of conf/reward/human.yaml with the smallest weight of the cost. Then
#   python -m agents.fit confirm=multirun/fit/eyesim-fit-noise preset=conf/reward/human_noise.yaml
defaults:
  - fit
  - override /reward: human
  - _self_

reward:
  noise_method: static
  extra:
    endpoint_variance: 0.01   # per deg^2; 0.0305 = lambda_a (pi/180)^2, the expected accuracy

hydra:
  sweeper:
    study_name: eyesim-fit-noise
    n_trials: 24
    params:
      reward.extra.endpoint_variance: tag(log, interval(0.01, 3.0))  # per deg^2 (docs/noise.md)
    baseline:             # trial 0: conf/reward/human.yaml, the cost at its smallest
      reward.lambda_e: 3.388e-07
      reward.lambda_d: 0.2516
      reward.lambda_f: 0.7379
      reward.lambda_o: 1.647
      reward.beta: 2.905
      env.pulse: gamma3
      reward.extra.endpoint_variance: 0.01
