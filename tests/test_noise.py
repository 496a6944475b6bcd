"""The cost of motor noise (eyesim/noise.py, the ``endpoint_variance`` term of the reward)."""

import numpy as np
import pytest

from eyesim import noise, reward
from eyesim.env import SaccadeConfig, SaccadeTask

# Hand-made pulse-steps of eye3 (motors H, R, L) from primary: about 20 deg and 10 deg
# leftward, 10 deg down (goals (r_y, r_z) deg), none of them an optimum.
PARAMS = {
    "B": np.array([[100.0, 68.0, 44.0], [70.0, 60.0, 60.0], [60.0, 50.0, 50.0]]),
    "D": np.array([[14.2, -0.3, 0.6], [7.0, 0.0, 0.0], [0.0, 6.0, 5.0]]),
    "k": np.array([[17.0, 22.0, 17.0], [15.0, 12.0, 12.0], [10.0, 10.0, 12.0]]),
}
GOALS = np.array([[0.0, 20.0], [0.0, 10.0], [10.0, 0.0]])


def _task(horizon_s: float = SaccadeConfig.horizon_s, **noise_keys) -> SaccadeTask:
    noise_keys.setdefault("noise_method", "mc")
    w = reward.RewardWeights(extra={noise.NAME: 1.0}, **noise_keys)
    return SaccadeTask(SaccadeConfig(weights=w, nthread=1, horizon_s=horizon_s))


def _cost(task: SaccadeTask, rows=slice(None)) -> np.ndarray:
    p = {k: v[rows] for k, v in PARAMS.items()}
    n = len(p["B"])
    res = task.run(p, np.tile([1.0, 0, 0, 0], (n, 1)), np.zeros((n, 3)),
                   np.tile(task.primary_deg, (n, 1)), GOALS[rows])
    assert not res.diverged.any()
    return res.costs[noise.NAME]


def test_zero_noise_gives_zero_cost():
    cost = _cost(_task(noise_signal_fraction=0.0, noise_constant_deg=0.0, noise_copies=4))
    assert np.all(cost == 0.0)  # K identical simulations: the same endpoint bit for bit


def test_cost_grows_with_each_noise_level():
    base = {"noise_copies": 8}
    sdn = [_cost(_task(noise_signal_fraction=s, noise_constant_deg=0.0, **base))
           for s in (0.05, 0.1)]
    const = [_cost(_task(noise_signal_fraction=0.0, noise_constant_deg=c, **base))
             for c in (0.3, 0.6)]
    for small, large in (sdn, const):
        assert np.all(small > 0) and np.all(large > small)
        # the same draws scaled by 2: small noise moves the endpoint nearly linearly, so the
        # variance about 4x (the plant's nonlinearity over a fraction of a degree: +-10 %)
        np.testing.assert_allclose(large / small, 4.0, rtol=0.1)


def test_same_seed_same_cost_other_seed_other_cost():
    a = _cost(_task(noise_copies=6, noise_seed=3))
    b = _cost(_task(noise_copies=6, noise_seed=3))
    c = _cost(_task(noise_copies=6, noise_seed=4))
    np.testing.assert_array_equal(a, b)
    assert np.all(a != c)


@pytest.mark.parametrize("method", ["linear", "static", "mc"])
def test_batched_equals_one_at_a_time(method):
    task = _task(noise_copies=6, noise_method=method)
    batch = _cost(task)
    alone = np.concatenate([_cost(task, slice(i, i + 1)) for i in range(len(GOALS))])
    # each saccade is its own MuJoCo rollout and its noise does not depend on the batch, so the
    # values agree to rounding; a tolerance, not equality, in case a numpy kernel orders a
    # reduction differently for another array size
    np.testing.assert_allclose(batch, alone, rtol=1e-9, atol=0.0)


def test_estimate_converges_to_large_k_within_its_stated_error():
    """The K-copy estimate's relative SD is at most sqrt(2 / (K - 1)) (Gaussian endpoints:
    the sample variance's SD is sqrt(2/(K-1)) of the variance per component): each seed's
    estimate lies within 3 of those of the K = 256 reference, and the mean error shrinks."""
    rows = slice(0, 2)
    ref = _cost(_task(noise_copies=256, noise_seed=99), rows)
    err = {}
    for k in (8, 64):
        est = np.array([_cost(_task(noise_copies=k, noise_seed=s), rows) for s in range(3)])
        bound = 3 * np.sqrt(2 / (k - 1)) + 3 * np.sqrt(2 / 255)  # both estimates' errors
        rel = np.abs(est / ref - 1)
        assert np.all(rel < bound), (k, rel, bound)
        err[k] = rel.mean()
    assert err[64] < err[8]


@pytest.mark.parametrize("method", ["linear", "static", "mc"])
def test_zero_noise_gives_zero_cost_either_way(method):
    task = _task(noise_signal_fraction=0.0, noise_constant_deg=0.0, noise_copies=2,
                 noise_method=method)
    assert np.all(_cost(task) == 0.0)


