"""Reward weights fitted through their optimum: ``python -m agents.fit --multirun`` (``make fit``).

Each trial is one weighting of eq. 7 (and pulse shape, eq. 3): the CMA-ES optimum of every
saccade of :func:`eyesim.fit.figure_set` under it, scored by the human-likeness score of those
optimal saccades (:func:`eyesim.fit.optimum_score`). No policy is trained or read: the score is
the reward's, not a learner's. The search is ``make tune``'s (the Optuna sweeper of
``hydra_plugins/eyesim_tune``: checked bounds, the config's reward as trial 0, resume after a
kill from the study's SQLite storage, a failed trial recorded and the search going on, the
table ``tune.md``), with this objective (conf/fit.yaml). Trials run through Hydra's launchers
(joblib here, ``hydra/launcher=slurm`` on a cluster).

Warm starts: a trial's searches start from the best, under its own reward, of the optimal
actions of the last ``fit.warm_trials`` finished trials (:func:`eyesim.fit.warm_start`), with
step size ``fit.warm_sigma0``; the search budget (``fit.budget``) is a fraction of a cold
start's. ``python -m agents.fit confirm=<sweep dir>`` re-optimises the winner and the paper's
weights at the full budget, checks both on held-out human data (:data:`eyesim.fit.HOPF_2018`),
and writes ``fit.md`` / ``fit.json`` / ``fit.png`` there and the winner as a reward preset
(``conf/reward/human.yaml``, with its provenance).
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from agents import cli
from agents.config import CONF_DIR, ConfigError, build_configs
from eyesim import fit, noise
from eyesim.analysis import SCORE_TERMS
from eyesim.atomic import write_atomic
from eyesim.env import SaccadeConfig, SaccadeTask
from eyesim.jsonio import jsonable, write_json
from eyesim.optimal import FULL_BUDGET, CMAConfig
from eyesim.reward import RewardWeights
from eyesim.smoothing import SmoothedTask

log = logging.getLogger(__name__)

TRIAL_FILE = "trial.json"  # what agents.tune.write_table reads per trial
OPTIMA_FILE = "optimum.npz"  # the trial's optimal actions (warm starts of later trials)
HELD_OUT_FILE = "held_out.json"  # bench.held_out --out: an optimum's held-out table
PRESET = CONF_DIR / "reward" / "human.yaml"


@dataclass
class FitConfig:
    """The ``fit`` section of conf/fit.yaml: the inner optimum of one trial."""

    horizon_s: float = 1.6  # simulated time per saccade, s (2x the task's: a saccade still
    #                         moving at 0.8 s pays for it, as in `make optimal`)
    budget: int = 400  # CMA-ES evaluations per saccade, all restarts together
    popsize: int = 12  # population of the first run
    sigma0: float = 0.4  # step size of a cold start, action units
    restarts: int = 1  # IPOP restarts while budget is left
    warm_sigma0: float = 0.15  # step size of a warm-started search, action units
    warm_trials: int = 3  # optima of the last this many finished trials start each search
    seed: int = 0  # CMA-ES seed (saccade i: [seed, i])
    warm_dir: str = ""  # another fit's sweep directory whose trials' optima are candidates too
    noise_sigma: float = 0.0  # pre-tanh SD of the learner's action noise the optimum must
    #                           hold (eyesim.smoothing: R_sigma); 0 = the noise-free reward
    noise_copies: int = 8  # antithetic noise draws of every R_sigma (even, >= 2)
    noise_seed: int = 0  # seed of those draws (the same for every trial: common numbers)

    def __post_init__(self) -> None:
        if self.warm_dir and not Path(self.warm_dir).is_dir():
            raise ValueError(f"fit.warm_dir={self.warm_dir}: no such directory")
        if isinstance(self.noise_sigma, bool) or not isinstance(self.noise_sigma, int | float) \
                or not (math.isfinite(self.noise_sigma) and 0 <= self.noise_sigma <= 1):
            raise ValueError(f"fit.noise_sigma must be a number in [0, 1] (pre-tanh SD), "
                             f"got {self.noise_sigma!r}")
        c = self.noise_copies
        if isinstance(c, bool) or not isinstance(c, int) or c < 2 or c % 2:
            raise ValueError(f"fit.noise_copies must be an even integer >= 2, got {c!r}")
        for name in ("budget", "popsize", "restarts", "warm_trials", "seed", "noise_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"fit.{name} must be an integer >= 0, got {v!r}")
        if not (math.isfinite(self.horizon_s) and self.horizon_s > 0):
            raise ValueError(f"fit.horizon_s must be > 0 s, got {self.horizon_s!r}")
        self.search()  # CMAConfig's and FitSearch's own checks (budget >= popsize, sigma0 ...)

    def search(self, budget: int | None = None) -> fit.FitSearch:
        try:
            return fit.FitSearch(
                cma=CMAConfig(budget=self.budget if budget is None else budget,
                              popsize=self.popsize, sigma0=self.sigma0, restarts=self.restarts,
                              seed=self.seed),
                warm_sigma0=self.warm_sigma0)
        except ValueError as exc:
            raise ValueError(f"fit: {exc}") from None

    def search_task(self, task: SaccadeTask):
        """What the optimum maximises: ``task``'s reward (eq. 7), or with ``noise_sigma`` > 0
        its mean over the learner's action noise (:class:`eyesim.smoothing.SmoothedTask`,
        R_sigma), whose optimum a stochastic learner can hold. Either way a step's
        trajectory, costs and metrics are the noise-free action's: the score reads those."""
        if self.noise_sigma == 0:
            return task
        return SmoothedTask(task, self.noise_sigma, self.noise_copies, self.noise_seed)

    def noise(self) -> dict | None:
        """The noise section of a trial's record (None: the noise-free reward)."""
        if self.noise_sigma == 0:
            return None
        return {"sigma": self.noise_sigma, "copies": self.noise_copies, "seed": self.noise_seed}


