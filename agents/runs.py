"""A training run's directory -> its configs and its policies (the one loader of a run).

:func:`load_run` reads ``<run_dir>/checkpoint.pt`` (agent and config), rebuilds the task's
:class:`~eyesim.env.SaccadeConfig` through :func:`agents.config.build_configs` and returns a
:class:`Run` whose policies are plain callables ``obs (N, obs_dim) -> action (N, act_dim)``, the
only thing ``eyesim`` (evaluation, optimiser) needs. Reward presets (``conf/reward``) are read
here too, so ``eyesim`` never reads the Hydra configs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from agents.checkpoint import CheckpointError, load_checkpoint
from agents.config import CONF_DIR, build_configs, load_run_config
from agents.sac import SAC, Actor, SACConfig
from eyesim.analysis import PAPER_TABLE1
from eyesim.env import SaccadeConfig, dims
from eyesim.reward import RewardWeights

Policy = Callable[[np.ndarray], np.ndarray]

#: Folder of the Hydra reward presets (their names are the rows of ``PAPER_TABLE1``).
REWARD_CONF_DIR = CONF_DIR / "reward"


def reward_preset(weights: RewardWeights, conf_dir: Path = REWARD_CONF_DIR,
                  table1_only: bool = True) -> str | None:
    """Name of the paper's Table I preset (``conf/reward/<name>.yaml``) with these weights
    (and the same duration metric); with ``table1_only=False``, of any reward preset (a fitted
    one such as ``human`` keeps its weights under ``reward:``, as a global package)."""
    words = ("duration", "extra", "noise_method")  # compared as they are, the rest as numbers
    fields = [f for f in RewardWeights.__dataclass_fields__ if f not in words]
    target = np.array([getattr(weights, f) for f in fields])
    for path in sorted(Path(conf_dir).glob("*.yaml")):
        if table1_only and path.stem not in PAPER_TABLE1:
            continue
        try:
            doc = OmegaConf.to_container(OmegaConf.load(path))
            preset = RewardWeights(**(doc["reward"] if "reward" in doc else doc))
        except (TypeError, ValueError):
            continue
        same = all(getattr(preset, f) == getattr(weights, f) for f in words)
        if same and np.allclose(
                [getattr(preset, f) for f in fields], target, rtol=1e-9, atol=0.0):
            return path.stem
    return None


def actor_policy(actor: Actor) -> Policy:
    """The deterministic action of an actor network, on numpy observations."""

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            o = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
            return actor.deterministic(o).cpu().numpy()

    return act


def load_snapshots(run_dir: str | Path, agent_config: SACConfig,
                   env_config: SaccadeConfig | None = None) -> list[tuple[str, Policy]]:
    """Deterministic policies of ``run_dir/snapshots/actor_*.pt``, sorted by episode (the
    networks' sizes follow ``env_config``'s plant)."""
    obs_dim, act_dim = dims(env_config)
    found = []
    for path in sorted(Path(run_dir).glob("snapshots/actor_*.pt")):
        snap = torch.load(path, map_location="cpu", weights_only=True)
        actor = Actor(obs_dim, act_dim, agent_config.actor_hidden, agent_config.log_std_min,
                      agent_config.log_std_max)
        actor.load_state_dict(snap["actor"])
        actor.eval()
        found.append((int(snap["episodes"]), actor))
    found.sort(key=lambda x: x[0])
    return [(f"{ep} episodes", actor_policy(actor)) for ep, actor in found]


@dataclass
class Run:
    """A loaded training run: its directory, checkpoint, configs and trained agent."""

    run_dir: Path
    checkpoint: dict
    cfg: DictConfig  # the run's config over today's defaults (or the one given)
    env_config: SaccadeConfig
    agent: SAC

    @property
    def episodes(self):
        """Training episodes of the checkpoint (``"?"`` when it does not say)."""
        return self.checkpoint.get("state", {}).get("episodes", "?")

    def policy(self) -> Policy:
        """The trained agent's deterministic policy."""
        return lambda o: self.agent.act(o, deterministic=True)

    def untrained_policy(self) -> Policy:
        """A freshly initialised agent of the run's config and seed, deterministic."""
        fresh = SAC(*dims(self.env_config), self.agent.config)
        return lambda o: fresh.act(o, deterministic=True)

    def snapshots(self) -> list[tuple[str, Policy]]:
        return load_snapshots(self.run_dir, self.agent.config, self.env_config)


def load_run(run_dir: str | Path, cfg: DictConfig | None = None) -> Run:
    """Load ``run_dir``; ``cfg`` replaces the config stored in the checkpoint.

    FileNotFoundError for a missing directory or checkpoint, CheckpointError (one line) for a
    damaged one, ``agents.config.ConfigError`` for a config that does not validate.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run directory {run_dir} does not exist")
    path = run_dir / "checkpoint.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint.pt in run directory {run_dir} "
                                f"(expected {path})")
    ck = load_checkpoint(path, required=("agent", "config"))
    if cfg is None:
        cfg = load_run_config(ck["config"])
    env_cfg, _, _ = build_configs(cfg)
    state = ck["agent"]
    try:
        agent = SAC(state["obs_dim"], state["act_dim"],
                    SACConfig(**{**state["config"], "device": "cpu"}))
        agent.load_state_dict(state)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{path} holds no usable agent ({type(exc).__name__}: "
                              f"{exc})") from None
    return Run(run_dir, ck, cfg, env_cfg, agent)
