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


def test_cli_refuses_a_mark_above_the_budget(capsys):
    assert optimum_budget.main(["--budget", "24", "--marks", "48"]) == 2
    assert "every mark" in capsys.readouterr().err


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
    assert optimum_budget.parse_seed(" r12") == (12, True)
    assert optimum_budget.main(["--budget", "24", "--seeds", "0,x1"]) == 2
    assert "r<integer>" in capsys.readouterr().err