def check_config(cfg: DictConfig) -> tuple[SaccadeConfig, FitConfig]:
    """Validate a fit trial's config: the ``fit`` section here, everything else as
    ``make train`` does (:func:`agents.train.build_configs`); ConfigError naming the key."""
    section = OmegaConf.to_container(cfg.get("fit") or {}, resolve=True)
    known = {f.name for f in fields(FitConfig)}
    unknown = sorted(set(section) - known)
    if unknown:
        raise ConfigError(f"unknown fit key(s) {unknown}; known: {sorted(known)}")
    try:
        fc = FitConfig(**section)
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc)) from None
    rest = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "fit"])
    env_cfg, _, _ = build_configs(rest)
    return replace(env_cfg, horizon_s=fc.horizon_s), fc


def compose_fit(overrides=()) -> tuple[SaccadeConfig, FitConfig]:
    """conf/fit.yaml composed with ``overrides`` (e.g. ``reward=human``, ``plant=eye3v``)
    outside a Hydra app, checked by :func:`check_config`: what a trial of it simulates."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return check_config(compose("fit", overrides=list(overrides)))


def validate(cfg: DictConfig) -> None:
    """The sweeper's check of a composed trial config (``hydra.sweeper.validate``)."""
    check_config(cfg)


# ----------------------------------------------------------------------------- the trial
def load_optima(trial_dir: Path, names: list[str]) -> np.ndarray | None:
    """The optimal actions (N, A) a trial wrote for the saccades ``names`` (None: absent,
    damaged, or of another figure set)."""
    try:
        with np.load(Path(trial_dir) / OPTIMA_FILE) as z:
            return z["actions"].copy() if list(z["names"]) == list(names) else None
    except (OSError, KeyError, ValueError):
        return None


def previous_optima(sweep_dir: Path, names: list[str], n: int, exclude: Path | None = None):
    """Optimal actions (C, N, A) of the last ``n`` finished trials in ``sweep_dir`` that
    optimised the same saccades (``names``), newest first; None when there are none."""
    if n <= 0:
        return None
    found = []
    for path in sweep_dir.glob(f"*/{OPTIMA_FILE}"):
        if exclude is not None and path.parent == exclude:
            continue
        actions = load_optima(path.parent, names)
        if actions is not None:
            found.append((path.stat().st_mtime, actions))
    found.sort(key=lambda x: -x[0])
    return np.stack([a for _, a in found[:n]]) if found else None


def run_trial(cfg: DictConfig, run_dir: Path, sweep_dir: Path | None = None) -> dict:
    """One weighting: its optimum on the figure set and that optimum's score (the trial's
    ``trial.json`` and ``optimum.npz`` in ``run_dir``). No policy is involved."""
    env_cfg, fc = check_config(cfg)
    t0 = time.perf_counter()
    task = SaccadeTask(env_cfg)
    try:
        saccades = fit.figure_set(task)
        found = [previous_optima(Path(d), saccades.names, fc.warm_trials, exclude=run_dir)
                 for d in (sweep_dir, fc.warm_dir or None) if d is not None]
        found = [c for c in found if c is not None]
        search_task = fc.search_task(task)
        x0 = fit.warm_start(search_task, saccades, np.concatenate(found) if found else None)
        optima = fit.optimum(search_task, saccades, fc.search(), x0=x0, seed=fc.seed)
        result = scored(task, saccades, optima, fc)
    finally:
        task.rollout.close()
    hl = result["human_likeness"]
    write_optima(run_dir, saccades.names, optima)
    doc = {
        "objective": "human-likeness score S of the reward's CMA-ES optimum (no policy)"
                     + ("" if fc.noise() is None else ", the optimum of R_sigma"),
        "overrides": _overrides(), "score": hl["score"], "terms": hl["terms"],
        "values": hl["values"], "reward_mean": result["reward_mean"],
        "noise": fc.noise(), "reward_sigma_mean": result.get("reward_sigma_mean"),
        "n_unsettled": result["n_unsettled"], "n_evaluations": result["n_evaluations"],
        "warm_started": x0 is not None, "n_saccades": len(saccades),
        "budget": fc.budget,
        "straightness_max": result["straightness_max"],
        "cross_coupling": {k: result["cross_coupling"].get(k)
                           for k in ("relative", "cos_model", "rms_to_cos", "rms_to_one")},
        "weights": asdict(env_cfg.weights), "pulse": env_cfg.pulse,
        "wall_s": time.perf_counter() - t0,
    }
    write_json(run_dir / TRIAL_FILE, doc, indent=1)
    return {**result, "trial": doc}


def scored(task: SaccadeTask, saccades, optima, fc: FitConfig) -> dict:
    """:func:`eyesim.fit.optimum_score` of ``optima``, searched on ``fc.search_task(task)``:
    the score of their noise-free saccades; under noise ``reward_mean`` is their noise-free
    reward (eq. 7) and ``reward_sigma_mean`` the R_sigma the search maximised."""
    result = fit.optimum_score(task, saccades, optima)
    if fc.noise() is not None:
        result["reward_sigma_mean"] = result["reward_mean"]
        actions = np.stack([o.action for o in optima])
        result["reward_mean"] = float(np.mean(saccades.step(task, actions).reward))
    return result


def write_optima(out_dir: Path, names: list[str], optima) -> Path:
    """``optimum.npz`` of the :class:`eyesim.optimal.Optimum` list ``optima``
    (:func:`write_actions`)."""
    return write_actions(out_dir, names, np.stack([o.action for o in optima]),
                         np.array([o.reward for o in optima]))


def write_actions(out_dir: Path, names: list[str], actions, reward) -> Path:
    """``optimum.npz`` (the saccades' names, optimal actions and rewards), written atomically:
    the warm starts of later trials and the reference of ``policy=``."""
    def save(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, names=np.array(names), actions=np.asarray(actions),
                     reward=np.asarray(reward))

    return write_atomic(out_dir / OPTIMA_FILE, save, mkdir=True)


