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
