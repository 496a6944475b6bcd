# Twin-Q SAC (agents/sac.py). Every default is SACConfig's, registered by agents/config.py as
# agent/base_sac: `make train` and `SAC(obs_dim, act_dim)` are one learner. The networks are
# the paper's (Section III-B); a preset (conf/preset) or the command line changes the rest, e.g.
# agent.actor_lr=3e-4. See every key and its value: python -m agents.train --cfg job -p agent
defaults:
  - base_sac
  - _self_
