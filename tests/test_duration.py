"""Movement-based duration (speed threshold) and the `reward.duration` / `env.pulse` choices."""

from __future__ import annotations

import numpy as np
import pytest

from eyesim import metrics, reward
from eyesim.env import SaccadeConfig, SaccadeVectorEnv

T = np.linspace(0.0, 0.4, 4001)  # 0.1 ms grid


def triangle(on, off, peak, t=T):
    """Speed rising linearly from 0 at ``on`` to ``peak`` and back to 0 at ``off``."""
    mid = 0.5 * (on + off)
    return peak * np.clip(np.minimum((t - on) / (mid - on), (off - t) / (off - mid)), 0, None)


def test_onset_offset_of_a_known_profile():
    # crossing 30 deg/s of a 300 deg/s triangle from 10 to 60 ms: 10 % of each ramp
    on, off = metrics.movement_times(T, triangle(0.010, 0.060, 300.0), 30.0)
    assert on == pytest.approx(0.0125, abs=1e-9)
    assert off == pytest.approx(0.0575, abs=1e-9)
    assert metrics.movement_duration(T, triangle(0.010, 0.060, 300.0), 30.0) == \
        pytest.approx(0.045, abs=1e-9)


def test_return_movement_after_an_overshoot_counts():
    """Main movement 10-60 ms, then a glissade back 80-120 ms: the offset is the last one."""
    s = triangle(0.010, 0.060, 300.0) + triangle(0.080, 0.120, 100.0)
    on, off = metrics.movement_times(T, s, 30.0)
    assert on == pytest.approx(0.0125, abs=1e-9)
    assert off == pytest.approx(0.120 - 0.3 * 0.020, abs=1e-9)


def test_no_movement_edges_and_batches():
    s = np.stack([np.full_like(T, 5.0), triangle(0.010, 0.060, 300.0), np.full_like(T, 50.0),
                  np.where(T > 0.3, 40.0, 0.0)])
    on, off = metrics.movement_times(T, s, 30.0)
    assert np.isnan(on[0]) and np.isnan(off[0])
    assert on[2] == 0.0 and off[2] == T[-1]  # above the whole time
    assert off[3] == T[-1]  # still moving at the end
    d = metrics.movement_duration(T, s, 30.0)
    assert d[0] == 0.0 and d[1] == pytest.approx(0.045, abs=1e-9)
    assert np.isnan(metrics.movement_duration(T, np.full_like(T, np.nan), 30.0))


def test_reward_duration_choice_is_validated():
    assert reward.RewardWeights().duration == "settling"
    reward.RewardWeights(duration="movement", duration_threshold_deg_s=20.0)
    with pytest.raises(ValueError, match="duration must be one of"):
        reward.RewardWeights(duration="settle")
    with pytest.raises(ValueError, match="duration_threshold_deg_s"):
        reward.RewardWeights(duration_threshold_deg_s=0.0)
    with pytest.raises(ValueError, match="pulse must be one of"):
        SaccadeConfig(pulse="square")


def test_env_uses_the_chosen_duration_and_pulse():
    a = np.random.default_rng(1).uniform(-1, 1, (6, 9))
    out = {}
    for key, cfg in {"paper": {}, "movement": {"weights": {"duration": "movement"}},
                     "gamma4": {"pulse": "gamma4"}}.items():
        env = SaccadeVectorEnv(6, config={**cfg, "nthread": 1})
        env.reset(seed=0)
        _, r, *_, info = env.step(a)
        out[key] = (r, info)
        env.close()
    r0, i0 = out["paper"]
    r1, i1 = out["movement"]
    # same simulation, the duration cost now from the movement duration (exact: the weights
    # differ, the simulation and its metrics are the same computation in one process)
    np.testing.assert_array_equal(i0["movement_duration_s"], i1["movement_duration_s"])
    # the env applies the same function to the same numbers, perhaps in row chunks: equal up to
    # a last-ulp difference of a vectorised libm loop; 1e-12 is thousands of ulp
    np.testing.assert_allclose(i1["cost_duration"],
                               reward.duration_cost(i1["movement_duration_s"]), rtol=1e-12)
    np.testing.assert_allclose(i0["cost_duration"],
                               reward.duration_cost(i0["settling_time_s"]), rtol=1e-12)
    assert np.all(np.isfinite(r1))
    assert not np.allclose(out["gamma4"][1]["peak_velocity_deg_s"], i0["peak_velocity_deg_s"])
