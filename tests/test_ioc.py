"""eyesim.ioc: the weight programme of inverse optimal control (docs/ioc.md)."""

import numpy as np
import pytest

from eyesim import ioc
from eyesim.reward import duration_cost

#: the paper's weights (COST_NAMES order) and make fit's bounds (accuracy's ignored)
W0 = np.array([100.0, 1e-6, 1.0, 2.0, 1.0])
BOUNDS = np.array([[np.nan, np.nan], [1e-8, 1e-4], [0.1, 10.0], [0.01, 20.0], [0.0, 4.0]])


def weighted(c, w):
    return c @ w


def pool(rng, n_sacc=6, m=40):
    """Per saccade ``m`` candidate cost vectors, each cost weighted near 1 at W0's scale."""
    return rng.uniform(0.0, 1.0, (n_sacc, m, 5)) / W0 * 0.05


def test_duration_at_moves_beta_for_the_same_duration():
    t = np.array([0.05, 0.2, 0.9])
    np.testing.assert_allclose(ioc.duration_at(duration_cost(t, 0.6), 0.6, 4.0),
                               duration_cost(t, 4.0), rtol=1e-12)
    c = np.tile(np.arange(5.0), (3, 1))
    c[:, 2] = duration_cost(t, 2.0)
    out = ioc.with_beta(c, 2.0, 0.5)
    np.testing.assert_allclose(out[:, 2], duration_cost(t, 0.5), rtol=1e-12)
    np.testing.assert_array_equal(np.delete(out, 2, axis=1), np.delete(c, 2, axis=1))


def test_programme_recovers_weights_under_which_the_demonstrations_are_optimal():
    """Demonstrations chosen as the best candidates under hidden weights w*: the programme
    finds weights (from W0, which ranks them otherwise) under which every demonstration beats
    every alternative, i.e. zero slack; the proximal term does not stop it."""
    rng = np.random.default_rng(0)
    cand = pool(rng)
    w_star = np.array([100.0, 2e-5, 0.2, 0.05, 3.0])
    best = np.argmin(weighted(cand, w_star), axis=1)
    rows = np.arange(len(cand))
    c_demo = cand[rows, best]
    alts = [np.delete(cand[i], best[i], axis=0) for i in rows]
    # W0 does not rank the demonstrations first: the problem is not trivial
    assert np.any(weighted(cand, W0).argmin(axis=1) != best)
    scale = np.abs(weighted(c_demo, W0))
    sol = ioc.solve_weights(c_demo, alts, W0, scale, BOUNDS, prox=0.01)
    w = sol.weights
    assert w[0] == W0[0]
    assert sol.objective < 1e-9 and np.all(sol.loss < 1e-9)
    for i in rows:
        assert weighted(c_demo[i], w) <= weighted(alts[i], w).min() + 1e-9
    for (lo, hi), x in zip(BOUNDS[1:], w[1:], strict=True):
        assert lo * (1 - 1e-9) <= x <= hi * (1 + 1e-9)


def test_programme_loss_is_relative_to_the_demonstrations_cost():
    """An alternative at half the demonstration's every cost beats it under every weighting by
    half the demonstration's cost: the loss is 0.5 whatever the weights (the programme's scale
    is the demonstrations' cost, so shrinking the weights does not shrink the loss)."""
    c_demo = np.array([[1e-4, 1e3, 0.1, 0.01, 0.02]])
    sol = ioc.solve_weights(c_demo, [c_demo * 0.5], W0, weighted(c_demo, W0), BOUNDS)
    np.testing.assert_allclose(sol.loss, [0.5], rtol=1e-7)
    assert sol.weights[0] == W0[0]
    # no alternatives: nothing to beat, zero loss, the proximal term holds the weights
    sol = ioc.solve_weights(c_demo, [np.zeros((0, 5))], W0, weighted(c_demo, W0), BOUNDS,
                            prox=0.1)
    assert sol.objective == 0
    np.testing.assert_allclose(sol.weights, W0, rtol=1e-9)


