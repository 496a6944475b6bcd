"""How fast the learner gets to the optimum: the default preset against the paper's, 3 seeds.

For each preset and seed, ``agents.train`` runs in-process (no final evaluation, no recording)
and at every evaluation the policy is measured on fixed yardsticks:

* **gap**: mean reward of the CMA-ES optimum minus the policy's, on a fixed set of saccades
  whose starts do not depend on the policy (Figs. 7 and 8 goals from primary position, and
  ``--n-random`` saccades from settled eccentric starts with goals drawn as in training), and
  apart on those two parts (``gap_primary``, ``gap_eccentric``). The optimum is found once
  per benchmark run (``eyesim.optimal.optimise_many``, batched).
* **accuracy** (deg) and **C** (deg, the main sequence's saturation constant, fitted on a
  300-saccade chained set), the **95 % settling time** (s) and the **straightness** of the
  oblique Figs. 7/10 saccades from primary (``analysis.straightness``), all deterministic.

Writes ``bench/out/learning.csv`` (one row per preset, seed and evaluation: episodes, wall
seconds, gap, accuracy, C, settling) and ``learning.png`` (each figure against episodes and
against seconds, every seed), then prints, per preset, the episodes and seconds the seeds
need to reach the targets of the issue (gap <= 0.03, C in 6-15 deg, accuracy <= 0.64 deg;
``n/a`` if a seed never does) and the ratio of the paper's 300,000 episodes to them.

    python -m bench.learning [--presets default,paper] [--seeds 0,1,2] [--n-random 24]
        [--label NAME] [--out DIR] [--nthread N] [HYDRA OVERRIDES ...]
    python -m bench.learning --score RUN_DIR[,RUN_DIR...] [--reward NAME] [plant=...]

``--score`` trains nothing: it holds finished runs (``make train``'s run directories, of the
yardstick's reward and plant) to the yardstick, as the last evaluation of a training run here
is held (``<label>_scored.csv``; a run of another reward, pulse or plant is refused).

The optimum is the per-saccade best of ``--searches`` CMA-ES searches (the first from the
box centre with eq. 6's linear k, the others from random starts with log-uniform k) among the
saccades whose command has reached D by the end of the horizon
(``SaccadeTask.command_settled``, which the searches also require: without it searches from
random starts find rewards up to 0.4 higher with commands that have not, whose eye drifts
7-16 deg off the goal after the horizon). It is kept as physical parameters (B, D, k), so the
critic check scores the optimum's own saccades whatever the run's action map; it also gives
``grad_cos``, how well the critics' action gradient at the policy's action (what the actor
ascends) points along the reward's own (central differences). The last row of
each run also holds how sharp the reward is about each action: the mean reward when the
pulse parameters (every B and k, D untouched) get Gaussian noise of ``SHARPNESS_SIGMAS`` in
the pre-tanh action, for the policy (``sharp_pol_*``) and the optimum (``sharp_opt_*``).

``--horizon`` (s, default 1.6, twice training's 0.8 s, as ``make optimal``) is where the
optimum is searched and the gap scored (the policy's actions are the same): settled commands
alone still let the optimum pass the goal at 0.8 s with the eye moving on at up to 33 deg/s,
4-10 deg off the goal by 1.6 s (docs/learner.md); at 1.6 s such saccades pay for it,
while the policies' score the same to 0.002. Its caches are
``..._settled_h<horizon>_search<i>.npz`` (``--horizon 0.8``: ``..._settled_search<i>.npz``).

Extra Hydra overrides (e.g. ``agent.critic_heads=costs``) apply to every run; ``--label``
names such a variant in the rows and the output files (``learning_<label>.csv``), and the
searches of the yardstick's optimum are kept in
``<out>/optimum_<n>_<budget>_settled_search<i>.npz`` for later runs.
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from bench import count, positive
from eyesim import analysis, numfmt, optimal, testsets
from eyesim.env import SaccadeBatch, SaccadeConfig, SaccadeTask, equilibrium_quat

PAPER_EPISODES = 300_000
SHARPNESS_SIGMAS = (0.03, 0.1, 0.3)  # pre-tanh std of the pulse-parameter noise
GRAD_STEP = 0.01  # action step of the reward's central differences (critic check)
TARGETS = {"gap": 0.03, "accuracy_deg": 0.64, "c_deg": (6.0, 15.0)}
OUT = Path(__file__).resolve().parent / "out"


def yardstick(task: SaccadeTask, n_random: int, seed: int = 7) -> optimal.SaccadeSet:
    """Fixed saccades: Figs. 7-8 goals from primary plus settled eccentric starts."""
    sets = [optimal.primary_set(testsets.FIG7_GOALS, "fig7"),
            optimal.primary_set(testsets.FIG8_GOALS, "fig8")]
    if n_random > 0:
        rng = np.random.default_rng(seed)
        u = rng.uniform(-15.0, 15.0, (n_random, 3))
        quat = equilibrium_quat(u, task.rollout)
        batch = SaccadeBatch(task, n_random, SaccadeConfig())
        batch.seed(seed)
        batch.quat = quat.copy()
        batch.draw_goals(range(n_random))
        sets.append(optimal.SaccadeSet([f"random {i}" for i in range(n_random)], quat,
                                       np.zeros((n_random, 3)), u, batch.goal_deg.copy()))
    return optimal.SaccadeSet.concatenate(sets)


def measure(policy, task: SaccadeTask, stick: optimal.SaccadeSet, r_opt: np.ndarray,
            score_task: SaccadeTask | None = None) -> dict:
    """The yardsticks of one policy (module doc); the gap is scored on ``score_task`` (the
    optimum's horizon, ``--horizon``) if given, the rest on ``task``."""
    score_task = score_task or task
    r_pol = stick.step(score_task, policy(stick.observation(task))).reward
    primary = np.array([not name.startswith("random") for name in stick.names])
    res, _ = testsets.chained(policy, task, n_saccades=300, seed=testsets.EVAL_SEED, n_chains=4,
                              keep_trajectories=False)
    ms = analysis.fit_main_sequence(res.metrics["amplitude_deg"],
                                    res.metrics["peak_velocity_deg_s"])
    fig7, _ = testsets.from_primary(policy, task, testsets.FIG7_GOALS)
    gap = r_opt - r_pol
    bins = {f"relgap_{b['bin_deg'][0]:g}_{b['bin_deg'][1]:g}": b["relative_gap"]
            for b in optimal.amplitude_bins(stick.amplitude_deg, gap, r_opt)}
    def mean(x):
        return float(np.mean(x)) if len(x) else float("nan")

    return {"gap": mean(gap), "gap_primary": mean(gap[primary]),
            "gap_eccentric": mean(gap[~primary]), **bins,
            "accuracy_deg": float(np.mean(res.metrics["accuracy_error_deg"])),
            "c_deg": float(ms["c"]), "settling_s": float(np.mean(fig7.metrics["settling_time_s"])),
            "straightness": float(np.mean(analysis.straightness(fig7.trajectory)))}


def pulse_noise_reward(task: SaccadeTask, stick: optimal.SaccadeSet, action: np.ndarray,
                       sigma: float, k: int = 16, seed: int = 0) -> float:
    """Mean reward of ``k`` copies of each saccade whose pulse parameters (B and k of every
    motor, not D) get N(0, sigma^2) noise in the pre-tanh action: how sharp the reward is
    about ``action``."""
    idx = np.repeat(np.arange(len(stick)), k)
    many = optimal.SaccadeSet([stick.names[i] for i in idx], stick.quat0[idx],
                              stick.omega0[idx], stick.u0_deg[idx], stick.goal_deg[idx])
    x = np.arctanh(np.clip(np.repeat(action, k, axis=0), -0.999999, 0.999999))
    noise = sigma * np.random.default_rng(seed).standard_normal(x.shape)
    noise[:, 1::3] = 0.0  # the (B, D, k) x motor layout: D stays
    return float(np.mean(many.step(task, np.tanh(x + noise)).reward))


def critic_check(agent, task: SaccadeTask, stick: optimal.SaccadeSet, r_opt, a_opt) -> dict:
    """The critics' view (min of the twins) against the truth, -log(cost + 0.01), at the
    policy's actions and at the optimum's, averaged over the yardstick: whether the critic
    rates the optimum above the policy, as it should; and ``grad_cos``, the median over the
    yardstick of the cosine between the critics' action gradient at the policy's action (what
    the actor ascends, :meth:`agents.sac.SAC.q_gradient`) and the reward's own
    (:func:`reward_gradient`): 1 if the critic points the actor the right way."""
    obs = stick.observation(task)
    a_pol = agent.act(obs, deterministic=True)
    r_pol = stick.step(task, a_pol).reward

    def true(r):
        return float(np.mean(-np.log(np.maximum(-r, 0.0) + 0.01)))

    q = {name: float(np.mean(np.minimum(*agent.q_values(obs, a))))
         for name, a in (("pol", a_pol), ("opt", a_opt))}
    g_true = reward_gradient(task, stick, a_pol)
    g_q = agent.q_gradient(obs, a_pol)
    cos = np.sum(g_q * g_true, axis=1) / np.maximum(
        np.linalg.norm(g_q, axis=1) * np.linalg.norm(g_true, axis=1), 1e-12)
    return {"q_pol": q["pol"], "true_pol": true(r_pol), "q_opt": q["opt"],
            "true_opt": true(r_opt), "grad_cos": float(np.median(cos))}


def reward_gradient(task: SaccadeTask, stick: optimal.SaccadeSet, action: np.ndarray,
                    h: float = GRAD_STEP) -> np.ndarray:
    """Central differences (step ``h`` in each action dimension) of the critic target
    -log(cost + 0.01) on ``task`` at ``action`` (N, M): the gradient the critic's should
    follow, (N, M)."""
    n, m = action.shape
    idx = np.repeat(np.arange(n), 2 * m)
    many = optimal.SaccadeSet([stick.names[i] for i in idx], stick.quat0[idx],
                              stick.omega0[idx], stick.u0_deg[idx], stick.goal_deg[idx])
    steps = np.zeros((2 * m, m))
    steps[0::2], steps[1::2] = h * np.eye(m), -h * np.eye(m)
    a = np.clip(action[:, None, :] + steps[None], -1.0, 1.0)
    y = -np.log(np.maximum(-many.step(task, a.reshape(-1, m)).reward, 0.0) + 0.01)
    y, width = y.reshape(n, m, 2), (a[:, 0::2] - a[:, 1::2])[:, np.arange(m), np.arange(m)]
    return (y[..., 0] - y[..., 1]) / np.maximum(width, 1e-12)


def task_overrides(overrides) -> list[str]:
    """The overrides that change the task itself (``plant=...``, ``env.*``), which the
    optimum must share with the runs it is the yardstick of."""
    out = []
    for o in overrides:
        key = o.split("=", 1)[0].lstrip("+~")
        if key == "plant" or key.startswith("env."):
            out.append(o)
    return out


def base_config(reward: str | None, overrides=()) -> SaccadeConfig:
    """The task the optimum is searched on: the paper's (``SaccadeConfig()``), or with the
    reward preset ``reward`` (``conf/reward/<reward>.yaml``: its weights, and the pulse shape
    a fitted preset sets) and the task's overrides (:func:`task_overrides`: another plant,
    ``env.*``), composed as ``make train ARGS="reward=<reward> ..."`` composes them."""
    task_over = task_overrides(overrides)
    if reward is None and not task_over:
        return SaccadeConfig()
    from hydra import compose, initialize_config_dir

    from agents.config import CONF_DIR, build_configs

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[*([f"reward={reward}"] if reward else []),
                                           *task_over])
    return build_configs(cfg)[0]


