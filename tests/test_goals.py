"""Goal samplers (eyesim.goals): the training mixture's amplitudes and its default's identity."""

import numpy as np
import pytest

from eyesim.env import SaccadeConfig
from eyesim.goals import LogAmplitudeGoals, MixedGoals, UniformGoals, training_goals


def _amplitudes(sampler, n=4000, seed=0, start=(0.0, 0.0)):
    rng = np.random.default_rng(seed)
    start = np.asarray(start)
    goals = np.array([sampler.draw(rng, start) for _ in range(n)])
    return goals, np.hypot(*(goals - start).T)


def test_log_amplitude_goals_are_log_uniform_and_in_range():
    sampler = LogAmplitudeGoals(range_deg=40.0, min_amplitude_deg=2.0, max_amplitude_deg=20.0)
    goals, amp = _amplitudes(sampler)
    assert np.all(np.abs(goals) <= 40.0)
    assert amp.min() >= 2.0 and amp.max() <= 20.0
    # log-uniform: each decade-half [2, 2 sqrt 10) and [2 sqrt 10, 20] holds half the draws;
    # 4000 draws give a binomial standard error of 0.8 %, so 4 % is five of them
    assert abs(np.mean(amp < 2.0 * np.sqrt(10.0)) - 0.5) < 0.04


def test_log_amplitude_goals_stay_in_range_from_an_eccentric_start():
    sampler = LogAmplitudeGoals(range_deg=40.0, min_amplitude_deg=2.0, max_amplitude_deg=60.0)
    goals, amp = _amplitudes(sampler, n=500, start=(35.0, -35.0))
    assert np.all(np.abs(goals) <= 40.0) and amp.min() >= 2.0


def test_mixture_puts_more_small_goals_than_uniform():
    cfg = SaccadeConfig()
    _, uniform = _amplitudes(UniformGoals.from_config(cfg))
    _, mixed = _amplitudes(training_goals(cfg, 0.5, 2.0))
    assert np.mean(mixed < 5.0) > 5 * np.mean(uniform < 5.0)
    assert mixed.min() >= 2.0 and mixed.max() <= cfg.max_amplitude_deg


def test_zero_fraction_is_the_uniform_sampler_itself():
    cfg = SaccadeConfig()
    assert training_goals(cfg, 0.0) == UniformGoals.from_config(cfg)
    a, _ = _amplitudes(training_goals(cfg, 0.0), n=50, seed=3)
    b, _ = _amplitudes(UniformGoals.from_config(cfg), n=50, seed=3)
    np.testing.assert_array_equal(a, b)  # same generator, same draws, one process


def test_fraction_one_draws_only_the_second_sampler():
    cfg = SaccadeConfig()
    second = LogAmplitudeGoals(40.0, 2.0, 4.0)
    _, amp = _amplitudes(MixedGoals(UniformGoals.from_config(cfg), second, 1.0), n=200)
    assert amp.max() <= 4.0


@pytest.mark.parametrize("bad", [dict(min_amplitude_deg=0.0), dict(min_amplitude_deg=70.0)])
def test_bad_amplitudes_are_refused(bad):
    with pytest.raises(ValueError, match="min_amplitude_deg"):
        LogAmplitudeGoals(**bad)


def test_bad_fraction_is_refused():
    with pytest.raises(ValueError, match="fraction"):
        MixedGoals(UniformGoals(), LogAmplitudeGoals(), 1.5)