def _overrides() -> list[str]:
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except ValueError:  # not inside a Hydra job
        return []


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="fit")
def main(cfg: DictConfig) -> float:
    """One trial of the fit: the score of its weighting's optimum (to be minimised)."""
    from hydra.core.hydra_config import HydraConfig

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    out = run_trial(cfg, run_dir, sweep_dir=run_dir.parent)
    score = float(out["trial"]["score"])
    print(f"trial {run_dir.name}: score of the optimum {score:.4f} "
          f"({out['trial']['wall_s']:.0f} s)")
    return score


# ------------------------------------------------------------------------ confirm the winner
def _trials(sweep_dir: Path) -> list[tuple[int, dict]]:
    out = []
    for path in sweep_dir.glob(f"*/{TRIAL_FILE}"):
        if path.parent.name.isdigit():
            out.append((int(path.parent.name), json.loads(path.read_text())))
    return sorted(out)


def _trial_cfg(sweep_dir: Path, num: int) -> DictConfig:
    """The config trial ``num`` ran with (its ``.hydra/config.yaml``, without the hydra node)."""
    cfg = OmegaConf.load(sweep_dir / str(num) / ".hydra" / "config.yaml")
    return OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=CONF_DIR.parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def confirm(sweep_dir: str | Path, budget: int = FULL_BUDGET, preset: str | Path | None = PRESET,
            progress: bool = True, searches: int = 3, top: int = 1) -> dict:
    """Re-optimise the ``top`` best trials and trial 0 (the study's baseline: the paper's
    weights for ``make fit``, :func:`baseline_label`) at ``budget``, warm-started from
    their own search optima (so the full budget can only raise each saccade's reward); with
    ``searches`` > 1, as many more cold searches (other seeds), the optimum being the
    per-saccade best of them all (:func:`eyesim.fit.best_of`) and each search's own S kept;
    the held-out check; ``fit.md``, ``fit.json``, ``fit.png``; the winner as a preset.

    With ``top`` > 1 the search's ranking is not trusted alone (one search's S moves by up to
    2 between seeds, docs/fit.md): each of the best ``top`` trials is confirmed into
    ``confirm/trial_N``, and the one with the lowest confirmed S is the winner, copied to
    ``confirm/fitted``. A row already confirmed for the same trial at this budget and number
    of searches (its ``trial.json``) is read back, not redone, so a killed confirmation
    resumes."""
    for name, v in (("searches", searches), ("top", top)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    sweep_dir = Path(sweep_dir)
    trials = [(n, t) for n, t in _trials(sweep_dir) if t.get("score") is not None]
    if not trials:
        raise ValueError(f"no finished fit trial in {sweep_dir}")
    ranked = sorted(trials, key=lambda x: x[1]["score"])[:top]
    base = next(((n, t) for n, t in trials if n == 0), None)
    confirm_dir = sweep_dir / "confirm"
    todo = ([("fitted", ranked[0])] if top == 1
            else [(f"trial {n}", (n, t)) for n, t in ranked])
    if base is not None and base[0] not in [n for n, _ in ranked]:
        todo.append((baseline_label(base[1]), base))
    rows = {}
    for label, (num, trial) in todo:
        cfg = _trial_cfg(sweep_dir, num)
        env_cfg, fc = check_config(cfg)
        out = confirm_dir / label.replace(" ", "_")
        source = {"trial": num, "search_score": trial["score"]}
        full = _confirmed(out, budget, searches, source)
        if full is None:
            full = _confirm_one(cfg, sweep_dir / str(num), out, budget, searches, source)
        rows[label] = {"trial": num, "search": trial, "full": full["trial"],
                       "searches": full["searches"],
                       "held_out": full["held_out"], "figures": full["figures"],
                       "cross_coupling": full["cross_coupling"],
                       "peak_velocity_deg_s": full["peak_velocity_deg_s"],
                       "amplitude_deg": full["amplitude_deg"], "weights": asdict(env_cfg.weights),
                       "pulse": env_cfg.pulse}
    if top > 1:  # the winner by its confirmed S, first in every table, in confirm/fitted
        cand = [f"trial {n}" for n, _ in ranked]
        win = min(cand, key=lambda k: rows[k]["full"]["score"])
        others = [k for k in rows if k not in cand] + [k for k in cand if k != win]
        rows = {"fitted": rows[win] | {"candidates": [
            {"trial": rows[k]["trial"], "search_score": rows[k]["search"]["score"],
             "score": rows[k]["full"]["score"]} for k in cand]}} | {k: rows[k] for k in others}
        fitted = confirm_dir / "fitted"
        if fitted.exists():
            shutil.rmtree(fitted)
        shutil.copytree(confirm_dir / win.replace(" ", "_"), fitted)
    doc = {"sweep_dir": str(sweep_dir), "budget": budget, "searches": searches, "top": top,
           "commit": _commit(),
           "n_trials": len(trials), "rows": rows,
           "trials": [{"trial": n, "score": t["score"], "terms": t["terms"],
                       "weights": t.get("weights"), "pulse": t.get("pulse")} for n, t in trials]}
    write_json(sweep_dir / "fit.json", doc, indent=1)
    write_atomic(sweep_dir / "fit.md", report(doc))
    figure(doc, sweep_dir / "fit.png")
    if preset:
        write_preset(Path(preset), rows["fitted"], doc)
    return doc


def _confirmed(out_dir: Path, budget: int, searches: int, source: dict) -> dict | None:
    """A confirmation already in ``out_dir`` of the same trial (``source``: its number and
    search score) at this budget and number of searches, with its optima; else None."""
    path = out_dir / TRIAL_FILE
    if not (path.is_file() and (out_dir / OPTIMA_FILE).is_file()):
        return None
    try:
        done = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    same = (done.get("trial", {}).get("budget") == budget
            and done.get("n_searches") == searches and done.get("source") == source)
    return done if same else None


def baseline_label(trial: dict) -> str:
    """The name of trial 0 in fit.md, fit.png and ``confirm/``: "paper" when it holds the
    paper's weights and pulse (make fit's baseline), else "trial 0" (another study's, e.g.
    conf/fit_noise.yaml's fitted reward)."""
    paper = trial.get("weights") == asdict(RewardWeights()) and trial.get("pulse") == "paper"
    return "paper" if paper else "trial 0"


def _confirm_one(cfg: DictConfig, trial_dir: Path, out_dir: Path, budget: int,
                 searches: int, source: dict) -> dict:
    env_cfg, fc = check_config(cfg)
    task = SaccadeTask(replace(env_cfg, nthread=None))  # one confirmation: every core
    try:
        saccades = fit.figure_set(task)
        own = load_optima(trial_dir, saccades.names)
        search_task = fc.search_task(task)  # under noise: R_sigma, its best_of too
        x0 = fit.warm_start(search_task, saccades, None if own is None else own[None])
        each = [fit.optimum(search_task, saccades, fc.search(budget), x0=x0, seed=fc.seed + 1)]
        for j in range(1, searches):  # cold, each with its own seed
            each.append(fit.optimum(search_task, saccades, fc.search(budget),
                                    seed=fc.seed + 1 + 1000 * j))
        alone = [scored(task, saccades, o, fc) for o in each] if searches > 1 else []
        optima = fit.best_of(each)
        result = scored(task, saccades, optima, fc)
        result["searches"] = [{"score": a["human_likeness"]["score"],
                               "reward_mean": a["reward_mean"]} for a in alone]
        result["n_searches"] = searches
        result["source"] = source  # which trial this confirms (a resumed confirm checks it)
        held = fit.held_out_set(task)
        hopt = fit.optimum(search_task, held, fc.search(budget), seed=fc.seed + 2)
        result["held_out"] = fit.held_out(held, [o.metrics["peak_velocity_deg_s"]
                                                 for o in hopt])
    finally:
        task.rollout.close()
    hl = result["human_likeness"]
    result["trial"] = {"score": hl["score"], "terms": hl["terms"], "values": hl["values"],
                       "reward_mean": result["reward_mean"], "n_unsettled": result["n_unsettled"],
                       "noise": fc.noise(), "reward_sigma_mean": result.get("reward_sigma_mean"),
                       "n_budget_limited": result["n_budget_limited"],
                       "budget": budget, "straightness_max": result["straightness_max"]}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_optima(out_dir, saccades.names, optima)
    write_json(out_dir / TRIAL_FILE, jsonable(result), indent=1)
    return result


def report(doc: dict) -> str:
    """fit.md: the trials, the winner against the paper's weights term by term, held out."""
    rows = doc["rows"]
    lines = [f"# Reward fitted through its optimum (`{doc['sweep_dir']}`)", "",
             f"{doc['n_trials']} finished trials; winner and the paper's weights re-optimised "
             f"at {doc['budget']} evaluations per saccade (commit {doc['commit']}). Score: the "
             "human-likeness score S of the reward's CMA-ES optimum on the figure set "
             "(`eyesim.fit.figure_set`); 0 = every property in its human band.", "",
             "## Score, term by term", "",
             "| term | " + " | ".join(f"{k} (search / full budget)" for k in rows) + " | band |",
             "|---|" + "---|" * len(rows) + "---|"]
    first = next(iter(rows.values()))
    for term in first["full"]["terms"]:
        cells = []
        for r in rows.values():
            v_s, v_f = r["search"]["values"].get(term), r["full"]["values"].get(term)
            t_f = r["full"]["terms"][term]
            cells.append(f"{_n(v_s)} / {_n(v_f)} ({t_f:.2f})")
        lo, hi = SCORE_TERMS[term][1]
        lines.append(f"| {term} | " + " | ".join(cells) + f" | {lo:g}-{hi:g} |")
    lines.append("| **S** | " + " | ".join(
        f"{r['search']['score']:.2f} / **{r['full']['score']:.2f}**" for r in rows.values())
        + " | 0 |")
    noise = first["full"].get("noise")
    if noise:
        lines += ["", f"Every optimum here is of R_sigma (`fit.noise_sigma`): the reward averaged "
                  f"over pre-tanh action noise of SD {noise['sigma']:g} ({noise['copies']} "
                  "antithetic draws, `eyesim.smoothing`), the optimum a learner with that noise "
                  "can hold; S is of its noise-free saccades."]
    cand = rows.get("fitted", {}).get("candidates")
    if cand:
        lines += ["", f"The winner is the lowest confirmed S of the search's best {len(cand)} "
                  "trials (search S / confirmed S): " + "; ".join(
                      f"trial {c['trial']} {c['search_score']:.2f} / {c['score']:.2f}"
                      for c in cand) + "."]
    if any(r.get("searches") for r in rows.values()):
        lines += ["", f"Full budget: the per-saccade best of {doc.get('searches')} searches "
                  "(the first warm-started from the trial's optima, the others cold, each its "
                  "own seed). S of each search alone:", ""]
        for k, r in rows.items():
            ss = [a["score"] for a in r.get("searches", [])]
            if ss:
                lines.append(f"* {k}: " + " / ".join(f"{x:.2f}" for x in ss)
                             + f" (mean {np.mean(ss):.2f} +- {np.std(ss, ddof=1):.2f} SD)")
    limited = {k: r["full"].get("n_budget_limited") for k, r in rows.items()}
    if any(limited.values()):
        lines += ["", "**Saccades whose full-budget optimum was still improving when the budget "
                  "stopped its search** (the optimum there may be better, and its terms move): "
                  + "; ".join(f"{k} {v} of {len(r['amplitude_deg'])}" for (k, v), r
                              in zip(limited.items(), rows.values(), strict=True)
                              if v is not None)
                  + f". Raise `budget=` (now {doc['budget']})."]
    lines += ["", "## Weights", "", "| | " + " | ".join(rows) + " |",
              "|---|" + "---|" * len(rows)]
    for key in ("lambda_a", "lambda_e", "lambda_d", "lambda_f", "lambda_o", "beta", "duration"):
        lines.append(f"| {key} | " + " | ".join(_n(r["weights"][key]) for r in rows.values())
                     + " |")
    for key in _extra_keys(r["weights"] for r in rows.values()):  # costs beside the five
        lines.append(f"| extra.{key} | " + " | ".join(
            _n(_extra(r["weights"]).get(key, 0.0)) for r in rows.values()) + " |")
    lines.append("| pulse | " + " | ".join(str(r["pulse"]) for r in rows.values()) + " |")
    lines += ["", "## Held out: peak velocity from primary (Hopf et al. 2018, PLoS ONE)", "",
              "Not in the score: the fit never saw it. Mean of the saccade to each side; "
              "human mean +- SD; z = (sim - mean) / SD.", "",
              "| direction | target (deg) | human (deg/s) | " + " | ".join(rows) + " |",
              "|---|---|---|" + "---|" * len(rows)]
    ho = {k: r["held_out"] for k, r in rows.items()}
    for i, h in enumerate(next(iter(ho.values()))):
        lines.append(f"| {h['direction']} | {h['amplitude_deg']:g} | "
                     f"{h['human_mean_deg_s']:.0f} +- {h['human_sd_deg_s']:.0f} | "
                     + " | ".join(f"{ho[k][i]['sim_deg_s']:.0f} (z {ho[k][i]['z']:+.1f})"
                                  for k in rows) + " |")
    lines.append("| within 2 SD | | | " + " | ".join(
        f"{sum(h['within_2sd'] for h in ho[k])} of {len(ho[k])}" for k in rows) + " |")
    keys = ["lambda_e", "lambda_d", "lambda_f", "lambda_o", "beta"]
    extra = _extra_keys(t.get("weights") for t in doc["trials"])
    lines += ["", "## Every trial (search budget)", "",
              "| trial | S | pulse | " + " | ".join(keys + [f"extra.{k}" for k in extra]) + " |",
              "|---|---|---|" + "---|" * (len(keys) + len(extra))]
    for t in doc["trials"]:
        w = t.get("weights") or {}
        lines.append(f"| {t['trial']} | {t['score']:.2f} | {t.get('pulse')} | "
                     + " | ".join([_n(w.get(k)) for k in keys]
                                  + [_n(_extra(w).get(k, 0.0)) for k in extra])
                     + " |")
    return "\n".join(lines) + "\n"


def _extra(weights: dict | None) -> dict:
    """The registered costs' weights (``reward.extra``) of a trial's weights, {} if none."""
    return (weights or {}).get("extra") or {}


def _extra_keys(weights) -> list[str]:
    """The registered costs that any of ``weights`` has, sorted: the report's extra columns."""
    return sorted({k for w in weights for k in _extra(w)})


def _n(x) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, str):
        return x
    return f"{x:.3g}"


