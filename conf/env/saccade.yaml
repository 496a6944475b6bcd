# The saccade task (eyesim/env.py). Every default is SaccadeConfig's, registered by
# agents/config.py as env/base_saccade: `make train` and gym.make("eyesim/Saccade-v0") are one
# task. Angles in degrees, rates in 1/s. Every key: python -m agents.train --cfg job -p env
defaults:
  - base_saccade
  - _self_

# the one setting `make train` changes, a machine setting, not the task's: one rollout thread
# (SaccadeConfig's default is one per core), so that with train.overlap the simulation takes
# one core and the updates the other
nthread: 1
