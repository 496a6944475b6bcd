# Twin-Q SAC (agents/sac.py). Networks are the paper's (Section III-B).
gamma: 0.0              # one saccade = one episode: the critics regress the immediate reward
tau: 0.005              # Polyak rate (used only with target networks, gamma > 0)
actor_lr: 1.0e-3        # Adam
critic_lr: 1.0e-3
alpha_lr: 1.0e-3
batch_size: 256         # minibatch, transitions
init_alpha: 0.01        # entropy temperature at start (small: one-step task, rewards ~0.1-1)
autotune: true          # tune alpha toward target_entropy
target_entropy: 0.0     # nats at the start of training (null = -act_dim, SAC's usual fixed target)
target_entropy_final: -36.0 # nats at the end, reached linearly (-4 per action dim; null: fixed)
target_entropy_end: 1.0  # fraction of training at which it is reached (then held)
actor_hidden: [32, 32, 32]
critic1_hidden: [128, 64, 32]
critic2_hidden: [128, 128, 16]
log_std_min: -5.0
log_std_max: 2.0
use_target_networks: null   # null = only when gamma > 0
actor_q: min             # actor ascends the "min" of the twin critics (paper) or their "mean"
critic_heads: total      # "total": each critic predicts the log-cost target; "costs": the five
                         # weighted costs of eq. 7 (softplus heads), Q = -log(sum + train.reward_eps)
critic_cost_weight: 1.0  # critic_heads=costs: weight of the per-cost loss on log(c + critic_cost_eps)
critic_cost_eps: 0.002   # critic_heads=costs: offset of that per-cost log (cost units of eq. 7)
critic_layernorm: true   # layer normalisation before each hidden nonlinearity of the critics (docs/learner.md)
critic_activation: silu  # the critics' hidden nonlinearity: silu (smooth action gradient) or relu (the paper's; docs/learner.md)
