# @package _global_
# eye3 with muscle viscosity (models/eye3v/): eye3's model with viscous horizontal strings (MR,
# LR tendon damping 4.5 N s/m), so that its step-response time constants are ~200 ms
# horizontally and vertically, as in the human orbit (models/eye3v/README.md, docs/fit.md).
# Same motors, strings, geometry and static equilibria as eye3, so every task number (pulse
# ranges, limits, state scales) is eye3's, conf/env/saccade.yaml's.
# `make train ARGS="plant=eye3v"`; the fit, in a study of its own:
# `python -m agents.fit --multirun plant=eye3v hydra.sweeper.study_name=eyesim-fit-eye3v`.
env:
  plant: eye3v          # models/eye3v/eye3v.xml: motors H, R, L; six strings in antagonist pairs
