# @package _global_
# The learner as the paper describes it and as eyesim first ran it: eq. 6's linear action map,
# SAC's usual fixed target entropy (-act_dim), 0.5 updates per saccade on 30,000 saccades, no
# overlap of simulation and learning (so the simulation gets every core), plain ReLU critics, a
# replay buffer of 300,000 saccades and no random restarts of the chains.
# Same networks and reward as the default; its batch of 256 and an actor step on every update.
# `make train ARGS="preset=paper"`.
env:
  B_scale: linear
  k_scale: linear
  nthread: null
agent:
  batch_size: 256     # eyesim's first landing (the default is 128 since docs/speed.md)
  actor_delay: 1      # SAC's schedule: the actor steps on every update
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