def search(stick: optimal.SaccadeSet, budget: int, i: int,
           horizon_s: float = SaccadeConfig.horizon_s,
           base: SaccadeConfig | None = None,
           nthread: int | None = None) -> tuple[np.ndarray, dict, np.ndarray]:
    """CMA-ES search ``i`` of every yardstick saccade: rewards (N,), parameters B, D, k
    (N, M) and whether the budget stopped it still improving (N,). Search 0 starts at the
    box centre with eq. 6's linear k; search i > 0 from uniform random actions (seed i) with
    log-uniform k (another path to the optimum). ``base``: the task's other settings (reward
    weights, pulse; default the paper's); ``nthread``: rollout threads (None: one per core)."""
    task = SaccadeTask(replace(base or SaccadeConfig(), k_scale="linear" if i == 0 else "log",
                               horizon_s=horizon_s, nthread=nthread))
    starts = list(zip(stick.quat0, stick.omega0, stick.u0_deg, stick.goal_deg, strict=True))
    x0 = None if i == 0 else np.random.default_rng([i, 99]).uniform(
        -1.0, 1.0, (len(stick), task.act_dim))
    optima = optimal.optimise_many(task, starts, optimal.CMAConfig(budget=budget, seed=i),
                                   x0=x0, seeds=[[i, j] for j in range(len(stick))])
    params = task.action_to_params(np.array([o.action for o in optima]))[0]
    task.rollout.close()
    return (np.array([o.reward for o in optima]), params,
            np.array([o.budget_limited for o in optima]))


