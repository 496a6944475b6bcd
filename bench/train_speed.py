"""Training against its simulation floor: is the learner hidden under the physics?

In one run, on the default config (``make train``'s, Hydra overrides may change it):

1. **floor**: the env's batched step on one thread (``env.nthread=1``) for the run's saccades
   with ``train.restart_fraction=0``: the saccades themselves, nothing else. The same step
   with the config's restarts (a share of the chains settled at a random start after each
   saccade) is timed beside it: that is what training pays, the restarts being overhead.
2. **updates**: the same number of SAC updates as training makes for those saccades
   (``train.updates_per_saccade`` per saccade), batch ``agent.batch_size``, one torch thread,
   on a replay buffer of the saccades just simulated (the learning-rate and entropy
   schedules advance as in training). Each ``--variant`` (Hydra overrides of the agent, e.g.
   ``agent.actor_delay=2``) is timed on the same data, its rounds interleaved with the
   default's so that load from other processes hits them alike.
3. **training**: ``agents.train.train`` itself on the same budget (no final evaluation, no
   recording): its wall time, and its own profile (train_summary.json).

Printed: saccades/s of the floor, updates/s and ms per update, and the ratios updates/floor
and training/floor (the issue's target: training <= 1.5 x floor). Wall clock and process CPU
time are both given: on a shared machine the CPU time is the less disturbed figure.

``--fraction`` scales the budget (default 0.25 of the default run's 30,080 saccades, in
whole batches; 1 for the real run); the training then has the default's learning_starts,
random_episodes and eval_every, so a small fraction overweights them.

``--restarts``: only :func:`compare_restarts`, the two ways a restart settles the eye
(``train.restart_settle``): CPU ms per restarted chain, the angle between the two starts, and
the env step's saccades/s without restarts and with them each way.

    python -m bench.train_speed [--fraction 0.25] [--rounds 4] [--variant OVERRIDES]
        [--no-train] [--restarts] [HYDRA OVERRIDES ...]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from hydra.errors import HydraException
from tqdm import tqdm

from agents.sac import SAC, ReplayBuffer
from agents.train import CONF_DIR, ConfigError, build_configs, critic_target, train
from eyesim.env import Restarts, SaccadeVectorEnv

TARGET = 1.5  # training wall time / floor (issue 26)


def compose(overrides: list[str]):
    """The default run's config with ``overrides`` (as ``make train ARGS=...``)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose("config", overrides=["eval.enabled=false", "record.enabled=false",
                                                  "train.progress=false", "env.nthread=1",
                                                  *overrides])


class Clock:
    """Accumulated wall and process CPU seconds of the timed blocks."""

    def __init__(self):
        self.wall = self.cpu = 0.0

    def __enter__(self):
        self._w, self._c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall += time.perf_counter() - self._w
        self.cpu += time.process_time() - self._c


