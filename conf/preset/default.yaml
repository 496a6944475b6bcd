# @package _global_
# The default learner of `make train`: its settings are the defaults of conf/agent, conf/env
# and conf/config.yaml themselves. Choose the first landing's learner with `preset=paper`.