def best_optimum(task: SaccadeTask, stick: optimal.SaccadeSet, out: Path, budget: int,
                 searches: int, reward: str | None = None, task_over=(),
                 nthread: int | None = None):
    """Per-saccade best settled saccade of ``searches`` CMA-ES searches, each cached in
    ``out``: (rewards, parameters, every search's rewards, every search's settled flags, the
    number of saccades no search settled, the number whose best was stopped by the budget
    still improving: None when a cache from before that was recorded is read)."""
    rewards, params, limited = [], [], []
    h = task.config.horizon_s
    tag = ("" if h == SaccadeConfig.horizon_s else f"_h{h:g}") + (f"_{reward}" if reward else "")
    tag += "".join("_" + "".join(c if c.isalnum() or c in ".-" else "-" for c in o)
                   for o in task_over)  # another plant or env: another optimum
    for i in range(searches):
        cache = out / f"optimum_{len(stick)}_{budget}_settled{tag}_search{i}.npz"
        if cache.is_file():
            with np.load(cache) as z:
                r, p = z["reward"], {key: z[key] for key in ("B", "D", "k")}
                lim = z["budget_limited"] if "budget_limited" in z else None
        else:
            r, p, lim = search(stick, budget, i, h, task.config, nthread)
            np.savez(cache, reward=r, budget_limited=lim, **p)
        rewards.append(r)
        params.append(p)
        limited.append(lim)
    ok = np.stack([task.command_settled(stick.u0_deg, p["B"], p["D"], p["k"])
                   for p in params])  # (searches, N)
    r_all = np.stack(rewards)
    none = ~ok.any(axis=0)  # no settled search: keep the best of all, and count it
    best = np.argmax(np.where(ok | none, r_all, -np.inf), axis=0)
    rows = np.arange(len(stick))
    p_opt = {key: np.stack([p[key] for p in params])[best, rows] for key in ("B", "D", "k")}
    n_limited = (None if any(x is None for x in limited)
                 else int(np.stack(limited)[best, rows].sum()))
    return r_all[best, rows], p_opt, rewards, ok, int(none.sum()), n_limited


