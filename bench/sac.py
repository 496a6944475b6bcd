"""Gradient updates per second of agents/sac.py beside Stable-Baselines3's SAC.

Same run, same core (torch.set_num_threads(1)), batch 256, gamma 0, the paper's network
sizes on the eye's dimensions (obs 8, act 9). SB3 cannot give its two critics different
sizes, so it gets qf=[128, 64, 32] for both (ours: 128-64-32 and 128-128-16); its policy is
pi=[32, 32, 32] like ours. SB3 is timed on ``model.train(gradient_steps=N, batch_size)``
after its replay buffer is filled; ours on N x (buffer.sample + agent.update), so both
include minibatch sampling. Rounds are interleaved and the best is kept (the machine may be
shared); rates are given by wall clock and by process CPU time. SB3 always keeps target
critics and evaluates them on s' even at gamma = 0; ours skips the bootstrap at gamma = 0
(that is part of the design, see agents/sac.py), and its gamma > 0 path (with target
critics) is timed too for reference. SB3 gets ent_coef="auto_0.01" like our init_alpha.

    python -m bench.sac [--updates N] [--batch-size B]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

from agents.sac import SAC, ReplayBuffer, SACConfig
from bench import count

OBS_DIM, ACT_DIM = 8, 9
TARGET_RATIO = 2.0


class OneStepEnv(gym.Env):
    """Dummy one-step episode with the eye's spaces (8-D observation, 9-D action)."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (OBS_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}


def synthetic_transitions(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "obs": rng.uniform(-1, 1, (n, OBS_DIM)).astype(np.float32),
        "act": rng.uniform(-1, 1, (n, ACT_DIM)).astype(np.float32),
        "rew": (-0.1 * rng.random(n)).astype(np.float32),
        "next_obs": rng.uniform(-1, 1, (n, OBS_DIM)).astype(np.float32),
        "done": np.ones(n, np.float32),
    }


def make_ours(data, batch_size: int, **overrides):
    """Our agent and a filled buffer; returns a function doing k timed-loop updates."""
    agent = SAC(OBS_DIM, ACT_DIM, SACConfig(batch_size=batch_size, seed=0, **overrides))
    buffer = ReplayBuffer(len(data["rew"]), OBS_DIM, ACT_DIM)
    buffer.add_batch(data["obs"], data["act"], data["rew"], data["next_obs"], data["done"])

    def run(k: int) -> None:
        for _ in range(k):
            agent.update(buffer.sample(batch_size, agent.generator), return_info=False)

    return run


def make_sb3(data, batch_size: int):
    """SB3's SAC with its replay buffer filled; returns a function doing k updates."""
    from stable_baselines3 import SAC as SB3SAC
    from stable_baselines3.common.logger import configure

    model = SB3SAC(
        "MlpPolicy", OneStepEnv(), buffer_size=len(data["rew"]), batch_size=batch_size,
        gamma=0.0, learning_starts=0, ent_coef="auto_0.01", device="cpu", seed=0, verbose=0,
        policy_kwargs=dict(net_arch=dict(pi=[32, 32, 32], qf=[128, 64, 32])),
    )
    model.set_logger(configure(None, []))
    rb = model.replay_buffer  # arrays of shape (buffer_size, n_envs=1, dim)
    rb.observations[:] = data["obs"][:, None]
    rb.next_observations[:] = data["next_obs"][:, None]
    rb.actions[:] = data["act"][:, None]
    rb.rewards[:] = data["rew"][:, None]
    rb.dones[:] = data["done"][:, None]
    rb.pos, rb.full = 0, True
    return lambda k: model.train(gradient_steps=k, batch_size=batch_size)


def measure(runners: dict, n_updates: int, rounds: int, warmup: int) -> dict:
    """Best (over rounds) updates/s by wall clock and by process CPU time, interleaved.

    Rounds alternate between the contenders so that load from other processes on a shared
    machine hits both alike; the best round is the least disturbed one.
    """
    for run in runners.values():
        run(warmup)
    per_round = max(1, n_updates // rounds)
    best = {name: [0.0, 0.0] for name in runners}
    for _ in range(rounds):
        for name, run in runners.items():
            wall, cpu = time.perf_counter(), time.process_time()
            run(per_round)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            best[name][0] = max(best[name][0], per_round / wall)
            best[name][1] = max(best[name][1], per_round / cpu)
    return best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=count(1), default=2000, help="timed updates per agent")
    parser.add_argument("--rounds", type=count(1), default=8, help="interleaved timing rounds")
    parser.add_argument("--batch-size", type=count(1), default=256)
    parser.add_argument("--warmup", type=count(0), default=50, help="untimed updates first")
    parser.add_argument("--buffer", type=count(1), default=50_000,
                        help="transitions in the buffers")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    data = synthetic_transitions(args.buffer)
    runners = {
        "SB3 SAC  (gamma 0, pi 32-32-32, qf 128-64-32 x2)": make_sb3(data, args.batch_size),
        "ours     (gamma 0, pi 32-32-32, qf 128-64-32 + 128-128-16)":
            make_ours(data, args.batch_size),
        "ours     (gamma 0.99 + target critics, for reference)":
            make_ours(data, args.batch_size, gamma=0.99),
    }
    best = measure(runners, args.updates, args.rounds, args.warmup)
    print(f"SAC gradient updates/s, batch {args.batch_size}, obs {OBS_DIM}, act {ACT_DIM}, "
          f"1 thread, {args.updates} updates each in {args.rounds} interleaved rounds (best)")
    print(f"  {'':60s} {'wall':>8s} {'CPU':>8s}")
    for name, (wall, cpu) in best.items():
        print(f"  {name:60s} {wall:8.1f} {cpu:8.1f}")
    (sb3_wall, sb3_cpu), (ours_wall, ours_cpu) = list(best.values())[:2]
    ratio_wall, ratio_cpu = ours_wall / sb3_wall, ours_cpu / sb3_cpu
    verdict = "met" if min(ratio_wall, ratio_cpu) >= TARGET_RATIO else "NOT met"
    print(f"  ratio ours/SB3 = {ratio_wall:.2f} (wall), {ratio_cpu:.2f} (CPU)  "
          f"(target >= {TARGET_RATIO:.1f}: {verdict})")


if __name__ == "__main__":
    main()
