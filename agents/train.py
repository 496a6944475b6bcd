"""Train the twin-Q SAC on the saccade task: ``python -m agents.train`` (Hydra app).

Loop: collect ``train.batch_envs`` chained saccades in one batched rollout (vector env) ->
store (state, action, critic target) -> ``updates_per_saccade`` gradient updates per saccade
-> every ``eval_every`` saccades: a quick deterministic evaluation on a fixed chained test set
(a row of ``metrics.csv``), Fig. 7 snapshots, and an atomic ``checkpoint.pt``. At the end the
full evaluation of ``agents.evaluate`` writes table1.json, the figures and report.md.

Critic target: by default ``-log(cost + eps)`` with ``cost = -R`` of eq. 7 (``train.
reward_transform=log``): costs span four decades (0.03 for a good saccade, 100 for a miss), and
regressing the log spreads the critic's resolution over all of them (the reference code also
stored a log of the reward). ``reward_transform=none`` regresses eq. 7 itself. Observations are
already scaled to about [-1, 1] by the environment (eq. 1, ``SaccadeConfig.obs_scale_*``).

Resume: ``python -m agents.train resume=true hydra.run.dir=<run_dir>`` continues from the last
checkpoint (episode count, replay buffer, agent, optimisers, env chains, RNGs and the
fractional update debt). The run's config must be given again: only the keys of
:data:`agents.checkpoint.ALLOWED_ON_RESUME` (the budget ``train.episodes``, ``eval.*``,
``record.*``, ``train.progress``, ``train.torch_threads``, ``env.nthread``) may differ. The
config's schema and checks are :mod:`agents.config`; every check of its :func:`preflight` also
runs from the Hydra callback ``on_run_start``, before Hydra writes ``.hydra/`` into the run
directory, so a refused resume leaves the directory as it was.
"""

from __future__ import annotations

import csv
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from agents.checkpoint import CheckpointError, save_atomic
from agents.config import (  # noqa: F401 (the config's names, as before the split)
    CONF_DIR,
    EVAL_KEYS,
    RECORD_KEYS,
    TOP_KEYS,
    TRAIN_KEYS,
    ConfigError,
    _env_message,
    build_configs,
    check_resume,
    exit_on_bad_choice,
    load_run_config,
    preflight,
)
from agents.rundir import RunLock, clear_results
from agents.sac import SAC, NonFiniteLossError, ReplayBuffer
from eyesim import testsets
from eyesim.atomic import write_atomic
from eyesim.env import Restarts, SaccadeVectorEnv
from eyesim.goals import training_goals
from eyesim.jsonio import write_json
from eyesim.plant import ModelLoadError
from eyesim.reward import Reward

METRIC_FIELDS = [
    "episodes", "updates", "wall_s", "reward", "cost_accuracy", "cost_energy", "cost_duration",
    "cost_force", "cost_overshoot", "accuracy_error_deg", "overshoot_pct", "settling_time_s",
    "train_reward", "alpha", "critic_loss", "actor_loss",
]


def critic_target(reward: np.ndarray, train: dict) -> np.ndarray:
    """What the critics regress: -log(cost + eps) (default) or the reward of eq. 7."""
    if train["reward_transform"] == "log":
        return -np.log(np.maximum(-reward, 0.0) + float(train["reward_eps"]))
    return reward


def updates_per_saccade(train: dict, progress: float) -> float:
    """Gradient updates owed per collected saccade at ``progress`` in [0, 1] of training:
    ``train.updates_per_saccade`` moving linearly to ``train.updates_per_saccade_final``
    (constant when that is None). Fewer updates late, when the learning rates have decayed,
    is the cheap end of the schedule (docs/speed.md)."""
    start, final = float(train["updates_per_saccade"]), train.get("updates_per_saccade_final")
    if final is None:
        return start
    return start + (float(final) - start) * min(max(float(progress), 0.0), 1.0)


def weighted_costs(info: dict, reward: np.ndarray, reward_fn: Reward) -> np.ndarray:
    """(n, K) w_i C_i of eq. 7 per saccade, one column per reward term (the paper's five, then
    ``reward.extra``'s; ``agent.critic_heads=costs``), summing to -R.

    A diverged saccade (reward = -divergence_penalty, its costs undefined) puts the whole
    penalty on the accuracy cost, so the sum is still the penalty the critic target sees.
    """
    terms = reward_fn.weights  # the env task's reward: its terms and weights
    w = np.array(list(terms.values()))
    c = np.stack([np.asarray(info[f"cost_{k}"], float) for k in terms], axis=1) * w
    bad = np.asarray(info["diverged"], bool) | ~np.all(np.isfinite(c), axis=1)
    c[bad] = 0.0
    c[bad, 0] = -np.asarray(reward, float)[bad]
    return c


