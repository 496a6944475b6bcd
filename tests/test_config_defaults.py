"""One source for every default (issue 25 item 5).

The composed Hydra config of ``make train`` equals the dataclasses' defaults (SACConfig,
SaccadeConfig, RewardWeights and agents.config's TrainConfig, EvalConfig, RecordConfig), apart
from the one setting conf/env/saccade.yaml changes on purpose (``env.nthread``). So
``gym.make("eyesim/Saccade-v0")``, ``SAC(obs_dim, act_dim)`` and ``make train`` are one task and
one learner; the paper preset still gives the paper's learner; the checkpoint's key lists and the
eval seed come from the same schema.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import gymnasium as gym
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import eyesim  # noqa: F401 (registers eyesim/Saccade-v0)
from agents import config as config_mod
from agents.sac import SACConfig
from eyesim import evaluate, optimal, testsets
from eyesim.env import SaccadeConfig
from eyesim.reward import RewardWeights

ROOT = Path(__file__).resolve().parent.parent
#: What conf/ sets differently from the dataclasses, each for a reason written beside it there.
MAKE_TRAIN_OVERRIDES = {"env.nthread": 1}


def make_cfg(overrides=()):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return OmegaConf.to_container(compose("config", overrides=list(overrides)), resolve=True)


def field_defaults(cls, exclude=()) -> dict:
    """Written out here, not with agents.config's helper: tuples as lists, as YAML has them."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        v = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if dataclasses.is_dataclass(v):
            v = field_defaults(type(v))
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def test_the_composed_config_is_the_dataclasses_defaults():
    cfg = make_cfg()
    for key, value in MAKE_TRAIN_OVERRIDES.items():
        section, name = key.split(".")
        assert cfg[section].pop(name) == value
    assert cfg["agent"] == field_defaults(SACConfig, config_mod.AGENT_DERIVED)
    assert cfg["env"] == field_defaults(SaccadeConfig, ("weights", "nthread"))
    # conf/reward/full.yaml is the paper's Table I row (a preset); "extra" (no further costs)
    # and the motor-noise model's keys (read only with the endpoint_variance cost, whose preset
    # conf/reward/noise.yaml sets them) are left out of the presets
    noise = tuple(f.name for f in dataclasses.fields(RewardWeights) if f.name.startswith("noise_"))
    assert noise and cfg["reward"] == field_defaults(RewardWeights, ("extra", *noise))
    run = field_defaults(config_mod.RunConfig)
    assert {k: cfg[k] for k in run} == run


def test_make_train_gym_make_and_sac_are_one_task_and_one_learner():
    env_cfg, sac_cfg, _ = config_mod.build_configs(OmegaConf.create(make_cfg()))
    assert env_cfg == SaccadeConfig(nthread=1)  # nthread: a machine setting (see above)
    assert sac_cfg == SACConfig()
    env = gym.make("eyesim/Saccade-v0")
    try:
        assert dataclasses.replace(env.unwrapped.config, nthread=1) == env_cfg
    finally:
        env.close()


def test_the_paper_preset_is_still_the_papers_learner():
    env_cfg, sac_cfg, train = config_mod.build_configs(
        OmegaConf.create(make_cfg(["preset=paper"])))
    assert (env_cfg.B_scale, env_cfg.k_scale) == ("linear", "linear")  # eq. 6
    assert sac_cfg.target_entropy is None and sac_cfg.target_entropy_final is None  # -act_dim
    assert not sac_cfg.critic_layernorm and sac_cfg.critic_activation == "relu"
    assert sac_cfg.actor_hidden == (32, 32, 32) and sac_cfg.actor_q == "min"
    assert (sac_cfg.batch_size, sac_cfg.actor_delay) == (256, 1)
    assert (train["buffer_size"], train["updates_per_saccade"], train["overlap"],
            train["restart_fraction"]) == (300000, 0.5, False, 0.0)


def test_the_checkpoint_key_lists_come_from_the_schema():
    cfg = make_cfg()
    assert config_mod.TRAIN_KEYS == set(cfg["train"])
    assert set(config_mod.EVAL_KEYS) == set(cfg["eval"])
    assert set(config_mod.RECORD_KEYS) == set(cfg["record"])
    assert config_mod.TOP_KEYS == set(cfg)


def test_the_eval_seed_is_one_constant():
    assert make_cfg()["eval"]["seed"] == testsets.EVAL_SEED
    for fn in (evaluate.evaluate_policy, optimal.test_set, testsets.chained):
        assert inspect.signature(fn).parameters["seed"].default == testsets.EVAL_SEED
    written = []
    for folder in ("agents", "eyesim", "bench", "conf"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix in (".py", ".yaml") and path.is_file():
                for n, line in enumerate(path.read_text().splitlines(), 1):
                    if re.search(r"(?<![\d-])2024(?![\d-])", line):
                        written.append(f"{path.relative_to(ROOT)}:{n}")
    assert written == ["eyesim/testsets.py:24"] or (
        len(written) == 1 and written[0].startswith("eyesim/testsets.py")), written


@pytest.mark.parametrize("override", ["agent.actor_lr=3e-4", "env.k_scale=linear"])
def test_an_override_still_reaches_the_dataclass(override):
    env_cfg, sac_cfg, _ = config_mod.build_configs(OmegaConf.create(make_cfg([override])))
    assert sac_cfg.actor_lr == (3e-4 if "actor_lr" in override else 1e-3)
    assert env_cfg.k_scale == ("linear" if "k_scale" in override else "log")


def test_the_config_is_its_own_module_and_no_import_circle_is_left():
    # issue 25 item 6: train -> evaluate -> runs -> train was a circle; the schema and its
    # checks are agents/config.py, which imports no training loop
    import subprocess
    import sys

    code = ("import sys, agents.evaluate, agents.runs, agents.optimal, agents.config\n"
            "print('agents.train' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "False"
