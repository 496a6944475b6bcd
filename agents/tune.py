"""Reward weights chosen by the human-likeness score: ``python -m agents.tune --multirun``.

``make tune`` (issue 15, the paper's Sec. VII: "without a single quantitative metric ... it is
not possible to optimize these parameters in a principled way"). Each trial trains the agent
of ``make train`` with the trial's weights (conf/tune.yaml: a smaller budget), evaluates it
on the standard test set and returns the score of :func:`eyesim.analysis.human_likeness`;
the Optuna sweeper (hydra-optuna-sweeper, conf/hydra/sweeper/tune.yaml) minimises it.

:class:`~hydra_plugins.eyesim_tune.tune_sweeper.TuneSweeper` is the plugin's ``OptunaSweeper``
with what a long search needs here:

* the search space is checked before anything runs: a negative bound, or a value that makes
  a bad config (unknown key, unknown pulse or duration name), stops with a message naming it;
* the study lives in its storage (SQLite in the sweep directory by default): run the same
  command again and an interrupted search resumes there, trials left running by the
  interruption are recorded as failed, ``n_trials`` counts the trials of the whole study and
  trial directories go on numbering where they stopped;
* the first trial of a new study is the paper's weights (``baseline``), trained on the same
  budget and seed, so the table holds the tuned score against the paper's;
* a trial that fails is recorded as failed and the search goes on (``max_failure_rate``:
  the fraction of a batch that may fail before the search stops);
* at the end, and after a failure, ``tune.md`` / ``tune.csv`` in the sweep directory list
  every trial with its score and terms, the best weights and which properties moved into
  (or out of) their bands against the paper's weights (:func:`write_table`; also
  ``python -m agents.tune table=<sweep dir>``).
"""

from __future__ import annotations

import csv
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from agents import cli
from agents.config import CONF_DIR
from agents.sweep_checks import SweepChecks
from eyesim import numfmt

log = logging.getLogger(__name__)
os.environ.setdefault("SQLALCHEMY_SILENCE_UBER_WARNING", "1")  # optuna 2.10 on SQLAlchemy 1.4

STORAGE_FILE = "optuna.db"
TRIAL_FILE = "trial.json"


class SearchSpaceError(ValueError):
    """A bad search space, found before any trial runs."""


