"""bench.held_out: the held-out table of one reward's optimum, without any policy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.fit import HELD_OUT_FILE, OPTIMA_FILE, compose_fit, load_optima
from bench import held_out
from eyesim import fit
from eyesim.env import SaccadeTask

ARGV = ["--budget", "24", "--nthread", "1"]


def test_cli_writes_the_pooled_optimum_and_its_table(tmp_path, capsys):
    argv = [*ARGV, "--seeds", "0,r1", "--save", str(tmp_path / "s"), "--out", str(tmp_path)]
    assert held_out.main(argv) == 0
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / HELD_OUT_FILE).read_text())
    rows = doc["held_out"]
    assert len(rows) == len(fit.HOPF_2018) and doc["budget"] == 24
    assert f"{sum(r['within_2sd'] for r in rows)} of {len(rows)} |" in out
    for r in rows:  # the row's verdict is its own z, and the row is printed
        assert r["within_2sd"] == (abs(r["z"]) <= 2.0)
        assert f"| {r['direction']} | {r['amplitude_deg']:g} | " in out
    # the pooled action of each saccade is one seed's, and no seed's is better under the reward
    env_cfg, _ = compose_fit(["reward=human"])
    from dataclasses import replace

    task = SaccadeTask(replace(env_cfg, nthread=1))
    try:
        held = fit.held_out_set(task)
        best = load_optima(tmp_path / "held_out", held.names)
        seeds = []
        for s in ("0", "r1"):
            with np.load(tmp_path / "s" / "held_out" / f"budget_s{s}.npz") as z:
                seeds.append(z["actions"][-1])
        assert all(any(np.array_equal(best[i], a[i]) for a in seeds) for i in range(len(held)))
        res = held.step(task, best)
        # the written rewards and peak velocities are this action's (one process, one task)
        np.testing.assert_allclose(res.reward, doc["reward"], rtol=1e-12)
        rows_again = fit.held_out(held, res.metrics["peak_velocity_deg_s"])
        assert [r["sim_deg_s"] for r in rows_again] == pytest.approx(
            [r["sim_deg_s"] for r in rows], rel=1e-9)
        ok = task.command_settled(held.u0_deg, res.params["B"], res.params["D"], res.params["k"])
        own = []
        for a in seeds:
            other = held.step(task, a)
            own.append(other.reward)
            # settled first, then the higher reward (eyesim.fit.warm_start's ranking)
            assert np.all(~ok | (res.reward >= other.reward - 1e-12))
            # each seed's own column is its own action's
            key = ("0", "r1")[len(own) - 1]
            mine = doc["per_seed"][key]
            np.testing.assert_allclose(mine["reward_searched"], other.reward, rtol=1e-12)
            assert [r["sim_deg_s"] for r in mine["held_out"]] == pytest.approx(
                [r["sim_deg_s"] for r in fit.held_out(
                    held, other.metrics["peak_velocity_deg_s"])], rel=1e-9)
        top = np.max(own, axis=0)
        for key, r in zip(("0", "r1"), own, strict=True):
            assert doc["per_seed"][key]["behind"] == int(np.sum(r < top - 0.005 * np.abs(top)))
        assert (f"saccades more than 0.5% below the best of the seeds in R: seed 0 "
                f"{doc['per_seed']['0']['behind']}, seed r1 {doc['per_seed']['r1']['behind']} "
                f"of {len(held)}") in out
        cols = (doc["per_seed"]["0"]["held_out"], doc["per_seed"]["r1"]["held_out"])
        for r, a, b in zip(rows, *cols, strict=True):
            v = (a["sim_deg_s"], b["sim_deg_s"])
            assert (f"| {a['sim_deg_s']:.0f} | {b['sim_deg_s']:.0f} | {r['sim_deg_s']:.0f} | "
                    f"{max(v) - min(v):.0f} |") in out
    finally:
        task.rollout.close()
    # read back from --save, not searched again
    stamp = {p: p.stat().st_mtime_ns for p in (tmp_path / "s" / "held_out").iterdir()}
    assert held_out.main(argv) == 0
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "s" / "held_out").iterdir()} == stamp
    # a wN seed starts from what --out wrote
    assert held_out.main([*ARGV, "--seeds", "w0", "--warm-from", str(tmp_path),
                          "--save", str(tmp_path / "w")]) == 0
    with np.load(tmp_path / "w" / "held_out" / "budget_sw0.npz") as z:
        np.testing.assert_array_equal(z["x0"], best)


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "w0"], "--warm-from, which is not given"),
    (["--seeds", "x1"], "--seeds are integers"),
    (["--seeds", ","], "must name one seed"),
    (["--budget", "0"], "must name one seed, --budget be >= 1"),
    (["--tol", "-1"], "--tol >= 0"),
    (["--seeds", "w0", "--warm-from", "/nonexistent/eyesim"], "no such directory"),
    (["--budget", "5"], "must hold one generation"),
    (["fit.bogus=1"], "Could not override 'fit.bogus'"),
    (["fit.noise_sigma=2"], "fit.noise_sigma must be a number in [0, 1]"),
    (["--fresh", "3"], "--fresh is an even number"),
    (["--fresh", "4", "--fresh-sigma", "0"], "a pre-tanh SD in (0, 1]"),
    (["--fresh", "4"], "give fit.noise_sigma or --fresh-sigma"),
])
def test_bad_arguments_stop_before_any_search(argv, message, capsys):
    assert held_out.main([*ARGV, *argv]) == 2
    assert message in capsys.readouterr().err


def test_warm_from_without_a_held_out_optimum_is_refused(tmp_path, capsys):
    (tmp_path / OPTIMA_FILE).write_bytes(b"")  # a folder, but no held_out/optimum.npz
    assert held_out.main([*ARGV, "--seeds", "w0", "--warm-from", str(tmp_path)]) == 2
    assert "holds no held-out optimum" in capsys.readouterr().err


def test_fresh_draws_score_the_optimum_on_noise_no_search_used(tmp_path):
    from dataclasses import replace

    from eyesim.smoothing import SmoothedTask

    argv = [*ARGV, "--seeds", "0", "--out", str(tmp_path), "--fresh", "4", "--fresh-sigma",
            "0.01", "fit.noise_seed=3"]
    assert held_out.main(argv) == 0
    doc = json.loads((tmp_path / HELD_OUT_FILE).read_text())
    assert doc["noise"] is None and doc["fresh"]["seed"] == 4  # noise seed + 1
    env_cfg, _ = compose_fit(["reward=human"])
    task = SaccadeTask(replace(env_cfg, nthread=1))
    try:
        held = fit.held_out_set(task)
        act = load_optima(tmp_path / "held_out", held.names)
        want = held.step(SmoothedTask(task, 0.01, 4, 4), act).reward
        other = held.step(SmoothedTask(task, 0.01, 4, 0), act).reward
    finally:
        task.rollout.close()
    # the same computation in one process (same batch, one thread): equal to rounding
    np.testing.assert_allclose(doc["fresh"]["reward_sigma"], want, rtol=1e-12)
    assert not np.allclose(want, other)  # other draws give another R_sigma


@pytest.mark.slow  # 10-30 s: keeps make test under 5 min on 2 cores
def test_a_listing_start_seed_starts_at_each_goals_equilibrium(tmp_path, capsys):
    """lN: CMA-ES starts at the command whose step holds the goal at rest on Listing's plane
    (B and k at the box centre), with the cold step size."""
    assert held_out.main([*ARGV, "--seeds", "l0", "--save", str(tmp_path)]) == 0
    assert "seed l0:" in capsys.readouterr().out
    env_cfg, _ = compose_fit(["reward=human"])
    from dataclasses import replace

    from eyesim.env import equilibrium_quat
    from eyesim.rotations import quat_to_rotvec

    task = SaccadeTask(replace(env_cfg, nthread=1))
    try:
        held = fit.held_out_set(task)
        with np.load(tmp_path / "held_out" / "budget_sl0.npz") as z:
            x0 = z["x0"]
        np.testing.assert_array_equal(x0, fit.listing_start(task, held))
        params, _ = task.action_to_params(x0)
        mid, _ = task.action_to_params(np.zeros_like(x0))
        np.testing.assert_allclose(params["B"], mid["B"], rtol=1e-12)
        np.testing.assert_allclose(params["k"], mid["k"], rtol=1e-12)
        # motors held at D settle the eye at the goal with no torsion (listing_starts' own
        # tolerance is 0.02 deg; a 4 s settle leaves well under that)
        rest = np.degrees(quat_to_rotvec(equilibrium_quat(params["D"], task.rollout, 4.0)))
        np.testing.assert_allclose(rest[:, 1:], held.goal_deg, atol=0.05)
        np.testing.assert_allclose(rest[:, 0], 0.0, atol=0.05)
    finally:
        task.rollout.close()
