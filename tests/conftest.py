"""Fixtures shared by several test modules."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def short_run(tmp_path_factory):
    """A short training run's directory (512 saccades, default config): a trained agent for
    the tests that score or probe one (built once, only when a test asks for it). Tests may
    write their reports into it, never change its checkpoint."""
    from hydra import compose, initialize_config_dir

    from agents.train import CONF_DIR, train

    run = tmp_path_factory.mktemp("short_run") / "run"
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[
            "train.episodes=512", "train.batch_envs=128", "train.eval_every=512",
            "train.learning_starts=256", "train.random_episodes=256", "eval.enabled=false",
            "record.enabled=false", "train.progress=false"])
    train(cfg, run)
    return run