def reached(row: dict, main_sequence: bool = True) -> bool:
    """Whether an evaluation row meets the targets (without C when not ``main_sequence``)."""
    lo, hi = TARGETS["c_deg"]
    return (row["gap"] <= TARGETS["gap"] and row["accuracy_deg"] <= TARGETS["accuracy_deg"]
            and (not main_sequence or lo <= row["c_deg"] <= hi))


def evaluation(agent, task: SaccadeTask, score_task: SaccadeTask, stick, r_opt, opt_params,
               final: bool) -> dict:
    """One evaluation row of ``agent`` (:func:`measure` and :func:`critic_check`; at the
    ``final`` one also the reward's sharpness about the policy and the optimum)."""
    m = measure(lambda o: agent.act(o, deterministic=True), task, stick, r_opt, score_task)
    # the optimum's saccades in this run's action map (B, D, k are physical)
    a_run = np.clip(task.params_to_action(opt_params["B"], opt_params["D"], opt_params["k"]),
                    -1.0, 1.0)
    m.update(critic_check(agent, task, stick, r_opt, a_run))
    if final:
        a_pol = agent.act(stick.observation(task), deterministic=True)
        for sig in SHARPNESS_SIGMAS:  # at the optimum's horizon
            m[f"sharp_pol_{sig}"] = pulse_noise_reward(score_task, stick, a_pol, sig)
            m[f"sharp_opt_{sig}"] = pulse_noise_reward(score_task, stick, a_run, sig)
    return m