def figure(doc: dict, path: Path) -> Path:
    """fit.png: main sequence of each optimum over the human band; Fig. 11 cross-coupling
    beside cos; held-out peak velocities against the normative table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eyesim.analysis import HUMAN_BAND, main_sequence

    rows = doc["rows"]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    a = np.linspace(0.5, 60, 200)
    (vlo, vhi), (clo, chi) = HUMAN_BAND["vmax_deg_s"], HUMAN_BAND["c_deg"]
    ax[0].fill_between(a, main_sequence(a, vlo, chi), main_sequence(a, vhi, clo), color="0.85",
                       label="human band (Vmax 450-750, C 6-15)")
    for (label, r), c in zip(rows.items(), ("C0", "C3", "C2", "C1", "C4", "C5"), strict=False):
        ax[0].plot(r["amplitude_deg"], r["peak_velocity_deg_s"], "o", color=c,
                   label=f"{label} optimum (S {r['full']['score']:.1f})")
        cc = r["cross_coupling"]
        ax[1].plot(cc["vertical_deg"], cc["relative"], "o-", color=c, label=f"{label} optimum")
        ho = r["held_out"]
        x = np.arange(len(ho))
        ax[2].plot(x, [h["sim_deg_s"] for h in ho], "o", color=c, label=f"{label} optimum")
    cc = next(iter(rows.values()))["cross_coupling"]
    ax[1].plot(cc["vertical_deg"], cc["cos_model"], "k--", label="cos(direction)")
    ax[1].axhline(1.0, color="0.5", ls=":", label="independent (1)")
    ho = next(iter(rows.values()))["held_out"]
    x = np.arange(len(ho))
    ax[2].errorbar(x, [h["human_mean_deg_s"] for h in ho],
                   yerr=[2 * h["human_sd_deg_s"] for h in ho], fmt="ks", capsize=4,
                   label="Hopf et al. 2018, mean +- 2 SD")
    ax[2].set_xticks(x, [f"{h['direction'][0].upper()} {h['amplitude_deg']:g}" for h in ho])
    ax[0].set(xlabel="amplitude (deg)", ylabel="peak velocity (deg/s)",
              title="main sequence of the optimum")
    ax[1].set(xlabel="vertical component (deg), 20 deg horizontal",
              ylabel="relative horizontal peak velocity", title="Fig. 11 cross-coupling")
    ax[2].set(xlabel="direction, target (deg)", ylabel="peak velocity (deg/s)",
              title="held out: normative table")
    for x_ in ax:
        x_.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: How ``make train`` learns a fitted reward (``train.*`` and ``agent.*``, written into its
#: preset): its optimum's small saccades are where the learner falls short (docs/fit.md,
#: "Learning the fitted reward"), so 80 % of the training goals have a log-uniform amplitude
#: from 2 deg (eyesim.goals), the log transform's offset is below the 0.03-0.05 cost of a small
#: optimal saccade, the update is SAC's plain one (batch 256, the actor on every update: the
#: default's cheaper update loses 5 points more of the 5-10 deg saccades' reward, 3 seeds), and
#: the run is three times the default's 30,000 saccades: the small saccades need the data
#: (docs/fit.md).
FITTED_LEARNER = {
    "train.episodes": (90000, "saccades: three times the default (the small saccades need them)"),
    "train.small_goal_fraction": (0.8, "training goals with log-uniform amplitude "
                                       "(eyesim.goals)"),
    "train.reward_eps": (0.002, "offset of the critic's log target, cost units of eq. 7"),
    "agent.batch_size": (256, "minibatch (the default's 128 learns small saccades worse)"),
    "agent.actor_delay": (1, "the actor steps on every update (docs/fit.md)"),
    "agent.critic_heads": ("costs", "each critic predicts the weighted costs, Q from their sum "
                                    "(docs/fit.md: 3 seeds on each plant)"),
}


#: the reward keys of the motor-noise cost (eyesim/noise.py), written with a fitted weight of it
NOISE_KEYS = tuple(f.name for f in fields(RewardWeights) if f.name.startswith("noise_"))


def _yaml_value(v):
    """A preset's value: a word or an integer as it is, a real number to 4 significant
    digits (so ``noise_copies: 16`` stays an integer)."""
    return v if isinstance(v, (str, int)) else float(f"{v:.4g}")


def write_preset(path: Path, row: dict, doc: dict) -> Path:
    """The fitted weights as a Hydra reward preset (``reward=human``), with provenance; the
    pulse shape goes with them (a global package: it sets ``env.pulse`` too), and so do the
    learner settings it is trained with (:data:`FITTED_LEARNER`)."""
    w = row["weights"]
    full = row["full"]
    outside = [k for k, v in full["terms"].items() if v > 0]
    lines = [
        "# @package _global_",
        "# The reward fitted through its optimum (`make fit`, agents/fit.py; docs/fit.md):",
        f"# trial {row['trial']} of {doc['n_trials']} in {doc['sweep_dir']}, commit "
        f"{doc['commit']}; confirmed at {doc['budget']} CMA-ES evaluations per saccade"
        + (f", best of {doc['searches']} searches" if doc.get("searches", 1) > 1 else "")
        + (f"; the lowest confirmed S of the search's best {doc['top']} trials"
           if doc.get("top", 1) > 1 else "") + ":",
        f"# S of the optimum {full['score']:.2f} (search budget {row['search']['score']:.2f});"
        f" terms outside their bands: {', '.join(outside) or 'none'}.",
        *([f"# Optimum of R_sigma: the reward over pre-tanh action noise of SD "
           f"{full['noise']['sigma']:g} ({full['noise']['copies']} antithetic draws, seed "
           f"{full['noise']['seed']}; fit.noise_sigma, eyesim/smoothing.py)."]
          if full.get("noise") else []),
        "# Reproduce: make fit && python -m agents.fit confirm=" + doc["sweep_dir"]
        + (f" searches={doc['searches']}" if doc.get("searches", 1) > 1 else "")
        + (f" top={doc['top']}" if doc.get("top", 1) > 1 else ""),
        "reward:",
    ]
    units = {"lambda_a": "accuracy, per rad^2", "lambda_e": "energy, per deg^2/s",
             "lambda_d": "duration, dimensionless", "lambda_f": "force, per N^2",
             "lambda_o": "overshoot, dimensionless", "beta": "duration discount, 1/s",
             "duration": "t_d of eqs. 9-10",
             "duration_threshold_deg_s": "movement-duration threshold, deg/s"}
    lines += [f"  {key}: {_yaml_value(w[key])}   # {unit}" for key, unit in units.items()]
    extra = _extra(w)
    if extra:
        lines.append("  extra:")
        lines += [f"    {k}: {_yaml_value(v)}" for k, v in extra.items()]
    if any(c in extra for c in noise.COSTS):  # the noise the fitted optimum was found under
        lines += [f"  {key}: {_yaml_value(w[key])}   # docs/noise.md" for key in NOISE_KEYS]
    lines += ["env:", f"  pulse: {row['pulse']}   # pulse shape (eq. 3) of the fitted optimum"]
    for section in dict.fromkeys(k.split(".")[0] for k in FITTED_LEARNER):
        lines += [f"{section}:   # how make train learns this reward "
                  "(agents.fit.FITTED_LEARNER, docs/fit.md)"]
        lines += [f"  {k.split('.', 1)[1]}: {v}   # {why}"
                  for k, (v, why) in FITTED_LEARNER.items() if k.startswith(section + ".")]
    write_atomic(path, "\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------------ a policy against it
#: How far a policy's score term may lie from its optimum's and still show what the optimum
#: shows (issue 24: "its S within 20 % of the optimum's, term by term").
TERM_TOLERANCE = 0.2


def terms_agree(policy: dict, optimum: dict, tol: float = TERM_TOLERANCE) -> dict[str, bool]:
    """Per score term (``human_likeness`` of each): True when the policy's value is within
    ``tol`` of the optimum's, relative to the optimum's, or both lie inside the human band (a
    value near 0, as accuracy or overshoot, has no useful relative difference)."""
    out = {}
    for term, v_opt in optimum["values"].items():
        v_pol = policy["values"].get(term)
        if v_pol is None or v_opt is None:
            out[term] = v_pol is None and v_opt is None
        elif policy["terms"][term] == 0 and optimum["terms"][term] == 0:
            out[term] = True
        else:
            out[term] = abs(v_pol - v_opt) <= tol * abs(v_opt)
    return out


def policy_against(run_dir: str | Path, optimum_dir: str | Path,
                   horizon_s: float = FitConfig.horizon_s) -> dict:
    """A trained run's policy on the figure set against a confirmed optimum of the same reward
    (``<sweep>/confirm/fitted``: its ``optimum.npz``): the score S of both term by term and
    whether each term agrees (:func:`terms_agree`), the gap per saccade re-scored on the run's
    own task at ``horizon_s``, the gap relative to the optimum's reward per amplitude bin, and
    the policy's peak velocities on the held-out table (:data:`eyesim.fit.HOPF_2018`) beside
    the optimum's (from its ``trial.json``, else the ``held_out.json`` of ``bench.held_out
    --out``). Written to ``<run_dir>/fit_policy.json``, with
    ``fit_policy.md`` and ``fit_policy.png`` (:func:`policy_report`, :func:`policy_figure`)."""
    from agents.runs import load_run
    from eyesim.optimal import amplitude_bins

    run = load_run(run_dir)
    optimum_dir = Path(optimum_dir)
    task = SaccadeTask(replace(run.env_config, horizon_s=horizon_s, nthread=None))
    policy = run.policy()
    try:
        saccades = fit.figure_set(task)
        actions = load_optima(optimum_dir, saccades.names)
        if actions is None:
            raise ValueError(f"{optimum_dir} holds no optimum of this figure set")
        res_opt = saccades.step(task, actions)
        res_pol = saccades.step(task, np.asarray(policy(saccades.observation(task))))
        scores = {who: fit.result_score(task, saccades, r)
                  for who, r in (("optimum", res_opt), ("policy", res_pol))}
        held = fit.held_out_set(task)
        res_held = held.step(task, np.asarray(policy(held.observation(task))))
    finally:
        task.rollout.close()
    gap = res_opt.reward - res_pol.reward
    trial_file = optimum_dir / TRIAL_FILE
    opt_trial = json.loads(trial_file.read_text()) if trial_file.is_file() else {}
    held_file = optimum_dir / HELD_OUT_FILE  # bench.held_out --out: an optimum without a trial
    opt_held = opt_trial.get("held_out") or (
        json.loads(held_file.read_text())["held_out"] if held_file.is_file() else None)
    doc = {"run_dir": str(run_dir), "optimum_dir": str(optimum_dir), "horizon_s": horizon_s,
           "commit": _commit(),
           "weights": asdict(run.env_config.weights), "pulse": run.env_config.pulse,
           "plant": run.env_config.plant,
           "episodes": run.episodes, "names": saccades.names,
           "amplitude_deg": saccades.amplitude_deg,
           "reward_policy": res_pol.reward, "reward_optimum": res_opt.reward, "gap": gap,
           "gap_mean": float(np.mean(gap)), "n_policy_better": int(np.sum(gap < 0)),
           "gap_by_amplitude": amplitude_bins(saccades.amplitude_deg, gap, res_opt.reward),
           "score": {who: sc["human_likeness"] for who, sc in scores.items()},
           "terms_agree": terms_agree(scores["policy"]["human_likeness"],
                                      scores["optimum"]["human_likeness"]),
           "straightness_max": {who: sc["straightness_max"] for who, sc in scores.items()},
           "cross_coupling": {who: sc["cross_coupling"] for who, sc in scores.items()},
           "main_sequence": {who: {"amplitude_deg": r.metrics["amplitude_deg"],
                                   "peak_velocity_deg_s": r.metrics["peak_velocity_deg_s"]}
                             for who, r in (("optimum", res_opt), ("policy", res_pol))},
           "held_out": {"policy": fit.held_out(held, res_held.metrics["peak_velocity_deg_s"]),
                        "optimum": opt_held}}
    doc = jsonable(doc)
    run_dir = Path(run_dir)
    write_json(run_dir / "fit_policy.json", doc, indent=1)
    write_atomic(run_dir / "fit_policy.md", policy_report(doc))
    policy_figure(doc, run_dir / "fit_policy.png")
    return doc


def policy_report(doc: dict) -> str:
    """fit_policy.md: the policy beside its reward's optimum, term by term, per amplitude bin
    and on the held-out table."""
    sp, so = doc["score"]["policy"], doc["score"]["optimum"]
    agree = doc["terms_agree"]
    lines = [f"# Policy against its reward's optimum (`{doc['run_dir']}`)", "",
             f"Optimum: `{doc['optimum_dir']}`; figure set at {doc['horizon_s']:g} s, plant "
             f"{doc['plant']}, pulse {doc['pulse']}, {doc['episodes']} training saccades "
             f"(commit {doc['commit']}). A term agrees when the policy's value is within "
             f"{100 * TERM_TOLERANCE:.0f} % of the optimum's or both are inside the human band.",
             "", "## Score, term by term", "",
             "| term | policy | optimum | band | agrees |", "|---|---|---|---|---|"]
    for term, v_opt in so["values"].items():
        lo, hi = so["bands"][term]
        lines.append(f"| {term} | {_n(sp['values'][term])} ({sp['terms'][term]:.2f}) | "
                     f"{_n(v_opt)} ({so['terms'][term]:.2f}) | {lo:g}-{hi:g} | "
                     f"{'yes' if agree[term] else '**no**'} |")
    lines.append(f"| **S** | **{sp['score']:.2f}** | **{so['score']:.2f}** | 0 | "
                 f"{sum(agree.values())} of {len(agree)} |")
    lines += ["", "## Gap to the optimum by amplitude", "",
              f"Mean gap {doc['gap_mean']:.4f}; the policy is better on "
              f"{doc['n_policy_better']} of {len(doc['names'])} saccades. Relative gap: "
              "(optimum's reward - policy's) / |optimum's|; target <= 5 % in every bin.", "",
              "| amplitude (deg) | saccades | gap | relative gap |", "|---|---|---|---|"]
    for b in doc["gap_by_amplitude"]:
        rel = "n/a" if b["relative_gap"] is None else f"{100 * b['relative_gap']:.1f} %"
        gap = "n/a" if b["gap"] is None else f"{b['gap']:.4f}"
        lines.append(f"| {b['bin_deg'][0]:g}-{b['bin_deg'][1]:g} | {b['n']} | {gap} | {rel} |")
    lines += ["", "## Held out: peak velocity from primary (Hopf et al. 2018, PLoS ONE)", "",
              "Not in the fit's score. Mean of the saccade to each side; z = (sim - mean) / SD.",
              "", "| direction | target (deg) | human (deg/s) | policy | optimum |",
              "|---|---|---|---|---|"]
    opt_held = doc["held_out"]["optimum"] or [None] * len(doc["held_out"]["policy"])
    for h, o in zip(doc["held_out"]["policy"], opt_held, strict=True):
        o_cell = "n/a" if o is None else f"{o['sim_deg_s']:.0f} (z {o['z']:+.1f})"
        lines.append(f"| {h['direction']} | {h['amplitude_deg']:g} | {h['human_mean_deg_s']:.0f}"
                     f" +- {h['human_sd_deg_s']:.0f} | {h['sim_deg_s']:.0f} (z {h['z']:+.1f}) | "
                     f"{o_cell} |")
    n_pol = sum(h["within_2sd"] for h in doc["held_out"]["policy"])
    opt = doc["held_out"]["optimum"]
    n_opt = "n/a" if opt is None else f"{sum(h['within_2sd'] for h in opt)} of {len(opt)}"
    lines.append(f"| within 2 SD | | | {n_pol} of {len(doc['held_out']['policy'])} | {n_opt} |")
    return "\n".join(lines) + "\n"


def policy_figure(doc: dict, path: Path) -> Path:
    """fit_policy.png: every score term of the policy and its optimum against the human band
    (distance outside it, 0 = inside); the main sequence of both over the human band; the
    Fig. 11 cross-coupling of both beside cos."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eyesim.analysis import HUMAN_BAND, main_sequence

    who = (("policy", "C0"), ("optimum", "C3"))
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.8), gridspec_kw={"width_ratios": [1.4, 1, 1]})
    terms = list(doc["score"]["optimum"]["terms"])
    y = np.arange(len(terms))
    for k, (name, c) in enumerate(who):
        sc = doc["score"][name]
        ax[0].barh(y + (0.2 - 0.4 * k), [sc["terms"][t] for t in terms], height=0.4, color=c,
                   label=f"{name} (S {sc['score']:.2f})")
    ax[0].set_yticks(y, [t + ("" if doc["terms_agree"][t] else "  *") for t in terms])
    ax[0].invert_yaxis()
    ax[0].set(xlabel="distance outside the human band (band widths; 0 = inside)",
              title="score terms (* : policy not within 20 % of the optimum)")
    a = np.linspace(0.5, 60, 200)
    (vlo, vhi), (clo, chi) = HUMAN_BAND["vmax_deg_s"], HUMAN_BAND["c_deg"]
    ax[1].fill_between(a, main_sequence(a, vlo, chi), main_sequence(a, vhi, clo), color="0.85",
                       label="human band (Vmax 450-750, C 6-15)")
    for name, c in who:
        ms = doc["main_sequence"][name]
        ax[1].plot(ms["amplitude_deg"], ms["peak_velocity_deg_s"], "o", color=c, ms=4,
                   label=name)
        cc = doc["cross_coupling"][name]
        ax[2].plot(cc["vertical_deg"], cc["relative"], "o-", color=c, label=name)
    cc = doc["cross_coupling"]["optimum"]
    ax[2].plot(cc["vertical_deg"], cc["cos_model"], "k--", label="cos(direction)")
    ax[2].axhline(1.0, color="0.5", ls=":", label="independent (1)")
    ax[1].set(xlabel="amplitude (deg)", ylabel="peak velocity (deg/s)", title="main sequence")
    ax[2].set(xlabel="vertical component (deg), 20 deg horizontal",
              ylabel="relative horizontal peak velocity", title="Fig. 11 cross-coupling")
    for x_ in ax:
        x_.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