def check_counts(n_trials, n_jobs, max_failure_rate) -> None:
    """SearchSpaceError naming ``hydra.sweeper.n_trials`` (>= 1), ``n_jobs`` (>= 1) or
    ``max_failure_rate`` (in [0, 1]) when out of range."""
    for key, value in (("n_trials", n_trials), ("n_jobs", n_jobs)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise SearchSpaceError(f"hydra.sweeper.{key} must be an integer >= 1, got {value!r}")
    if isinstance(max_failure_rate, bool) or not isinstance(max_failure_rate, (int, float)) \
            or not 0.0 <= max_failure_rate <= 1.0:
        raise SearchSpaceError(f"hydra.sweeper.max_failure_rate must be in [0, 1], got "
                               f"{max_failure_rate!r}")


# ------------------------------------------------------------------------ search space
def _numbers(override) -> list[tuple[str, Any]]:
    """(what, value) of every number bounding a sweep override (interval, range, choice)."""
    from hydra.core.override_parser.types import ChoiceSweep, IntervalSweep, RangeSweep

    v = override.value()
    if isinstance(v, IntervalSweep):
        return [("lower bound", v.start), ("upper bound", v.end)]
    if isinstance(v, RangeSweep):
        return [("range start", v.start), ("range stop", v.stop)]
    if isinstance(v, ChoiceSweep):
        return [("choice", x) for x in v.list]
    return [("value", v)]


def _parse(overrides: list[str]) -> list:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        return OverridesParser.create().parse_overrides(list(overrides))
    except Exception as exc:  # hydra's OverrideParseException: the text names the override
        raise SearchSpaceError(f"search space: {exc}") from None


def check_search_space(overrides: list[str]) -> list[tuple[str, list[str]]]:
    """Parse the searched overrides; SearchSpaceError naming a key with a negative bound.

    Returns, per key, the extreme settings to validate as configs (``key=value`` strings:
    an interval's two bounds, every choice, a fixed value).
    """
    from hydra.core.override_parser.types import IntervalSweep

    out = []
    for o in _parse(overrides):
        key = o.get_key_element()
        values = _numbers(o)
        for what, x in values:
            if isinstance(x, (int, float)) and not isinstance(x, bool) and x < 0:
                raise SearchSpaceError(
                    f"search space: {key} has a negative {what} {x:g} "
                    f"({o.input_line}); every searched number must be >= 0")
        if isinstance(o.value(), IntervalSweep) and not values[0][1] < values[1][1]:
            raise SearchSpaceError(f"search space: {key}: the interval {o.input_line} is empty")
        out.append((key, [f"{key}={x}" for _, x in values]))
    return out


# ------------------------------------------------------------------------ the callback
# (the sweeper itself: hydra_plugins/eyesim_tune/tune_sweeper.py, where Hydra looks for it)
class TuneChecks(SweepChecks):
    """The sweep callback of ``make train`` (error.txt per failed job, threads per job) for
    the tuning search: the jobs are checked by :class:`TuneSweeper`, no ablation table."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from agents.sweep_checks import NTHREAD_KEY

        task = OmegaConf.to_container(config.hydra.overrides.task, resolve=False)
        if not any(cli.split_override(str(o))[0] == NTHREAD_KEY for o in task):
            self._set_nthread(config, [[]])


# ----------------------------------------------------------------------------- the trial
def evaluate_trial(cfg: DictConfig, run_dir: Path) -> dict:
    """Evaluate a trained trial's checkpoint on the standard set (no figures, no recording)."""
    from agents.runs import load_run
    from eyesim import evaluate
    from eyesim.env import SaccadeTask

    run = load_run(run_dir, cfg)
    task = SaccadeTask(run.env_config)
    try:
        return evaluate.evaluate_policy(
            run.policy(), task, run_dir,
            n_chained=int(cfg.eval.n_chained), n_mild=int(cfg.eval.n_mild),
            seed=int(cfg.eval.seed), title=f"eyesim tuning trial {run_dir.name}",
            notes=[f"Trial `{run_dir}`: {run.episodes} training episodes (the tuning "
                   "budget)."], figures=False)
    finally:
        task.rollout.close()


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="tune")
def main(cfg: DictConfig) -> float:
    """One trial: train, evaluate, return the human-likeness score (to be minimised)."""
    from hydra.core.hydra_config import HydraConfig

    from agents.rundir import RunLock
    from agents.train import train

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    with RunLock(run_dir, "tuning trial"):
        train(cfg, run_dir)  # raises on a bad config: the trial fails, the search goes on
        out = evaluate_trial(cfg, run_dir)
    score = float(out["score"])
    (run_dir / TRIAL_FILE).write_text(json.dumps({
        "overrides": list(hc.overrides.task), "score": score,
        "terms": out["human_likeness"]["terms"], "values": out["human_likeness"]["values"],
    }, indent=1))
    print(f"trial {run_dir.name}: score {score:.4f}")
    return score


# ----------------------------------------------------------------------------- the table
def _fmt(x, digits: int = 3) -> str:
    """A cell of tune.md: ``digits`` significant digits, "-" for a missing figure."""
    return numfmt.sig(x, digits, na="-", exponent=True)


#: what a `make tune` trial's score is (the table's header; `make fit` scores the optimum)
OBJECTIVE = "the human-likeness score S of the trained policy's `table1.json`"


