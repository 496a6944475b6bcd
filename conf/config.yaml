# eyesim training: `python -m agents.train` (or `make train`). Every number with its unit.
defaults:
  - agent: sac
  - env: saccade
  - reward: full
  - _self_
  - plant: eye3         # the eye model (conf/plant): eye3 = models/eye3/ (after _self_: a plant
                        # may set train keys too, e.g. eye6's restart_fraction)
  - preset: default     # "paper": the paper's learner (conf/preset/paper.yaml)
  - override hydra/launcher: local   # --multirun: joblib, one job per core (conf/hydra/launcher)

seed: 0                 # seeds the env chains, the agent and the test sets' policy noise
resume: false           # continue from <run_dir>/checkpoint.pt (set hydra.run.dir to the run)
overwrite: false        # a fresh run may replace the results of another run in its directory

train:
  episodes: 30000       # training budget, saccades (one saccade = one episode; whole batches)
  batch_envs: 128       # saccades simulated per batch (vector env size)
  updates_per_saccade: 2.0    # gradient updates per collected saccade
  lr_final_fraction: 0.1      # learning rates decay linearly to this fraction at the end
  overlap: true         # simulate the next batch while the last one's updates run (one-batch lag)
  random_episodes: 2048 # first saccades use uniform random actions (exploration)
  explore_fraction: 0.0  # fraction of each batch acting with wide Gaussian noise about the policy's mean
  explore_std: 0.3      # its std in the pre-tanh action at the start ...
  explore_std_final: 0.3  # ... and at the end (linear)
  restart_fraction: 0.25  # after each saccade a chain restarts, with this probability, settled at ...
  restart_range_deg: 15.0  # ... motor angles uniform in primary +- this: starts off the policy's
                           # own end points (README, "The learner"); 0: chains only return to primary
  learning_starts: 1024 # no updates before the buffer holds this many saccades
  buffer_size: 10000    # replay capacity, saccades: the critics fit the last 10,000 (README, "The learner")
  reward_transform: log # critic target: "log" = -log(cost + reward_eps), or "none" (raw eq. 7)
  reward_eps: 0.01      # offset of the log transform (cost units of eq. 7)
  eval_every: 4000      # saccades between evaluations (metrics.csv rows, checkpoint)
  eval_chains: 8        # quick evaluation: parallel chains ...
  eval_saccades: 32     # ... of this many chained saccades each (fixed seed)
  snapshot_fractions: [0.0, 0.1, 0.25, 0.5, 1.0]  # keep actor snapshots (Fig. 7) at these
  torch_threads: 1      # torch intra-op threads (the paper's nets are tiny)
  progress: true        # tqdm progress bar

eval:
  enabled: true         # run the final evaluation (table1.json, figures, report.md)
  n_chained: 1000       # the standard chained test set of REFERENCE.md
  n_mild: 300           # the milder set: 5-30 deg saccades within +-30 deg
  seed: 2024            # seed of the test sets' goals (fixed: same test set for every run)

record:
  enabled: true         # write training.rrd (Fig. 7 goals per evaluation) and saccades.rrd
  every: 2              # log every k-th simulation step
  max_saccades: 200     # saccades of the test sets written to saccades.rrd
  live: false           # stream training to a viewer: false, spawn, serve (browser), or a
                        # viewer's address rerun+http://HOST:PORT/proxy (eyesim/live.py)
  live_port: 9876       # gRPC port for live=spawn / live=serve
  live_web_port: 9090   # web-viewer port for live=serve

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [resume, overwrite]
  callbacks:
    sweep_checks:         # --multirun only: validate every job first, write ablation.md at the end
      _target_: agents.sweep_checks.SweepChecks
      job_nthread: auto   # env.nthread per job unless given: the launcher's cpus_per_task, else 1
      ablation: true      # write <sweep dir>/ablation.md and ablation.csv (agents.ablation)