@pytest.mark.parametrize("margin", [0.05, 0.5])
def test_margin_asks_each_alternative_to_lose_by_its_distance(margin):
    """Alternatives as accurate as the demonstrations, cheaper in energy and dearer in
    duration: with a margin each must lose by margin x min(distance, 1) of the demonstration's
    cost, at the programme's scale (the demonstrations' mean relative cost 1); what the
    weights cannot win is the loss. A larger margin leaves some loss."""
    c_demo = np.array([[1e-4, 1e3, 0.1, 0.01, 0.02], [2e-4, 2e3, 0.2, 0.03, 0.01]])
    alts = [c_demo[i:i + 1] * np.array([1.0, 0.5, 1.5, 1.0, 1.0]) for i in range(2)]
    scale = weighted(c_demo, W0)
    d = [np.array([2.0]), np.array([0.5])]
    sol = ioc.solve_weights(c_demo, alts, W0, scale, BOUNDS, margin=margin, d_alt=d)
    w = sol.weights
    kappa = len(c_demo) / np.sum(weighted(c_demo, w) / scale)  # back to the programme's scale
    gain = np.array([kappa * (weighted(alts[i], w)[0] - weighted(c_demo[i], w))
                     for i in range(2)]) / scale  # relative to each demonstration's cost
    need = margin * np.minimum([2.0, 0.5], 1.0)
    assert np.all(gain + sol.loss >= need - 1e-9)
    assert (sol.objective > 1e-6) == (margin == 0.5)
    with pytest.raises(ValueError, match="d_alt"):
        ioc.solve_weights(c_demo, alts, W0, scale, BOUNDS, margin=0.05)


def test_trust_region_keeps_each_weight_within_its_factor():
    """Demonstrations that only much lower weights would make optimal: with a trust region
    the weights move by at most its factor from the last ones, and no further than the box."""
    rng = np.random.default_rng(0)
    cand = pool(rng)
    w_star = np.array([100.0, 1e-8, 0.1, 0.01, 0.0])  # the box's corner
    best = np.argmin(weighted(cand, w_star), axis=1)
    rows = np.arange(len(cand))
    c_demo, alts = cand[rows, best], [np.delete(cand[i], best[i], axis=0) for i in rows]
    scale = np.abs(weighted(c_demo, W0))
    free = ioc.solve_weights(c_demo, alts, W0, scale, BOUNDS)
    sol = ioc.solve_weights(c_demo, alts, W0, scale, BOUNDS, trust=2.0)
    m = sol.weights[1:] / W0[1:]
    assert np.all(m >= 0.5 - 1e-9) and np.all(m <= 2.0 + 1e-9)
    assert sol.objective >= free.objective - 1e-12
    m_free = free.weights[1:] / W0[1:]
    assert np.any((m_free < 0.5) | (m_free > 2.0))  # unconstrained, they move further
    with pytest.raises(ValueError, match="trust"):
        ioc.solve_weights(c_demo, alts, W0, scale, BOUNDS, trust=1.0)


def test_programme_refuses_bad_input():
    c = np.ones((2, 5))
    with pytest.raises(ValueError, match="scales"):
        ioc.solve_weights(c, [c[:1]], W0, np.ones(2), BOUNDS)
    with pytest.raises(ValueError, match="> 0"):
        ioc.solve_weights(c, [c[:1], c[:1]], W0, np.array([1.0, 0.0]), BOUNDS)
    bad = BOUNDS.copy()
    bad[2] = (2.0, 1.0)
    with pytest.raises(ValueError, match="bad bounds of weight 2"):
        ioc.solve_weights(c, [c[:1], c[:1]], W0, np.ones(2), bad)
    with pytest.raises(ValueError, match="reference weight"):
        ioc.solve_weights(c, [c[:1], c[:1]], W0 * 0, np.ones(2), BOUNDS)


def test_price_is_relative_and_never_negative():
    np.testing.assert_allclose(ioc.price([-0.11, -0.05], [-0.1, -0.1]), [0.1, 0.0])


# ---------------------------------------------------------------- the command (bench.ioc)
@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """Two saccades of the figure set and demonstration actions for them in a DIR."""
    from dataclasses import replace

    from agents.fit import compose_fit, write_actions
    from bench.human_saccade import subset
    from eyesim import fit
    from eyesim.env import SaccadeTask

    env_cfg, _ = compose_fit(["reward=human"])
    task = SaccadeTask(replace(env_cfg, nthread=1))
    try:
        full = fit.figure_set(task)
    finally:
        task.rollout.close()
    idx = [full.names.index("primary (20, 0)"), full.names.index("primary (0, 5)")]
    demos = tmp_path_factory.mktemp("demos")
    act = np.zeros((len(full), task.act_dim))
    act[idx[1], :] = 0.3
    write_actions(demos, full.names, act, np.zeros(len(full)))
    return {"idx": idx, "demos": demos, "sub": subset(full, idx), "act": act[idx]}


