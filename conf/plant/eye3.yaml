# @package _global_
# The plant: which eye model (models/<plant>/) the task drives. eye3 is the paper's 3-motor eye;
# its task numbers (pulse ranges, limits, state scales) are conf/env/saccade.yaml's. A new
# plant is a model folder plus a file here that names it and sets what differs (env.*).
env:
  plant: eye3           # models/eye3/eye3.xml: motors H, R, L; six strings in antagonist pairs
