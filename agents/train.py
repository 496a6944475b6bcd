"""Train the twin-Q SAC on the saccade task: ``python -m agents.train`` (Hydra app).

Loop: collect ``train.batch_envs`` chained saccades in one batched rollout (vector env) ->
store (state, action, critic target) -> ``updates_per_saccade`` gradient updates per saccade
-> every ``eval_every`` saccades: a quick deterministic evaluation on a fixed chained test set
(a row of ``metrics.csv``), Fig. 7 snapshots, and an atomic ``checkpoint.pt``. At the end the
full evaluation of ``eyesim.evaluate`` writes table1.json, the figures and report.md.

Critic target: by default ``-log(cost + eps)`` with ``cost = -R`` of eq. 7 (``train.
reward_transform=log``): costs span four decades (0.03 for a good saccade, 100 for a miss), and
regressing the log spreads the critic's resolution over all of them (the reference code also
stored a log of the reward). ``reward_transform=none`` regresses eq. 7 itself. Observations are
already scaled to about [-1, 1] by the environment (eq. 1, ``SaccadeConfig.obs_scale_*``).

Resume: ``python -m agents.train resume=true hydra.run.dir=<run_dir>`` continues from the last
checkpoint (episode count, replay buffer, agent, optimisers, env chains and RNGs).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from dataclasses import fields
from pathlib import Path

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from agents.sac import SAC, NonFiniteLossError, ReplayBuffer, SACConfig
from eyesim import testsets
from eyesim.env import ACT_DIM, OBS_DIM, SaccadeConfig, SaccadeVectorEnv
from eyesim.reward import RewardWeights

TRAIN_KEYS = {
    "episodes", "batch_envs", "updates_per_saccade", "random_episodes", "learning_starts",
    "buffer_size", "reward_transform", "reward_eps", "eval_every", "eval_chains",
    "eval_saccades", "snapshot_fractions", "torch_threads", "progress", "lr_final_fraction",
}
METRIC_FIELDS = [
    "episodes", "updates", "wall_s", "reward", "cost_accuracy", "cost_energy", "cost_duration",
    "cost_force", "cost_overshoot", "accuracy_error_deg", "overshoot_pct", "settling_time_s",
    "train_reward", "alpha", "critic_loss", "actor_loss",
]


CONF_DIR = Path(__file__).resolve().parent.parent / "conf"


def load_run_config(stored: dict) -> DictConfig:
    """A run's stored config merged over today's defaults (keys added since keep defaults)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    stored = {k: v for k, v in stored.items() if k != "hydra"}
    if GlobalHydra.instance().is_initialized():
        base = compose("config")
    else:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            base = compose("config")
    OmegaConf.set_struct(base, False)
    return OmegaConf.merge(base, OmegaConf.create(stored))


class ConfigError(ValueError):
    """A bad configuration value, found before training starts."""


# ------------------------------------------------------------------------- configuration
def _plain(node) -> dict:
    return OmegaConf.to_container(node, resolve=True) if node is not None else {}


def _check_keys(section: str, given: dict, known) -> None:
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ConfigError(f"unknown {section} key(s) {unknown}; known: {sorted(known)}")


def build_configs(cfg: DictConfig) -> tuple[SaccadeConfig, SACConfig, dict]:
    """Validate every section; raise ConfigError naming the bad key or value."""
    weights = _plain(cfg.get("reward"))
    _check_keys("reward", weights, {f.name for f in fields(RewardWeights)})
    try:
        w = RewardWeights(**weights)
        env_cfg = SaccadeConfig.from_dict({**_plain(cfg.get("env")), "weights": w})
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc)) from exc
    agent = _plain(cfg.get("agent"))
    _check_keys("agent", agent, {f.name for f in fields(SACConfig)})
    try:
        sac_cfg = SACConfig(**{**agent, "seed": int(cfg.seed)})
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    train = _plain(cfg.get("train"))
    _check_keys("train", train, TRAIN_KEYS)
    for key in ("episodes", "batch_envs", "buffer_size", "eval_every", "eval_chains",
                "eval_saccades"):
        if int(train[key]) < 1:
            raise ConfigError(f"train.{key} must be >= 1, got {train[key]}")
    if not 0.0 < float(train["lr_final_fraction"]) <= 1.0:
        raise ConfigError(f"train.lr_final_fraction must be in (0, 1], got "
                          f"{train['lr_final_fraction']}")
    for key in ("updates_per_saccade", "random_episodes", "learning_starts", "reward_eps"):
        if not math.isfinite(float(train[key])) or float(train[key]) < 0:
            raise ConfigError(f"train.{key} must be finite and >= 0, got {train[key]}")
    if train["reward_transform"] not in ("log", "none"):
        raise ConfigError(f"train.reward_transform must be 'log' or 'none', got "
                          f"{train['reward_transform']!r}")
    if train["reward_transform"] == "log" and float(train["reward_eps"]) <= 0:
        raise ConfigError("train.reward_eps must be > 0 with reward_transform=log")
    return env_cfg, sac_cfg, train


