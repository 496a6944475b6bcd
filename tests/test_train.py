"""The training program: config validation, checkpoint/resume, reproducibility, learning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from agents import train as train_mod
from agents.sac import SAC
from eyesim import testsets
from eyesim.env import SaccadeTask, dims

CONF = str(Path(__file__).resolve().parent.parent / "conf")
TINY = [
    "train.episodes=512",
    "train.batch_envs=64",
    "train.eval_every=256",
    "train.eval_chains=4",
    "train.eval_saccades=4",
    "train.learning_starts=128",
    "train.random_episodes=128",
    "eval.enabled=false",
    "record.enabled=false",
    "train.progress=false",
]


def make_cfg(overrides=()):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize(
    "override, needle",
    [
        ("reward.lambda_f=-1", "lambda_f"),
        ("agent.critic_lr=-0.1", "critic_lr"),
        ("+train.bogus=3", "bogus"),
        ("+reward.lambda_z=1", "lambda_z"),
        ("+env.horizon=1", "horizon"),
        ("train.episodes=0", "episodes"),
        ("train.explore_fraction=1.5", "explore_fraction"),
        ("train.explore_pulse_only=2", "explore_pulse_only"),
        ("train.explore_std=-0.1", "explore_std"),
        ("train.restart_fraction=-0.1", "restart_fraction"),
        ("train.restart_range_deg=nan", "restart_range_deg"),
        ("train.small_goal_fraction=1.5", "small_goal_fraction"),
        ("train.small_goal_min_deg=-1", "small_goal_min_deg"),
    ],
)
def test_bad_config_stops_before_training(tmp_path, override, needle):
    cfg = make_cfg([*TINY, override])
    with pytest.raises(train_mod.ConfigError, match=needle):
        train_mod.train(cfg, tmp_path)
    assert not (tmp_path / "checkpoint.pt").exists()


def test_unknown_key_without_plus_is_rejected_by_hydra():
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match="bogus"):
        make_cfg(["train.bogus=3"])


def test_resume_without_checkpoint_names_path(tmp_path):
    cfg = make_cfg([*TINY, "resume=true"])
    with pytest.raises(train_mod.ConfigError, match=str(tmp_path / "checkpoint.pt")):
        train_mod.train(cfg, tmp_path)


@pytest.mark.slow  # a learning run (make test-all, CI)
def test_same_seed_same_results(tmp_path):
    cfg = make_cfg(TINY)
    a = train_mod.train(cfg, tmp_path / "a")
    b = train_mod.train(cfg, tmp_path / "b")
    # exact: the same computation twice in one process (same shapes and threads; MuJoCo's
    # rollout threads each simulate whole saccades). Only within one machine: another CPU's
    # kernels give another run (the README's reproducibility note)
    assert a == {**b, "wall_s": a["wall_s"]}
    sa = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)["agent"]
    sb = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["agent"]
    for k, v in sa["actor"].items():
        assert torch.equal(v, sb["actor"][k]), k
    c = train_mod.train(make_cfg([*TINY, "seed=1"]), tmp_path / "c")
    assert c["reward"] != a["reward"]


@pytest.mark.slow  # a learning run (make test-all, CI)
@pytest.mark.parametrize("extra", [(), ("train.explore_fraction=0.5",
                                    "train.explore_std_final=0.1"),
                                   ("train.restart_fraction=0.3",)],
                         ids=["default", "explore", "restarts"])
def test_checkpoint_resume_continues(tmp_path, monkeypatch, extra):
    """A run killed right after its first checkpoint and resumed equals one never killed
    (also with wide exploration, whose noise comes from the checkpointed explore RNG, and
    with random restarts, drawn from the checkpointed chain RNGs)."""
    tiny = [*TINY, *extra]
    straight = train_mod.train(make_cfg(tiny), tmp_path / "straight")
    run = tmp_path / "resumed"
    real_save = train_mod.save_atomic

    def save_then_die(obj, path, **kw):
        real_save(obj, path, **kw)
        if path.name == "checkpoint.pt":
            raise KeyboardInterrupt("killed")

    monkeypatch.setattr(train_mod, "save_atomic", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        train_mod.train(make_cfg(tiny), run)
    monkeypatch.undo()
    ck = torch.load(run / "checkpoint.pt", weights_only=False)
    assert ck["state"]["episodes"] == 256
    assert ck["buffer"]["size"] == 256
    resumed = train_mod.train(make_cfg([*tiny, "resume=true"]), run)
    ck2 = torch.load(run / "checkpoint.pt", weights_only=False)
    assert ck2["state"]["episodes"] == 512
    assert ck2["buffer"]["size"] == 512
    assert resumed == {**straight, "wall_s": resumed["wall_s"]}
    rows = (run / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3  # header + untrained + one row per evaluation, none duplicated


def test_checkpoint_is_atomic(tmp_path, monkeypatch):
    """A crash while writing leaves the previous checkpoint intact."""
    path = tmp_path / "checkpoint.pt"
    train_mod.save_atomic({"v": 1}, path)

    def boom(obj, f, *a, **k):
        Path(f).write_bytes(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(train_mod.torch, "save", boom)
    with pytest.raises(KeyboardInterrupt):
        train_mod.save_atomic({"v": 2}, path)
    monkeypatch.undo()
    assert torch.load(path, weights_only=False) == {"v": 1}


def test_nan_loss_stops_with_last_checkpoint(tmp_path, monkeypatch):
    cfg = make_cfg(TINY)
    real = SAC.update
    calls = {"n": 0}

    def poisoned(self, batch, return_info=True):
        calls["n"] += 1
        if (tmp_path / "checkpoint.pt").exists():  # poison after the first checkpoint
            batch = batch._replace(rew=batch.rew * float("nan"))
        return real(self, batch, return_info)

    monkeypatch.setattr(SAC, "update", poisoned)
    with pytest.raises(FloatingPointError, match="update"):
        train_mod.train(cfg, tmp_path)
    ck = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert ck["state"]["episodes"] == 256
    for v in ck["agent"]["actor"].values():
        assert torch.isfinite(v).all()


@pytest.mark.slow  # a learning run (make test-all, CI)
@pytest.mark.parametrize("plant", ["eye3", "eye6"])
def test_short_training_halves_accuracy_error(tmp_path, plant):
    """A few thousand saccades at least halve the untrained policy's error on a fixed test set
    (on the paper's eye and on the six-cable eye, whose 18 actions the same SAC learns)."""
    cfg = make_cfg(
        [
            f"plant={plant}",
            "train.episodes=3072",
            "train.eval_every=3072",
            "train.eval_chains=4",
            "train.eval_saccades=4",
            "eval.enabled=false",
            "record.enabled=false",
            "train.progress=false",
        ]
    )
    train_mod.train(cfg, tmp_path)
    env_cfg, sac_cfg, _ = train_mod.build_configs(cfg)
    task = SaccadeTask(env_cfg)
    trained = SAC.from_state_dict(
        torch.load(tmp_path / "checkpoint.pt", weights_only=False)["agent"]
    )
    untrained = SAC(*dims(env_cfg), sac_cfg)

    def error(agent):
        res, _ = testsets.chained(
            lambda o: agent.act(o, deterministic=True), task, n_saccades=64, seed=99, n_chains=8
        )
        return float(np.mean(res.metrics["accuracy_error_deg"]))

    e0, e1 = error(untrained), error(trained)
    assert e1 <= 0.5 * e0, (e0, e1)


@pytest.mark.slow  # a learning run (make test-all, CI)
def test_recording_off_writes_no_file_and_on_writes_training_rrd(tmp_path):
    train_mod.train(make_cfg(TINY), tmp_path / "off")
    assert not list((tmp_path / "off").rglob("*.rrd"))
    on = [o for o in TINY if not o.startswith("record.")] + ["record.enabled=true"]
    train_mod.train(make_cfg(on), tmp_path / "on")
    rrd = tmp_path / "on" / "training.rrd"
    assert rrd.is_file() and rrd.stat().st_size > 1000
    from rerun.chunk import RrdReader

    episodes = set()
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.entity_path == "/world/eye" and not chunk.is_static:
            episodes.update(chunk.to_record_batch().column("episode").to_pylist())
    # the Fig. 7 goals at every evaluation: untrained, 256 and 512 saccades
    assert episodes == {0, 256, 512}


@pytest.mark.parametrize("blocker", ["file_as_run_dir", "rrd_is_a_directory"])
def test_unwritable_output_fails_before_training(tmp_path, blocker):
    cfg = make_cfg([o for o in TINY if not o.startswith("record.")] + ["record.enabled=true"])
    if blocker == "file_as_run_dir":
        (tmp_path / "taken").write_text("a file, not a directory")
        run_dir, named = tmp_path / "taken" / "run", tmp_path / "taken"
    else:
        run_dir = tmp_path / "run"
        (run_dir / "training.rrd").mkdir(parents=True)
        named = run_dir / "training.rrd"
    with pytest.raises(train_mod.ConfigError, match=str(named)):
        train_mod.train(cfg, run_dir)
    assert not list(tmp_path.rglob("checkpoint.pt"))
    assert not list(tmp_path.rglob("metrics.csv"))


def test_run_stored_before_the_presets_is_read_with_the_paper_learner():
    """A config saved before env.k_scale existed loads with the paper preset's missing keys
    (the linear action map it was trained with), a current one with its own."""
    old = OmegaConf.to_container(make_cfg(["preset=paper"]), resolve=True)
    for key in ("k_scale", "B_scale"):
        del old["env"][key]
    for key in ("target_entropy_final", "actor_q"):
        del old["agent"][key]
    del old["train"]["overlap"]
    cfg = train_mod.load_run_config(old)
    assert cfg.env.k_scale == "linear" and cfg.agent.target_entropy_final is None
    assert cfg.train.overlap is False
    new = OmegaConf.to_container(make_cfg([]), resolve=True)
    assert train_mod.load_run_config(new).env.k_scale == new["env"]["k_scale"]


def test_update_schedule_counts_the_updates(tmp_path):
    """train.updates_per_saccade_final: the updates owed fall linearly with progress (the
    count is the sum of the schedule over the batches after learning_starts, to the integer
    debt's remainder)."""
    base = train_mod.updates_per_saccade
    assert base({"updates_per_saccade": 2.0}, 0.7) == 2.0
    tr = {"updates_per_saccade": 2.0, "updates_per_saccade_final": 0.5}
    assert [base(tr, p) for p in (0.0, 0.5, 1.0, 2.0)] == [2.0, 1.25, 0.5, 0.5]
    cfg = make_cfg([*TINY, "train.updates_per_saccade_final=0.5"])
    train_mod.train(cfg, tmp_path / "run")
    ck = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    # batches of 64 from learning_starts (128) to 512: 2 updates a saccade falling to 0.5
    owed = sum(64 * (2.0 - 1.5 * e / 512) for e in range(128, 513, 64))
    assert ck["state"]["updates"] == int(owed)


def test_wide_actions_pulse_only_keep_each_step():
    """train.explore_pulse_only: the wide noise moves B and k of every motor, never D, and
    draws the same numbers as the noise in every direction (a resumed RNG stays in step)."""
    from agents.sac import SAC
    from agents.train import wide_actions

    agent = SAC(8, 9)
    obs = np.random.default_rng(0).standard_normal((16, 8)).astype(np.float32)
    det = agent.act(obs, deterministic=True)
    rng_all, rng_pulse = np.random.default_rng(5), np.random.default_rng(5)
    everywhere = wide_actions(agent, obs, 0.5, rng_all)
    pulse = wide_actions(agent, obs, 0.5, rng_pulse, pulse_only=True)
    # D (columns 1, 4, 7): tanh(arctanh(a)) is a at float32 rounding of the policy's action
    np.testing.assert_allclose(pulse[:, 1::3], det[:, 1::3], rtol=0, atol=1e-6)
    assert np.all(np.abs(everywhere[:, 1::3] - det[:, 1::3]) > 0)
    # B and k: the very same noisy values either way
    np.testing.assert_array_equal(np.delete(pulse, np.s_[1::3], axis=1),
                                  np.delete(everywhere, np.s_[1::3], axis=1))
    assert rng_all.bit_generator.state == rng_pulse.bit_generator.state
