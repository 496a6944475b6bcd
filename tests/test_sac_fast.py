"""The learner's speed devices (issue 26) keep its update: the delayed actor
(``agent.actor_delay``) and the updates on another device (``agent.device``).

A delayed agent's update is the plain update on its actor steps and the plain critic step on
the others (bit for bit: the same computation in one process); a run resumed mid-cycle of
the delay continues exactly; a CUDA agent's critic step equals the CPU's to a tolerance
(skipped where torch finds no CUDA device).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from agents import train as train_mod
from agents.checkpoint import load_checkpoint
from agents.sac import SAC, ReplayBuffer, SACConfig

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
OBS, ACT = 8, 9
# the default learner's critics (conf/agent/sac.yaml): layer norm and SiLU
DEFAULT_NETS = dict(critic_layernorm=True, critic_activation="silu")
HAS_CUDA = torch.cuda.is_available()


def random_buffer(n=1000, seed=0, device="cpu"):
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(n, OBS, ACT, device=device)
    buf.add_batch(rng.uniform(-1, 1, (n, OBS)), rng.uniform(-1, 1, (n, ACT)),
                  rng.normal(0, 0.1, n), rng.uniform(-1, 1, (n, OBS)), np.ones(n))
    return buf


def batches(buf, n, seed=1, size=64):
    gen = torch.Generator(device=buf.device).manual_seed(seed)
    return [buf.sample(size, gen) for _ in range(n)]


def snapshot(agent: SAC) -> dict:
    return {"critic": agent.critic_flat.detach().clone(),
            "actor": agent.actor_flat.detach().clone(), "log_alpha": agent.log_alpha,
            "gen": agent.generator.get_state()}


# ------------------------------------------------------------------ the delayed actor
@pytest.mark.parametrize("delay", [2, 3])
def test_delayed_actor_and_temperature_step_on_every_kth_update_only(delay):
    agent = SAC(OBS, ACT, SACConfig(actor_delay=delay, seed=3, **DEFAULT_NETS))
    before = snapshot(agent)
    for i, batch in enumerate(batches(random_buffer(), 2 * delay), start=1):
        agent.update(batch, return_info=False)
        now = snapshot(agent)
        assert not torch.equal(now["critic"], before["critic"])  # the critics: every update
        stepped = i % delay == 0
        assert torch.equal(now["actor"], before["actor"]) is not stepped, i
        assert (now["log_alpha"] == before["log_alpha"]) is not stepped, i
        assert agent.alpha_opt.t == i // delay
        before = now
    assert agent.n_updates == 2 * delay


def test_delayed_update_is_the_plain_update_on_its_steps():
    """From the same state and batch: a skipped actor step leaves the plain update's critics,
    a taken one is the plain update, bit for bit (one process, the same kernels)."""
    delayed = SAC(OBS, ACT, SACConfig(actor_delay=2, seed=5, **DEFAULT_NETS))
    plain = SAC(OBS, ACT, SACConfig(actor_delay=1, seed=5, **DEFAULT_NETS))
    b = batches(random_buffer(), 4)
    info_d = delayed.update(b[0])  # update 1 of 2: critics only
    info_p = plain.update(b[0])
    assert torch.equal(delayed.critic_flat, plain.critic_flat)
    assert info_d["critic_loss"] == info_p["critic_loss"]
    assert np.isnan(info_d["actor_loss"])  # no actor step made yet: nothing to report
    plain.load_state_dict(delayed.state_dict())  # the delayed agent's state, plain schedule
    info_d, info_p = delayed.update(b[1]), plain.update(b[1])  # update 2 of 2: both step
    for key in ("critic", "actor", "log_alpha", "gen"):
        assert torch.equal(torch.as_tensor(snapshot(delayed)[key]),
                           torch.as_tensor(snapshot(plain)[key])), key
    assert info_d == info_p
    info_d = delayed.update(b[2])  # skipped again: reports the last actor step
    assert info_d["actor_loss"] == info_p["actor_loss"]
    assert info_d["entropy"] == info_p["entropy"]


def test_delayed_agent_checkpoint_mid_cycle_continues_exactly():
    cfg = SACConfig(actor_delay=3, seed=7, **DEFAULT_NETS)
    agent = SAC(OBS, ACT, cfg)
    b = batches(random_buffer(), 8)
    for batch in b[:4]:  # 4 updates: one into the second cycle
        agent.update(batch, return_info=False)
    clone = SAC.from_state_dict(agent.state_dict())
    for batch in b[4:]:
        agent.update(batch, return_info=False)
        clone.update(batch, return_info=False)
    a, c = snapshot(agent), snapshot(clone)
    assert all(torch.equal(torch.as_tensor(a[k]), torch.as_tensor(c[k])) for k in a)
    assert clone.n_updates == agent.n_updates == 8 and clone.alpha_opt.t == 2


def make_cfg(overrides=()):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


TINY = [  # as tests/test_resume.py: checkpoints after 256 and 512 saccades
    "train.episodes=512", "train.batch_envs=64", "train.eval_every=256", "train.eval_chains=4",
    "train.eval_saccades=4", "train.learning_starts=128", "train.random_episodes=128",
    "eval.enabled=false", "record.enabled=false", "train.progress=false", "env.nthread=1",
]


@pytest.mark.slow
def test_training_resumed_mid_cycle_of_the_actor_delay_is_exact(tmp_path, monkeypatch):
    """384 updates by the first checkpoint, 384 = 76 x 5 + 4: the resume starts mid-cycle."""
    delayed = [*TINY, "agent.actor_delay=5"]
    straight = train_mod.train(make_cfg(delayed), tmp_path / "straight")
    real_save = train_mod.save_atomic

    def save_then_kill(obj, path, **kw):
        real_save(obj, path, **kw)
        if Path(path).name == "checkpoint.pt":
            raise KeyboardInterrupt("killed after the first checkpoint")

    monkeypatch.setattr(train_mod, "save_atomic", save_then_kill)
    with pytest.raises(KeyboardInterrupt):
        train_mod.train(make_cfg(delayed), tmp_path / "resumed")
    monkeypatch.undo()
    ck = load_checkpoint(tmp_path / "resumed" / "checkpoint.pt")
    assert ck["agent"]["n_updates"] % 5 != 0  # mid-cycle
    resumed = train_mod.train(make_cfg([*delayed, "resume=true"]), tmp_path / "resumed")
    assert resumed == {**straight, "wall_s": resumed["wall_s"]}


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize("value", [0, -1, 1.5, True, "2"])
def test_bad_actor_delay_raises_naming_it(value):
    with pytest.raises((ValueError, TypeError), match="actor_delay"):
        SACConfig(actor_delay=value)


@pytest.mark.parametrize("device", ["gpu", "cuda:x"])
def test_bad_device_raises_naming_it(device):
    with pytest.raises(ValueError, match="SACConfig.device"):
        SACConfig(device=device)


@pytest.mark.skipif(HAS_CUDA, reason="this machine has CUDA")
def test_cuda_without_a_device_is_a_config_error_naming_agent_device():
    with pytest.raises(train_mod.ConfigError, match="agent: SACConfig.device"):
        train_mod.build_configs(make_cfg(["agent.device=cuda"]))


# ------------------------------------------------------------------ CUDA (where present)
@pytest.mark.skipif(not HAS_CUDA, reason="no CUDA device")
def test_cuda_critic_step_matches_cpu():
    """Same seed, same weights (built on the CPU), same batch: the critic step (no noise at
    gamma = 0) agrees to 1e-4 relative; the kernels differ, so not bit for bit."""
    cpu = SAC(OBS, ACT, SACConfig(seed=4, **DEFAULT_NETS))
    gpu = SAC(OBS, ACT, SACConfig(seed=4, device="cuda", **DEFAULT_NETS))
    assert torch.equal(cpu.critic_flat, gpu.critic_flat.cpu())
    batch = batches(random_buffer(), 1)[0]
    info_c = cpu.update(batch)
    info_g = gpu.update(type(batch)(*(t.cuda() for t in batch)))
    assert info_g["critic_loss"] == pytest.approx(info_c["critic_loss"], rel=1e-4)
    torch.testing.assert_close(gpu.critic_flat.cpu(), cpu.critic_flat, rtol=1e-4, atol=1e-6)
    assert gpu.act(np.zeros((3, OBS), np.float32)).shape == (3, ACT)


@pytest.mark.skipif(not HAS_CUDA, reason="no CUDA device")
def test_training_runs_with_the_updates_on_cuda(tmp_path):
    out = train_mod.train(make_cfg([*TINY, "agent.device=cuda"]), tmp_path / "run")
    assert np.isfinite(out["reward"]) and out["updates"] > 0