USAGE = ("usage: python -m agents.fit --multirun [overrides]   (the search; make fit)\n"
         f"       python -m agents.fit confirm=SWEEP_DIR [budget={FULL_BUDGET}] [searches=3] "
         "[top=1] "
         "[preset=PATH|none]\n"
         "       python -m agents.fit policy=RUN_DIR against=SWEEP_DIR/confirm/fitted")


def confirm_main(argv: list[str]) -> int:
    try:
        args = cli.parse(argv, {"confirm": str, "budget": int, "preset": str,
                                "searches": int, "top": int}, required=("confirm",))
    except cli.UsageError as exc:
        print(f"error: {exc}\n{USAGE}", file=sys.stderr)
        return 2
    sweep = Path(args["confirm"])
    if not sweep.is_dir():
        print(f"error: confirm={sweep}: no such sweep directory", file=sys.stderr)
        return 2
    preset = args.get("preset", str(PRESET))
    try:
        doc = confirm(sweep, int(args.get("budget", FULL_BUDGET)),
                      None if preset == "none" else Path(preset),
                      searches=int(args.get("searches", 3)), top=int(args.get("top", 1)))
    except (ValueError, FileNotFoundError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    r = doc["rows"]["fitted"]
    print(f"fitted (trial {r['trial']}): S of the optimum {r['full']['score']:.2f}; "
          f"report {sweep / 'fit.md'}")
    return 0


def policy_main(argv: list[str]) -> int:
    try:
        args = cli.parse(argv, {"policy": str, "against": str}, required=("policy", "against"))
        doc = policy_against(args["policy"], args["against"])
    except cli.UsageError as exc:
        print(f"error: {exc}\n{USAGE}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    s = doc["score"]
    agree = doc["terms_agree"]
    print(f"{args['policy']}: fit_policy.md, fit_policy.png, fit_policy.json; terms agreeing "
          f"with the optimum (within {100 * TERM_TOLERANCE:.0f} %): {sum(agree.values())} of "
          f"{len(agree)}")
    print(f"S policy {s['policy']['score']:.2f}, optimum {s['optimum']['score']:.2f}; gap "
          f"{doc['gap_mean']:.4f}; relative gap by amplitude: " + ", ".join(
              f"{b['bin_deg'][0]:g}-{b['bin_deg'][1]:g} deg {100 * b['relative_gap']:.1f} %"
              for b in doc["gap_by_amplitude"] if b["relative_gap"] is not None))
    return 0


if __name__ == "__main__":
    argv = sys.argv[1:]
    if any(a.startswith("confirm=") for a in argv):
        raise SystemExit(confirm_main(argv))
    if any(a.startswith("policy=") for a in argv):
        raise SystemExit(policy_main(argv))
    main()
