"""Evaluate a training run's checkpoint: ``python -m agents.evaluate run_dir=PATH [...]``.

``[n_chained=N] [n_mild=N] [seed=S] [record=BOOL]`` (also ``make report RUN=PATH``; training
calls :func:`evaluate_run` at its end). The run is loaded by :func:`agents.runs.load_run`; the
test sets, figures and report are :func:`eyesim.evaluate.evaluate_policy`'s.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from agents import cli
from agents.checkpoint import CheckpointError
from agents.config import ConfigError
from agents.rundir import RunDirError, RunLock
from agents.runs import load_run, reward_preset
from eyesim import evaluate, numfmt
from eyesim.env import SaccadeTask
from eyesim.testsets import EVAL_SEED


def evaluate_run(
    run_dir: str | Path,
    cfg=None,
    *,
    n_chained: int | None = None,
    n_mild: int | None = None,
    seed: int | None = None,
    record: bool | None = None,
    recorder=None,
) -> dict:
    """Evaluate the checkpoint of a training run and write the outputs into ``run_dir``.

    ``cfg``: the run's Hydra config (default: the one stored in ``checkpoint.pt``).
    ``n_chained``, ``n_mild``, ``seed`` default to ``cfg.eval.*`` and ``record`` to
    ``cfg.record.enabled``. ``recorder``: an open training recording that also gets the
    recorded chain (at the checkpoint's episode). Returns the content of ``table1.json``.
    """
    for name, value, least in (("n_chained", n_chained, 1), ("n_mild", n_mild, 0),
                               ("seed", seed, 0)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                  or value < least):
            raise ConfigError(f"{name} must be an integer >= {least}, got {value!r}")
    run = load_run(run_dir, cfg)
    with RunLock(run.run_dir, "evaluation"):  # RunLocked while another process uses it
        return _evaluate(run, n_chained, n_mild, seed, record, recorder)


def _evaluate(run, n_chained, n_mild, seed, record, recorder) -> dict:
    cfg, run_dir = run.cfg, run.run_dir
    ev = cfg.get("eval") or {}
    rec = cfg.get("record") or {}
    n_chained = int(ev.get("n_chained", 1000) if n_chained is None else n_chained)
    n_mild = int(ev.get("n_mild", 300) if n_mild is None else n_mild)
    seed = int(ev.get("seed", EVAL_SEED) if seed is None else seed)
    record = bool(rec.get("enabled", False) if record is None else record)
    preset = reward_preset(run.env_config.weights)
    notes = [f"Run: `{run_dir}`, checkpoint after {run.episodes} training episodes."]
    name = preset
    if preset is None:
        name = reward_preset(run.env_config.weights, table1_only=False)  # e.g. human
        if name is None:
            notes.append("The reward weights match no preset of conf/reward; the paper column "
                         "is the full-reward row.")
            name = "custom"
    task = SaccadeTask(run.env_config)
    try:
        return evaluate.evaluate_policy(
            run.policy(), task, run_dir,
            n_chained=n_chained, n_mild=n_mild, seed=seed,
            snapshots=run.snapshots() or None,
            weights_label=preset or "full", reward_name=name,
            title=f"eyesim evaluation of {run_dir.name}",
            notes=notes, record=record,
            record_max_saccades=int(rec.get("max_saccades", 200)),
            record_every=int(rec.get("every", 2)),
            recorder=recorder, recorder_episode=run.checkpoint.get("state", {}).get("episodes"),
        )
    finally:
        task.rollout.close()


# ------------------------------------------------------------------------------------ CLI
_CLI_KEYS = {"run_dir": str, "n_chained": int, "n_mild": int, "seed": int, "record": bool}
USAGE = ("usage: python -m agents.evaluate run_dir=PATH [n_chained=N] [n_mild=N] [seed=S] "
         "[record=true|false]")


def parse_args(argv: Sequence[str]) -> dict:
    """``key=value`` arguments (keys of ``_CLI_KEYS``) -> typed dict; ValueError when bad."""
    return cli.parse(argv, _CLI_KEYS, required=("run_dir",))


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = parse_args(argv)
    except ValueError as exc:
        print(f"error: {exc}\n{USAGE}", file=sys.stderr)
        return 2
    run_dir = Path(args.pop("run_dir"))
    try:
        out = evaluate_run(run_dir, **args)
    except (FileNotFoundError, CheckpointError, ConfigError, RunDirError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"evaluation written to {run_dir.resolve()}:")
    for name in out["files"]:
        print(f"  {run_dir / name}")
    v = out["verdicts"]["standard"]
    print(f"accuracy error {numfmt.fixed(out['accuracy_error_deg'])} deg "
          f"({v['accuracy_error_deg']}); see {run_dir / 'report.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
