"""`make tune` (agents/tune.py): the Optuna search of the reward weights by the score."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from agents import tune

ROOT = Path(__file__).resolve().parent.parent
TINY = ["hydra/launcher=basic", "train.episodes=128", "train.batch_envs=64",
        "train.eval_every=128", "eval.n_chained=10",
        # a budget below these is refused (issue 27): every trial would tie untrained
        "train.random_episodes=64", "train.learning_starts=64"]


def run_tune(sweep_dir: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "agents.tune", "--multirun", f"hydra.sweep.dir={sweep_dir}",
           *TINY, *args]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)


def _rows(sweep_dir: Path) -> list[dict]:
    with open(sweep_dir / "tune.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow  # a learning run (make test-all, CI)
def test_two_trials_end_to_end_then_resume(tmp_path):
    """Trial 0 is the paper's weights; the table lists both; a resumed search goes on."""
    sweep = tmp_path / "tune"
    p = run_tune(sweep, "hydra.sweeper.n_trials=2")
    assert p.returncode == 0, p.stderr[-3000:]
    rows = _rows(sweep)
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE"]
    assert rows[0]["baseline"] == "True" and float(rows[0]["reward.lambda_e"]) == 1e-6
    assert float(rows[0]["reward.lambda_f"]) == 2.0 and float(rows[0]["reward.beta"]) == 0.6
    for r in rows:
        trial = json.loads((sweep / r["trial"] / "trial.json").read_text())
        assert float(r["score"]) == pytest.approx(trial["score"])
        table1 = json.loads((sweep / r["trial"] / "table1.json").read_text())
        assert table1["score"] == pytest.approx(trial["score"])
    text = (sweep / "tune.md").read_text()
    assert "## Best weights" in text and "for the paper's weights (trial 0" in text
    assert "| 1 | COMPLETE |" in text

    # an interrupted search: a trial left running; the same command resumes the study
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = optuna.load_study(study_name="eyesim-tune",
                                  storage=f"sqlite:///{sweep / tune.STORAGE_FILE}")
        study.ask()  # trial 2, RUNNING, never told
    p = run_tune(sweep, "hydra.sweeper.n_trials=4")
    assert p.returncode == 0, p.stderr[-3000:]
    rows = _rows(sweep)
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE", "FAIL", "COMPLETE"]
    assert rows[2]["failure"] == "interrupted"
    assert (sweep / "3" / "trial.json").is_file()  # numbering went on
    assert rows[3]["reward.lambda_e"] != rows[1]["reward.lambda_e"]  # no repeated proposal
    # the same study with another budget is refused: it would mix two searches
    p = run_tune(sweep, "hydra.sweeper.n_trials=5", "train.episodes=64")
    assert p.returncode == 2 and "resume it with the same overrides" in p.stderr
    assert not (sweep / "4").exists()


@pytest.mark.slow  # a learning run (make test-all, CI)
def test_a_failed_trial_is_recorded_and_the_search_goes_on(tmp_path):
    """Trial 0 (enqueued) points at a missing model and fails; trial 1 runs and completes."""
    sweep = tmp_path / "tune"
    good, bad = ROOT / "models" / "eye3" / "eye3.xml", "/nonexistent/eye.xml"
    p = run_tune(sweep, "hydra.sweeper.n_trials=2", "hydra.sweeper.params=null",
                 f"env.model_path=choice({good},{bad})", "hydra/sweeper/sampler=random",
                 "hydra.sweeper.sampler.seed=2", "~hydra.sweeper.baseline",
                 f"+hydra.sweeper.baseline={{env.model_path:{bad}}}")
    assert p.returncode == 0, p.stderr[-3000:]
    rows = _rows(sweep)
    assert [r["state"] for r in rows] == ["FAIL", "COMPLETE"]
    assert "eye model not found" in rows[0]["failure"]
    assert (sweep / "0" / "error.txt").is_file()
    assert "| 0 (paper) | FAIL |" in (sweep / "tune.md").read_text()


@pytest.mark.parametrize("space,named", [
    ("reward.lambda_o=interval(-1.0,2.0)", "reward.lambda_o has a negative lower bound -1"),
    ("reward.lambda_f=choice(1.0,-2.0)", "reward.lambda_f has a negative choice -2"),
    ("reward.beta=interval(2.0,1.0)", "the interval"),
])
def test_search_space_bounds(space, named):
    with pytest.raises(tune.SearchSpaceError, match=named.replace("(", r"\(")):
        tune.check_search_space([space])
    assert tune.check_search_space(["reward.lambda_o=interval(0,4)"]) == [
        ("reward.lambda_o", ["reward.lambda_o=0.0", "reward.lambda_o=4.0"])]


@pytest.mark.parametrize("bad,named", [
    ("reward.lambda_o=interval(-1,2)", "reward.lambda_o has a negative lower bound"),
    ("env.pulse=choice(paper,square)", "env.pulse=square"),
    ("reward.duration=choice(settling,onset)", "reward.duration=onset"),
])
@pytest.mark.slow
def test_a_bad_search_space_stops_before_any_trial(tmp_path, bad, named):
    sweep = tmp_path / "tune"
    p = run_tune(sweep, bad)
    assert p.returncode == 2, p.stderr[-2000:]
    assert named in p.stderr
    assert not (sweep / "0").exists()
