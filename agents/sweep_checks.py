"""Hydra callback of `python -m agents.train` (conf/config.yaml, hydra.callbacks).

* A single run (``on_run_start``): :func:`agents.config.preflight` before Hydra creates the run
  directory and writes ``.hydra/`` into it; a bad value, an unusable checkpoint or a resume that
  would change the run stops with one line and exit status 2, the run directory as it was.

* Before any job starts (``on_multirun_start``): expands the sweep into its jobs, composes each
  job's config and validates it with :func:`agents.config.build_configs` (and, with
  ``resume=true``, that its checkpoint exists). A bad job (unknown preset, negative weight,
  unknown key added with ``+``) stops the whole sweep with exit status 2 and a message naming
  the key and the jobs; nothing is launched. Hydra itself already refuses an unknown key
  without ``+`` when it composes the sweep. (Inside a job, ``agents.train.main`` turns a
  ConfigError into SystemExit, which the joblib launcher answers by killing every running job.)
  Also refused: a run directory name longer than the file system allows.
* Threads: a job gets ``env.nthread`` = the launcher's ``cpus_per_task`` (1 for joblib, which
  runs one job per core) unless the command line sets ``env.nthread``; so parallel jobs do not
  each start one rollout thread per core.
* A job that raises (``on_job_end``) leaves ``error.txt`` (its traceback) in its run directory;
  the other jobs go on (Hydra keeps the exception and raises it when all jobs are done).
* At the end, also when a job failed (then from an exit hook), the sweep directory gets
  ``ablation.md`` / ``ablation.csv`` (:func:`agents.ablation.write_ablation`), missing runs
  listed.
"""

from __future__ import annotations

import atexit
import logging
import os
import sys
import traceback
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, flag_override, open_dict

from agents import ablation, cli

log = logging.getLogger(__name__)
NTHREAD_KEY = "env.nthread"


def sweep_jobs(config: DictConfig, config_loader=None) -> list[list[str]]:
    """Per-job override lists of the multirun described by ``config`` (the master config)."""
    params = OmegaConf.select(config, "hydra.sweeper.params")
    params = OmegaConf.to_container(params, resolve=True) if params is not None else None
    task = OmegaConf.to_container(config.hydra.overrides.task, resolve=False)
    return ablation.expand_sweep(task, params, config_loader)


def _job_dir(cfg: DictConfig) -> Path:
    return Path(str(cfg.hydra.sweep.dir)) / str(cfg.hydra.sweep.subdir)


def _name_max(path: Path, default: int = 255) -> int:
    """Longest file name (bytes) on the file system of ``path``'s nearest existing ancestor."""
    for p in (path, *path.parents):
        if p.exists():
            try:
                return int(os.pathconf(p, "PC_NAME_MAX"))
            except (OSError, ValueError, AttributeError):
                return default
    return default


def check_job(config_loader, config: DictConfig, job: list[str], num: int = 0,
              validate=None) -> str | None:
    """Compose job number ``num`` like the launcher will and validate it (``validate(cfg)``,
    default :func:`agents.config.build_configs`); the problem, or None."""
    from agents.config import ConfigError, build_configs

    try:
        cfg = config_loader.load_sweep_config(config, list(job))
    except Exception as exc:  # Hydra's composition errors (unknown preset, bad syntax)
        return f"{type(exc).__name__}: {exc}".strip()
    with open_dict(cfg.hydra.job):  # what the launcher sets (hydra.sweep.subdir may use them)
        cfg.hydra.job.num = num
        cfg.hydra.job.id = f"{cfg.hydra.job.name}_{num}"
    try:
        (validate or build_configs)(cfg)
    except ConfigError as exc:
        return f"ConfigError: {exc}"
    job_dir = _job_dir(cfg)
    too_long = [p for p in job_dir.parts if len(os.fsencode(p)) > _name_max(job_dir)]
    if too_long:
        return ("OSError: the run directory name (hydra.sweep.subdir: the job's overrides) is "
                f"longer than the file system's {_name_max(job_dir)} bytes: use fewer or "
                "shorter overrides, or hydra.sweep.subdir='${hydra.job.num}'")
    if cfg.get("resume"):
        from agents.checkpoint import CheckpointError, load_checkpoint
        from agents.config import check_resume

        ckpt = job_dir / "checkpoint.pt"
        if not ckpt.is_file():
            return f"ConfigError: resume=true but no checkpoint at {ckpt}"
        try:
            check_resume(cfg, load_checkpoint(ckpt), ckpt)
        except (ConfigError, CheckpointError) as exc:
            return f"{type(exc).__name__}: {exc}"
    return None


def check_jobs(config_loader, config: DictConfig, jobs: list[list[str]]) -> dict[str, list]:
    """Problem -> the jobs that have it, over all ``jobs``."""
    problems: dict[str, list] = {}
    for num, job in enumerate(jobs):
        problem = check_job(config_loader, config, job, num)
        if problem is not None:
            problems.setdefault(problem, []).append(job)
    return problems


def format_problems(problems: dict[str, list], jobs: list[list[str]], examples: int = 2) -> str:
    """The error message: each problem once, with the sweep overrides of (some of) its jobs."""
    values: dict[str, set] = {}
    for job in jobs:
        for key, value in map(cli.split_override, job):
            values.setdefault(key, set()).add(value)
    swept = {k for k, v in values.items() if len(v) > 1}
    n_bad = sum(len(v) for v in problems.values())
    lines = [f"the sweep was not started: {n_bad} of {len(jobs)} jobs have a bad configuration"]
    for problem, bad in problems.items():
        lines.append(f"  {problem}")
        if len(bad) == len(jobs):
            lines.append("    in every job")
            continue
        shown = "; ".join(" ".join(o for o in job if cli.split_override(o)[0] in swept)
                          for job in bad[:examples])
        more = f" (and {len(bad) - examples} more)" if len(bad) > examples else ""
        lines.append(f"    in {len(bad)} job(s): {shown}{more}")
    return "\n".join(lines)


