"""bench.critic_probe: the critic's view on the line from a policy's action to an optimum's,
and the ascent up the critic, on a short training run."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from eyesim import fit
from eyesim.env import SaccadeTask


@pytest.mark.slow  # a short training run
def test_probe_on_the_policys_own_actions_and_on_another(tmp_path, capsys, short_run):
    from agents.fit import OPTIMA_FILE
    from agents.runs import load_run
    from bench import critic_probe

    run = short_run
    r = load_run(run)
    task = SaccadeTask(replace(r.env_config, horizon_s=0.8))
    try:
        s = fit.figure_set(task)
        own = np.asarray(r.policy()(s.observation(task)))
        other = np.clip(own + 0.3, -1.0, 1.0)
        gap = s.step(task, other).reward - s.step(task, own).reward
    finally:
        task.rollout.close()
    for name, actions in (("own", own), ("other", other)):
        (tmp_path / name).mkdir()
        np.savez(tmp_path / name / OPTIMA_FILE, names=np.array(s.names), actions=actions)

    same = critic_probe.probe(run, tmp_path / "own", horizon_s=0.8, points=3, steps=0)
    for row in same["line"]:  # every point of the line is the policy's own action
        assert np.allclose(row["true"], 0.0, atol=0.0, equal_nan=True)
        assert np.allclose(row["critic"], 0.0, atol=0.0, equal_nan=True)
    assert same["ascent"][0]["gap"] == 0.0  # one computation, twice

    doc = critic_probe.probe(run, tmp_path / "other", horizon_s=0.8, points=3, steps=4,
                             every=2)
    assert [row["t"] for row in doc["line"]] == [0.0, 0.5, 1.0]
    assert [row["step"] for row in doc["ascent"]] == [0, 2, 4]
    assert doc["ascent"][0]["gap"] == pytest.approx(float(np.mean(gap)), rel=1e-12)
    assert sum(doc["n_per_bin"]) == len(s.names)
    assert critic_probe.main([str(run), str(tmp_path / "other"), "--horizon", "0.8",
                              "--points", "2", "--steps", "1", "--every", "1"]) == 0
    out = capsys.readouterr().out
    assert "t = 1.00" in out and "step    1" in out


def test_probe_refuses_a_missing_folder(tmp_path):
    from bench import critic_probe

    with pytest.raises(SystemExit):
        critic_probe.main([str(tmp_path / "nope"), str(tmp_path)])