def simulate_and_update(overrides: list[str], variants: dict[str, list[str]], n_saccades: int,
                        rounds: int, progress: bool = True) -> tuple[dict, dict, int]:
    """Clocks of the floor, the step with restarts, and each agent's updates, interleaved.

    Rounds: simulate a slice of the saccades (without, then with restarts), add them to the
    buffers, then make that slice's updates with each agent in turn (like training with
    ``train.overlap=false``, one kind of work at a time).
    """
    cfg = compose(overrides)
    env_cfg, _, tr = build_configs(cfg)
    seed = int(cfg.seed)
    n_env = int(tr["batch_envs"])
    envs = {name: SaccadeVectorEnv(num_envs=n_env, config=env_cfg,
                                   restarts=Restarts(frac, tr["restart_range_deg"],
                                                     settle=tr["restart_settle"]))
            for name, frac in (("floor", 0.0), ("restarts", tr["restart_fraction"]))}
    agents = {}
    for name, extra in variants.items():
        _, sac_cfg, _ = build_configs(compose([*overrides, *extra]))
        agents[name] = SAC(envs["floor"].single_observation_space.shape[0],
                           envs["floor"].single_action_space.shape[0], sac_cfg)
    obs_dim = envs["floor"].single_observation_space.shape[0]
    act_dim = envs["floor"].single_action_space.shape[0]
    buffers = {name: ReplayBuffer(int(tr["buffer_size"]), obs_dim, act_dim,
                                  device=agent.config.device)  # where its updates run
               for name, agent in agents.items()}
    rng = np.random.default_rng(seed)
    obs = {name: env.reset(seed=seed)[0] for name, env in envs.items()}
    clocks = {name: Clock() for name in [*envs, *agents]}
    n_batches = -(-n_saccades // n_env)
    per_round = -(-n_batches // rounds)
    debt, done, n_updates = 0.0, 0, 0
    bar = tqdm(total=n_batches * n_env, unit="sacc", desc="floor+updates", disable=not progress)
    for start in range(0, n_batches, per_round):
        k = min(per_round, n_batches - start)
        for _ in range(k):
            action = rng.uniform(-1.0, 1.0, (n_env, act_dim))
            for name, env in envs.items():
                with clocks[name]:
                    nxt, rew, _, _, info = env.step(action)
                if name == "restarts":  # the transitions training would store
                    for buf in buffers.values():
                        buf.add_batch(obs[name], action, critic_target(rew, tr),
                                      info["final_obs"], np.ones(n_env))
                obs[name] = nxt
            bar.update(n_env)
        debt += k * n_env * float(tr["updates_per_saccade"])
        n_up, debt = int(debt), debt - int(debt)
        for name, agent in agents.items():
            agent.set_progress(done / (n_batches * n_env), float(tr["lr_final_fraction"]))
            with clocks[name]:
                for _ in range(n_up):
                    batch = buffers[name].sample(agent.config.batch_size, agent.generator)
                    agent.update(batch, return_info=False)
        done += k * n_env
        n_updates += n_up
    bar.close()
    for env in envs.values():
        env.close()
    sims = {name: clocks[name] for name in envs}
    ups = {name: clocks[name] for name in agents}
    return sims, ups, n_updates


def compare_restarts(overrides: list[str], n_saccades: int, n_starts: int = 128,
                     repeats: int = 3, progress: bool = True) -> dict:
    """The two ways a restart settles the eye (``train.restart_settle``), in one process.

    1. **cost per restarted chain**: ``n_starts`` motor angles drawn as a restart draws them
       (uniform in primary +- ``train.restart_range_deg``), settled by simulation
       (:func:`eyesim.env.equilibrium_quat`, ``Restarts.settle_s``) and by the solver
       (:func:`eyesim.env.rest_quat`); process CPU ms per chain (the least of ``repeats``
       interleaved tries), and the angle between the two starts (max and mean, deg).
    2. **the env's batched step** (one thread) for ``n_saccades`` random actions without
       restarts (the floor) and with the config's restarts each way, batch by batch in turn:
       saccades/s by CPU time.
    """
    from eyesim import rotations
    from eyesim.env import equilibrium_quat, rest_quat

    cfg = compose(overrides)
    env_cfg, _, tr = build_configs(cfg)
    seed, n_env = int(cfg.seed), int(tr["batch_envs"])
    ways = {"floor": None, "simulate": "simulate", "solve": "solve"}
    envs = {name: SaccadeVectorEnv(num_envs=n_env, config=env_cfg, restarts=Restarts(
        0.0 if way is None else tr["restart_fraction"], tr["restart_range_deg"],
        settle=way or "solve")) for name, way in ways.items()}
    rollout = envs["floor"].task.rollout
    settle_s = Restarts().settle_s
    lim = tr["restart_range_deg"]
    primary = envs["floor"].task.primary_deg
    u = primary + np.random.default_rng(seed).uniform(-lim, lim, (n_starts, len(primary)))
    rest_quat(u[:2], rollout)  # the solver's MjData made outside the clock
    best = {"simulate": np.inf, "solve": np.inf}
    for _ in range(repeats):  # interleaved, the least CPU time of each (load hits both alike)
        with Clock() as c_sim:
            q_sim = equilibrium_quat(u, rollout, settle_s)
        with Clock() as c_solve:
            q_solve = rest_quat(u, rollout, settle_s)
        best = {"simulate": min(best["simulate"], c_sim.cpu),
                "solve": min(best["solve"], c_solve.cpu)}
    rel = rotations.quat_mul(q_sim * np.array([1.0, -1.0, -1.0, -1.0]), q_solve)
    diff = np.degrees(2 * np.arcsin(np.clip(np.linalg.norm(rel[:, 1:], axis=1), 0.0, 1.0)))
    act_dim = envs["floor"].single_action_space.shape[0]
    for env in envs.values():
        env.reset(seed=seed)
    clocks = {name: Clock() for name in envs}
    rng = np.random.default_rng(seed)
    n_batches = -(-n_saccades // n_env)
    for _ in tqdm(range(n_batches), desc="env steps", disable=not progress):
        action = rng.uniform(-1.0, 1.0, (n_env, act_dim))
        for name, env in envs.items():
            with clocks[name]:
                env.step(action)
    for env in envs.values():
        env.close()
    return {"n_starts": n_starts, "n_saccades": n_batches * n_env,
            "fraction": tr["restart_fraction"], "settle_s": settle_s,
            "ms_per_chain": {k: 1e3 * v / n_starts for k, v in best.items()},
            "diff_deg": {"max": float(diff.max()), "mean": float(diff.mean())},
            "step_cpu_s": {name: c.cpu for name, c in clocks.items()},
            "step_wall_s": {name: c.wall for name, c in clocks.items()}}


def print_restarts(r: dict) -> None:
    ms = r["ms_per_chain"]
    print(f"restarts (train.restart_fraction {r['fraction']}): {r['n_starts']} starts, "
          f"{r['n_saccades']} saccades a way; CPU times")
    print(f"  cost per restarted chain: simulate {r['settle_s']} s {ms['simulate']:.2f} ms, "
          f"solve {ms['solve']:.3f} ms, ratio {ms['simulate'] / ms['solve']:.1f}")
    print(f"  solved start vs simulated: max {r['diff_deg']['max']:.4f} deg, mean "
          f"{r['diff_deg']['mean']:.5f} deg")
    cpu, floor = r["step_cpu_s"], r["step_cpu_s"]["floor"]
    for name in ("floor", "simulate", "solve"):
        print(f"  env step, {name:9s} {cpu[name]:7.2f} s CPU ({r['step_wall_s'][name]:6.2f} wall)"
              f"  {r['n_saccades'] / cpu[name]:6.0f} saccades/s  x{cpu[name] / floor:.3f} floor")
    print(f"  step with restarts, simulate / solve = {cpu['simulate'] / cpu['solve']:.2f}")


def time_training(overrides: list[str], n_saccades: int) -> tuple[Clock, dict]:
    """Wall/CPU time of ``agents.train.train`` on ``n_saccades``, and its profile."""
    cfg = compose([*overrides, f"train.episodes={n_saccades}"])
    with tempfile.TemporaryDirectory() as tmp:
        with Clock() as clock:
            train(cfg, tmp)
        summary = json.loads((Path(tmp) / "train_summary.json").read_text())
    return clock, summary


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fraction", type=float, default=0.25,
                    help="share of the default run's saccades (whole batches); 1: all")
    ap.add_argument("--rounds", type=int, default=4, help="interleaved simulate/update rounds")
    ap.add_argument("--variant", action="append", default=[],
                    help="agent overrides timed beside the default, e.g. 'agent.actor_delay=2' "
                         "(space-separated overrides in one string; repeatable)")
    ap.add_argument("--no-train", action="store_true", help="skip the real training")
    ap.add_argument("--restarts", action="store_true",
                    help="only compare the restarts' settle ways (train.restart_settle): cost "
                         "per restarted chain and the env step's saccades/s each way")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for everything")
    args = ap.parse_args(argv)
    if not 0.0 < args.fraction <= 1.0:
        ap.error(f"--fraction must be in (0, 1], got {args.fraction}")
    if args.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {args.rounds}")
    torch.set_num_threads(1)
    try:  # every config first: a bad override is one line, exit status 2
        _, _, tr = build_configs(compose(args.overrides))
        for v in args.variant:
            build_configs(compose([*args.overrides, *v.split()]))
    except (HydraException, ConfigError) as exc:
        ap.error(str(exc).splitlines()[0])
    n_env = int(tr["batch_envs"])
    n_sacc = -(-int(round(args.fraction * int(tr["episodes"]))) // n_env) * n_env
    if args.restarts:
        print_restarts(compare_restarts(args.overrides, n_sacc))
        return
    variants = {"as configured": []} | {v: v.split() for v in args.variant}
    sims, ups, n_up = simulate_and_update(args.overrides, variants, n_sacc, args.rounds)
    floor = sims["floor"]
    print(f"{n_sacc} saccades (fraction {args.fraction} of {int(tr['episodes'])}, batches of "
          f"{n_env}), {n_up} updates ({tr['updates_per_saccade']} per saccade), 1 thread each; "
          f"times: wall s (CPU s)")
    print(f"  floor: env step, no restarts   {floor.wall:8.1f} ({floor.cpu:6.1f})  "
          f"{n_sacc / floor.wall:7.0f} saccades/s")
    r = sims["restarts"]
    print(f"  env step with the restarts     {r.wall:8.1f} ({r.cpu:6.1f})  "
          f"{n_sacc / r.wall:7.0f} saccades/s  x{r.wall / floor.wall:.2f} floor")
    for name, c in ups.items():
        print(f"  updates {name:22s} {c.wall:8.1f} ({c.cpu:6.1f})  {n_up / c.wall:7.0f} "
              f"updates/s  {1e3 * c.cpu / max(n_up, 1):.2f} ms CPU each  x{c.wall / floor.wall:.2f}"
              f" floor (CPU x{c.cpu / floor.cpu:.2f})")
    if args.no_train:
        return
    clock, summary = time_training(args.overrides, n_sacc)
    prof = ", ".join(f"{k} {v:.1f}" for k, v in summary["profile_s"].items())
    ratio = clock.wall / floor.wall
    print(f"  training (agents.train)        {clock.wall:8.1f} ({clock.cpu:6.1f})  profile s: "
          f"{prof}")
    print(f"  ratio training / floor = {ratio:.2f} (target <= {TARGET}: "
          f"{'met' if ratio <= TARGET else 'NOT met'})")


if __name__ == "__main__":
    main()