def critic_target(reward: np.ndarray, train: dict) -> np.ndarray:
    """What the critics regress: -log(cost + eps) (default) or the reward of eq. 7."""
    if train["reward_transform"] == "log":
        return -np.log(np.maximum(-reward, 0.0) + float(train["reward_eps"]))
    return reward


# ---------------------------------------------------------------------------- checkpoints
def save_atomic(obj, path: Path) -> None:
    """torch.save to a temporary file in the same directory, then rename (atomic on POSIX)."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _chain_state(env: SaccadeVectorEnv) -> dict:
    b = env.batch
    return {"quat": b.quat.copy(), "omega": b.omega.copy(), "u_deg": b.u_deg.copy(),
            "goal_deg": b.goal_deg.copy(), "rngs": [r.bit_generator.state for r in b.rngs]}


def _load_chain_state(env: SaccadeVectorEnv, st: dict) -> None:
    b = env.batch
    b.quat, b.omega, b.u_deg, b.goal_deg = (np.array(st[k]) for k in
                                            ("quat", "omega", "u_deg", "goal_deg"))
    for rng, s in zip(b.rngs, st["rngs"], strict=True):
        rng.bit_generator.state = s


# ------------------------------------------------------------------------------ evaluation
def quick_eval(agent: SAC, env: SaccadeVectorEnv, train: dict, seed: int) -> dict:
    """Deterministic policy on a fixed chained test set; means of reward, costs and metrics."""
    res, _ = testsets.chained(
        lambda o: agent.act(o, deterministic=True), env.task,
        n_saccades=int(train["eval_chains"]) * int(train["eval_saccades"]), seed=seed,
        n_chains=int(train["eval_chains"]), keep_trajectories=False,
    )
    out = {"reward": float(np.mean(res.reward))}
    out.update({f"cost_{k}": float(np.mean(v)) for k, v in res.costs.items()})
    for k in ("accuracy_error_deg", "overshoot_pct"):
        out[k] = float(np.mean(res.metrics[k]))
    return out


def _settling_eval(agent: SAC, env: SaccadeVectorEnv) -> float:
    res, _ = testsets.from_primary(lambda o: agent.act(o, deterministic=True), env.task,
                                   testsets.FIG7_GOALS)
    return float(np.mean(res.metrics["settling_time_s"]))


# -------------------------------------------------------------------------------- training
def train(cfg: DictConfig, run_dir: str | Path, final=None) -> dict:
    """Train in ``run_dir``; return the last metrics row. Everything is validated first.

    ``final(recorder)`` (``recorder`` may be ``None``) runs at the end, before the recording
    is closed: :func:`run` puts the final evaluation there, so its chain is recorded too.
    """
    run_dir = Path(run_dir)
    env_cfg, sac_cfg, tr = build_configs(cfg)
    ckpt_path = run_dir / "checkpoint.pt"
    if cfg.resume and not ckpt_path.is_file():
        raise ConfigError(f"resume=true but no checkpoint at {ckpt_path}")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the run directory {run_dir}: {exc}") from exc
    if not os.access(run_dir, os.W_OK):
        raise ConfigError(f"run directory {run_dir} is not writable")
    recorder = _open_recorder(cfg, run_dir)  # fails here, before training, if it cannot write
    torch.set_num_threads(int(tr["torch_threads"]))
    seed = int(cfg.seed)

    env = SaccadeVectorEnv(num_envs=int(tr["batch_envs"]), config=env_cfg)
    agent = SAC(OBS_DIM, ACT_DIM, sac_cfg)
    buffer = ReplayBuffer(int(tr["buffer_size"]), OBS_DIM, ACT_DIM)
    explore = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    obs, _ = env.reset(seed=seed)
    state = {"episodes": 0, "updates": 0, "wall_s": 0.0, "rows": [], "snapshots": [],
             "next_eval": int(tr["eval_every"])}
    if cfg.resume:
        ck = torch.load(ckpt_path, weights_only=False)
        agent.load_state_dict(ck["agent"])
        buffer.load_state_dict(ck["buffer"])
        _load_chain_state(env, ck["chains"])
        explore.bit_generator.state = ck["explore"]
        obs = ck["obs"]
        state = ck["state"]
    total = -(-int(tr["episodes"]) // env.num_envs) * env.num_envs  # whole batches, rounded up
    fractions = sorted(float(f) for f in tr["snapshot_fractions"])
    snap_dir = run_dir / "snapshots"
    snap_dir.mkdir(exist_ok=True)
    _write_metrics(run_dir, state["rows"])  # on resume, drops rows after the checkpoint

    def snapshot_due() -> None:
        for f in fractions:
            if f not in state["snapshots"] and state["episodes"] >= f * total:
                path = snap_dir / f"actor_{state['episodes']:08d}.pt"
                save_atomic({"actor": agent.actor.state_dict(), "episodes": state["episodes"],
                             "fraction": f}, path)
                state["snapshots"].append(f)

    def checkpoint() -> None:
        save_atomic({"agent": agent.state_dict(), "buffer": buffer.state_dict(),
                     "chains": _chain_state(env), "explore": explore.bit_generator.state,
                     "obs": obs, "state": state, "config": OmegaConf.to_container(cfg)},
                    ckpt_path)

    def evaluation(train_reward: float) -> dict:
        """A metrics.csv row from the quick test set; Fig. 7 snapshot and recording."""
        row = {"episodes": state["episodes"], "updates": state["updates"],
               "wall_s": round(time.perf_counter() - t_start, 3),
               "train_reward": train_reward, "alpha": agent.alpha,
               "critic_loss": last_info.get("critic_loss", float("nan")),
               "actor_loss": last_info.get("actor_loss", float("nan"))}
        row.update(quick_eval(agent, env, tr, int(cfg.eval.seed)))
        row["settling_time_s"] = _settling_eval(agent, env)
        state["rows"].append(row)
        state["wall_s"] = row["wall_s"]
        _write_metrics(run_dir, state["rows"])
        snapshot_due()
        if recorder is not None:
            recorder.log_curve(state["rows"])  # after a resume, the rows before it too
            _record_fig7(recorder, agent, env, state["episodes"], cfg)
        return row

    snapshot_due()
    bar = tqdm(total=total, initial=state["episodes"], unit="sacc", dynamic_ncols=True,
               disable=not tr["progress"], desc="train", file=sys.stdout)
    t_start = time.perf_counter() - state["wall_s"]
    last_info: dict = {}
    debt = 0.0
    if not state["rows"]:  # the untrained policy: the learning curve's first point
        evaluation(float("nan"))
    while state["episodes"] < total:
        t0 = time.perf_counter()
        if state["episodes"] < int(tr["random_episodes"]):
            action = explore.uniform(-1.0, 1.0, size=(env.num_envs, ACT_DIM))
        else:
            action = agent.act(obs)
        next_obs, rew, _, _, info = env.step(action)
        buffer.add_batch(obs, action, critic_target(rew, tr), info["final_obs"],
                         np.ones(env.num_envs))
        obs = next_obs
        state["episodes"] += env.num_envs
        if len(buffer) >= int(tr["learning_starts"]):
            debt += env.num_envs * float(tr["updates_per_saccade"])
            n_up = int(debt)
            debt -= n_up
            progress = min(state["episodes"] / total, 1.0)
            agent.scale_learning_rates(1.0 - (1.0 - float(tr["lr_final_fraction"])) * progress)
            for j in range(n_up):
                batch = buffer.sample(sac_cfg.batch_size, agent.generator)
                try:
                    out = agent.update(batch, return_info=(j == n_up - 1))
                except NonFiniteLossError as exc:
                    bar.close()
                    raise NonFiniteLossError(exc.loss, state["updates"]) from exc
                state["updates"] += 1
                if out is not None:
                    last_info = out
        bar.update(env.num_envs)
        rate = env.num_envs / max(time.perf_counter() - t0, 1e-9)
        if state["episodes"] >= state["next_eval"] or state["episodes"] >= total:
            row = evaluation(float(np.mean(rew)))
            state["next_eval"] += int(tr["eval_every"])
            checkpoint()
            bar.set_postfix(sacc_s=f"{rate:.0f}", R=f"{row['reward']:.3f}",
                            acc=f"{row['accuracy_error_deg']:.2f}deg")
        else:
            bar.set_postfix(sacc_s=f"{rate:.0f}", R=f"{np.mean(rew):.3f}")
    bar.close()
    summary = state["rows"][-1] if state["rows"] else {}
    (run_dir / "train_summary.json").write_text(json.dumps(summary, indent=2))
    plot_learning_curve(run_dir)
    env.close()
    try:
        if final is not None:
            final(recorder)
    finally:
        if recorder is not None:
            recorder.close()
    return summary


def run(cfg: DictConfig, run_dir: str | Path) -> dict:
    """Train, then (``eval.enabled``) the final evaluation; return the last metrics row.

    The evaluation's chain also goes into the training recording (and a live viewer).
    """
    run_dir = Path(run_dir)

    def final(recorder) -> None:
        if cfg.eval.enabled:
            from eyesim import evaluate

            evaluate.evaluate_run(run_dir, cfg, recorder=recorder)

    return train(cfg, run_dir, final=final)


def _write_metrics(run_dir: Path, rows: list[dict]) -> None:
    tmp = run_dir / "metrics.csv.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=METRIC_FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, run_dir / "metrics.csv")


def plot_learning_curve(run_dir: Path) -> Path | None:
    """learning_curve.png: accuracy error and reward against episodes and wall-clock seconds."""
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = np.array([float(r["episodes"]) for r in rows])
    wall = np.array([float(r["wall_s"]) for r in rows])
    acc = np.array([float(r["accuracy_error_deg"]) for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, x, label in ((axes[0], ep, "training episodes (saccades)"),
                         (axes[1], wall, "wall-clock time (s)")):
        ax.plot(x, acc, "o-", ms=3)
        ax.axhline(0.64, ls="--", c="gray", label="paper, 300,000 episodes (0.64 deg)")
        ax.set_xlabel(label)
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean accuracy error (deg)")
    axes[0].legend()
    fig.suptitle("learning curve: quick chained evaluation (deterministic policy)")
    fig.tight_layout()
    out = run_dir / "learning_curve.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _open_recorder(cfg: DictConfig, run_dir: Path):
    """training.rrd and the live target (``record.live``), checked; ``None`` if neither."""
    live = cfg.record.get("live", False)
    if not cfg.record.enabled and not live:
        return None
    from eyesim import live as live_mod
    from eyesim import recording

    path = run_dir / "training.rrd" if cfg.record.enabled else None
    try:
        if path is not None:
            recording.check_writable(path)
            recording.check_writable(run_dir / "saccades.rrd")  # written by the final evaluation
        target = live_mod.open_sinks(
            live, port=int(cfg.record.get("live_port", live_mod.DEFAULT_PORT)),
            web_port=int(cfg.record.get("live_web_port", live_mod.DEFAULT_WEB_PORT)))
    except (recording.RecordingPathError, live_mod.LiveTargetError) as exc:
        raise ConfigError(str(exc)) from exc
    if target is not None:
        print(target.message, file=sys.stderr)
    return recording.Recorder(path, app_id="eyesim-training", blueprint="training",
                              sinks=target.sinks if target is not None else ())


def _record_fig7(recorder, agent: SAC, env: SaccadeVectorEnv, episodes: int, cfg) -> None:
    res, _ = testsets.from_primary(lambda o: agent.act(o, deterministic=True), env.task,
                                   testsets.FIG7_GOALS)
    recorder.log(res.trajectory, goals_deg=res.goal_deg, episode=episodes,
                 every=int(cfg.record.every))


# ------------------------------------------------------------------------------------ main
@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> float:
    run_dir = Path(hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
    try:
        summary = run(cfg, run_dir)
    except ConfigError as exc:
        from hydra.types import RunMode

        if hydra.core.hydra_config.HydraConfig.get().mode == RunMode.MULTIRUN:
            raise  # a failed job, recorded by the launcher; the sweep's other jobs go on
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"results in {run_dir}")
    return float(summary.get("reward", float("nan")))


if __name__ == "__main__":
    main()
