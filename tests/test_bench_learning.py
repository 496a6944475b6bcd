"""bench/learning.py's pulse-noise sharpness against an independent computation."""

from __future__ import annotations

import numpy as np
import pytest

from bench import learning
from eyesim import optimal, testsets
from eyesim.env import SaccadeConfig, SaccadeTask


@pytest.fixture(scope="module")
def task():
    t = SaccadeTask(SaccadeConfig(nthread=1))
    yield t
    t.rollout.close()


def test_pulse_noise_reward_is_the_plain_reward_without_noise_and_keeps_d(task, monkeypatch):
    stick = optimal.primary_set(testsets.FIG7_GOALS[:3], "fig7")
    action = np.random.default_rng(0).uniform(-0.5, 0.5, (len(stick), task.act_dim))
    plain = stick.step(task, action).reward.mean()
    assert learning.pulse_noise_reward(task, stick, action, 0.0, k=2) == pytest.approx(plain)
    seen = []
    real_step = optimal.SaccadeSet.step

    def spy(self, task_, act):
        seen.append(np.asarray(act).copy())
        return real_step(self, task_, act)

    monkeypatch.setattr(optimal.SaccadeSet, "step", spy)
    noisy = learning.pulse_noise_reward(task, stick, action, 0.3, k=4)
    moved = seen[-1] - np.repeat(action, 4, axis=0)
    assert np.allclose(moved[:, 1::3], 0.0, atol=1e-6)  # D of every motor untouched
    assert np.abs(moved[:, 0::3]).mean() > 0.05 and np.abs(moved[:, 2::3]).mean() > 0.05
    assert noisy != pytest.approx(plain)


def test_reward_gradient_is_the_central_difference_of_the_critic_target(task):
    stick = optimal.primary_set(testsets.FIG7_GOALS[:2], "fig7")
    action = np.random.default_rng(1).uniform(-0.5, 0.5, (len(stick), task.act_dim))
    action[0, 4] = 0.995  # a step that would leave [-1, 1] is cut at the bound
    g = learning.reward_gradient(task, stick, action, h=0.01)
    assert g.shape == action.shape

    def target(a):
        return -np.log(-stick.step(task, a).reward + 0.01)

    for i, j in ((0, 0), (1, 5), (0, 4)):
        hi, lo = action.copy(), action.copy()
        hi[i, j] = min(hi[i, j] + 0.01, 1.0)
        lo[i, j] -= 0.01
        assert g[i, j] == pytest.approx((target(hi)[i] - target(lo)[i]) / (hi[i, j] - lo[i, j]),
                                        rel=1e-9, abs=1e-9)


def test_q_gradient_is_the_gradient_of_the_min_of_the_twin_critics():
    from agents.sac import SAC, SACConfig

    agent = SAC(3, 2, SACConfig(seed=2, critic_activation="silu"))
    rng = np.random.default_rng(0)
    obs, act = rng.uniform(-1, 1, (6, 3)), rng.uniform(-0.9, 0.9, (6, 2))
    g = agent.q_gradient(obs, act)
    h = 1e-3
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        diff = (np.minimum(*agent.q_values(obs, act + e))
                - np.minimum(*agent.q_values(obs, act - e))) / (2 * h)
        np.testing.assert_allclose(g[:, j], diff, rtol=2e-2, atol=2e-3)


def test_the_yardstick_optimum_is_searched_on_the_runs_plant():
    """A plant (or env.*) override reaches the optimum's task, not only the training runs, and
    names its cache apart; learner overrides do not change the task."""
    from bench.learning import base_config, task_overrides

    over = ["plant=eye3v", "agent.actor_delay=1", "env.pulse=gamma4", "+train.x=1"]
    assert task_overrides(over) == ["plant=eye3v", "env.pulse=gamma4"]
    eye3v = base_config("human_eye3v", over)
    assert eye3v.plant == "eye3v" and eye3v.pulse == "gamma4"
    assert base_config(None, ["agent.actor_delay=2"]) == base_config(None)
    assert base_config("human_eye3v").plant != "eye3v"


def test_score_run_measures_a_finished_run_against_the_yardstick(short_run, tmp_path):
    """--score: a finished run's checkpoint on the yardstick, its gap the optimum's reward
    less its policy's at the optimum's horizon; another reward or an unfinished run refused."""
    import shutil
    from dataclasses import replace

    from agents.runs import load_run

    run = load_run(short_run)
    stick = optimal.primary_set([(10.0, 0.0), (0.0, -6.0)], "p")
    score_task = SaccadeTask(replace(run.env_config, horizon_s=1.6, nthread=1))
    try:
        a_pol = run.policy()(stick.observation(score_task))
        r_pol = stick.step(score_task, a_pol).reward
        # a made-up "optimum": the policy's action with another final angle D on motor 0
        a_opt = np.array(a_pol, dtype=float)
        a_opt[:, 1] = np.clip(a_opt[:, 1] + 0.3, -1, 1)
        r_opt = stick.step(score_task, a_opt).reward
        params = score_task.action_to_params(a_opt)[0]
    finally:
        score_task.rollout.close()
    row = learning.score_run(short_run, stick, r_opt, params, 1.6, None)
    assert row["preset"] == short_run.name and row["episodes"] == run.episodes
    assert row["gap"] == pytest.approx(float(np.mean(r_opt - r_pol)), rel=1e-9, abs=1e-12)
    assert np.isfinite(row["q_opt"]) and np.isfinite(row["sharp_pol_0.1"])
    with pytest.raises(ValueError, match="weights"):
        learning.score_run(short_run, stick, r_opt, params, 1.6, "human")
    unfinished = tmp_path / "unfinished"
    shutil.copytree(short_run, unfinished)
    (unfinished / "train_summary.json").unlink()
    with pytest.raises(ValueError, match="not finished"):
        learning.score_run(unfinished, stick, r_opt, params, 1.6, None)


def test_score_refuses_a_missing_run_before_any_search(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("sys.argv", ["bench.learning", "--out", str(tmp_path),
                                     "--score", str(tmp_path / "nope")])
    with pytest.raises(SystemExit):
        learning.main()
    assert "is not a directory" in capsys.readouterr().err
    assert not list(tmp_path.glob("optimum_*"))  # nothing searched
