"""Aggregate a Hydra multirun of ``agents.train`` into the paper's Table I with spread.

``python -m agents.ablation sweep_dir=PATH [out_dir=PATH]`` (the sweep writes it itself at its
end, through ``agents.sweep_checks``). Every run directory under ``sweep_dir`` (one holding
``.hydra/overrides.yaml``) is one job; its ``table1.json`` (``agents.evaluate``) holds its
Table I row. Runs are grouped by their overrides without the seed, so a group is one reward
preset (``reward=no_force``) or one swept value (``reward.lambda_f=4``); each Table I column
is reported as mean +- SD over the group's seeds (sample SD, ddof 1), with the paper's row
(``analysis.PAPER_TABLE1``, one seed each) beside it when the group's reward weights are one of
the paper's presets. The jobs the sweep asked for are read from ``sweep_dir/multirun.yaml``;
a job without a run directory or without ``table1.json`` is a missing run, listed with its
reason (``error.txt`` of the run, written by the sweep callback when the job raised).

Writes ``ablation.md`` and ``ablation.csv`` into ``out_dir`` (default ``sweep_dir``); exit
status 0 when every run has results, 1 when some are missing, 2 on a usage error.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents import cli
from agents.cli import split_override
from eyesim import numfmt, report
from eyesim.analysis import PAPER_TABLE1
from eyesim.atomic import write_atomic

#: Table I columns of ``table1.json`` (``analysis.table1_row``), rows of report.md's Table I
#: (:mod:`eyesim.report`, which says what each is); the paper's value beside each column in
#: the same unit (``PAPER_TABLE1`` key; its energy is in its own kJ kg^-1 m^-2, shown but not
#: comparable) comes from the same rows.
TABLE1_COLUMNS = report.TABLE1_COLUMNS
PAPER_BESIDE = report.paper_beside(TABLE1_COLUMNS)
#: Override keys that index repetitions (averaged over) and keys that never define a group.
SEED_KEYS = ("seed",)
IGNORED_KEYS = ("resume",)
ERROR_FILE = "error.txt"  # written into a run directory by agents.sweep_checks when it failed


# ----------------------------------------------------------------------- sweep expansion
def expand_sweep(overrides: Sequence[str], params: dict | None = None,
                 config_loader=None) -> list[list[str]]:
    """The per-job override lists of a multirun, as Hydra's basic sweeper makes them.

    ``params`` (``hydra.sweeper.params``, key -> value string) come first, then ``overrides``
    (``hydra.overrides.task``); comma lists and ``range()`` multiply (cartesian product), a
    later override of the same key replaces an earlier one. Raises Hydra's exception for a
    sweep the basic sweeper cannot expand (intervals).
    """
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    lines = [f"{k}={v}" for k, v in (params or {}).items()] + list(overrides)
    parser = OverridesParser.create(config_loader=config_loader)
    (jobs,) = BasicSweeper.split_arguments(parser.parse_overrides(lines), None)
    return jobs


def expected_jobs(sweep_dir: str | Path) -> list[list[str]] | None:
    """Jobs the sweep asked for, from ``sweep_dir/multirun.yaml``; None if it cannot tell."""
    from omegaconf import OmegaConf

    path = Path(sweep_dir) / "multirun.yaml"
    if not path.is_file():
        return None
    try:
        cfg = OmegaConf.load(path)
        task = OmegaConf.to_container(cfg.hydra.overrides.task)
        params = OmegaConf.select(cfg, "hydra.sweeper.params")
        params = OmegaConf.to_container(params) if params is not None else None
        return expand_sweep(task, params)
    except Exception:  # another sweeper's syntax, a damaged file: fall back to the run dirs
        return None


# ------------------------------------------------------------------------------ the runs
@dataclass
class Run:
    """One job of the sweep: where it ran, its overrides, its Table I row or why there is none."""

    overrides: tuple[str, ...]
    path: Path | None = None
    table1: dict | None = None
    reason: str | None = None  # why table1 is None
    preset: str | None = None  # the paper's row its reward weights match
    seed: str = "?"


def _load_yaml(path: Path):
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(path), resolve=False)


def _preset_of(config: dict) -> str | None:
    """Paper row (``PAPER_TABLE1`` key) whose reward preset equals this run's reward weights."""
    reward = config.get("reward") if isinstance(config, dict) else None
    if not isinstance(reward, dict):
        return None
    from agents.runs import reward_preset
    from eyesim.reward import RewardWeights

    try:
        return reward_preset(RewardWeights(**reward))
    except (TypeError, ValueError):
        return None


