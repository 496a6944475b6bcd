"""A training run against the reward's optimum: ``python -m agents.optimal run_dir=PATH``.

``[key=value ...]`` are the fields of :class:`eyesim.optimal.OptimalConfig` (dotted for
``cma.*``; also ``make optimal RUN=PATH``). Writes ``optimal.json`` and the section of
``report.md`` (:func:`eyesim.optimal.report_section`). The run is loaded by
:func:`agents.runs.load_run`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

from agents import cli
from agents.rundir import RunLock
from agents.runs import load_run
from eyesim import optimal as opt
from eyesim.env import SaccadeTask
from eyesim.jsonio import write_json
from eyesim.optimal import OptimalConfig
from eyesim.testsets import EVAL_SEED


def load_policies(run_dir: str | Path):
    """(env config, trained policy, untrained policy, run config) of a training run.

    Policies are deterministic; the untrained one is a freshly initialised SAC with the run's
    agent config and seed.
    """
    run = load_run(run_dir)
    return run.env_config, run.policy(), run.untrained_policy(), run.cfg


def check_counts(cfg: OptimalConfig) -> None:
    """ValueError naming a count of ``cfg`` out of range (before any CMA-ES is run)."""
    least = {"n_chained": 0, "chain_seed": -1, "cma.budget": 1, "cma.restarts": 0,
             "cma.seed": 0}
    for key, minimum in least.items():
        value = getattr(cfg.cma, key[4:]) if key.startswith("cma.") else getattr(cfg, key)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ValueError(f"{key} must be an integer >= {minimum}, got {value!r}")
    if cfg.n_chained == 0 and not cfg.fig_goals:
        raise ValueError("n_chained=0 with fig_goals=false leaves no saccade to optimise")


def run(cfg: OptimalConfig) -> dict:
    """Everything of the CLI; returns the JSON document that was written."""
    if not cfg.run_dir:
        raise ValueError("run_dir=PATH is required")
    check_counts(cfg)
    run_dir = Path(cfg.run_dir)
    env_cfg, policy, untrained, run_cfg = load_policies(run_dir)
    with RunLock(run_dir, "optimum"):  # RunLocked while another process uses the directory
        return _run(cfg, run_dir, env_cfg, policy, untrained, run_cfg)


def _run(cfg: OptimalConfig, run_dir: Path, env_cfg, policy, untrained, run_cfg) -> dict:
    train_horizon = env_cfg.horizon_s
    env_cfg = replace(env_cfg, horizon_s=cfg.horizon_s if cfg.horizon_s > 0
                      else round(cfg.horizon_factor * train_horizon, 9),
                      nthread=cfg.nthread or None)  # threads: a machine setting, not the task's
    seed = cfg.chain_seed if cfg.chain_seed >= 0 else int(run_cfg.get("eval", {}).get(
        "seed", EVAL_SEED))
    task = SaccadeTask(env_cfg)
    t0 = time.perf_counter()
    saccades = opt.test_set(policy, task, cfg.n_chained, seed, cfg.fig_goals, cfg.mild)
    comp = opt.compare(task, saccades, policy, untrained, cfg.cma, cfg.start, cfg.progress)
    doc = {
        "settings": {**asdict(cfg), "chain_seed": seed, "horizon_s": env_cfg.horizon_s,
                     "train_horizon_s": train_horizon,
                     "weights": asdict(env_cfg.weights)},
        "summary": comp.summary(),
        "saccades": comp.records(),
    }
    if cfg.properties:
        doc["properties"] = opt.properties(task, comp, policy, untrained, cfg)
    doc["wall_s"] = time.perf_counter() - t0
    out = Path(cfg.out) if cfg.out else run_dir / "optimal.json"
    write_json(out, doc, indent=1)
    if cfg.report:
        opt.write_report_section(run_dir / "report.md", opt.report_section(doc))
    task.rollout.close()
    return doc


USAGE = ("usage: python -m agents.optimal run_dir=PATH [key=value ...] (the fields of "
         "eyesim.optimal.OptimalConfig; cma.* for CMAConfig's)")


def parse_args(argv: list[str]) -> OptimalConfig:
    """``key=value`` arguments (dotted for ``cma.*``) over :class:`OptimalConfig`'s defaults;
    :class:`agents.cli.UsageError` for a bad argument, ValueError for a bad setting."""
    cfg = cli.parse_dataclass(argv, OptimalConfig, required=("run_dir",))
    check_counts(cfg)
    return cfg


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        cfg = parse_args(argv)
    except cli.UsageError as exc:
        print(f"error: {exc}\n{USAGE}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        doc = run(cfg)
    except (ValueError, KeyError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    s = doc["summary"]
    print(f"{s['n']} saccades: reward policy {s['reward_policy']:.4f}, untrained "
          f"{s['reward_untrained']:.4f}, optimum {s['reward_optimum']:.4f}; gap {s['gap']:.4f} "
          f"= {s['gap_fraction']:.3f} of the untrained gap; not converged: "
          f"{s['n_not_converged']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
