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
