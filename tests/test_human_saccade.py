"""eyesim.human_saccade and bench.human_saccade: the nearest human saccade in the command space."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from agents.fit import OPTIMA_FILE, compose_fit, load_optima, write_actions
from bench import human_saccade as bench_hs
from eyesim import analysis, fit
from eyesim import human_saccade as hs
from eyesim.env import SaccadeTask


@pytest.fixture(scope="module")
def task():
    env_cfg, _ = compose_fit(["reward=human"])
    t = SaccadeTask(replace(env_cfg, nthread=1))
    yield t
    t.rollout.close()


@pytest.fixture(scope="module")
def figures(task):
    return fit.figure_set(task)


def test_bands_follow_the_scores_bands():
    b = hs.bands([5.0, 30.0, 55.0, 20.0], [False, False, False, True])
    hb = analysis.HUMAN_BAND
    # the main-sequence envelope: slowest Vmax with the largest C, fastest with the smallest
    lo, hi = b["peak_velocity"]
    assert lo[0] == pytest.approx(hb["vmax_deg_s"][0] * (1 - np.exp(-5 / hb["c_deg"][1])))
    assert hi[0] == pytest.approx(hb["vmax_deg_s"][1] * (1 - np.exp(-5 / hb["c_deg"][0])))
    lo, hi = b["duration"]
    assert (lo[1], hi[1]) == pytest.approx((20 + 2 * 30, 30 + 3 * 30))
    lo, hi = b["skewness"]  # small, none between 10 and 50 deg, large
    assert (lo[0], hi[0]) == hb["skewness_small"] and (lo[2], hi[2]) == hb["skewness_large"]
    assert np.isnan(lo[1]) and np.isnan(hi[3])
    near = hs.bands([10.0 + 1e-4, 50.0 - 1e-4], [False, False])["skewness"][0]
    assert np.isfinite(near).all()  # an eccentric start's 1e-4 deg keeps its band
    lo, hi = b["straightness"]  # obliques only
    assert np.isnan(hi[:3]).all() and hi[3] == hs.STRAIGHTNESS_LIMIT


def test_band_distances_as_the_score_counts_them():
    d = hs.band_distances([0.45, 0.30, 0.60, np.nan, 5.0, 3.0],
                          [0.4, 0.4, 0.4, 0.4, np.nan, 0.0], [0.5, 0.5, 0.5, 0.5, np.nan, 2.0])
    # inside; one band width below; one above; unmeasured; no band; one-sided: 1 over / 2
    assert d == pytest.approx([0.0, 1.0, 1.0, analysis.SCORE_NA_TERM, 0.0, 0.5])
    for x in (0.3, 0.45, 0.6):
        assert hs.band_distances([x], [0.4], [0.5])[0] == pytest.approx(
            analysis.band_distance(x, 0.4, 0.5))


def test_drift_is_the_movement_after_the_velocity_offset():
    t = np.linspace(0.0, 0.4, 401)  # 1 ms steps
    # 4 deg at 100 deg/s (0-40 ms), then 1 deg more at 20 deg/s, under the threshold (40-90 ms)
    x = np.clip(100 * t, 0, 4) + np.clip(20 * (t - 0.04), 0, 1)
    gaze = np.stack([x, np.zeros_like(x)], axis=-1)[None]
    spd = np.gradient(x, t)[None]
    assert hs.drift(t, gaze, spd, 30.0)[0] == pytest.approx(1.0, abs=0.03)
    assert hs.drift(t, gaze, spd, 10.0)[0] == pytest.approx(0.0, abs=1e-9)  # one movement
    assert np.isnan(hs.drift(t, gaze, spd, 150.0)[0])  # never above the threshold


def test_the_task_charges_the_distance_and_keeps_the_rest(task, figures):
    rng = np.random.default_rng(0)
    act = rng.uniform(-1, 1, (4, task.act_dim))
    sub = bench_hs.subset(figures, [0, 5, 12, 23])
    plain = sub.step(task, act)
    charged = sub.step(hs.HumanSaccadeTask(task, penalty=3.0), act)
    dist = hs.distance(plain, sub.quat0, sub.goal_deg)
    assert np.all(dist > 0)  # random commands are not human saccades
    np.testing.assert_allclose(charged.reward, plain.reward - 3.0 * dist, rtol=1e-12)
    np.testing.assert_array_equal(charged.trajectory.quat, plain.trajectory.quat)
    assert charged.costs.keys() == plain.costs.keys()
    one = sub.step(hs.HumanSaccadeTask(task, penalty=3.0, cost="energy"), act)
    np.testing.assert_allclose(  # one weighted cost in place of the reward
        one.reward, -task.reward.weights["energy"] * plain.costs["energy"] - 3.0 * dist,
        rtol=1e-12)
    with pytest.raises(ValueError, match="penalty"):
        hs.HumanSaccadeTask(task, penalty=0.0)
    with pytest.raises(ValueError, match="not a term"):
        hs.HumanSaccadeTask(task, cost="endpoint_variance")


def test_a_search_comes_nearer_a_human_saccade(task, figures):
    sub = bench_hs.subset(figures, [figures.names.index("primary (20, 0)")])
    start = np.zeros((1, task.act_dim))  # the box centre's command
    d0 = hs.distance(sub.step(task, start), sub.quat0, sub.goal_deg)[0]
    assert d0 > 0.5
    search = fit.FitSearch(cma=replace(fit.FitSearch().cma, budget=240))
    found = fit.optimum(hs.HumanSaccadeTask(task), sub, search, x0=start, seed=0)
    d1 = hs.distance(sub.step(task, found[0].action[None]), sub.quat0, sub.goal_deg)[0]
    assert d1 < 0.5 * d0


def test_cli_compares_with_an_optimum_and_writes_what_it_found(task, figures, tmp_path, capsys):
    idx = [figures.names.index("primary (20, 0)"), figures.names.index("primary (7, 7)")]
    opt = tmp_path / "opt"
    write_actions(opt, figures.names, np.zeros((len(figures), task.act_dim)),
                  np.zeros(len(figures)))
    argv = ["--budget", "24", "--nthread", "1", "--against", str(opt), "--only",
            ",".join(map(str, idx)), "--out", str(tmp_path / "out")]
    assert bench_hs.main(argv) == 0
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "out" / bench_hs.RESULT_FILE).read_text())
    assert doc["names"] == [figures.names[i] for i in idx]
    sub = bench_hs.subset(figures, idx)
    act = load_optima(tmp_path / "out", sub.names)
    res = sub.step(task, act)  # the written figures are this action's (one process)
    terms = hs.terms(res, sub.quat0, sub.goal_deg)
    for k in hs.TERMS:
        np.testing.assert_allclose(doc["terms"][k], terms[k], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(doc["reward"], res.reward, rtol=1e-12)
    # the search started at the optimum's action, so its charged reward is no lower
    opt_res = sub.step(task, np.zeros((2, task.act_dim)))
    d_opt = hs.distance(opt_res, sub.quat0, sub.goal_deg)
    assert np.all(res.reward - 10 * np.array(doc["distance"]) >= opt_res.reward - 10 * d_opt
                  - 1e-12)
    assert "human by every band:" in out and "the price by cost" in out
    assert (tmp_path / "out" / OPTIMA_FILE).is_file()
    assert (tmp_path / "out" / bench_hs.FIGURE_FILE).stat().st_size > 10_000


def test_pool_takes_each_saccades_nearest(task, figures, tmp_path, capsys):
    idx = [figures.names.index(n) for n in ("primary (20, 0)", "primary (7, 7)", "primary (0, 5)")]
    sub = bench_hs.subset(figures, idx)
    rng = np.random.default_rng(1)
    runs = [np.zeros((3, task.act_dim)), rng.uniform(-1, 1, (3, task.act_dim)),
            rng.uniform(-0.5, 0.5, (3, task.act_dim))]
    for j, a in enumerate(runs):
        write_actions(tmp_path / f"r{j}", sub.names, a, np.zeros(3))
    pool = ",".join(str(tmp_path / f"r{j}") for j in range(3))
    argv = ["--nthread", "1", "--only", ",".join(map(str, idx)), "--pool", pool,
            "--out", str(tmp_path / "out")]
    assert bench_hs.main(argv) == 0
    got = load_optima(tmp_path / "out", sub.names)
    dist = np.stack([hs.distance(sub.step(task, a), sub.quat0, sub.goal_deg) for a in runs])
    for i in range(3):  # each saccade's action is the run's with the smallest distance
        j = int(np.argmin(dist[:, i]))
        np.testing.assert_array_equal(got[i], runs[j][i])
    assert "pooled from" in capsys.readouterr().out
    assert bench_hs.main([*argv[:4], "--pool", str(tmp_path)]) == 2  # no optimum.npz there


@pytest.mark.parametrize("argv, message", [
    (["--only", "99"], "--only"),
    (["--against", "nowhere"], "no optimum.npz"),
    (["--penalty", "-1"], "--penalty"),
    (["fit.nosuchkey=1"], "nosuchkey"),
])
def test_bad_input_stops_with_an_error_line(argv, message, capsys):
    assert bench_hs.main(["--budget", "24", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("error: ") and "Traceback" not in err


def test_cheaper_in_names_the_costs_a_weighting_could_favour():
    h = {"energy": np.array([1.0, 2.0]), "force": np.array([0.5, 0.5])}
    o = {"energy": np.array([2.0, 2.0]), "force": np.array([0.4, 0.5 + 1e-6])}
    assert bench_hs.cheaper_in(h, o, 0) == "energy"
    assert bench_hs.cheaper_in(h, o, 1) == "none"  # within rtol: no weighting favours it