# ---------------------------------------------------------------------------- checkpoints
def _chain_state(env: SaccadeVectorEnv) -> dict:
    return env.state_dict()


def _load_chain_state(env: SaccadeVectorEnv, st: dict) -> None:
    env.load_state_dict(st)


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


def wide_actions(agent, obs: np.ndarray, std: float, rng: np.random.Generator,
                 pulse_only: bool = False) -> np.ndarray:
    """Wide exploration (``train.explore_fraction``): tanh(mean + std * N(0, I)) about the
    policy's pre-tanh mean. ``pulse_only``: the noise leaves each motor's step D (the middle
    of its (B, D, k), eq. 6) as the policy sets it and moves only the pulse's shape (B, k),
    the directions along which the reward is nearly flat. The same draws either way."""
    mean = np.arctanh(np.clip(agent.act(obs, deterministic=True), -0.999999, 0.999999))
    noise = std * rng.standard_normal(mean.shape)
    if pulse_only:
        noise[:, 1::3] = 0.0
    return np.tanh(mean + noise)


def train(cfg: DictConfig, run_dir: str | Path, final=None, on_eval=None) -> dict:
    """Train in ``run_dir``; return the last metrics row. Everything is validated first.

    ``final(recorder)`` (``recorder`` may be ``None``) runs at the end, before the recording
    is closed: :func:`run` puts the final evaluation there, so its chain is recorded too.
    ``on_eval(agent, task, row)``, if given, is called at every evaluation (after the row is
    made, before it is written) and may add columns to the row (e.g. a benchmark's own).
    The run holds ``run_dir/run.lock`` throughout (:class:`agents.rundir.RunLock`).
    """
    run_dir = Path(run_dir)
    checked = preflight(cfg, run_dir)  # nothing is written before this passes
    with RunLock(run_dir, "training"):
        if not cfg.resume and cfg.get("overwrite", False):
            clear_results(run_dir)  # the run before: nothing of it mixes with this one
        return _train(cfg, run_dir, *checked, final=final, on_eval=on_eval)


