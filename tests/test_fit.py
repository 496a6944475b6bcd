"""The reward fitted through its optimum (eyesim/fit.py, agents/fit.py: `make fit`)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from eyesim import analysis, fit, optimal, rotations
from eyesim.env import SaccadeConfig, SaccadeTask
from eyesim.optimal import CMAConfig

ROOT = Path(__file__).resolve().parents[1]

TINY = dict(primary_goals=((0.0, 5.0),), eccentric=(((0.0, -25.0), (0.0, 25.0)),),
            fig11_vertical=(-10.0, 0.0, 10.0))


@pytest.fixture(scope="module")
def task():
    t = SaccadeTask(replace(SaccadeConfig(), horizon_s=0.8, k_scale="log", nthread=1))
    yield t
    t.rollout.close()


@pytest.fixture(scope="module")
def tiny(task):
    return fit.figure_set(task, **TINY)


def test_listing_starts_hold_the_eye_on_listings_plane(task):
    gaze = np.array([[0.0, 25.0], [-20.0, 15.0]])
    u, q = fit.listing_starts(task, gaze)
    r = np.degrees(rotations.quat_to_rotvec(q))
    # the solver's own tolerance (0.02 deg); the eye is settled, so the equilibrium itself
    np.testing.assert_allclose(r[:, 1:], gaze, atol=0.02)
    np.testing.assert_allclose(r[:, 0], 0.0, atol=0.02)
    assert np.all(np.abs(u) <= 30.0)  # inside the rods' range (env.D_range_deg)


def test_figure_set_names_and_starts(tiny):
    assert [n.split()[0] for n in tiny.names] == ["fig11"] * 3 + ["primary", "eccentric"]
    np.testing.assert_array_equal(fit.fig11_rows(tiny), [0, 1, 2])
    start = np.degrees(rotations.quat_to_rotvec(tiny.quat0[-1]))
    assert abs(start[2] + 25.0) < 0.05 and np.all(tiny.omega0 == 0)


def test_inner_optimum_beats_random_and_scores_every_term(task, tiny):
    search = fit.FitSearch(cma=CMAConfig(budget=96, popsize=12, restarts=0))
    optima = fit.optimum(task, tiny, search, seed=0)
    rng = np.random.default_rng(1)
    random = tiny.step(task, rng.uniform(-1, 1, (len(tiny), task.act_dim)))
    assert np.all(np.array([o.reward for o in optima]) > random.reward)
    out = fit.optimum_score(task, tiny, optima)
    hl = out["human_likeness"]
    assert set(hl["terms"]) == set(analysis.SCORE_TERMS)
    assert np.isfinite(hl["score"]) and hl["score"] == pytest.approx(sum(hl["terms"].values()))
    assert out["n_evaluations"] == sum(o.n_evaluations for o in optima)


def test_warm_start_takes_the_best_candidate_under_this_reward(task, tiny):
    search = fit.FitSearch(cma=CMAConfig(budget=48, popsize=12, restarts=0))
    good = np.stack([o.action for o in fit.optimum(task, tiny, search, seed=0)])
    bad = np.full_like(good, -1.0)  # every rod to its limit: far from every goal
    x0 = fit.warm_start(task, tiny, np.stack([bad, good]))
    np.testing.assert_array_equal(x0, good)
    assert fit.warm_start(task, tiny, None) is None
    with pytest.raises(ValueError, match="saccades"):
        fit.warm_start(task, tiny, good[None, :2])


def test_warm_started_optimum_is_never_below_its_start(task, tiny):
    search = fit.FitSearch(cma=CMAConfig(budget=48, popsize=12, restarts=0), warm_sigma0=0.1)
    start = np.stack([o.action for o in fit.optimum(task, tiny, search, seed=3)])
    r_start = tiny.step(task, start).reward
    warm = fit.optimum(task, tiny, search, x0=start, seed=4)
    # x0 is injected into the first generation: the same saccade in another batch, so a
    # rollout's float noise (MuJoCo is deterministic per saccade; 1e-9 covers summation order)
    assert np.all(np.array([o.reward for o in warm]) >= r_start - 1e-9)


def test_best_of_searches_takes_each_saccades_best(task, tiny):
    search = fit.FitSearch(cma=CMAConfig(budget=24, popsize=12, restarts=0))
    a, b = (fit.optimum(task, tiny, search, seed=s) for s in (5, 6))
    best = fit.best_of([a, b])
    for i, o in enumerate(best):
        assert o is max(a[i], b[i], key=lambda x: (x.settled, x.reward))
    # a settled command wins over a higher reward without one (as the search ranks)
    unsettled = [replace(o, settled=False, reward=o.reward + 1.0) for o in a]
    assert all(o is b[i] for i, o in enumerate(fit.best_of([unsettled, b])) if b[i].settled)
    with pytest.raises(ValueError, match="one set"):
        fit.best_of([a, b[:1]])


def test_held_out_table_is_not_a_score_term():
    # the normative table is split by direction; the score's bands pool all directions
    assert not any("hopf" in k.lower() for k in analysis.SCORE_TERMS)
    means = [m for m, _ in fit.HOPF_2018.values()]
    sds = [s for _, s in fit.HOPF_2018.values()]
    v = np.repeat(means, 2)
    rows = fit.held_out(None, v)
    assert all(r["z"] == 0 and r["within_2sd"] for r in rows)
    v_far = np.repeat(np.array(means) + 3 * np.array(sds), 2)
    assert not any(r["within_2sd"] for r in fit.held_out(None, v_far))


def test_held_out_set_covers_both_sides(task):
    s = fit.held_out_set(task)
    assert len(s) == 2 * len(fit.HOPF_2018)
    np.testing.assert_array_equal(s.goal_deg[:2], [[0.0, 5.0], [0.0, -5.0]])


def test_amplitude_bins_relative_gap():
    amp = np.array([3.0, 4.0, 7.0, 15.0, 30.0, 60.0])
    gap = np.array([0.01, 0.03, 0.0, 0.01, 0.02, 0.0])
    r_opt = np.array([-0.1, -0.3, -0.2, -0.5, -1.0, -2.0])
    bins = optimal.amplitude_bins(amp, gap, r_opt)
    assert bins[0]["n"] == 2 and bins[0]["relative_gap"] == pytest.approx(0.02 / 0.2)
    assert bins[-1]["n"] == 1  # 60 deg: the last bin is closed
    assert not fit.relative_gap_ok(bins) and fit.relative_gap_ok(bins, limit=0.1)


# ------------------------------------------------------------------ the command and its search
def _fit_cmd(sweep: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "agents.fit", "--multirun", f"hydra.sweep.dir={sweep}",
            "hydra.sweeper.n_jobs=1", "fit.budget=12", "fit.restarts=0", "fit.horizon_s=0.8",
            *extra]


@pytest.mark.slow
def test_trial_score_is_the_optimum_score_not_a_policy(tmp_path):
    """run_trial reads no checkpoint; re-simulating its stored optimal actions gives its score."""
    from agents.fit import OPTIMA_FILE, check_config, run_trial

    base = _compose(["fit.budget=24", "fit.restarts=0", "fit.horizon_s=0.8"])
    out = run_trial(base, tmp_path / "0")
    doc = json.loads((tmp_path / "0" / "trial.json").read_text())
    assert "no policy" in doc["objective"] and not list(tmp_path.glob("**/checkpoint.pt"))
    env_cfg, _ = check_config(base)
    task = SaccadeTask(env_cfg)
    try:
        s = fit.figure_set(task)
        with np.load(tmp_path / "0" / OPTIMA_FILE) as z:
            res = s.step(task, z["actions"])
        again = fit.saccades_score(task, s, res.trajectory, res.metrics, res.costs["energy"])
    finally:
        task.rollout.close()
    # the same saccades simulated in another batch: equal up to summation order in the fits
    assert again["human_likeness"]["score"] == pytest.approx(doc["score"], rel=1e-6)
    assert out["trial"]["score"] == doc["score"]


def _compose(overrides: list[str]):
    from hydra import compose, initialize_config_dir

    from agents.config import CONF_DIR

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        return compose("fit", overrides=overrides)


@pytest.mark.slow
def test_bad_bounds_and_keys_stop_before_any_trial(tmp_path):
    for i, (bad, words) in enumerate((("reward.lambda_e=tag(log,interval(-1,1))", "negative"),
                                      ("+fit.nope=1", "unknown fit key"))):
        sweep = tmp_path / str(i)
        p = subprocess.run(_fit_cmd(sweep, bad), cwd=ROOT, capture_output=True, text=True,
                           timeout=120)
        assert p.returncode == 2, p.stderr[-2000:]
        assert words in p.stderr
        assert not list(sweep.glob("*/trial.json"))


@pytest.mark.slow
def test_killed_fit_resumes_without_losing_finished_trials(tmp_path):
    sweep = tmp_path / "fit"
    cmd = _fit_cmd(sweep, "hydra.sweeper.n_trials=3")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    first = sweep / "0" / "trial.json"
    deadline = time.monotonic() + 240
    while not first.is_file() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.5)
    assert first.is_file(), "the first trial did not finish"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    kept = first.read_text()
    p = subprocess.run(_fit_cmd(sweep, "hydra.sweeper.n_trials=3"), cwd=ROOT,
                       capture_output=True, text=True, timeout=400)
    assert p.returncode == 0, p.stderr[-3000:]
    assert first.read_text() == kept  # a finished trial is never redone
    table = (sweep / "tune.md").read_text()
    # trial 0 had written its score when the search was killed: recorded, not "interrupted"
    assert "CMA-ES optimum" in table and "| 0 (paper) | COMPLETE |" in table
    done = [json.loads(f.read_text()) for f in sweep.glob("*/trial.json")]
    assert len(done) >= 2 and any(d["warm_started"] for d in done)
    # the confirmation, with a second (cold) search per weighting: each search's own S kept
    p = subprocess.run([sys.executable, "-m", "agents.fit", f"confirm={sweep}", "budget=12",
                        "searches=2", "preset=none"], cwd=ROOT, capture_output=True, text=True,
                       timeout=400)
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads((sweep / "fit.json").read_text())
    assert doc["searches"] == 2
    for row in doc["rows"].values():
        assert len(row["searches"]) == 2 and all(np.isfinite(x["score"]) for x in row["searches"])
    assert "S of each search alone" in (sweep / "fit.md").read_text()
    # 12 evaluations a saccade cannot converge: every row says how many the budget stopped
    assert all(row["full"]["n_budget_limited"] > 0 for row in doc["rows"].values())
    assert "still improving when the budget stopped" in (sweep / "fit.md").read_text()
    # the search's best two trials confirmed, the winner by its confirmed S; rows already
    # confirmed at this budget and these searches are read back (a killed confirm resumes)
    ranked = sorted(done, key=lambda d: d["score"])[:2]
    p = subprocess.run([sys.executable, "-m", "agents.fit", f"confirm={sweep}", "budget=12",
                        "searches=2", "top=2", "preset=none"], cwd=ROOT, capture_output=True,
                       text=True, timeout=400)
    assert p.returncode == 0, p.stderr[-3000:]
    doc2 = json.loads((sweep / "fit.json").read_text())
    cand = doc2["rows"]["fitted"]["candidates"]
    assert len(cand) == 2 and [c["search_score"] for c in cand] == [d["score"] for d in ranked]
    assert doc2["rows"]["fitted"]["full"]["score"] == min(c["score"] for c in cand)
    win = doc2["rows"]["fitted"]["trial"]
    assert (sweep / "confirm" / "fitted" / "optimum.npz").read_bytes() == (
        sweep / "confirm" / f"trial_{win}" / "optimum.npz").read_bytes()
    assert "lowest confirmed S of the search's best 2 trials" in (sweep / "fit.md").read_text()
    stamp = {f: f.stat().st_mtime_ns for f in (sweep / "confirm").glob("trial_*/trial.json")}
    p = subprocess.run([sys.executable, "-m", "agents.fit", f"confirm={sweep}", "budget=12",
                        "searches=2", "top=2", "preset=none"], cwd=ROOT, capture_output=True,
                       text=True, timeout=400)
    assert p.returncode == 0, p.stderr[-3000:]
    assert {f: f.stat().st_mtime_ns for f in stamp} == stamp  # read back, not redone
    assert json.loads((sweep / "fit.json").read_text())["rows"] == doc2["rows"]


def test_preset_round_trips(tmp_path):
    from dataclasses import asdict

    from agents.fit import write_preset
    from eyesim.reward import RewardWeights

    w = RewardWeights(lambda_e=3.3e-7, lambda_d=2.5, lambda_f=0.05, lambda_o=1.5, beta=1.2)
    row = {"trial": 7, "weights": asdict(w), "pulse": "gamma4",
           "full": {"score": 3.2, "terms": {"c_deg": 0.5, "vmax_deg_s": 0.0}},
           "search": {"score": 3.5}}
    doc = {"n_trials": 9, "sweep_dir": "multirun/fit/x", "commit": "abc1234", "budget": 1500}
    path = write_preset(tmp_path / "human.yaml", row, doc)
    text = path.read_text()
    assert text.startswith("# @package _global_") and "c_deg" in text and "abc1234" in text
    loaded = OmegaConf.to_container(OmegaConf.load(path))
    assert RewardWeights(**loaded["reward"]) == w
    assert loaded["env"]["pulse"] == "gamma4"
    from agents.fit import FITTED_LEARNER
    for section in ("train", "agent"):
        assert loaded[section] == {k.split(".")[1]: v for k, (v, _) in FITTED_LEARNER.items()
                                   if k.startswith(section + ".")}
    assert "R_sigma" not in text
    row["full"]["noise"] = {"sigma": 0.0067, "copies": 8, "seed": 0}
    text = write_preset(tmp_path / "robust.yaml", row, doc).read_text()
    assert "# Optimum of R_sigma: the reward over pre-tanh action noise of SD 0.0067" in text
    assert RewardWeights(**OmegaConf.to_container(OmegaConf.load(tmp_path / "robust.yaml"))
                         ["reward"]) == w


@pytest.mark.parametrize("cost", ["endpoint_variance", "relative_endpoint_variance"])
def test_preset_with_the_noise_cost_keeps_its_noise(tmp_path, cost):
    """A fitted weight of a noise cost is written with the noise it was fitted under
    (levels, estimator), so the preset's optimum is the fit's."""
    from dataclasses import asdict

    from agents.fit import write_preset
    from eyesim.reward import RewardWeights

    w = RewardWeights(lambda_d=0.4, extra={cost: 0.0585}, noise_method="static",
                      noise_constant_deg=0.5)
    row = {"trial": 3, "weights": asdict(w), "pulse": "gamma4",
           "full": {"score": 2.0, "terms": {}}, "search": {"score": 1.9}}
    doc = {"n_trials": 40, "sweep_dir": "multirun/fit/y", "commit": "abc1234", "budget": 1500}
    loaded = OmegaConf.to_container(OmegaConf.load(write_preset(tmp_path / "n.yaml", row, doc)))
    assert RewardWeights(**loaded["reward"]) == w
    assert type(loaded["reward"]["noise_copies"]) is int  # not 16.0


def test_the_shipped_human_preset_trains_as_the_writer_says():
    """conf/reward/human.yaml (written by hand after its confirmation) carries the learner
    settings write_preset writes, and composes into a valid training config."""
    from hydra import compose, initialize_config_dir

    from agents.config import CONF_DIR, build_configs
    from agents.fit import FITTED_LEARNER

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["reward=human"])
        eye3v = compose("config", overrides=["reward=human_eye3v", "plant=eye3v"])
    for key, (value, _) in FITTED_LEARNER.items():
        assert OmegaConf.select(cfg, key) == value, key
        assert OmegaConf.select(eye3v, key) == value, key
    # self-imitation was measured on eye3 only (docs/fit.md), so it is this preset's alone
    assert cfg.agent.sil_weight == 50.0 and eye3v.agent.sil_weight == 0.0
    env_cfg, _, _ = build_configs(cfg)
    assert env_cfg.pulse == "gamma3"


def test_fit_section_is_checked():
    from agents.config import ConfigError
    from agents.fit import check_config

    env_cfg, fc = check_config(_compose(["fit.horizon_s=1.2"]))
    assert env_cfg.horizon_s == 1.2 and fc.budget == 400
    for bad, words in (("fit.budget=5", "budget"), ("fit.warm_sigma0=0", "warm_sigma0"),
                       ("fit.horizon_s=-1", "horizon_s"), ("reward.lambda_d=-1", "lambda_d"),
                       ("fit.noise_sigma=-0.1", "noise_sigma"),
                       ("fit.noise_sigma=nan", "noise_sigma"),
                       ("fit.noise_copies=3", "noise_copies"),
                       ("fit.noise_copies=0", "noise_copies"), ("fit.noise_seed=-1", "noise_seed")):
        with pytest.raises(ConfigError, match=words):
            check_config(_compose([bad]))
    assert check_config(_compose([]))[1].search_task(None) is None  # noise off: the task itself


@pytest.mark.slow
def test_trial_under_noise_searches_r_sigma_and_scores_noise_free_saccades(tmp_path):
    """fit.noise_sigma > 0: the optimum maximises R_sigma (eyesim.smoothing), the trial's
    score and reward_mean are of its noise-free saccades, and reward_sigma_mean is R_sigma."""
    from agents.fit import OPTIMA_FILE, check_config, run_trial
    from eyesim.smoothing import SmoothedTask

    base = ["fit.budget=24", "fit.restarts=0", "fit.horizon_s=0.8", "fit.noise_sigma=0.05",
            "fit.noise_copies=2"]
    run_trial(_compose(base), tmp_path / "0")
    doc = json.loads((tmp_path / "0" / "trial.json").read_text())
    assert doc["noise"] == {"sigma": 0.05, "copies": 2, "seed": 0}
    assert "R_sigma" in doc["objective"]
    env_cfg, fc = check_config(_compose(base))
    task = SaccadeTask(env_cfg)
    try:
        s = fit.figure_set(task)
        with np.load(tmp_path / "0" / OPTIMA_FILE) as z:
            actions = z["actions"]
        res = s.step(task, actions)
        smooth = s.step(SmoothedTask(task, 0.05, 2, 0), actions).reward
        again = fit.saccades_score(task, s, res.trajectory, res.metrics, res.costs["energy"])
    finally:
        task.rollout.close()
    # other batches than the trial's: equal up to the batch's summation order
    assert doc["reward_mean"] == pytest.approx(float(np.mean(res.reward)), rel=1e-6)
    assert doc["reward_sigma_mean"] == pytest.approx(float(np.mean(smooth)), rel=1e-6)
    assert doc["reward_sigma_mean"] != pytest.approx(doc["reward_mean"], rel=1e-3)
    assert again["human_likeness"]["score"] == pytest.approx(doc["score"], rel=1e-6)
    assert isinstance(fc.search_task(task), SmoothedTask)


def test_step_time_constants_match_the_linearised_plant(task):
    # models/eye3/README.md: time constants b/K of the plant linearised at rest, 81 ms
    # (torsion), 198 ms (vertical), 57 ms (horizontal); a 5 deg step is near enough to
    # linear for 10 %
    tau = fit.step_time_constants(task)
    for axis, b_over_k in (("torsion", 0.081), ("vertical", 0.198), ("horizontal", 0.057)):
        assert tau[axis] == pytest.approx(b_over_k, rel=0.1)
    lo, hi = fit.HUMAN_PLANT_TAU_S
    assert tau["horizontal"] < lo  # faster than the human orbit: docs/fit.md


@pytest.mark.slow
def test_policy_against_an_optimum(tmp_path, short_run):
    """A trained policy scored on the figure set against an 'optimum' that is the policy's own
    saccades (gap 0, the same S), then against a worse one (the policy is better: counted)."""
    from agents.fit import OPTIMA_FILE, policy_against
    from agents.runs import load_run

    run = short_run
    r = load_run(run)
    task = SaccadeTask(replace(r.env_config, horizon_s=0.8))
    try:
        s = fit.figure_set(task)
        own = np.asarray(r.policy()(s.observation(task)))
    finally:
        task.rollout.close()
    for name, actions in (("same", own), ("worse", np.full_like(own, -1.0))):
        (tmp_path / name).mkdir()
        np.savez(tmp_path / name / OPTIMA_FILE, names=np.array(s.names), actions=actions)
    same = policy_against(run, tmp_path / "same", horizon_s=0.8)
    assert same["gap_mean"] == pytest.approx(0.0, abs=1e-12)  # one computation, twice
    assert same["score"]["policy"]["score"] == pytest.approx(same["score"]["optimum"]["score"])
    assert all(b["n"] == 0 or b["relative_gap"] == pytest.approx(0.0, abs=1e-12)
               for b in same["gap_by_amplitude"])
    assert all(same["terms_agree"].values())  # its own saccades: every term the same
    assert same["held_out"]["optimum"] is None  # no trial.json beside these optima
    worse = policy_against(run, tmp_path / "worse", horizon_s=0.8)
    assert worse["n_policy_better"] == sum(g < 0 for g in worse["gap"]) > 0
    assert not all(worse["terms_agree"].values())
    assert len(worse["held_out"]["policy"]) == len(fit.HOPF_2018)
    for name in ("fit_policy.json", "fit_policy.png"):
        assert (run / name).stat().st_size > 0
    md = (run / "fit_policy.md").read_text()
    assert "| c_deg |" in md and "| 2-5 |" in md and "within 2 SD" in md
    # an optimum without a trial (bench.optimum_budget --best-out) takes its held-out column
    # from the held_out.json of bench.held_out --out
    from agents.fit import HELD_OUT_FILE

    means = np.repeat([m for m, _ in fit.HOPF_2018.values()], 2)  # each row at the human mean
    rows = fit.held_out(None, means)
    (tmp_path / "worse" / HELD_OUT_FILE).write_text(json.dumps({"held_out": rows}))
    again = policy_against(run, tmp_path / "worse", horizon_s=0.8)
    assert again["held_out"]["optimum"] == rows and all(r["z"] == 0 for r in rows)
    n_pol = sum(h["within_2sd"] for h in again["held_out"]["policy"])
    assert f"| {n_pol} of {len(rows)} | {len(rows)} of {len(rows)} |" in (
        run / "fit_policy.md").read_text()


def test_terms_agree_by_relative_difference_or_both_in_band():
    from agents.fit import terms_agree

    optimum = {"values": {"c_deg": 20.0, "accuracy_error_deg": 0.1},
               "terms": {"c_deg": 0.5, "accuracy_error_deg": 0.0}}
    close = {"values": {"c_deg": 23.9, "accuracy_error_deg": 0.3},
             "terms": {"c_deg": 0.9, "accuracy_error_deg": 0.0}}
    far = {"values": {"c_deg": 24.1, "accuracy_error_deg": 0.7},
           "terms": {"c_deg": 1.0, "accuracy_error_deg": 0.1}}
    assert terms_agree(close, optimum) == {"c_deg": True, "accuracy_error_deg": True}
    assert terms_agree(far, optimum) == {"c_deg": False, "accuracy_error_deg": False}


def test_the_baseline_is_called_paper_only_when_it_is_the_papers():
    from dataclasses import asdict

    from agents.fit import baseline_label
    from eyesim.reward import RewardWeights

    paper = {"weights": asdict(RewardWeights()), "pulse": "paper"}
    assert baseline_label(paper) == "paper"
    assert baseline_label({**paper, "pulse": "gamma3"}) == "trial 0"
    noisy = asdict(RewardWeights(extra={"endpoint_variance": 0.01}))
    assert baseline_label({"weights": noisy, "pulse": "paper"}) == "trial 0"


def test_report_lists_the_extra_weights():
    """fit.md shows a registered cost's weight (e.g. fit_noise's endpoint_variance) in the
    winner's weight table and in every trial's row, beside the five."""
    from dataclasses import asdict

    from agents.fit import report
    from eyesim.reward import RewardWeights

    def row(w):
        part = {"score": 1.0, "values": {"c_deg": 12.0}, "terms": {"c_deg": 0.0}}
        held = [{"direction": "horizontal", "amplitude_deg": 5.0, "human_mean_deg_s": 213.0,
                 "human_sd_deg_s": 29.0, "sim_deg_s": 200.0, "z": -0.4, "within_2sd": True}]
        return {"weights": asdict(w), "pulse": "gamma4", "search": part, "full": part,
                "held_out": held}

    noisy = RewardWeights(lambda_d=0.4, extra={"endpoint_variance": 0.0333})
    doc = {"sweep_dir": "multirun/fit/z", "n_trials": 2, "budget": 1500, "commit": "abc1234",
           "rows": {"fitted": row(noisy), "trial 0": row(RewardWeights())},
           "trials": [{"trial": 0, "score": 3.0, "pulse": "paper",
                       "weights": asdict(RewardWeights())},
                      {"trial": 1, "score": 2.0, "pulse": "gamma4", "weights": asdict(noisy)}]}
    text = report(doc)
    assert "| extra.endpoint_variance | 0.0333 | 0 |" in text
    assert "| 1 | 2.00 | gamma4 | " in text and text.rstrip().endswith("| 0.0333 |")
    plain = dict(doc, rows={"fitted": row(RewardWeights())}, trials=doc["trials"][:1])
    assert "extra." not in report(plain)


def test_report_says_when_the_optima_are_of_r_sigma():
    from dataclasses import asdict

    from agents.fit import report
    from eyesim.reward import RewardWeights

    def doc(noise):
        part = {"score": 1.0, "values": {"c_deg": 12.0}, "terms": {"c_deg": 0.0}}
        full = dict(part, noise=noise)
        held = [{"direction": "horizontal", "amplitude_deg": 5.0, "human_mean_deg_s": 213.0,
                 "human_sd_deg_s": 29.0, "sim_deg_s": 200.0, "z": -0.4, "within_2sd": True}]
        row = {"weights": asdict(RewardWeights()), "pulse": "paper", "search": part,
               "full": full, "held_out": held}
        return {"sweep_dir": "multirun/fit/z", "n_trials": 1, "budget": 1500, "commit": "abc",
                "rows": {"fitted": row}, "trials": [{"trial": 0, "score": 1.0, "pulse": "paper",
                                                     "weights": asdict(RewardWeights())}]}

    assert "R_sigma" not in report(doc(None))
    text = report(doc({"sigma": 0.0067, "copies": 8, "seed": 0}))
    assert "R_sigma" in text and "SD 0.0067 (8 antithetic draws" in text


def test_the_shipped_noise_preset_composes_with_its_two_noise_parts():
    """conf/reward/human_sdn.yaml (written by hand from docs/ioc.md's confirmation): the learner
    settings of reward=human, the narrow burst, and a reward whose noise costs are the
    signal-dependent parts alone, under the static estimate."""
    from hydra import compose, initialize_config_dir

    from agents.config import CONF_DIR, build_configs
    from agents.fit import FITTED_LEARNER
    from eyesim import noise
    from eyesim.reward import Reward

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["reward=human_sdn"])
    for key, (value, _) in FITTED_LEARNER.items():
        assert OmegaConf.select(cfg, key) == value, key
    env_cfg, _, _ = build_configs(cfg)
    assert env_cfg.pulse == "gamma8" and env_cfg.weights.noise_method == "static"
    costs = Reward.from_weights(env_cfg.weights).weights
    assert {c for c in costs if c in noise.COSTS} == {
        f"{noise.NAME}_signal", f"{noise.RELATIVE_NAME}_signal"}
