"""The tuning sweeper of ``make tune``: hydra-optuna-sweeper's OptunaSweeper plus what a long
search on a small machine needs (agents/tune.py has the whole story; Hydra only instantiates
sweepers defined under ``hydra_plugins``, hence this module)."""

from __future__ import annotations

import logging
import sys
import warnings
from pathlib import Path
from typing import Any

from hydra_plugins.hydra_optuna_sweeper.optuna_sweeper import OptunaSweeper
from omegaconf import DictConfig

from agents.sweep_checks import NTHREAD_KEY
from agents.tune import (
    TRIAL_FILE,
    SearchSpaceError,
    _parse,
    check_counts,
    check_search_space,
    write_table,
)

log = logging.getLogger(__name__)


def finished_score(trial_dir: Path) -> float | None:
    """The score a trial's job wrote (``trial.json``) before the search was interrupted, or
    None when it did not finish."""
    import json
    import math

    try:
        score = json.loads((trial_dir / TRIAL_FILE).read_text())["score"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return float(score) if isinstance(score, (int, float)) and math.isfinite(score) else None


class TuneSweeper(OptunaSweeper):
    """``OptunaSweeper`` with checks, resume, a baseline trial and the table (module doc).

    ``baseline``: ``{key: value}`` enqueued as the first trial of a new study (null: none);
    ``validate``: the dotted name of the function that checks a trial's composed config
    (raises ``ConfigError``; ``make fit`` has its own section); ``objective``: what a trial's
    score is, for the table; the other arguments are the plugin's (``hydra/sweeper/optuna``).
    """

    def __init__(self, baseline: Any = None, validate: str = "agents.train.build_configs",
                 objective: str | None = None, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.baseline = dict(baseline) if baseline else {}
        self.validate = validate
        self.objective = objective

    def setup(self, *, hydra_context, task_function, config: DictConfig) -> None:
        super().setup(hydra_context=hydra_context, task_function=task_function, config=config)
        self._hydra_context = hydra_context
        self._config = config

    def sweep(self, arguments: list[str]) -> Any:
        import optuna

        impl = self.sweeper
        given = [f"{k!s}={v}" for k, v in (impl.params or {}).items()] + list(arguments)
        try:
            check_counts(impl.n_trials, impl.n_jobs, impl.max_failure_rate)
            parsed = _parse(given)
            fixed = [o.input_line for o in parsed if not o.is_sweep_override()]
            checks = check_search_space([o.input_line for o in parsed if o.is_sweep_override()])
            self._check_configs(fixed, checks)
        except SearchSpaceError as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
        sweep_dir = Path(str(self._config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        study = optuna.create_study(study_name=impl.study_name, storage=impl.storage,
                                    sampler=optuna.samplers.RandomSampler(),
                                    directions=impl._get_directions(), load_if_exists=True)
        trials = study.get_trials(deepcopy=False)
        setup = sorted(o for o in given if not o.startswith(NTHREAD_KEY + "="))
        stored = study.user_attrs.get("setup")
        if trials and stored is not None and stored != setup:
            print(f"error: study {study.study_name} in {impl.storage} was run with "
                  f"{stored}, this search gives {setup}: resume it with the same overrides, "
                  "or start another study (hydra.sweeper.study_name=...)", file=sys.stderr)
            raise SystemExit(2)
        study.set_user_attr("setup", setup)
        for t in trials:  # left running by an interrupted search
            if t.state == optuna.trial.TrialState.RUNNING:
                score = finished_score(sweep_dir / str(t.number))
                if score is not None:  # the job ended, the sweeper was killed before its tell
                    study._storage.set_trial_values(t._trial_id, [score])
                    study._storage.set_trial_state(t._trial_id,
                                                   optuna.trial.TrialState.COMPLETE)
                    log.warning(f"trial {t.number} had finished before the interruption: "
                                f"its score {score:.4g} recorded")
                    continue
                study._storage.set_trial_user_attr(t._trial_id, "failure", "interrupted")
                study._storage.set_trial_state(t._trial_id, optuna.trial.TrialState.FAIL)
                log.warning(f"trial {t.number} was interrupted: recorded as failed")
        done = [t for t in trials if t.state != optuna.trial.TrialState.WAITING]
        if done and hasattr(impl.sampler, "reseed_rng"):
            impl.sampler.reseed_rng()  # a resumed search: no repeat of the first proposals
        if not trials and self.baseline:
            searched_keys = {k for k, _ in checks}
            base = {k: v for k, v in self.baseline.items() if k in searched_keys}
            if base:
                with warnings.catch_warnings():  # enqueue_trial is "experimental" in 2.10
                    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                    study.enqueue_trial(base)
                study.set_user_attr("baseline_trial", 0)
                study.set_user_attr("baseline", base)
        total = impl.n_trials
        impl.n_trials = max(int(total) - len(done), 0)
        impl.job_idx = len(done)  # trial directories go on numbering: <sweep dir>/<trial>
        log.info(f"study {study.study_name}: {len(done)} trials in {impl.storage}, "
                 f"{impl.n_trials} to run (n_trials={total})")
        try:
            return super().sweep(arguments)
        finally:
            try:
                path = write_table(sweep_dir, impl.study_name, impl.storage,
                                   objective=self.objective)
                print(f"tuning table: {path}")
            except Exception as exc:  # never hide the search's own outcome
                print(f"tuning table not written: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _check_configs(self, fixed: list[str], checks: list[tuple[str, list[str]]]) -> None:
        """Compose and validate the config at each searched extreme (one key at a time)."""
        from hydra.utils import get_method

        from agents.sweep_checks import check_job

        loader = self._hydra_context.config_loader
        validate = get_method(self.validate)
        problem = check_job(loader, self._config, fixed, validate=validate)
        if problem:
            raise SearchSpaceError(f"the fixed overrides {fixed}: {problem}")
        for _, settings in checks:
            for setting in settings:
                problem = check_job(loader, self._config, [*fixed, setting], validate=validate)
                if problem:
                    raise SearchSpaceError(f"search space: {setting}: {problem}")
