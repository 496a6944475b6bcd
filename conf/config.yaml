# eyesim training: `python -m agents.train` (or `make train`). The defaults of seed, resume,
# overwrite, train.*, eval.* and record.* are the dataclasses of agents/config.py (RunConfig,
# TrainConfig, EvalConfig, RecordConfig, registered as base_config), each with its unit; the
# task's and the agent's are SaccadeConfig's and SACConfig's. Show them all:
#   python -m agents.train --cfg job
defaults:
  - base_config
  - agent: sac
  - env: saccade
  - reward: full
  - _self_
  - plant: eye3         # the eye model (conf/plant): eye3 = models/eye3/ (after _self_: a plant
                        # may set train keys too, e.g. eye6's restart_fraction)
  - preset: default     # "paper": the paper's learner (conf/preset/paper.yaml)
  - override hydra/launcher: local   # --multirun: joblib, one job per core (conf/hydra/launcher)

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