def _failure_reason(run_dir: Path) -> str:
    err = run_dir / ERROR_FILE
    if err.is_file():
        lines = [ln.strip() for ln in err.read_text().splitlines() if ln.strip()]
        last = lines[-1] if lines else "(empty)"
        return f"the job failed: {last} (see {err})"
    return (f"no table1.json: the job failed, was killed or is still running "
            f"(see {run_dir / 'train.log'})")


def load_run(run_dir: Path, seed_keys: Sequence[str] = SEED_KEYS) -> Run:
    """Read one run directory (``.hydra/overrides.yaml``, ``config.yaml``, ``table1.json``)."""
    overrides = tuple(str(x) for x in _load_yaml(run_dir / ".hydra" / "overrides.yaml"))
    run = Run(overrides=overrides, path=run_dir)
    cfg_path = run_dir / ".hydra" / "config.yaml"
    config = _load_yaml(cfg_path) if cfg_path.is_file() else {}
    run.preset = _preset_of(config)
    seeds = [v for k, v in map(split_override, overrides) if k in seed_keys]
    if seeds:
        run.seed = seeds[-1]
    elif isinstance(config, dict) and any(k in config for k in seed_keys):
        run.seed = str(next(config[k] for k in seed_keys if k in config))
    table = run_dir / "table1.json"
    if not table.is_file():
        run.reason = _failure_reason(run_dir)
        return run
    try:
        run.table1 = json.loads(table.read_text())
    except (OSError, ValueError) as exc:
        run.reason = f"table1.json unreadable: {exc}"
    return run


def find_runs(sweep_dir: str | Path, seed_keys: Sequence[str] = SEED_KEYS) -> list[Run]:
    """Every run directory under ``sweep_dir`` (submitit's ``.submitit`` folder skipped)."""
    sweep_dir = Path(sweep_dir)
    runs = []
    for ov in sorted(sweep_dir.rglob(".hydra/overrides.yaml")):
        run_dir = ov.parent.parent
        if any(part.startswith(".") for part in run_dir.relative_to(sweep_dir).parts):
            continue
        runs.append(load_run(run_dir, seed_keys))
    return runs


def _job_key(overrides: Sequence[str]) -> tuple[str, ...]:
    return tuple(sorted(f"{k}={v}" for k, v in map(split_override, overrides)))


def collect(sweep_dir: str | Path, seed_keys: Sequence[str] = SEED_KEYS) -> list[Run]:
    """Runs found under ``sweep_dir`` plus an empty :class:`Run` per expected job not found.

    Order: the sweep's job order (``multirun.yaml``), then runs it did not list.
    """
    found = find_runs(sweep_dir, seed_keys)
    expected = expected_jobs(sweep_dir)
    if expected is None:
        return found
    by_key = {}
    for run in found:
        by_key.setdefault(_job_key(run.overrides), []).append(run)
    runs = []
    for job in expected:
        hits = by_key.pop(_job_key(job), None)
        if hits:
            runs.extend(hits)
            continue
        seeds = [v for k, v in map(split_override, job) if k in seed_keys]
        runs.append(Run(overrides=tuple(job), seed=seeds[-1] if seeds else "?",
                        reason="no run directory: the job never started"))
    for rest in by_key.values():
        runs.extend(rest)
    return runs


# ------------------------------------------------------------------------------ grouping
@dataclass
class Group:
    """Runs that differ only in their seed, and their statistics per column."""

    label: str
    runs: list[Run] = field(default_factory=list)
    preset: str | None = None
    stats: dict[str, tuple[float, float, int]] = field(default_factory=dict)  # mean, sd, n

    @property
    def done(self) -> list[Run]:
        return [r for r in self.runs if r.table1 is not None]

    @property
    def missing(self) -> list[Run]:
        return [r for r in self.runs if r.table1 is None]

    @property
    def paper(self) -> dict | None:
        return PAPER_TABLE1.get(self.preset) if self.preset else None