def score_run(run_dir: Path, stick, r_opt, opt_params, horizon_s: float,
              reward: str | None, task_over=()) -> dict:
    """The final evaluation row of a finished run (``--score``): its checkpoint's policy on
    the yardstick, as :func:`run_one` measures its last evaluation. The run must have the
    optimum's task (reward weights, pulse, plant): a ValueError says which differs."""
    from agents.runs import load_run

    if not (Path(run_dir) / "train_summary.json").is_file():
        raise ValueError(f"{run_dir} has not finished training (no train_summary.json)")
    run = load_run(run_dir)
    want = base_config(reward, task_over)
    for field in ("weights", "pulse", "plant", "model_path", "energy_scale", "force_scale"):
        if getattr(run.env_config, field) != getattr(want, field):
            raise ValueError(f"{run_dir}: its {field} ({getattr(run.env_config, field)!r}) is "
                             f"not the yardstick's ({getattr(want, field)!r}); pass the run's "
                             f"--reward and plant=")
    task = SaccadeTask(run.env_config)
    score_task = SaccadeTask(replace(run.env_config, horizon_s=horizon_s))
    try:
        m = evaluation(run.agent, task, score_task, stick, r_opt, opt_params, final=True)
    finally:
        task.rollout.close()
        score_task.rollout.close()
    return {"preset": run_dir.name, "seed": int(run.cfg.seed), "episodes": run.episodes,
            "wall_s": float("nan"), "reward": float("nan"), "profile_s": float("nan"), **m}