class SweepChecks(Callback):
    """Validate every job before launch, keep failures, write the ablation table at the end.

    ``job_nthread``: rollout threads per job when the command line does not set
    ``env.nthread``: "auto" (the launcher's ``cpus_per_task``, else 1), an int, or None (leave
    ``env.nthread`` alone). ``ablation``: write ``ablation.md`` / ``.csv`` at the end.
    """

    def __init__(self, job_nthread: Any = "auto", ablation: bool = True) -> None:
        self.job_nthread = job_nthread
        self.ablation = bool(ablation)
        self._sweep_dir: Path | None = None

    # ------------------------------------------------------------------------ single run
    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        from agents.checkpoint import CheckpointError
        from agents.config import ConfigError, preflight
        from agents.rundir import RunLock, RunLocked

        run_dir = Path(str(config.hydra.run.dir))
        try:
            preflight(config, run_dir)
            # held from here (before Hydra writes .hydra/) to the end of this process
            self._lock = RunLock(run_dir, "training").acquire()
        except (ConfigError, CheckpointError, RunLocked) as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None

    def on_run_end(self, config: DictConfig, **kwargs: Any) -> None:
        lock = getattr(self, "_lock", None)
        if lock is not None:
            lock.release()
            self._lock = None

    # ----------------------------------------------------------------- multirun, master
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        # Hydra turns a callback's exceptions into warnings: a bad job stops the sweep with
        # SystemExit; a failure of this check itself only warns (the sweep goes on unchecked).
        try:
            self._check(config)
        except SystemExit:
            raise
        except Exception as exc:
            log.warning(f"the sweep's jobs were NOT validated ({type(exc).__name__}: {exc})")
        if self.ablation:
            self._sweep_dir = Path(str(config.hydra.sweep.dir))
            atexit.register(self._write_ablation)

    def _check(self, config: DictConfig) -> None:
        from hydra.core.global_hydra import GlobalHydra

        gh = GlobalHydra.instance()
        if not gh.is_initialized():
            raise RuntimeError("GlobalHydra is not initialised")
        loader = gh.config_loader()
        nthread = self._set_nthread(config, sweep_jobs(config, loader))
        jobs = sweep_jobs(config, loader)
        problems = check_jobs(loader, config, jobs)
        if problems:
            print(f"error: {format_problems(problems, jobs)}", file=sys.stderr)
            raise SystemExit(2)
        log.info(f"validated the configs of all {len(jobs)} jobs")
        if nthread is not None:
            log.info(f"each job simulates on {NTHREAD_KEY}={nthread} thread(s)")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        self._write_ablation()

    def _set_nthread(self, config: DictConfig, jobs: list[list[str]]) -> int | None:
        """Add ``env.nthread`` to the sweeper's params unless a job sets it; the value or None."""
        if self.job_nthread is None or not jobs:
            return None
        if any(cli.split_override(o)[0] == NTHREAD_KEY for o in jobs[0]):
            return None  # set on the command line
        if self.job_nthread == "auto":
            n = OmegaConf.select(config, "hydra.launcher.cpus_per_task") or 1
        else:
            n = int(self.job_nthread)
        with flag_override(config.hydra, ["readonly", "struct"], [False, False]):
            if config.hydra.sweeper.get("params") is None:
                config.hydra.sweeper.params = {}
            with open_dict(config.hydra.sweeper.params):
                config.hydra.sweeper.params[NTHREAD_KEY] = str(int(n))
        return int(n)

    def _write_ablation(self) -> None:
        if self._sweep_dir is None:
            return
        sweep_dir, self._sweep_dir = self._sweep_dir, None  # once: end of sweep or exit hook
        atexit.unregister(self._write_ablation)
        try:
            groups = ablation.write_ablation(sweep_dir)
        except Exception as exc:  # never hide the sweep's own outcome
            print(f"ablation not written: {type(exc).__name__}: {exc}", file=sys.stderr)
            return
        missing = [r for g in groups for r in g.runs if r.table1 is None]
        n = sum(len(g.runs) for g in groups)
        print(f"ablation of {n - len(missing)}/{n} runs: {sweep_dir / 'ablation.md'}")
        for r in missing:
            print(f"missing run: {' '.join(r.overrides)}: {r.reason}", file=sys.stderr)

    # ---------------------------------------------------------------------- each job
    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        err = self._error_file(config)
        if err is not None and err.is_file():
            err.unlink()  # a rerun into the same directory

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        err = self._error_file(config)
        # the dataclass field behind JobReturn.return_value (which re-raises on failure)
        exc = getattr(job_return, "_return_value", None)
        if err is None or job_return.status != JobStatus.FAILED or \
                not isinstance(exc, BaseException):
            return
        text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        err.write_text(f"overrides: {' '.join(job_return.overrides or [])}\n{text}")

    @staticmethod
    def _error_file(config: DictConfig) -> Path | None:
        """``<run dir>/error.txt`` of a multirun job (None in a single run)."""
        out = OmegaConf.select(config, "hydra.runtime.output_dir")
        if out is None or OmegaConf.select(config, "hydra.mode") != RunMode.MULTIRUN:
            return None
        return Path(str(out)) / ablation.ERROR_FILE
