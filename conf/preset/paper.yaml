# @package _global_
# The learner as the paper describes it and as eyesim first ran it: eq. 6's linear action map,
# SAC's usual fixed target entropy (-act_dim), no overlap of simulation and learning. Same
# networks, reward, episodes and batch as the default. `make train ARGS="preset=paper"`.
env:
  B_scale: linear
  k_scale: linear
agent:
  target_entropy: null
  target_entropy_final: null
  actor_q: min
train:
  overlap: false
