"""bench.noise_optimum best: the per-saccade best of several saved optima of the figure set."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from agents.config import CONF_DIR
from agents.fit import check_config
from bench import noise_optimum
from eyesim import fit
from eyesim.env import SaccadeTask


def test_best_takes_each_saccades_best_settled_search(tmp_path, capsys):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("fit", overrides=["reward=human"])
    env_cfg, _ = check_config(cfg)
    task = SaccadeTask(replace(env_cfg, nthread=1))
    try:
        figs = fit.figure_set(task)
        rng = np.random.default_rng(0)
        cands = [rng.uniform(-1, 1, (len(figs), task.act_dim)), np.zeros((len(figs), task.act_dim))]
        for i, a in enumerate(cands):
            (tmp_path / str(i)).mkdir()
            order = rng.permutation(len(figs))  # a saved file's order is its own
            np.savez(tmp_path / str(i) / "optimum_w0.npz", names=np.array(figs.names)[order],
                     actions=a[order])
        rank = []
        for a in cands:
            res = figs.step(task, a)
            ok = task.command_settled(figs.u0_deg, res.params["B"], res.params["D"],
                                      res.params["k"])
            rank.append(np.where(ok, res.reward, res.reward - 1000.0))
    finally:
        task.rollout.close()
    assert noise_optimum.main(["best", "--preset", "human", "--nthread", "1", "--out",
                               str(tmp_path / "best"), str(tmp_path / "0"),
                               str(tmp_path / "1")]) == 0
    with np.load(tmp_path / "best" / "optimum.npz") as z:
        assert list(z["names"]) == list(figs.names)
        want = np.stack(cands)[np.argmax(np.stack(rank), axis=0), np.arange(len(figs))]
        np.testing.assert_array_equal(z["actions"], want)
    out = capsys.readouterr().out
    assert "per-saccade best of 2: S" in out
    # each search is held to the best term by term, as a policy is (agents.fit.terms_agree)
    lines = [ln for ln in out.splitlines() if "against the best:" in ln]
    assert [ln.split(" against")[0] for ln in lines] == [str(tmp_path / "0"), str(tmp_path / "1")]
    assert all("terms within 20%" in ln for ln in lines)
    # a search against a best made of it alone agrees on every term
    assert noise_optimum.main(["best", "--preset", "human", "--nthread", "1",
                               str(tmp_path / "0")]) == 0
    (line,) = [ln for ln in capsys.readouterr().out.splitlines() if "against the best:" in ln]
    n, of = line.split("best: ")[1].split(" terms")[0].split(" of ")
    assert n == of and line.endswith("differ: none")


def test_best_names_a_missing_folder(tmp_path):
    with pytest.raises(SystemExit, match="no such file"):
        noise_optimum.main(["best", str(tmp_path / "nope")])