def _value(table1: dict, column: str) -> float:
    v = table1.get(column)
    try:
        return float(v) if v is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def mean_sd(values: Sequence[float]) -> tuple[float, float, int]:
    """Mean and sample SD (ddof 1) of the finite values, and their count (NaN when too few)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    mean = float(np.mean(x)) if x.size else math.nan
    sd = float(np.std(x, ddof=1)) if x.size > 1 else math.nan
    return mean, sd, int(x.size)


def group_runs(runs: Sequence[Run], columns: Sequence[str] = TABLE1_COLUMNS,
               seed_keys: Sequence[str] = SEED_KEYS,
               ignored_keys: Sequence[str] = IGNORED_KEYS) -> list[Group]:
    """Group by the overrides that vary between runs, seeds and ``ignored_keys`` left out.

    A group's label is those overrides (``reward=no_force``); "all runs" when only the seed
    varies. Its preset is the paper row shared by all its runs that have a run directory.
    """
    values: dict[str, set] = {}
    order: list[str] = []
    for run in runs:
        for k, v in map(split_override, run.overrides):
            if k in seed_keys or k in ignored_keys:
                continue
            if k not in values:
                values[k] = set()
                order.append(k)
            values[k].add(v)
    # a key absent from some runs varies too (it takes its config default there)
    for run in runs:
        present = {k for k, _ in map(split_override, run.overrides)}
        for k in order:
            if k not in present:
                values[k].add(None)
    varying = [k for k in order if len(values[k]) > 1]
    groups: dict[str, Group] = {}
    for run in runs:
        ov = dict(map(split_override, run.overrides))
        label = ",".join(f"{k}={ov[k]}" for k in varying if k in ov) or "all runs"
        groups.setdefault(label, Group(label=label)).runs.append(run)
    for g in groups.values():
        presets = {r.preset for r in g.runs if r.path is not None}
        g.preset = presets.pop() if len(presets) == 1 else None
        g.stats = {c: mean_sd([_value(r.table1, c) for r in g.done]) for c in columns}
    return list(groups.values())


# ------------------------------------------------------------------------------- tables
def _cell(stat: tuple[float, float, int], n_done: int, digits: int) -> str:
    mean, sd, n = stat
    if n == 0:
        return "n/a"
    text = numfmt.sig(mean, digits) if n == 1 else numfmt.pm(mean, sd, digits)
    return text if n == n_done else f"{text} (n={n})"


def _seeds(group: Group) -> str:
    done = ", ".join(r.seed for r in group.done) or "none"
    return f"{done} ({len(group.done)}/{len(group.runs)})"


def _energy_unit(runs: Sequence[Run]) -> str:
    units = sorted({str(r.table1.get("energy_unit")) for r in runs
                    if r.table1 is not None and r.table1.get("energy_unit") is not None})
    return " / ".join(units) if units else "unit not stated"


def _where(run: Run) -> str:
    return f"`{run.path}`" if run.path is not None else "no directory"


def to_markdown(sweep_dir: str | Path, groups: Sequence[Group],
                columns: Sequence[str] = TABLE1_COLUMNS, digits: int = 3) -> str:
    """``ablation.md``: one row per group (mean ± SD over seeds), the paper's row under it."""
    runs = [r for g in groups for r in g.runs]
    missing = [r for r in runs if r.table1 is None]
    lines = [
        f"# Ablation of the reward (the paper's Table I): `{sweep_dir}`",
        "",
        f"- {len(runs) - len(missing)} of {len(runs)} runs have results, in {len(groups)} "
        "groups (runs whose overrides differ only in the seed).",
        "- Cells: mean ± SD over the group's seeds (sample SD, ddof 1; the mean alone for one "
        "seed; (n=k) when only k runs had the figure). Seeds column: seeds with results "
        "(done/asked).",
        "- Paper rows: the paper's Table I (one seed, 300,000 training episodes) for groups "
        "whose reward weights are one of its presets. Its Listing's-plane figures are "
        "Euler-Rodrigues degrees, under the `*_er_deg` columns.",
        f"- Energy: ours in {_energy_unit(runs)}; the paper's in its own kJ kg^-1 m^-2, "
        "not comparable.",
        "",
        "| group | preset | seeds | " + " | ".join(columns) + " |",
        "|---|---|---|" + "---|" * len(columns),
    ]
    for g in groups:
        cells = [_cell(g.stats[c], len(g.done), digits) for c in columns]
        lines.append(f"| {g.label} | {g.preset or '-'} | {_seeds(g)} | " + " | ".join(cells)
                     + " |")
        if g.paper is not None:
            paper = [numfmt.sig(g.paper[PAPER_BESIDE[c]], digits)
                     if c in PAPER_BESIDE and PAPER_BESIDE[c] in g.paper else "-"
                     for c in columns]
            lines.append(f"| paper: {g.preset} | | 1 | " + " | ".join(paper) + " |")
    lines += ["", f"## Missing runs ({len(missing)})", ""]
    if not missing:
        lines.append("None: every run of the sweep has its table1.json.")
    for r in missing:
        lines.append(f"- `{' '.join(r.overrides) or '(no overrides)'}` ({_where(r)}): "
                     f"{r.reason}")
    return "\n".join(lines) + "\n"


