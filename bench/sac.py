"""Gradient updates per second of agents/sac.py beside Stable-Baselines3's SAC.

Same run, same core (torch.set_num_threads(1)), batch 256, gamma 0, the paper's network
sizes on the eye's dimensions (obs 8, act 9). SB3 cannot give its two critics different
sizes, so it gets qf=[128, 64, 32] for both (ours: 128-64-32 and 128-128-16); its policy is
pi=[32, 32, 32] like ours. SB3 is timed on ``model.train(gradient_steps=N, batch_size)``
after its replay buffer is filled; ours on N x (buffer.sample + agent.update), so both
include minibatch sampling. SB3 always keeps target critics and evaluates them on s' even
at gamma = 0; ours skips the bootstrap at gamma = 0 (that is part of the design, see
agents/sac.py), and its gamma > 0 path is timed too for reference.

    python -m bench.sac [--updates N] [--batch-size B]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

from agents.sac import SAC, ReplayBuffer, SACConfig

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


def time_ours(data, n_updates: int, batch_size: int, warmup: int, **overrides) -> float:
    cfg = SACConfig(batch_size=batch_size, seed=0, **overrides)
    agent = SAC(OBS_DIM, ACT_DIM, cfg)
    n = len(data["rew"])
    buffer = ReplayBuffer(n, OBS_DIM, ACT_DIM)
    buffer.add_batch(data["obs"], data["act"], data["rew"], data["next_obs"], data["done"])
    for _ in range(warmup):
        agent.update(buffer.sample(batch_size, agent.generator), return_info=False)
    start = time.perf_counter()
    for _ in range(n_updates):
        agent.update(buffer.sample(batch_size, agent.generator), return_info=False)
    return n_updates / (time.perf_counter() - start)


def time_sb3(data, n_updates: int, batch_size: int, warmup: int) -> float:
    from stable_baselines3 import SAC as SB3SAC
    from stable_baselines3.common.logger import configure

    n = len(data["rew"])
    model = SB3SAC(
        "MlpPolicy", OneStepEnv(), buffer_size=n, batch_size=batch_size, gamma=0.0,
        learning_starts=0, ent_coef="auto_0.01", device="cpu", seed=0, verbose=0,
        policy_kwargs=dict(net_arch=dict(pi=[32, 32, 32], qf=[128, 64, 32])),
    )
    model.set_logger(configure(None, []))
    rb = model.replay_buffer  # shapes (buffer_size, n_envs=1, dim)
    rb.observations[:] = data["obs"][:, None]
    rb.next_observations[:] = data["next_obs"][:, None]
    rb.actions[:] = data["act"][:, None]
    rb.rewards[:] = data["rew"][:, None]
    rb.dones[:] = data["done"][:, None]
    rb.pos, rb.full = 0, True
    model.train(gradient_steps=warmup, batch_size=batch_size)
    start = time.perf_counter()
    model.train(gradient_steps=n_updates, batch_size=batch_size)
    return n_updates / (time.perf_counter() - start)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=2000, help="timed updates per agent")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--warmup", type=int, default=100, help="untimed updates first")
    parser.add_argument("--buffer", type=int, default=50_000, help="transitions in the buffers")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    data = synthetic_transitions(args.buffer)
    common = (data, args.updates, args.batch_size, args.warmup)

    sb3 = time_sb3(*common)
    ours = time_ours(*common)
    ours_boot = time_ours(*common, gamma=0.99)
    ratio = ours / sb3
    print(f"SAC gradient updates/s, batch {args.batch_size}, obs {OBS_DIM}, act {ACT_DIM}, "
          f"1 thread, {args.updates} updates each")
    print(f"  SB3 SAC  (gamma 0, pi 32-32-32, qf 128-64-32 x2)          {sb3:8.1f}")
    print(f"  ours     (gamma 0, pi 32-32-32, qf 128-64-32 + 128-128-16) {ours:8.1f}")
    print(f"  ours     (gamma 0.99, target critics, for reference)        {ours_boot:8.1f}")
    verdict = "met" if ratio >= TARGET_RATIO else "NOT met"
    print(f"  ratio ours/SB3 = {ratio:.2f}  (target >= {TARGET_RATIO:.1f}: {verdict})")


if __name__ == "__main__":
    main()
