# The same sweep on a SLURM cluster, one array task per job (hydra-submitit-launcher):
#   python -m agents.train --multirun hydra/launcher=slurm \
#       reward=full,no_force,no_overshoot,no_energy seed=0,1,2
# The command blocks until the array is done (run it in tmux/screen on the login node), then
# writes ablation.md; else `python -m agents.ablation sweep_dir=multirun/<date>/<time>`.
# The sweep directory must be on a file system the compute nodes share.
# EDIT the lines marked EDIT for your cluster. Every key: hydra_submitit_launcher's
# SlurmQueueConf (`python -m agents.train hydra/launcher=slurm --cfg hydra -p hydra.launcher`).
defaults:
  - submitit_slurm
  - _self_

partition: null          # EDIT: sbatch --partition (null = the cluster's default)
account: null            # EDIT: sbatch --account (null = your default account)
qos: null                # EDIT if your cluster needs a QoS
timeout_min: 240         # EDIT: wall-clock limit per job, minutes (train.episodes=20000 takes
                         # ~5 min on 2 cores; the paper's 300000 about 16x that)
cpus_per_task: 2         # cores per job; each job runs env.nthread = this many rollout threads
mem_gb: 8                # memory per job, GB (replay buffer + test sets)
gpus_per_node: null      # CPU-only: the networks are tiny
array_parallelism: 12    # array tasks at once (12 = the whole Table I sweep)
max_num_timeout: 0       # no automatic requeue on timeout
setup:                   # EDIT: shell lines run before each job (modules, environment)
  # - module load python/3.11
  - source ${hydra.runtime.cwd}/.venv/bin/activate
additional_parameters: {}  # any other sbatch option, e.g. {mail-type: END, mail-user: you@x}
