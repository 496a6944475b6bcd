# @package _global_
# The learner as the paper describes it and as eyesim first ran it: eq. 6's linear action map,
# SAC's usual fixed target entropy (-act_dim), 0.5 updates per saccade on 30,000 saccades, no
# overlap of simulation and learning (so the simulation gets every core), plain ReLU critics, a
# replay buffer of 300,000 saccades and no random restarts of the chains.
# Same networks, reward and batch as the default.
# `make train ARGS="preset=paper"`.
env:
  B_scale: linear
  k_scale: linear
  nthread: null
agent:
  target_entropy: null
  target_entropy_final: null
  actor_q: min
  critic_layernorm: false
  critic_activation: relu
train:
  buffer_size: 300000
  episodes: 30000
  updates_per_saccade: 0.5
  eval_every: 2000
  overlap: false
  restart_fraction: 0.0