def run_one(preset: str, seed: int, overrides: list[str], stick, r_opt, opt_params,
            label: str | None = None, horizon_s: float | None = None,
            runs_dir: Path | None = None) -> list[dict]:
    from hydra import compose, initialize_config_dir

    from agents.train import CONF_DIR, train

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"preset={preset}", f"seed={seed}",
                                           "eval.enabled=false", "record.enabled=false",
                                           "train.progress=false", *overrides])
    rows: list[dict] = []
    total = int(cfg.train.episodes)

    scoring: dict = {}  # the run's task at the optimum's horizon, made at the first evaluation

    def on_eval(agent, task, row):
        if "task" not in scoring:
            own = horizon_s not in (None, task.config.horizon_s)
            scoring.update(own=own, task=SaccadeTask(replace(task.config, horizon_s=horizon_s))
                           if own else task)
        m = evaluation(agent, task, scoring["task"], stick, r_opt, opt_params,
                       final=row["episodes"] >= total)
        rows.append({"preset": label or preset, "seed": seed, "episodes": row["episodes"],
                     "wall_s": row["wall_s"], "reward": row["reward"], **m})

    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) if runs_dir is None else runs_dir / f"{label or preset}_seed{seed}"
        train(cfg, run_dir, on_eval=on_eval)
        summary = json.loads((run_dir / "train_summary.json").read_text())
    if scoring.get("own"):  # the run's own task is train's to close
        scoring["task"].rollout.close()
    rows[-1]["profile_s"] = round(sum(summary["profile_s"].values()), 1)
    return rows


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [("gap", "reward gap to the optimum"), ("accuracy_deg", "accuracy error (deg)"),
            ("c_deg", "main sequence C (deg)"), ("settling_s", "95 % settling (s)")]
    fig, axes = plt.subplots(2, 4, figsize=(16, 7))
    presets = sorted({r["preset"] for r in rows})
    colours = dict(zip(presets, ("C0", "C3", "C2", "C1"), strict=False))
    for row_i, xkey in enumerate(("episodes", "wall_s")):
        for col, (key, label) in enumerate(keys):
            ax = axes[row_i, col]
            for (p, s) in sorted({(r["preset"], r["seed"]) for r in rows}):
                rr = [r for r in rows if r["preset"] == p and r["seed"] == s]
                ax.plot([r[xkey] for r in rr], [r[key] for r in rr], "o-", ms=2,
                        c=colours[p], alpha=0.8, label=f"{p} seed {s}" if col == 0 else None)
            if key == "gap":
                ax.axhline(TARGETS["gap"], ls="--", c="gray")
                ax.set_yscale("symlog", linthresh=0.2)
                ax.set_ylim(-0.02, None)
            elif key == "c_deg":
                ax.axhspan(*TARGETS["c_deg"], color="gray", alpha=0.2)
                ax.set_yscale("log")
            elif key == "accuracy_deg":
                ax.axhline(TARGETS["accuracy_deg"], ls="--", c="gray")
                ax.set_yscale("log")
            ax.set_xlabel("training episodes" if xkey == "episodes" else "wall-clock s")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_rows(path: Path, rows: list[dict]) -> None:
    """The rows as CSV, with the last row's columns (a missing value is written nan)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[-1]), restval="nan", extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def print_row(name: str, seed: int, last: dict) -> None:
    """The final evaluation of one run, as printed."""
    trained = np.isfinite(last["wall_s"])  # a run scored by --score has no training here
    print(f"{name} seed {seed}: {last['episodes']} episodes "
          + (f"{last['wall_s']:.0f} s (profile {last['profile_s']:.0f} s)  " if trained else "")
          + f"gap {last['gap']:.4f} (from primary "
          f"{last['gap_primary']:.4f}, eccentric {last['gap_eccentric']:.4f})  "
          + (f"reward {last['reward']:.4f}  " if trained else "")
          + f"accuracy {last['accuracy_deg']:.2f} deg  "
          f"C {last['c_deg']:.1f} deg  settling {last['settling_s']:.3f} s  critic "
          f"{last['q_pol']:.3f}/{last['true_pol']:.3f} at the policy, "
          f"{last['q_opt']:.3f}/{last['true_opt']:.3f} at the optimum, gradient "
          f"cosine {last['grad_cos']:.2f}", flush=True)
    print("  gap relative to the optimum's reward by amplitude: " + ", ".join(
        f"{k.removeprefix('relgap_').replace('_', '-')} deg {100 * v:.1f} %"
        for k, v in last.items() if k.startswith("relgap_") and np.isfinite(v)),
        flush=True)
    print("  reward under pulse noise (pre-tanh std: policy / optimum): " + ", ".join(
        f"{sig}: {last[f'sharp_pol_{sig}']:.4f} / {last[f'sharp_opt_{sig}']:.4f}"
        for sig in SHARPNESS_SIGMAS), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="default,paper")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--n-random", type=count(0), default=24)
    ap.add_argument("--budget", type=count(1), default=optimal.FULL_BUDGET,
                    help="CMA-ES evaluations per saccade")
    ap.add_argument("--searches", type=count(1), default=3,
                    help="CMA-ES searches per saccade; the optimum is the best of them")
    ap.add_argument("--horizon", type=positive, default=2.0 * SaccadeConfig.horizon_s,
                    help="horizon (s) at which the optimum is searched and the gap scored "
                         "(default twice training's, as make optimal: no optimum whose eye is "
                         "still moving; 0.8 for training's own)")
    ap.add_argument("--reward", default=None,
                    help="reward preset (conf/reward/NAME.yaml) of the optimum and of every "
                         "training run (default: the paper's weights)")
    ap.add_argument("--keep", action="store_true",
                    help="keep the rows of an existing learning.csv and skip their runs")
    ap.add_argument("--label", default=None,
                    help="name of this variant in the rows and output files (with overrides)")
    ap.add_argument("--out", type=Path, default=OUT, help="output folder")
    ap.add_argument("--nthread", type=count(1), default=None,
                    help="rollout threads of the optimum's searches (default one per core)")
    ap.add_argument("--score", default=None,
                    help="comma-separated finished run directories: score each one's "
                         "checkpoint on the yardstick instead of training (--presets and "
                         "--seeds unused; pass the runs' --reward and plant=)")
    ap.add_argument("--runs-dir", type=Path, default=None,
                    help="keep each training run here (<preset>_seed<seed>/; default: none kept)")
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides for every run")
    args = ap.parse_args()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    stem = f"learning_{args.label}" if args.label else "learning"
    csv_path, png_path = out / f"{stem}.csv", out / f"{stem}.png"
    score_dirs = [Path(d) for d in args.score.split(",")] if args.score else []
    for d in score_dirs:  # before the searches, which take an hour
        if not d.is_dir():
            ap.error(f"--score: {d} is not a directory")
    task_over = task_overrides(args.overrides)
    task = SaccadeTask(replace(base_config(args.reward, task_over), horizon_s=args.horizon))
    stick = yardstick(task, args.n_random)
    t0 = time.perf_counter()
    r_opt, opt_params, r_each, ok, n_unsettled, n_limited = best_optimum(
        task, stick, out, args.budget, args.searches, args.reward, task_over, args.nthread)
    if args.reward:
        args.overrides = [f"reward={args.reward}", *args.overrides]
    each = ", ".join(f"{r.mean():.4f} ({int(k.sum())} settled)"
                     for r, k in zip(r_each, ok, strict=True))
    print(f"optimum of {len(stick)} yardstick saccades: mean reward {r_opt.mean():.4f}, the "
          f"best settled saccade of {args.searches} searches (each alone: {each}"
          f"; {n_unsettled} saccades with no settled search keep their best; "
          f"{'?' if n_limited is None else n_limited} whose best was stopped by the budget "
          f"still improving: raise --budget if many) ({time.perf_counter() - t0:.0f} s)")
    if score_dirs:
        rows = []
        for run_dir in score_dirs:
            rows.append(score_run(run_dir, stick, r_opt, opt_params, args.horizon, args.reward,
                                  task_over))
            print_row(rows[-1]["preset"], rows[-1]["seed"], rows[-1])
        scored = out / f"{stem}_scored.csv"
        write_rows(scored, rows)
        gaps = [r["gap"] for r in rows]
        print(f"mean gap {np.mean(gaps):.4f} +- {np.std(gaps):.4f} over {len(rows)} runs; "
              f"wrote {scored}")
        return
    rows = []
    if args.keep and csv_path.is_file():
        with open(csv_path) as fh:
            rows = [{k: (v if k == "preset" else float(v)) for k, v in r.items()}
                    for r in csv.DictReader(fh)]
        for r in rows:
            r["seed"] = int(r["seed"])
    done = {(r["preset"], r["seed"]) for r in rows}
    names = {p: (f"{p}+{args.label}" if args.label else p) for p in args.presets.split(",")}
    for preset, name in names.items():
        for seed in (int(s) for s in args.seeds.split(",")):
            if (name, seed) in done:
                continue
            rows += run_one(preset, seed, args.overrides, stick, r_opt, opt_params,
                            name if args.label else None, args.horizon, args.runs_dir)
            print_row(name, seed, rows[-1])
            write_rows(csv_path, rows)
            plot(rows, png_path)
    for main_sequence in (True, False):
        what = "targets" if main_sequence else "gap+accuracy"
        print(f"\n{'preset':8s} {'final gap':>16s} {'episodes to ' + what:>26s} "
              f"{'seconds':>10s} {'x fewer than 300k':>18s}")
        for preset in names.values():
            seeds = sorted({r["seed"] for r in rows if r["preset"] == preset})
            need_ep, need_s, gaps = [], [], []
            for s in seeds:
                rr = [r for r in rows if r["preset"] == preset and r["seed"] == s]
                gaps.append(rr[-1]["gap"])
                hit = next((r for r in rr if reached(r, main_sequence)), None)
                need_ep.append(hit["episodes"] if hit else np.nan)
                need_s.append(hit["wall_s"] if hit else np.nan)
            ep = np.nanmax(need_ep) if np.all(np.isfinite(need_ep)) else np.nan
            sec = np.nanmax(need_s) if np.all(np.isfinite(need_s)) else np.nan
            ratio = numfmt.spec(PAPER_EPISODES / ep, ".1f")
            print(f"{preset:8s} {np.mean(gaps):8.4f} +- {np.std(gaps):.4f} "
                  f"{numfmt.spec(ep, '.0f'):>26} {numfmt.spec(sec, '.0f'):>10} {ratio:>18s}")
    print(f"(episodes/seconds: the slowest seed's first evaluation meeting every target, then "
          f"the gap and accuracy targets alone; ratio = {PAPER_EPISODES:,} / that)\n"
          f"wrote {csv_path}, {png_path}")


if __name__ == "__main__":
    main()
