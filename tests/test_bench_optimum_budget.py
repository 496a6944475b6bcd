"""bench.optimum_budget: smaller budgets read off one search, and its table."""

from __future__ import annotations

import re

import numpy as np
import pytest

from bench import optimum_budget
from eyesim import optimal
from eyesim.env import SaccadeConfig, SaccadeTask

PRIMARY = (np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))


def test_a_smaller_budget_is_the_same_search_stopped_earlier():
    task = SaccadeTask(SaccadeConfig(nthread=1))
    try:
        # IPOP with a tolfun so loose that every run stops after one generation: runs of 6,
        # 12 and 24 (a budget of 30 fits the first two only)
        cfg = optimal.CMAConfig(budget=60, popsize=6, restarts=2, tolfun=1e3, seed=4,
                                settled_only=False)
        long = optimal.optimise(task, *PRIMARY, (8.0, -4.0), cfg, seed=[4, 0])
        for b in (6, 18, 30):
            short = optimal.optimise(task, *PRIMARY, (8.0, -4.0),
                                     optimal.CMAConfig(**{**cfg.__dict__, "budget": b}),
                                     seed=[4, 0])
            np.testing.assert_array_equal(optimum_budget.action_at(long, b), short.action)
        assert [r["popsize"] for r in long.runs] == [6, 12, 24]
        np.testing.assert_array_equal(optimum_budget.action_at(long, 60), long.action)
        with pytest.raises(ValueError, match="below the first generation"):
            optimum_budget.action_at(long, 5)
    finally:
        task.rollout.close()


