# The paper's weights (eq. 7) plus the cost of motor noise (eyesim/noise.py; docs/noise.md):
# the variance of each saccade's final gaze when its commands carry signal-dependent and
# constant noise. `reward=noise`; its weight: `reward.extra.endpoint_variance=W`.
lambda_a: 100.0   # accuracy, per rad^2 (squared yaw/pitch error)
lambda_e: 1.0e-6  # energy, per deg^2/s (integrated squared motor velocity)
lambda_d: 1.0     # duration, dimensionless (1 - 1/(1 + beta t_d))
lambda_f: 2.0     # force, per N^2 (antagonist tension difference, squared)
lambda_o: 1.0     # overshoot, dimensionless (max/final displacement - 1)
beta: 0.6         # temporal discount rate of the duration cost, 1/s
duration: settling          # t_d of eqs. 9-10: "settling" (95 %) or "movement" (speed threshold)
duration_threshold_deg_s: 30.0  # speed threshold of the movement duration, deg/s
extra:
  # per deg^2 of final-gaze variance; 0.0305 = lambda_a (pi/180)^2, with which accuracy plus
  # this term is the expected accuracy cost (eq. 8) under the noise
  endpoint_variance: 0.0305
# The noise (Harris & Wolpert 1998, Nature 394:780; van Beers 2008, PLoS ONE 3:e2070): added to
# the pulse of eq. 3 during the saccade (0 <= t < t_d) and integrated like it (eq. 2).
noise_signal_fraction: 0.075  # signal-dependent SD per unit |pulse|, dimensionless
noise_constant_deg: 0.6       # constant SD on the pulse, deg (motor angle)
noise_bin_s: 0.005            # each draw is held this long (correlation time), s
noise_method: linear          # "linear": closed-form variance x the plant's gain (3 extra
                              # simulations a saccade, deterministic); "static": the same x the
                              # static gain at the final command (4 equilibria, no simulation;
                              # right once the eye has settled); "mc": K noisy copies
noise_copies: 16              # K, noisy copies per saccade for noise_method=mc (K simulations)
noise_seed: 0                 # seed of the mc draws, common to all saccades (common random numbers)
# The two levels are hand-calibrated (docs/noise.md): on the paper optimum's 20 deg horizontal
# saccade each alone gives a final-gaze SD of about 0.5 deg (together 0.7 deg, 3.5 % of it).