@pytest.mark.slow  # 10 s: three rounds of two saccades, and the figure set twice
def test_cli_rounds_follow_the_programme_and_resume(small, tmp_path, capsys):
    """Each round's weights are the programme's answer to the rounds before (recomputed here
    from the state it wrote), and a second call with more rounds keeps the finished ones."""
    import json

    from agents.fit import load_optima
    from bench import ioc as bench_ioc

    out = tmp_path / "out"
    argv = ["--demos", str(small["demos"]), "--out", str(out), "--only",
            ",".join(map(str, small["idx"])), "--any-demos", "--budget", "24",
            "--nthread", "1", "--betas", "1,2.905"]
    assert bench_ioc.main([*argv, "--rounds", "2"]) == 0
    first = bench_ioc.load_state(out)
    assert len(first["beta"]) == 2
    # round 1 ran the weights round 0's programme chose, and they are its answer
    np.testing.assert_array_equal(first["weights"][1], first["next_weights"][0])
    assert first["beta"][1] == first["next_beta"][0] and first["beta"][1] in (1.0, 2.905)
    assert bench_ioc.main([*argv, "--rounds", "3"]) == 0
    assert "resuming" in capsys.readouterr().out
    again = bench_ioc.load_state(out)
    assert len(again["beta"]) == 3
    for k in ("weights", "beta", "actions", "costs", "next_weights"):
        np.testing.assert_array_equal(again[k][:2], first[k][:2])
    doc = json.loads((out / bench_ioc.RESULT_FILE).read_text())
    assert [r["round"] for r in doc["rounds"]] == [0, 1, 2]
    assert doc["demonstrations"] == small["sub"].names
    best = load_optima(out / bench_ioc.BEST_DIR, small["sub"].names)
    np.testing.assert_array_equal(best, again["actions"][doc["best_round"]])
    assert (out / bench_ioc.FIGURE_FILE).stat().st_size > 10_000
    # the least loss over the whole box is no more than the last round's, whose programme
    # had the same alternatives but a trust region (the same process: the same costs)
    assert bench_ioc.main([*argv, "--rounds", "3", "--least-loss"]) == 0
    least = json.loads((out / "least_loss.json").read_text())
    assert len(least["betas"]) == 2 and least["rounds"] == 3
    assert min(b["objective"] for b in least["betas"]) <= again["objective"][-1] + 1e-9
    for b in least["betas"]:  # no proximal term: the objective is the demonstrations' losses
        assert list(b["loss"]) == small["sub"].names
        assert sum(b["loss"].values()) == pytest.approx(b["objective"], rel=1e-9, abs=1e-12)
    # every round's optimum is no worse than the demonstrations under that round's weights
    # (they are among its warm-start candidates; round 0 searched from them)
    for r in range(3):
        assert np.all(again["reward"][r] >= again["demo_reward"][r] - 1e-12)