def to_csv(groups: Sequence[Group], columns: Sequence[str] = TABLE1_COLUMNS) -> str:
    """``ablation.csv``: per group its runs and, per column, mean, sd, n and the paper's value."""
    head = ["group", "preset", "seeds", "n_runs", "n_done", "n_missing"]
    for c in columns:
        head += [f"{c}_mean", f"{c}_sd", f"{c}_n", f"paper_{c}"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for g in groups:
        row = [g.label, g.preset or "", " ".join(r.seed for r in g.done), len(g.runs),
               len(g.done), len(g.missing)]
        for c in columns:
            mean, sd, n = g.stats[c]
            key = PAPER_BESIDE.get(c)
            paper = g.paper.get(key) if g.paper is not None and key else None
            row += [repr(mean) if math.isfinite(mean) else "",
                    repr(sd) if math.isfinite(sd) else "", n,
                    "" if paper is None else repr(float(paper))]
        w.writerow(row)
    return buf.getvalue()


def write_ablation(sweep_dir: str | Path, out_dir: str | Path | None = None,
                   columns: Sequence[str] = TABLE1_COLUMNS,
                   seed_keys: Sequence[str] = SEED_KEYS, digits: int = 3) -> list[Group]:
    """Aggregate ``sweep_dir`` and write ``ablation.md`` and ``ablation.csv`` into ``out_dir``.

    Returns the groups (their runs, missing ones included). Raises FileNotFoundError when
    ``sweep_dir`` holds neither runs nor a ``multirun.yaml``.
    """
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise FileNotFoundError(f"sweep directory {sweep_dir} does not exist")
    runs = collect(sweep_dir, seed_keys)
    if not runs:
        raise FileNotFoundError(f"no runs in {sweep_dir} (no .hydra/overrides.yaml below it "
                                "and no multirun.yaml)")
    groups = group_runs(runs, columns, seed_keys)
    out_dir = Path(out_dir) if out_dir is not None else sweep_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "ablation.md", to_markdown(sweep_dir, groups, columns, digits))
    write_atomic(out_dir / "ablation.csv", to_csv(groups, columns))
    return groups


# ------------------------------------------------------------------------------------ CLI
USAGE = "usage: python -m agents.ablation sweep_dir=PATH [out_dir=PATH]"


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = cli.parse(argv, {"sweep_dir": str, "out_dir": str}, required=("sweep_dir",))
    except cli.UsageError as exc:
        print(f"error: {exc}\n{USAGE}", file=sys.stderr)
        return 2
    try:
        groups = write_ablation(args["sweep_dir"], args.get("out_dir"))
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.get("out_dir", args["sweep_dir"]))
    missing = [r for g in groups for r in g.runs if r.table1 is None]
    n = sum(len(g.runs) for g in groups)
    print(f"ablation of {n - len(missing)}/{n} runs in {len(groups)} groups: "
          f"{out / 'ablation.md'}, {out / 'ablation.csv'}")
    for r in missing:
        print(f"missing run: {' '.join(r.overrides)}: {r.reason}", file=sys.stderr)
    return 1 if missing else 0


if __name__ == "__main__":
    raise SystemExit(main())