@pytest.mark.slow
def test_linear_estimate_matches_monte_carlo():
    """The linearised variance (3 simulations a saccade) against K = 256 noisy copies: within
    the Monte-Carlo reference's own 3-sigma error, sqrt(2/255) per unit, plus 5 % for what the
    linearisation neglects (docs/noise.md measures both on optima and random actions)."""
    lin = _cost(_task(noise_method="linear"))
    ref = _cost(_task(noise_method="mc", noise_copies=256, noise_seed=7))
    np.testing.assert_allclose(lin, ref, rtol=3 * np.sqrt(2 / 255) + 0.05)
    # each noise alone, too: the closed-form offset variance has both terms right
    for keys in ({"noise_constant_deg": 0.0}, {"noise_signal_fraction": 0.0}):
        lin = _cost(_task(noise_method="linear", **keys))
        ref = _cost(_task(noise_method="mc", noise_copies=256, noise_seed=7, **keys))
        np.testing.assert_allclose(lin, ref, rtol=3 * np.sqrt(2 / 255) + 0.05)


@pytest.mark.parametrize("horizon_s", [0.8, 1.6])
def test_static_estimate_matches_monte_carlo_and_the_simulated_gain(horizon_s):
    """The static gain (M + 1 equilibria, no simulation) against K = 256 noisy copies, within
    the reference's 3-sigma error plus 10 % for the unfinished settling the static gain
    neglects (the 10 deg vertical saccade settles with eye3's 198 ms vertical time constant,
    so at 0.8 s a few percent of a late offset is still to come); at 1.6 s every offset has
    settled, and the static gain is the simulated one's (:func:`noise.linear_variance`) to
    1 %, what the linearisation itself leaves (a 0.5 deg step at another time)."""
    ref = _cost(_task(noise_method="mc", noise_copies=256, noise_seed=7, horizon_s=horizon_s))
    static = _cost(_task(noise_method="static", horizon_s=horizon_s))
    np.testing.assert_allclose(static, ref, rtol=3 * np.sqrt(2 / 255) + 0.10)
    if horizon_s == 1.6:
        linear = _cost(_task(noise_method="linear", horizon_s=horizon_s))
        np.testing.assert_allclose(static, linear, rtol=0.01)


def test_static_estimate_falls_back_to_the_simulated_gain_where_the_solver_fails(monkeypatch):
    task = _task(noise_method="static")
    solve = task.rollout.rest_quat

    def failing_first_saccade(u, *args, **kw):  # 4 equilibria a saccade; the first 4 fail
        quat, ok = solve(u, *args, **kw)
        ok[:4] = False
        return quat, ok

    monkeypatch.setattr(task.rollout, "rest_quat", failing_first_saccade)
    mixed = _cost(task)
    linear = _cost(_task(noise_method="linear"))
    static = _cost(_task(noise_method="static"))
    # the failed saccade gets the simulated gain, the others keep the static one; computed in
    # batches of other sizes, so to rounding (as test_batched_equals_one_at_a_time)
    np.testing.assert_allclose(mixed[0], linear[0], rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(mixed[1:], static[1:], rtol=1e-9, atol=0.0)
    assert abs(static[0] / linear[0] - 1) > 1e-6  # the two gains differ, so the check can fail


def test_context_without_copies_is_a_clear_error():
    ctx = reward.SaccadeContext(trajectory=None, goal=None, u0_deg=None, B=None, D_deg=None,
                                k=None, t_d=None, t_energy=None)
    with pytest.raises(ValueError, match="endpoint_variance.*noisy copies"):
        reward.COSTS[noise.NAME](ctx)


@pytest.mark.parametrize("key,bad", [("noise_copies", 1), ("noise_copies", 2.5),
                                     ("noise_signal_fraction", -0.1),
                                     ("noise_constant_deg", float("nan")),
                                     ("noise_bin_s", 0.0), ("noise_seed", -1),
                                     ("noise_method", "exact")])
def test_bad_noise_key_names_it(key, bad):
    with pytest.raises(ValueError, match=key):
        reward.RewardWeights(**{key: bad})


def test_paper_reward_has_no_noise_term():
    assert noise.NAME not in reward.Reward.from_weights(reward.RewardWeights()).weights
    w = reward.RewardWeights(extra={noise.NAME: 0.5})
    assert reward.Reward.from_weights(w).weights[noise.NAME] == 0.5


@pytest.mark.parametrize("argv", [["estimate", "--copies", "1"], ["estimate", "--ref-copies", "1"],
                                  ["optimum", "--budget", "0"]])
def test_bench_bad_argument_exits_2(argv, capsys):
    from bench import noise_optimum
    assert noise_optimum.main(argv) == 2
    assert "must be >=" in capsys.readouterr().err


def test_relative_cost_is_the_variance_over_the_squared_amplitude():
    """relative_endpoint_variance: the same variance, divided by the squared intended amplitude
    (start to goal, deg; at least noise.MIN_AMPLITUDE_DEG), in the same computation."""
    w = reward.RewardWeights(extra={noise.NAME: 1.0, noise.RELATIVE_NAME: 1.0},
                             noise_method="static")
    task = SaccadeTask(SaccadeConfig(weights=w, nthread=1))
    n = len(PARAMS["B"])
    res = task.run(PARAMS, np.tile([1.0, 0, 0, 0], (n, 1)), np.zeros((n, 3)),
                   np.tile(task.primary_deg, (n, 1)), GOALS)
    amp = np.linalg.norm(GOALS, axis=1)  # deg, from primary: the start is 0
    assert np.all(amp > noise.MIN_AMPLITUDE_DEG)
    v = res.costs[noise.NAME]
    assert np.all(v > 0)
    np.testing.assert_allclose(res.costs[noise.RELATIVE_NAME], v / amp ** 2, rtol=1e-12)
    # a saccade to where the eye is divides by the floor, not by 0
    got = reward.relative_variance_cost(np.array([0.5, 0.5]), np.zeros((2, 3)),
                                        np.radians([[0.0, 0.0], [0.0, 20.0]]))
    np.testing.assert_allclose(got, [0.5 / noise.MIN_AMPLITUDE_DEG ** 2, 0.5 / 400.0])


def test_relative_noise_fit_composes_and_bounds_its_weight():
    """conf/fit_relative_noise.yaml composes, and bench.ioc reads its weight's bounds."""
    from agents.fit import CONF_DIR
    from bench.ioc import fit_bounds

    b = fit_bounds(CONF_DIR, ["accuracy", noise.RELATIVE_NAME])
    assert np.isnan(b[0]).all() and b[1].tolist() == [0.1, 1000.0]
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR.resolve()), version_base=None):
        cfg = compose("fit_relative_noise")
    assert cfg.reward.extra[noise.RELATIVE_NAME] == 0.1


