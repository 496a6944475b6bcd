# The saccade task (eyesim/env.py, SaccadeConfig). Angles in degrees, rates in 1/s.
horizon_s: 0.8              # simulated time per saccade, s (plant settled to 0.03 deg)
B_range: [1.0, 150.0]       # pulse decay rate B, 1/s (eq. 3)
D_range_deg: [-30.0, 30.0]  # final motor angle D, deg (eq. 5)
k_range: [1.0, 25.0]        # integrator gain k, 1/s (eq. 2)
goal_range_deg: 40.0        # goal yaw and pitch uniform in +-this, deg
min_amplitude_deg: 3.0      # goals 3-60 deg from the start (docs/reference/human.md)
max_amplitude_deg: 60.0
reset_limit_deg: 40.0       # back to primary when the eye leaves +-40 deg
motor_reset_limit_deg: 45.0 # ... or a motor ends beyond +-45 deg (keeps the state bounded)
obs_scale_rot_deg: 40.0     # state scaling (eq. 1 -> about [-1, 1])
obs_scale_motor_deg: 30.0
obs_scale_goal_deg: 40.0
divergence_penalty: 100.0   # reward of a diverged simulation: minus this
nthread: 1                  # rollout threads (null = one per core); 1: with train.overlap the
                            # simulation takes one core and the updates the other
plant: eye3                 # the plant (set by the plant group, conf/plant): models/<plant>/
model_path: null            # another MJCF file; null = the plant's models/<plant>/<plant>.xml
B_scale: linear             # action -> B: "linear" (eq. 6) or "log" (log-uniform, same range)
k_scale: log                # action -> k: "log" (log-uniform, same range) or "linear" (eq. 6)
pulse: paper                # pulse shape (eq. 3): "paper" A t^2 e^{-Bt}, or "gamma3" / "gamma4": same peak
                            # time 2/B, 1.5x / 2x faster decay (eyesim/pulse.py)
energy_scale: 1.0           # factor on the energy cost (eq. 9): 1 for eye3 (conf/plant/eye6.yaml)
force_scale: 1.0            # factor on the force cost (eq. 11): 1 for eye3 (conf/plant/eye6.yaml)
