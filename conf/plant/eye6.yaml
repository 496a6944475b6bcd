# @package _global_
# The six-cable eye of the paper's future work (models/eye6/, docs/reference/eye6.md): one
# motor per cable, IR MR SR LR IO SO; no antagonist pairs built in. `make train ARGS="plant=eye6"`.
# Only env keys (and the train and agent keys below) differ from eye3 (the reward presets,
# conf/reward, stay the paper's weights):
env:
  plant: eye6                 # models/eye6/eye6.xml: straight cable paths (the wrapped variant:
                              # env.model_path=<checkout>/models/eye6/eye6_wrap.xml)
  # D is an offset from each motor's primary angle (eyesim:primary_motors, ~115 deg): a spindle
  # (r = 24 mm) moves its cable 0.42 mm per degree, a sixth of eye3's rod tips (100-140 mm);
  # the measured equilibria need ~10 deg of MR/LR per 10 deg horizontal but ~30 deg of IR/SR
  # per 10 deg vertical (models/eye6/README.md)
  D_range_deg: [-100.0, 100.0]
  motor_reset_limit_deg: 110.0  # back to primary when a motor ends this far from its primary
  obs_scale_motor_deg: 100.0    # state scaling of the motor angles (offsets from primary)
  # eq. 9 charges motor velocity in deg^2/s; eye6's motor degree moves its cable ~1/5 as far as
  # eye3's (24 mm against ~120 mm per rad), so the same cable speed costs ~25x more:
  # (24/120)^2 = 0.04 keeps the paper's price per unit of cable speed
  energy_scale: 0.04
  # The force term (eq. 11) needs antagonist pairs, which eye6 has not (they are to emerge): for
  # a plant without pairs the force cost is sum_i (T_i - T_i^primary)^2 (N^2; eyesim/reward.py,
  # tension_change_cost), 0 at primary like eq. 11. The reward's optimum (CMA-ES, chained
  # standard-set saccades) pays 0.89 N^2 of it on eye6 against eye3's 0.215 N^2 of eq. 11, about
  # 4x: 1/4 brings it back to eye3's size, so lambda_f keeps the paper's balance against
  # accuracy (docs/eye6.md)
  force_scale: 0.25
  # a rollout thread per core: eye6's six motors simulate slower, and without restarts the
  # simulation gains more than it takes from the updates (make train: 287 s; on one thread 307 s)
  nthread: null
train:
  # no random restarts: eye6's cables are not in antagonist pairs, so independent random motor
  # angles slacken or over-stretch them (eye3's restarts, docs/learner.md, were not
  # measured on eye6, whose results in docs/eye6.md come from chains without them)
  restart_fraction: 0.0
  # eye3's budget before it became 30,000 saccades at 2 updates each on a 10,000-saccade buffer:
  # on eye6 this one reaches the higher reward (quick evaluation -1.285 against -1.364, seed 0;
  # docs/eye6.md)
  episodes: 60000
  updates_per_saccade: 1.0
  buffer_size: 30000
agent:
  # the update of docs/eye6.md's runs, kept: eye3's cheaper update (batch 128, the actor on every
  # other update; docs/speed.md) was not measured on eye6
  batch_size: 256
  actor_delay: 1