@pytest.mark.parametrize("method", ["static", "linear"])
def test_the_two_sources_add_up_to_the_whole_noise(method):
    """endpoint_variance_signal + endpoint_variance_constant == endpoint_variance for the
    closed-form estimators (independent sources: their variances add), each part is its level
    squared times the same function of the saccade (so a weight on it is a level), and the
    relative parts are the parts over A^2. "static": same process, same gains, so the
    tolerance is the summation order's round-off; "linear" steps each motor at the mean time
    its offset accumulates, which depends on the mix of the sources, so its parts add up only
    to within that time's effect on the gain (measured 5e-4 here; 2e-3 allowed)."""
    names = [noise.NAME, *noise.SOURCE_COSTS]
    def run(**levels):
        w = reward.RewardWeights(extra={c: 1.0 for c in names}, noise_method=method, **levels)
        task = SaccadeTask(SaccadeConfig(weights=w, nthread=1))
        n = len(PARAMS["B"])
        return task.run(PARAMS, np.tile([1.0, 0, 0, 0], (n, 1)), np.zeros((n, 3)),
                        np.tile(task.primary_deg, (n, 1)), GOALS).costs
    c = run()
    s, k = c[f"{noise.NAME}_signal"], c[f"{noise.NAME}_constant"]
    assert np.all(s > 0) and np.all(k > 0)
    np.testing.assert_allclose(s + k, c[noise.NAME], rtol=1e-12 if method == "static" else 2e-3)
    amp = np.linalg.norm(GOALS, axis=1)
    for src in noise.SOURCES:
        np.testing.assert_allclose(c[f"{noise.RELATIVE_NAME}_{src}"],
                                   c[f"{noise.NAME}_{src}"] / amp ** 2, rtol=1e-12)
    # doubling one level quadruples its part and leaves the other's
    d = run(noise_signal_fraction=2 * noise.MotorNoise.signal_fraction)
    np.testing.assert_allclose(d[f"{noise.NAME}_signal"], 4 * s, rtol=1e-12)
    np.testing.assert_allclose(d[f"{noise.NAME}_constant"], k, rtol=1e-12)


def test_a_source_cost_without_its_variance_is_an_error():
    ctx = reward.SaccadeContext(trajectory=None, goal=np.zeros((1, 2)), u0_deg=None, B=None,
                                D_deg=None, k=None, t_d=None, t_energy=None, metrics={})
    with pytest.raises(ValueError, match="constant noise alone"):
        reward.COSTS[f"{noise.RELATIVE_NAME}_constant"](ctx)
    with pytest.raises(ValueError, match="must be one of"):
        noise.source_noise(noise.MotorNoise(), "thermal")


def test_noise_sources_fit_composes_and_bounds_its_weights():
    from hydra import compose, initialize_config_dir

    from agents.fit import CONF_DIR
    from bench.ioc import fit_bounds

    costs = list(noise.SOURCE_COSTS)  # the absolute two, then the relative two
    assert fit_bounds(CONF_DIR, costs).tolist() == [[1e-4, 10.0]] * 2 + [[0.001, 1000.0]] * 2
    with initialize_config_dir(config_dir=str(CONF_DIR.resolve()), version_base=None):
        cfg = compose("fit_noise_sources", return_hydra_config=True)
    # trial 0 and the composed reward: every part at its bound's floor
    assert [cfg.reward.extra[c] for c in costs] == [1e-4, 1e-4, 0.001, 0.001]
    base = cfg.hydra.sweeper.baseline
    assert [base[f"reward.extra.{c}"] for c in costs] == [1e-4, 1e-4, 0.001, 0.001]