def write_table(sweep_dir: str | Path, study_name: str | None = None,
                storage: str | None = None, objective: str | None = None) -> Path:
    """``tune.md`` and ``tune.csv``: every trial, the best weights, the paper's weights' score.

    Reads the study from ``storage`` (default: ``<sweep_dir>/optuna.db``) and each trial's
    ``<sweep_dir>/<number>/trial.json`` for its score terms. Returns the path of tune.md.
    """
    import optuna

    sweep_dir = Path(sweep_dir)
    storage = storage or f"sqlite:///{sweep_dir / STORAGE_FILE}"
    if study_name is None:
        names = optuna.get_all_study_summaries(storage)
        if len(names) != 1:
            raise ValueError(f"{storage} holds {len(names)} studies: name one")
        study_name = names[0].study_name
    study = optuna.load_study(study_name=study_name, storage=storage)
    trials = study.get_trials(deepcopy=False)
    base_num = study.user_attrs.get("baseline_trial")
    params = sorted({k for t in trials for k in t.params})
    rows = []
    for t in trials:
        info_file = sweep_dir / str(t.number) / TRIAL_FILE
        info = json.loads(info_file.read_text()) if info_file.is_file() else {}
        terms = info.get("terms", {})
        reason = t.user_attrs.get("failure")
        err = sweep_dir / str(t.number) / "error.txt"
        if reason is None and t.state.name == "FAIL" and err.is_file():
            reason = err.read_text().strip().splitlines()[-1][:160]
        rows.append({
            "trial": t.number, "state": t.state.name,
            "baseline": t.number == base_num, "score": t.value,
            **{p: t.params.get(p) for p in params},
            "outside": " ".join(n for n, v in terms.items() if v > 0),
            "failure": reason or "",
            "duration_s": t.duration.total_seconds() if t.duration else None,
        })
    with open(sweep_dir / "tune.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["trial"])
        w.writeheader()
        w.writerows(rows)

    done = [r for r in rows if r["state"] == "COMPLETE" and r["score"] is not None]
    best = min(done, key=lambda r: r["score"]) if done else None
    base = next((r for r in rows if r["baseline"]), None)
    lines = [f"# Tuning: study `{study_name}`", "",
             f"{len(rows)} trials ({len(done)} complete, "
             f"{sum(r['state'] == 'FAIL' for r in rows)} failed) in `{storage}`. Score: "
             f"{objective or OBJECTIVE} (0 = every property inside its band; docs/score.md), "
             "minimised.", ""]
    if best is not None:
        lines += ["## Best weights", "",
                  f"Trial {best['trial']}: **S = {_fmt(best['score'], 4)}**"
                  + ("" if base is None or base["score"] is None else
                     f" against S = {_fmt(base['score'], 4)} for the paper's weights "
                     f"(trial {base['trial']}, same budget and seed)") + ".", ""]
        lines += [f"- `{p}={best[p]!r}`" for p in params]
        if base is not None and base["score"] is not None:
            b_out = set(base["outside"].split())
            t_out = set(best["outside"].split())
            lines += ["", f"- moved into their bands: {', '.join(sorted(b_out - t_out)) or 'none'}",
                      f"- moved out of their bands: {', '.join(sorted(t_out - b_out)) or 'none'}",
                      f"- outside in both: {', '.join(sorted(b_out & t_out)) or 'none'}"]
        lines.append("")
    lines += ["## Every trial", "",
              "| trial | state | S | " + " | ".join(params) + " | outside their bands |",
              "|---" * (4 + len(params)) + "|"]
    for r in rows:
        tag = " (paper)" if r["baseline"] else ""
        note = r["outside"] if r["state"] == "COMPLETE" else r["failure"]
        lines.append(f"| {r['trial']}{tag} | {r['state']} | {_fmt(r['score'], 4)} | "
                     + " | ".join(_fmt(r[p]) for p in params) + f" | {note} |")
    out = sweep_dir / "tune.md"
    out.write_text("\n".join(lines) + "\n")
    return out


if __name__ == "__main__":
    if len(sys.argv) == 2 and sys.argv[1].startswith("table="):
        try:
            table = cli.parse(sys.argv[1:], {"table": str})["table"]
        except cli.UsageError as exc:
            raise SystemExit(f"error: {exc}\nusage: python -m agents.tune table=SWEEP_DIR") \
                from None
        print(write_table(table))
    else:
        from agents.config import exit_on_bad_choice

        exit_on_bad_choice(sys.argv[1:])
        main()
