"""The reward under the learner's own action noise (eyesim/smoothing.py) and the policy against
its optimum there (bench/noise_floor.py)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from eyesim import fit
from eyesim.env import SaccadeConfig, SaccadeTask
from eyesim.optimal import optimise_many
from eyesim.smoothing import SmoothedTask, noise_draws, perturb

TINY = dict(primary_goals=((0.0, 5.0), (-2.0, 0.0)), eccentric=(), fig11_vertical=(0.0,))


@pytest.fixture(scope="module")
def task():
    t = SaccadeTask(replace(SaccadeConfig(), horizon_s=0.8, nthread=1))
    yield t
    t.rollout.close()


@pytest.fixture(scope="module")
def tiny(task):
    return fit.figure_set(task, **TINY)


def _actions(n: int, dim: int) -> np.ndarray:
    return np.random.default_rng(3).uniform(-0.9, 0.9, (n, dim))


def test_draws_come_in_antithetic_pairs_and_are_fixed_by_their_seed():
    xi = noise_draws(6, 9, seed=4)
    assert xi.shape == (6, 9)
    np.testing.assert_array_equal(xi[1::2], -xi[0::2])
    np.testing.assert_array_equal(xi, noise_draws(6, 9, seed=4))
    assert not np.array_equal(xi, noise_draws(6, 9, seed=5))
    for bad in (0, 1, 3):
        with pytest.raises(ValueError, match="even"):
            noise_draws(bad, 9)


def test_noise_is_added_before_the_squash():
    a = np.array([[0.0, 0.5, 1.0]])
    xi = np.array([[1.0, 1.0, 1.0]])
    out = perturb(a, 0.1, xi)[0, 0]
    np.testing.assert_allclose(out[:2], np.tanh(np.arctanh(a[0, :2]) + 0.1), rtol=1e-12)
    assert 1.0 - 1e-6 <= out[2] <= 1.0  # a bound barely moves


def test_smoothed_reward_is_the_mean_over_the_noisy_copies(task, tiny):
    a = _actions(len(tiny), task.act_dim)
    noisy = SmoothedTask(task, sigma=0.05, copies=4, seed=2)
    res = tiny.step(noisy, a)
    plain = tiny.step(task, a)
    # an independent computation: each noisy copy simulated by itself, then averaged. One
    # batch of 5 copies against five batches of one: MuJoCo steps each saccade alone, so only
    # the order of the mean's sum can differ (1e-12 of a reward of order 0.1-10)
    by_hand = np.mean([tiny.step(task, perturb(a, 0.05, xi[None])[0]).reward
                       for xi in noisy.xi], axis=0)
    np.testing.assert_allclose(res.reward, by_hand, rtol=1e-12, atol=1e-12)
    assert not np.allclose(res.reward, plain.reward)  # the noise matters at 0.05
    for k, v in plain.costs.items():  # the rest is the noise-free action's
        np.testing.assert_allclose(res.costs[k], v, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.params["B"], plain.params["B"], rtol=1e-12)


def test_without_noise_the_smoothed_reward_is_the_reward(task, tiny):
    a = _actions(len(tiny), task.act_dim)
    res = tiny.step(SmoothedTask(task, sigma=0.0, copies=2), a)
    # the same saccades in a batch three times the size (see above for the tolerance)
    np.testing.assert_allclose(res.reward, tiny.step(task, a).reward, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("sigma", [-0.1, float("nan"), float("inf")])
def test_smoothed_task_refuses_a_bad_sigma(task, sigma):
    with pytest.raises(ValueError, match="sigma"):
        SmoothedTask(task, sigma)


def test_the_smoothed_optimum_is_searched_like_the_plain_one(task, tiny):
    noisy = SmoothedTask(task, sigma=0.02, copies=2)
    search = fit.FitSearch(cma=replace(fit.FitSearch().cma, budget=24, restarts=0))
    found = fit.optimum(noisy, tiny, search)
    a = np.stack([o.action for o in found])
    # each optimum's reward is its R_sigma, as a fresh evaluation of its action gives it
    np.testing.assert_allclose([o.reward for o in found], tiny.step(noisy, a).reward,
                               rtol=1e-12, atol=1e-12)


def test_a_search_without_the_noise_free_saccade_finds_the_same_optimum(task, tiny):
    noisy = SmoothedTask(task, sigma=0.02, copies=2, seed=1)
    a = _actions(len(tiny), task.act_dim)
    view = tiny.step(noisy.reward_only(), a)  # 2 simulations an action, not 3
    full = tiny.step(noisy, a)
    # the same noisy saccades, averaged in the same order: the same R_sigma
    np.testing.assert_allclose(view.reward, full.reward, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(view.params["D"], full.params["D"])
    search = fit.FitSearch(cma=replace(fit.FitSearch().cma, budget=36, restarts=0))
    found = fit.optimum(noisy, tiny, search, seed=2)  # searches the view, then completes
    starts = list(zip(tiny.quat0, tiny.omega0, tiny.u0_deg, tiny.goal_deg, strict=True))
    before = optimise_many(noisy, starts, search.cma, seeds=[[2, i] for i in range(len(tiny))])
    for o, b in zip(found, before, strict=True):
        # every generation ranked the same rewards, so CMA-ES took the same path
        np.testing.assert_array_equal(o.action, b.action)
        np.testing.assert_array_equal(o.history["best"], b.history["best"])
        assert o.reward == pytest.approx(b.reward, rel=1e-12, abs=1e-12)
        assert o.settled == b.settled and o.n_evaluations == b.n_evaluations
        # and each optimum carries its noise-free saccade, as a search of the full task does
        for k, v in b.metrics.items():
            assert o.metrics[k] == pytest.approx(v, rel=1e-12, abs=1e-12), k
        np.testing.assert_allclose(o.result.trajectory.quat, b.result.trajectory.quat,
                                   rtol=0, atol=1e-12)


def test_bench_smoothed_search_finds_the_same_optimum(capsys):
    from bench import smoothed_search

    assert smoothed_search.main(["--budget", "12", "--nthread", "1"]) == 0  # one generation
    assert "the same optimum on every saccade: yes" in capsys.readouterr().out
    for bad in (["--copies", "3"], ["--sigma", "0"]):
        with pytest.raises(SystemExit) as exc:
            smoothed_search.main(bad)
        assert exc.value.code == 2


@pytest.mark.slow  # a short training run
def test_noise_floor_without_noise_is_the_plain_gap(tmp_path, capsys, short_run):
    from agents.fit import OPTIMA_FILE, load_optima
    from agents.runs import load_run
    from bench import noise_floor

    r = load_run(short_run)
    task = SaccadeTask(replace(r.env_config, horizon_s=0.8))
    try:
        s = fit.figure_set(task)
        own = np.asarray(r.policy()(s.observation(task)))
        other = np.clip(own + 0.3, -1.0, 1.0)
        r_own, r_other = s.step(task, own).reward, s.step(task, other).reward
        h_own, h_other = (fit.result_score(task, s, s.step(task, a))["human_likeness"]
                          for a in (own, other))
    finally:
        task.rollout.close()
    np.savez(tmp_path / OPTIMA_FILE, names=np.array(s.names), actions=other)

    doc, best, _, names = noise_floor.measure(short_run, tmp_path, horizon_s=0.8, sigma=0.0,
                                              copies=2, nthread=1)
    assert names == s.names
    assert doc["gap"] == pytest.approx(float(np.mean(r_other - r_own)), rel=1e-9)
    # without noise R_sigma is R: the best under noise is the better action of the two. Up
    # to the atanh's edge: an action at a bound of the box is simulated 1e-6 inside it, which
    # moves a reward by about 1e-6 of itself
    better = np.maximum(r_own, r_other)
    assert doc["gap_under_noise"] == pytest.approx(float(np.mean(better - r_own)), rel=1e-4)
    assert doc["n_optimum_below_policy_under_noise"] == int(np.sum(r_other < r_own))
    assert np.allclose(doc["optimum_loss_under_noise"], 0.0, atol=1e-4, equal_nan=True)
    np.testing.assert_allclose(best, np.where((r_other > r_own)[:, None], other, own))
    from agents.fit import terms_agree

    t = doc["terms"]  # the terms of both, as the fit's own score computes them
    assert t["score_optimum"] == pytest.approx(h_other["score"], rel=1e-9)
    assert t["score_policy"] == pytest.approx(h_own["score"], rel=1e-9)
    assert {k: r["agree"] for k, r in t["by_term"].items()} == terms_agree(h_own, h_other)
    alone, best, _, _ = noise_floor.measure(short_run, tmp_path, horizon_s=0.8, sigma=0.0,
                                            copies=2, nthread=1, with_policy=False)
    assert alone["gap_under_noise"] == pytest.approx(doc["gap"], rel=1e-4)  # the optimum's
    np.testing.assert_array_equal(best, other)
    assert alone["best_from"] == {"optimum": len(s.names)}

    out = tmp_path / "out"
    assert noise_floor.main([str(short_run), str(tmp_path), "--horizon", "0.8", "--copies",
                             "2", "--budget", "12", "--search-copies", "2", "--nthread", "1",
                             "--cold", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "gap under noise" in text and "price of robustness" in text and "cross_coupling" in text
    assert load_optima(out, s.names) is not None  # agents.fit policy= can score against it
    written = json.loads((out / noise_floor.OUT_FILE).read_text())
    assert written["cold"] and written["budget"] == 12 and "search" in written["best_from"]


def test_noise_floor_refuses_bad_arguments(tmp_path):
    from bench import noise_floor

    with pytest.raises(SystemExit):
        noise_floor.main([str(tmp_path / "nope"), str(tmp_path)])
    with pytest.raises(SystemExit):
        noise_floor.main([str(tmp_path), str(tmp_path), "--copies", "3"])
    with pytest.raises(SystemExit):
        noise_floor.main([str(tmp_path), str(tmp_path), "--budget", "5"])


def test_bench_yardstick_optimum_from_its_cached_searches(tmp_path):
    from bench import learning, noise_floor

    t = SaccadeTask(replace(SaccadeConfig(), horizon_s=1.6, nthread=1))
    try:
        with pytest.raises(ValueError, match="lacks"):  # no hour of searches started here
            noise_floor.bench_optimum(t, tmp_path, "human")
        stick = learning.yardstick(t, 24)
        rng = np.random.default_rng(0)
        cached = []
        for i in range(3):  # bench.learning's cache: rewards and parameters per search
            p = t.action_to_params(rng.uniform(-0.9, 0.9, (len(stick), t.act_dim)))[0]
            np.savez(tmp_path / f"optimum_{len(stick)}_{noise_floor.FULL_BUDGET}_settled_h1.6_"
                     f"human_search{i}.npz", reward=np.full(len(stick), -1.0 - i),
                     budget_limited=np.zeros(len(stick), bool), **p)
            cached.append(p)
        saccades, actions = noise_floor.bench_optimum(t, tmp_path, "human")
        assert saccades.names == stick.names
        back = t.action_to_params(actions)[0]
        for j in range(len(stick)):  # each saccade's action is one search's parameters
            assert any(all(np.allclose(back[k][j], p[k][j], rtol=1e-9, atol=1e-9)
                           for k in ("B", "D", "k")) for p in cached)
    finally:
        t.rollout.close()