def _train(cfg: DictConfig, run_dir: Path, env_cfg, sac_cfg, tr: dict, ck, final=None,
           on_eval=None) -> dict:
    ckpt_path = run_dir / "checkpoint.pt"
    torch.set_num_threads(int(tr["torch_threads"]))
    seed = int(cfg.seed)

    try:
        env = SaccadeVectorEnv(num_envs=int(tr["batch_envs"]), config=env_cfg,
                               goal_sampler=training_goals(env_cfg, tr["small_goal_fraction"],
                                                           tr["small_goal_min_deg"]),
                               restarts=Restarts(tr["restart_fraction"], tr["restart_range_deg"],
                                                 settle=tr["restart_settle"]))
    except ModelLoadError as exc:
        raise ConfigError(f"env.model_path: {exc}") from exc
    except ValueError as exc:  # what only the model knows (its time step)
        raise ConfigError(_env_message(exc)) from exc
    obs_dim = env.single_observation_space.shape[0]
    act_dim = env.single_action_space.shape[0]
    agent = SAC(obs_dim, act_dim, sac_cfg)
    n_costs = sac_cfg.n_costs if sac_cfg.critic_heads == "costs" else 0
    buffer = ReplayBuffer(int(tr["buffer_size"]), obs_dim, act_dim, n_costs=n_costs,
                          device=sac_cfg.device)  # beside the networks (agent.device)
    explore = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    obs, _ = env.reset(seed=seed)
    state = {"episodes": 0, "updates": 0, "wall_s": 0.0, "rows": [], "snapshots": [],
             "next_eval": int(tr["eval_every"]), "debt": 0.0}
    if ck is not None:
        try:
            agent.load_state_dict(ck["agent"])
            buffer.load_state_dict(ck["buffer"])
            _load_chain_state(env, ck["chains"])
            explore.bit_generator.state = ck["explore"]
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(f"{ckpt_path} does not fit this run "
                                  f"({type(exc).__name__}: {exc})") from None
        obs = ck["obs"]
        state = ck["state"]
    total = -(-int(tr["episodes"]) // env.num_envs) * env.num_envs  # whole batches, rounded up
    recorder = _open_recorder(cfg, run_dir, env.task.rollout.model, episodes=total,
                              keep_before=state["episodes"] if ck is not None else None)
    if recorder is not None and ck is not None:  # the rest of training.rrd, from the checkpoint
        recorder.log_curve(state["rows"])
        _record_fig7(recorder, agent, env, state["episodes"], cfg)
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
        state["debt"] = debt  # the fractional update not yet made, so a resume is exact
        save_atomic({"agent": agent.state_dict(), "buffer": buffer.state_dict(),
                     "chains": _chain_state(env), "explore": explore.bit_generator.state,
                     "obs": obs, "state": state, "config": OmegaConf.to_container(cfg)},
                    ckpt_path, keep_previous=True)

    def evaluation(train_reward: float) -> dict:
        """A metrics.csv row from the quick test set; Fig. 7 snapshot and recording."""
        row = {"episodes": state["episodes"], "updates": state["updates"],
               "wall_s": round(time.perf_counter() - t_start, 3),
               "train_reward": train_reward, "alpha": agent.alpha,
               "critic_loss": last_info.get("critic_loss", float("nan")),
               "actor_loss": last_info.get("actor_loss", float("nan"))}
        row.update(quick_eval(agent, env, tr, int(cfg.eval.seed)))
        row["settling_time_s"] = _settling_eval(agent, env)
        if on_eval is not None:
            on_eval(agent, env.task, row)
        state["rows"].append(row)
        state["wall_s"] = row["wall_s"]
        _write_metrics(run_dir, state["rows"])
        snapshot_due()
        if recorder is not None:
            recorder.log_curve(state["rows"])
            _record_fig7(recorder, agent, env, state["episodes"], cfg)
        return row

    snapshot_due()
    bar = tqdm(total=total, initial=state["episodes"], unit="sacc", dynamic_ncols=True,
               disable=not tr["progress"], desc="train", file=sys.stdout)
    t_start = time.perf_counter() - state["wall_s"]
    last_info: dict = {}
    debt = float(state.get("debt", 0.0))
    if not state["rows"]:  # the untrained policy: the learning curve's first point
        evaluation(float("nan"))

    def run_updates(n_up: int) -> None:
        nonlocal last_info
        for j in range(n_up):
            batch = buffer.sample(sac_cfg.batch_size, agent.generator)
            try:
                out = agent.update(batch, return_info=(j == n_up - 1))
            except NonFiniteLossError as exc:
                bar.close()
                raise NonFiniteLossError(exc.loss, state["updates"], exc.stepped) from exc
            state["updates"] += 1
            if out is not None:
                last_info = out

    # train.overlap: the updates owed for batch t run while batch t+1 is simulated (MuJoCo
    # and torch release the GIL), so batch t+1's actions come from the policy before them:
    # a one-batch lag, deterministic. They are always flushed before an evaluation.
    pool = ThreadPoolExecutor(max_workers=1) if tr["overlap"] else None
    pending = 0
    # where this session's wall time goes (s): acting, simulating (with overlap: waiting for
    # the simulation once the updates are done), updating, evaluating, checkpointing
    prof = dict.fromkeys(("act", "simulate", "update", "buffer", "evaluate", "checkpoint"), 0.0)

    def timed(key: str, t_prev: float) -> float:
        now = time.perf_counter()
        prof[key] += now - t_prev
        return now

    while state["episodes"] < total:
        t0 = t = time.perf_counter()
        if state["episodes"] < int(tr["random_episodes"]):
            action = explore.uniform(-1.0, 1.0, size=(env.num_envs, act_dim))
        else:
            action = agent.act(obs)
            n_wide = int(round(float(tr["explore_fraction"]) * env.num_envs))
            if n_wide > 0:  # wide Gaussian exploration about the policy's mean (pre-tanh)
                p = min(state["episodes"] / total, 1.0)
                std = tr["explore_std"] + (tr["explore_std_final"] - tr["explore_std"]) * p
                action[:n_wide] = wide_actions(agent, obs[:n_wide], std, explore,
                                               tr["explore_pulse_only"])
        t = timed("act", t)
        if pool is not None:
            future = pool.submit(env.step, action)
            run_updates(pending)
            pending = 0
            t = timed("update", t)
            next_obs, rew, _, _, info = future.result()
        else:
            next_obs, rew, _, _, info = env.step(action)
        t = timed("simulate", t)
        buffer.add_batch(obs, action, critic_target(rew, tr), info["final_obs"],
                         np.ones(env.num_envs),
                         weighted_costs(info, rew, env.task.reward) if n_costs else None)
        obs = next_obs
        state["episodes"] += env.num_envs
        t = timed("buffer", t)
        if len(buffer) >= int(tr["learning_starts"]):
            progress = min(state["episodes"] / total, 1.0)
            debt += env.num_envs * updates_per_saccade(tr, progress)
            n_up = int(debt)
            debt -= n_up
            agent.set_progress(progress, float(tr["lr_final_fraction"]))
            if pool is not None:
                pending = n_up
            else:
                run_updates(n_up)
        t = timed("update", t)
        bar.update(env.num_envs)
        rate = env.num_envs / max(time.perf_counter() - t0, 1e-9)
        if state["episodes"] >= state["next_eval"] or state["episodes"] >= total:
            run_updates(pending)
            pending = 0
            t = timed("update", t)
            row = evaluation(float(np.mean(rew)))
            state["next_eval"] += int(tr["eval_every"])
            t = timed("evaluate", t)
            checkpoint()
            timed("checkpoint", t)
            bar.set_postfix(sacc_s=f"{rate:.0f}", R=f"{row['reward']:.3f}",
                            acc=f"{row['accuracy_error_deg']:.2f}deg")
        else:
            bar.set_postfix(sacc_s=f"{rate:.0f}", R=f"{np.mean(rew):.3f}")
    if pool is not None:
        pool.shutdown()
    bar.close()
    summary = state["rows"][-1] if state["rows"] else {}
    profile = {k: round(v, 3) for k, v in prof.items()}  # this session's seconds only
    write_json(run_dir / "train_summary.json", {**summary, "profile_s": profile})
    plot_learning_curve(run_dir)
    env.close()
    try:
        if final is not None:
            final(recorder)
    finally:
        if recorder is not None:
            _close_recorder(recorder)
    return summary


def run(cfg: DictConfig, run_dir: str | Path) -> dict:
    """Train, then (``eval.enabled``) the final evaluation; return the last metrics row.

    The evaluation's chain also goes into the training recording (and a live viewer).
    """
    run_dir = Path(run_dir)

    def final(recorder) -> None:
        if cfg.eval.enabled:
            from agents.evaluate import evaluate_run

            evaluate_run(run_dir, cfg, recorder=recorder)

    return train(cfg, run_dir, final=final)


def _write_metrics(run_dir: Path, rows: list[dict]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=METRIC_FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)

    write_atomic(run_dir / "metrics.csv", write)


def plot_learning_curve(run_dir: Path) -> Path | None:
    """learning_curve.png: accuracy error and reward against episodes and wall-clock seconds."""
    with open(run_dir / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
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


def _open_recorder(cfg: DictConfig, run_dir: Path, model=None, episodes=None, keep_before=None):
    """training.rrd and the live target (``record.live``), checked; ``None`` if neither.
    ``keep_before``: on resume, the checkpoint's episode (see ``Recorder``)."""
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
    return recording.Recorder(path, model=model, app_id="eyesim-training",
                              blueprint="training", episodes=episodes, keep_before=keep_before,
                              sinks=target.sinks if target is not None else ())


def _close_recorder(recorder) -> None:
    """Close the training recording; a live viewer that went away during the run costs one
    warning line, not the run (the SDK flushes the file sink all the same)."""
    try:
        recorder.close()
    except RuntimeError as exc:  # the gRPC sink's flush: "gRPC connection severed", ...
        if "grpc" not in str(exc).lower():
            raise
        recorder.rec.disconnect()  # finishes the file sink
        first = (str(exc).splitlines() or [""])[0]
        print(f"warning: the live viewer went away during training ({first}); the run's "
              f"files are complete", file=sys.stderr)


def _record_fig7(recorder, agent: SAC, env: SaccadeVectorEnv, episodes: int, cfg) -> None:
    res, _ = testsets.from_primary(lambda o: agent.act(o, deterministic=True), env.task,
                                   testsets.FIG7_GOALS)
    recorder.log(res.trajectory, goals_deg=res.goal_deg, episode=episodes,
                 every=int(cfg.record.every))
    recorder.log_fig7(res.trajectory, res.goal_deg, episodes)


# ------------------------------------------------------------------------------------ main
@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> float:
    run_dir = Path(hydra.core.hydra_config.HydraConfig.get().runtime.output_dir)
    try:
        summary = run(cfg, run_dir)
    except (ConfigError, CheckpointError) as exc:
        from hydra.types import RunMode

        if hydra.core.hydra_config.HydraConfig.get().mode == RunMode.MULTIRUN:
            raise  # a failed job, recorded by the launcher; the sweep's other jobs go on
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"results in {run_dir}")
    return float(summary.get("reward", float("nan")))


if __name__ == "__main__":
    exit_on_bad_choice(sys.argv[1:])  # Hydra's own message is 11 lines and exit status 1
    main()
