"""Defects of issue 12, each pinned by a test: overrides, recorder model, losses, files, loads."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.sac import SAC, NonFiniteLossError, ReplayBuffer
from eyesim import evaluate, recording, testsets
from eyesim.env import SaccadeBatch, SaccadeConfig, SaccadeTask, SaccadeVectorEnv
from eyesim.plant import MODEL_PATH, ModelLoadError, load_model

ROOT = Path(__file__).resolve().parent.parent
ROD_H_POS = 'name="rod_H" mocap="true" childclass="eye3" pos="-0.323 0 0"'
MOVED_ROD_H = 'name="rod_H" mocap="true" childclass="eye3" pos="-0.300 0 0"'


def _model_file(tmp_path: Path, edit) -> Path:
    path = tmp_path / "eye_variant.xml"
    text = MODEL_PATH.read_text()
    edited = edit(text)
    assert edited != text, "the edit did not change the model (has the MJCF changed?)"
    path.write_text(edited)
    return path


def test_vector_env_applies_overrides_to_a_config():
    env = SaccadeVectorEnv(num_envs=2, config=SaccadeConfig(), horizon_s=0.3, nthread=1)
    try:
        assert env.config.horizon_s == 0.3
        assert env.task.steps == round(0.3 / env.task.dt)
    finally:
        env.close()


def test_goal_draw_that_cannot_succeed_raises_naming_the_config():
    cfg = SaccadeConfig(goal_range_deg=1.0, min_amplitude_deg=20.0, nthread=1)
    task = SaccadeTask(cfg)
    try:
        batch = SaccadeBatch(task, 1)
        batch.seed(0)
        with pytest.raises(ValueError, match="min_amplitude_deg=20.0"):
            batch.draw_goals(0)
    finally:
        task.rollout.close()


def test_load_model_names_every_missing_part(tmp_path):
    def edit(text):
        text = text.replace('<tendonpos name="len_SO" tendon="SO"/>', "")
        text = text.replace('<framequat name="eye_quat" objtype="body" objname="eyeball"/>', "")
        return text.replace('name="rod_L" mocap="true"', 'name="rod_X" mocap="true"')

    with pytest.raises(ModelLoadError) as info:
        load_model(_model_file(tmp_path, edit))
    msg = str(info.value)
    for name in ("tendonpos sensor of string 'SO'", "eye_quat", "rod_L"):
        assert name in msg
    assert "rod_X" not in msg


def _geometry_spy(monkeypatch) -> list[float]:
    """x position of rod_H in every model the recorder draws."""
    seen = []
    original = recording.SceneGeometry.from_model.__func__

    def spy(cls, model):
        seen.append(float(model.body_pos[model.body("rod_H").id][0]))
        return original(cls, model)

    monkeypatch.setattr(recording.SceneGeometry, "from_model", classmethod(spy))
    return seen


def test_evaluation_recording_draws_the_tasks_model(tmp_path, monkeypatch):
    path = _model_file(tmp_path, lambda t: t.replace(ROD_H_POS, MOVED_ROD_H))
    task = SaccadeTask(SaccadeConfig(model_path=str(path), nthread=1))
    try:
        res, _ = testsets.from_primary(lambda o: np.zeros((len(o), 9)), task,
                                       testsets.FIG7_GOALS[:2])
        seen = _geometry_spy(monkeypatch)
        assert evaluate._record(tmp_path / "s.rrd", res, task, 2, 4)
    finally:
        task.rollout.close()
    assert seen and all(x == pytest.approx(-0.300) for x in seen)


def _tiny_cfg(overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=[
            "train.episodes=64", "train.batch_envs=64", "train.eval_every=64",
            "train.eval_chains=2", "train.eval_saccades=2", "train.random_episodes=64",
            "train.progress=false", "eval.enabled=false", "env.nthread=1", *overrides])


def test_training_recording_draws_the_tasks_model_and_summary_is_strict(tmp_path,
                                                                        monkeypatch):
    from agents import train as train_mod

    path = _model_file(tmp_path, lambda t: t.replace(ROD_H_POS, MOVED_ROD_H))
    # no update (0 per saccade), so the losses of the summary are NaN (a learning_starts
    # past the budget, as before, is refused since issue 27: the run would learn nothing)
    cfg = _tiny_cfg([f"env.model_path={path}", "record.enabled=true",
                     "train.updates_per_saccade=0", "train.learning_starts=64"])
    seen = _geometry_spy(monkeypatch)
    run = tmp_path / "run"
    train_mod.train(cfg, run)
    assert seen and all(x == pytest.approx(-0.300) for x in seen)
    text = (run / "train_summary.json").read_text()
    assert "NaN" not in text
    summary = json.loads(text)
    assert summary["critic_loss"] is None and "profile_s" in summary


def test_learning_curve_closes_metrics_file(tmp_path):
    from agents import train as train_mod

    (tmp_path / "metrics.csv").write_text("episodes,wall_s,accuracy_error_deg,reward\n"
                                          "0,0.1,5.0,-1.0\n64,1.0,4.0,-0.9\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train_mod.plot_learning_curve(tmp_path)
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


def _agent_and_batch():
    obs_dim, act_dim = 4, 3
    agent = SAC(obs_dim, act_dim)
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(256, obs_dim, act_dim)
    buf.add_batch(rng.uniform(-1, 1, (256, obs_dim)), rng.uniform(-1, 1, (256, act_dim)),
                  rng.normal(0, 0.1, 256), rng.uniform(-1, 1, (256, obs_dim)), np.ones(256))
    return agent, buf.sample(64, agent.generator)


def _params(module) -> dict:
    return {k: v.clone() for k, v in module.state_dict().items()}


def test_nonfinite_critic_loss_steps_nothing():
    agent, batch = _agent_and_batch()
    batch.rew[0] = float("nan")
    critic, actor = _params(agent.critic1), _params(agent.actor)
    with pytest.raises(NonFiniteLossError) as info:
        agent.update(batch)
    assert info.value.loss == "critic_loss" and info.value.stepped == ()
    assert all(torch.equal(v, critic[k]) for k, v in agent.critic1.state_dict().items())
    assert all(torch.equal(v, actor[k]) for k, v in agent.actor.state_dict().items())


def test_nonfinite_actor_loss_says_the_critic_has_stepped(monkeypatch):
    agent, batch = _agent_and_batch()
    for _ in range(agent.config.actor_delay - 1):  # the updates before the actor's turn
        agent.update(batch)
    done = agent.n_updates
    critic, actor = _params(agent.critic1), _params(agent.actor)
    log_alpha = agent.log_alpha
    sample = agent.actor.sample

    def nan_logp(obs, generator=None):
        a, logp = sample(obs, generator)
        return a, logp * float("nan")

    monkeypatch.setattr(agent.actor, "sample", nan_logp)
    with pytest.raises(NonFiniteLossError, match=re.escape("already stepped: critic")) as info:
        agent.update(batch)
    assert info.value.loss == "actor_loss" and info.value.stepped == ("critic",)
    assert not all(torch.equal(v, critic[k]) for k, v in agent.critic1.state_dict().items())
    assert all(torch.equal(v, actor[k]) for k, v in agent.actor.state_dict().items())
    assert agent.log_alpha == log_alpha and agent.n_updates == done


def test_readme_cites_the_paper_by_its_title():
    head = (ROOT / "README.md").read_text()[:1500]
    title = ("Learning open-loop saccadic control of a 3D biomimetic eye using the actor-critic "
             "algorithm")
    assert title in " ".join(head.split())
    assert "Pimentel" not in head