@pytest.mark.slow  # 10-30 s: keeps make test under 5 min on 2 cores
def test_cli_prints_every_mark_and_reads_its_searches_back(tmp_path, capsys):
    argv = ["--budget", "24", "--marks", "12", "--seeds", "0,1", "--nthread", "1",
            "--save", str(tmp_path)]
    assert optimum_budget.main(argv) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| 12 |")
            or line.startswith("| 24 |")]
    assert len(rows) == 2 and re.search(r"seed 1: .* \d+ of 30 searches stopped by the budget", out)
    saved = sorted(p.name for p in tmp_path.iterdir())
    assert saved == ["budget_s0.npz", "budget_s1.npz"]
    stamp = {p: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    assert optimum_budget.main(argv) == 0  # read back, not searched again
    assert {p: p.stat().st_mtime_ns for p in tmp_path.iterdir()} == stamp
    assert [line for line in capsys.readouterr().out.splitlines()
            if line.startswith("| 12 |") or line.startswith("| 24 |")] == rows
    # --best-out: each saccade's action is one seed's at the full budget, as policy= reads it
    assert optimum_budget.main([*argv, "--best-out", str(tmp_path / "best")]) == 0
    from agents.fit import load_optima
    from eyesim import fit

    with np.load(tmp_path / "budget_s0.npz") as z0, np.load(tmp_path / "budget_s1.npz") as z1:
        names, seeds = [str(n) for n in z0["names"]], np.stack([z0["actions"][-1],
                                                                z1["actions"][-1]])
    task = SaccadeTask(SaccadeConfig(nthread=1))
    try:
        assert names == fit.figure_set(task).names
    finally:
        task.rollout.close()
    best = load_optima(tmp_path / "best", names)
    assert best is not None and best.shape == seeds.shape[1:]
    assert all(any(np.array_equal(best[i], seeds[s, i]) for s in (0, 1))
               for i in range(len(names)))
    assert not np.array_equal(seeds[0], seeds[1])  # two seeds: a choice was made
    with np.load(tmp_path / "budget_s0.npz") as z0, np.load(tmp_path / "budget_s1.npz") as z1:
        early = np.stack([z0["actions"][0], z1["actions"][0]])  # the mark at 12
    at12 = load_optima(tmp_path / "best" / "at12", names)
    assert at12 is not None and all(any(np.array_equal(at12[i], early[s, i]) for s in (0, 1))
                                    for i in range(len(names)))
    # --fresh: the per-saccade best's R_sigma on draws no search used (read back, not searched)
    assert optimum_budget.main([*argv, "--fresh", "4", "--fresh-sigma", "0.01"]) == 0
    line = re.search(r"per-saccade best at 24: R_sigma on 4 fresh draws \(SD 0.01, noise seed "
                     r"1\): (-?[\d.]+)", capsys.readouterr().out)
    from dataclasses import replace

    from agents.fit import compose_fit
    from eyesim.smoothing import SmoothedTask

    env_cfg, _ = compose_fit(["reward=human"])
    task = SaccadeTask(replace(env_cfg, nthread=1))
    try:
        want = fit.figure_set(task).step(SmoothedTask(task, 0.01, 4, 1), best).reward.mean()
    finally:
        task.rollout.close()
    assert line and float(line[1]) == pytest.approx(want, abs=5e-5)  # printed to 4 decimals
    assert optimum_budget.main([*argv, "--fresh", "4"]) == 2  # no SD to score at
    assert "give fit.noise_sigma or --fresh-sigma" in capsys.readouterr().err


def test_cli_refuses_a_mark_above_the_budget(capsys):
    assert optimum_budget.main(["--budget", "24", "--marks", "48"]) == 2
    assert "every mark" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--budget", "5", "--marks", "5"], "must hold one generation"),
    (["fit.bogus=1"], "Could not override 'fit.bogus'"),
])
def test_cli_refuses_a_bad_config_with_one_error_before_any_search(argv, message, capsys):
    assert optimum_budget.main(["--nthread", "1", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_a_random_start_seed_searches_from_elsewhere(tmp_path, capsys):
    """rN: the same CMA-ES seed from uniform random actions, saved apart from seed N's."""
    argv = ["--budget", "12", "--marks", "12", "--seeds", "0,r0", "--nthread", "1",
            "--save", str(tmp_path)]  # one generation of each search
    assert optimum_budget.main(argv) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["budget_s0.npz", "budget_sr0.npz"]
    with np.load(tmp_path / "budget_s0.npz") as a, np.load(tmp_path / "budget_sr0.npz") as b:
        assert not np.allclose(a["actions"], b["actions"])
    out = capsys.readouterr().out
    assert "seed r0:" in out
    held = re.search(r"held by: seed 0 (\d+), seed r0 (\d+)", out)
    assert held and int(held[1]) + int(held[2]) == 30
    assert re.search(r"best from random starts beats .*: \d+", out)
    assert re.search(r"best from the box centre beats .*: \d+", out)
    assert optimum_budget.parse_seed(" r12") == (12, "r")
    assert optimum_budget.parse_seed("w3") == (3, "w") and optimum_budget.parse_seed("4") == (4, "")
    assert optimum_budget.main(["--budget", "24", "--seeds", "0,x1"]) == 2
    assert "r<integer>" in capsys.readouterr().err


@pytest.mark.slow
def test_noise_sigma_searches_r_sigma_and_keeps_its_cache_apart(tmp_path, capsys):
    """fit.noise_sigma: the search and its mean are of R_sigma (eyesim.smoothing), below the
    noise-free reward of the same actions; a noise-free cache is not read back for it."""
    base = ["--budget", "12", "--marks", "12", "--seeds", "0", "--nthread", "1",
            "--save", str(tmp_path)]
    assert optimum_budget.main(base) == 0
    plain = capsys.readouterr().out
    stamp = (tmp_path / "budget_s0.npz").stat().st_mtime_ns
    noisy = [*base, "--best-out", str(tmp_path / "best"), "fit.noise_sigma=0.2",
             "fit.noise_copies=2"]
    assert optimum_budget.main(noisy) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "budget_s0.npz").stat().st_mtime_ns != stamp  # searched again
    free = re.search(r"Noise-free reward of the per-saccade best at 12: (-?[\d.]+)", out)
    row = re.search(r"^\| 12 \| (-?[\d.]+) \| (-?[\d.]+) \|", out, re.M)
    assert "R_sigma" in out and free and row and "R_sigma" not in plain
    # noise of SD 0.2 on a short search's optimum costs reward on average
    assert float(row[2]) < float(free[1])
    with np.load(tmp_path / "budget_s0.npz") as z:
        assert list(z["noise"]) == [0.2, 2.0, 0.0]


@pytest.mark.slow
def test_a_warm_seed_starts_from_another_optimum(tmp_path, capsys):
    """wN: seed N from --warm-from's actions with the warm step size; refused without it."""
    cold = ["--budget", "12", "--marks", "12", "--seeds", "0", "--nthread", "1",
            "--best-out", str(tmp_path / "cold")]
    assert optimum_budget.main(cold) == 0
    assert optimum_budget.main(["--budget", "12", "--marks", "12", "--seeds", "w0"]) == 2
    assert "--warm-from" in capsys.readouterr().err
    assert optimum_budget.main(["--budget", "12", "--marks", "12", "--seeds", "w0", "--warm-from",
                                str(tmp_path)]) == 2
    assert "holds no optimum" in capsys.readouterr().err
    warm = ["--budget", "12", "--marks", "12", "--seeds", "w0", "--nthread", "1",
            "--warm-from", str(tmp_path / "cold"), "--save", str(tmp_path / "s")]
    assert optimum_budget.main(warm) == 0
    from agents.fit import load_optima

    with np.load(tmp_path / "s" / "budget_sw0.npz") as z:
        names, x0, found = [str(n) for n in z["names"]], z["x0"], z["actions"][-1]
    start = load_optima(tmp_path / "cold", names)
    np.testing.assert_array_equal(x0, start)
    # one generation at the warm step size (0.15) moves near its start (or keeps it, a warm
    # search's best never being below its start)
    step = np.abs(found - start).max(axis=1)
    assert np.any(step > 0) and np.median(step) < 0.6