@pytest.mark.slow  # 15 s: three rounds of two saccades with their human saccades searched
def test_cli_refresh_keeps_the_better_demonstration_and_resumes(small, tmp_path, capsys):
    """--refresh: each round's demonstrations are no farther from the human bands than the
    last round's and, where both are human, no worse under the round's weights; the next
    weights are the programme's answer for the refreshed demonstrations; a resume keeps the
    rounds and their demonstrations, and refuses another --refresh."""
    from dataclasses import replace

    from agents.fit import CONF_DIR, compose_fit, load_optima
    from bench import ioc as bench_ioc
    from eyesim import human_saccade, ioc
    from eyesim.env import SaccadeTask

    out = tmp_path / "out"
    argv = ["--demos", str(small["demos"]), "--out", str(out), "--only",
            ",".join(map(str, small["idx"])), "--any-demos", "--budget", "24",
            "--refresh", "24", "--nthread", "1", "--betas", "1,2.905"]
    assert bench_ioc.main([*argv, "--rounds", "2"]) == 0
    first = bench_ioc.load_state(out)
    assert bench_ioc.main([*argv, "--rounds", "3"]) == 0
    assert "resuming" in capsys.readouterr().out
    st = bench_ioc.load_state(out)
    for k in ("demo_actions", "weights", "next_weights"):
        np.testing.assert_array_equal(st[k][:2], first[k][:2])
    np.testing.assert_array_equal(load_optima(out / bench_ioc.DEMOS_DIR, small["sub"].names),
                                  st["demo_actions"][-1])
    env_cfg, _ = compose_fit(["reward=human"])
    sub, costs = small["sub"], list(st["cost_names"])
    thr = env_cfg.weights.duration_threshold_deg_s
    before = small["act"]
    for r in range(3):
        task = SaccadeTask(replace(env_cfg, nthread=1, weights=bench_ioc.with_weights(
            env_cfg.weights, costs, st["weights"][r], st["beta"][r])))
        try:
            old, now = sub.step(task, before), sub.step(task, st["demo_actions"][r])
        finally:
            task.rollout.close()
        d_old, d_now = (human_saccade.distance(x, sub.quat0, sub.goal_deg, thr)
                        for x in (old, now))
        np.testing.assert_array_equal(d_now, st["demo_distance"][r])
        assert np.all(d_now <= d_old)
        both = (d_now == 0) & (d_old == 0)
        assert np.all(now.reward[both] >= old.reward[both])
        before = st["demo_actions"][r]
    # the last round's programme held the refreshed demonstrations (all: --any-demos)
    task = SaccadeTask(replace(env_cfg, nthread=1))
    try:
        use, c_demo, scale = bench_ioc.demonstrations(task, sub, st["demo_actions"][-1], costs,
                                                      every=True)
    finally:
        task.rollout.close()
    b, sol = min(bench_ioc.programmes(
        c_demo, env_cfg.weights.beta, use, st["costs"], st["beta"], st["distance"], costs,
        [1.0, 2.905], st["weights"][0], scale, bench_ioc.fit_bounds(CONF_DIR, costs),
        previous=st["weights"][-1], prox=0.05, trust=3.0, margin=0.0),
        key=lambda f: f[1].objective)  # round 0's weights are the reference
    assert b == st["next_beta"][-1]
    np.testing.assert_allclose(sol.weights, st["next_weights"][-1], rtol=1e-9)
    assert sol.weights[costs.index(ioc.FIXED)] == st["weights"][0][costs.index(ioc.FIXED)]
    argv[argv.index("--refresh") + 1] = "0"
    assert bench_ioc.main([*argv, "--rounds", "4"]) == 2
    assert "--refresh 24" in capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["--rounds", "0"], "--rounds"),
    (["--trust", "0.5"], "--trust"),
    (["--margin", "-1"], "--margin"),
    (["--betas", "1,-2"], "--betas"),
    (["--betas", "fast"], "--betas"),
    (["fit.nosuchkey=1"], "nosuchkey"),
])
def test_cli_refuses_bad_input_before_any_simulation(tmp_path, extra, message, capsys):
    from agents.fit import write_actions
    from bench import ioc as bench_ioc

    write_actions(tmp_path / "d", ["a"], np.zeros((1, 9)), np.zeros(1))
    argv = ["--demos", str(tmp_path / "d"), "--out", str(tmp_path / "o"), "--budget", "24"]
    assert bench_ioc.main([*argv, *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("error: ") and "Traceback" not in err
    assert bench_ioc.main(["--demos", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "no optimum.npz" in capsys.readouterr().err


@pytest.mark.slow  # 4 s: the figure set twice
def test_cli_refuses_demonstrations_it_cannot_use(small, tmp_path, capsys):
    from bench import ioc as bench_ioc

    argv = ["--demos", str(small["demos"]), "--out", str(tmp_path / "o"), "--budget", "24",
            "--nthread", "1"]
    assert bench_ioc.main([*argv, "--only", "99"]) == 2
    assert "--only" in capsys.readouterr().err
    # zero actions are no human saccades
    assert bench_ioc.main([*argv, "--only", ",".join(map(str, small["idx"]))]) == 2
    assert "none of its saccades is human" in capsys.readouterr().err


def test_each_demonstration_meets_its_own_saccades_alternatives():
    """With saccade 0 left out of the demonstrations, the one demonstration (saccade 1) is
    held against saccade 1's alternatives, not against the first saccade's: saccade 0's
    alternative is cheaper than it in every cost, saccade 1's dearer."""
    from bench.ioc import programmes

    c_demo = np.array([[1e-4, 1e3, 0.1, 0.01, 0.02]])
    alt = np.stack([c_demo * 0.5, c_demo * 2.0])[None]  # (R=1, N=2, K)
    found = programmes(c_demo, 2.0, np.array([1]), alt, np.array([2.0]), np.ones((1, 2)),
                       ioc.COST_NAMES, [2.0], W0, weighted(c_demo, W0), BOUNDS)
    (beta, sol), = found
    assert beta == 2.0 and sol.objective == 0 and sol.n_constraints == 1
    # and a human alternative (distance 0) is no competitor
    found = programmes(c_demo, 2.0, np.array([0]), alt, np.array([2.0]),
                       np.array([[0.0, 1.0]]), ioc.COST_NAMES, [2.0], W0,
                       weighted(c_demo, W0), BOUNDS)
    assert found[0][1].n_constraints == 0
