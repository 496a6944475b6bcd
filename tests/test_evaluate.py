"""eyesim.evaluate: a trained run gets every output; the verdicts tell good from goal-blind."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg
from omegaconf import OmegaConf
from scipy import integrate

from agents import evaluate as evaluate_cli
from agents.runs import reward_preset
from eyesim import evaluate, pulse
from eyesim import report as report_md
from eyesim.env import SaccadeTask
from eyesim.reward import RewardWeights
from eyesim.rollout import BatchRollout

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TINY_TRAINING = [
    "train.episodes=512", "train.batch_envs=64", "train.eval_every=256",
    "train.learning_starts=256", "train.random_episodes=256", "eval.enabled=false",
    "record.enabled=false", "train.progress=false",
]
TABLE1_KEYS = (
    "accuracy_error_deg", "settling_time_s", "listing_mean_deg", "listing_sd_deg",
    "listing_fit_sd_deg", "listing_sd_er_deg", "listing_endpoint_sd_deg", "overshoot_pct",
    "energy", "energy_unit", "n_saccades", "main_sequence", "duration", "skewness",
    "cross_coupling",
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A run directory trained for 512 saccades (checkpoint, snapshots, metrics.csv)."""
    from hydra import compose, initialize_config_dir

    from agents.train import train

    run_dir = tmp_path_factory.mktemp("run")
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=TINY_TRAINING)
    train(cfg, run_dir)
    return run_dir


@pytest.fixture(scope="module")
def task():
    task = SaccadeTask()
    yield task
    task.rollout.close()


def _accuracy_row(report: str) -> str:
    rows = [line for line in report.splitlines() if line.startswith("| accuracy error")]
    assert len(rows) == 1, report
    return rows[0]


# ------------------------------------------------------------------------- a trained run
def test_evaluate_run_writes_every_file(tiny_run):
    out = evaluate_cli.evaluate_run(tiny_run, n_chained=60, n_mild=30)

    for name in evaluate.OUTPUTS:
        assert (tiny_run / name).is_file(), name
    table = json.loads((tiny_run / "table1.json").read_text())
    assert table == json.loads(json.dumps(out))
    for key in TABLE1_KEYS:
        assert key in table, key
    assert table["energy_unit"] == "deg^2/s"
    assert table["n_saccades"] + table["n_diverged"] == 60
    assert table["mild"]["n_saccades"] + table["mild"]["n_diverged"] == 30
    # the Fig. 7 stages are the snapshots the training saved, in episode order
    episodes = sorted(int(p.stem.split("_")[1]) for p in (tiny_run / "snapshots").glob("*.pt"))
    assert table["training_stages"] == [f"{e} episodes" for e in episodes]

    for name in evaluate.FIGURES:
        path = tiny_run / name
        assert path.read_bytes()[:8] == PNG_SIGNATURE, name
        img = mpimg.imread(path)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300, (name, img.shape)
        assert np.ptp(img[..., :3]) > 0.5, f"{name} is blank"

    report = (tiny_run / "report.md").read_text()
    assert "| property | standard set | milder set | paper |" in report
    row = _accuracy_row(report)
    assert row.split("|")[-2].strip() in ("inside", "outside", "n/a")
    assert "Euler-Rodrigues" in report and "milder set" in report
    assert "- Reward weights: **full** (paper column: Table I row `full`)." in report
    # a reward that is not a row of Table I is named as what it is, beside the full row
    text = report_md.render({**table, "reward_name": "human"}, "t")
    assert "- Reward weights: **human**, not a row of the paper's Table I (paper column: " \
           "Table I row `full`)." in text and "**full**" not in text


def test_cli_names_a_missing_run_dir(tmp_path, capsys):
    missing = tmp_path / "no_such_run"
    assert evaluate_cli.main([f"run_dir={missing}"]) == 2
    assert str(missing) in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert evaluate_cli.main([f"run_dir={tmp_path / 'empty'}"]) == 2
    assert "checkpoint.pt" in capsys.readouterr().err
    assert evaluate_cli.main(["n_chained=5"]) == 2
    assert "run_dir" in capsys.readouterr().err
    with pytest.raises(ValueError, match="n_chaned"):
        evaluate_cli.parse_args(["run_dir=x", "n_chaned=5"])
    assert evaluate_cli.parse_args(["run_dir=x", "n_mild=7", "record=false"]) == {
        "run_dir": "x", "n_mild": 7, "record": False}


# ------------------------------------------------------------------------------ verdicts
def _static_inverse(task: SaccadeTask, n: int = 120, settle_s: float = 1.5, seed: int = 0):
    """Motor angles (H, R, L) deg that hold the eye at a rotation vector, from the plant itself.

    Motors held at angles spread by plant.md's small-angle gains over +-45 deg are simulated
    until the eye settles; a cubic polynomial fitted to (settled orientation -> motor angles)
    is the inverse of the static plant.
    """
    rng = np.random.default_rng(seed)
    r = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-45, 45, (n, 2))])
    u = np.column_stack([r[:, 2] / 1.46, (r[:, 1] / 1.57 - r[:, 0] / 0.16) / 2,
                         (r[:, 1] / 1.57 + r[:, 0] / 0.16) / 2])
    br = BatchRollout(model=task.config.model_path, nthread=2)
    steps = int(round(settle_s / br.dt))
    traj = br.simulate(np.repeat(np.radians(u)[:, None], steps + 1, axis=1),
                       np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
    br.close()
    settled = traj.rotvec_deg[:, -1]

    def features(v):
        x = np.asarray(v) / 40.0
        cols = [np.ones(len(x))]
        for degree in (1, 2, 3):
            for c in itertools.combinations_with_replacement(range(3), degree):
                cols.append(np.prod(x[:, list(c)], axis=1))
        return np.column_stack(cols)

    coef, *_ = np.linalg.lstsq(features(settled), u, rcond=None)
    return lambda goal_deg: features(np.column_stack([np.zeros(len(goal_deg)), goal_deg])) @ coef


def _matched_pulse_step_policy(task: SaccadeTask):
    """Reads the goal from the state and sends a matched pulse-step to it (gains: plant.md)."""
    inverse = _static_inverse(task)
    scale = task.config.obs_scale_goal_deg

    def policy(obs):
        goal = np.asarray(obs, float)[:, 6:8] * scale
        n = len(goal)
        B = np.full((n, 3), 120.0)
        k = np.tile([17.7, 5.0, 5.0], (n, 1))  # H horizontal, R and L vertical (1/s)
        return task.params_to_action(B, inverse(goal), k)

    return policy


def test_goal_blind_policy_fails_accuracy_and_a_matched_pulse_step_passes(task, tmp_path):
    blind = evaluate.evaluate_policy(lambda o: np.zeros((len(o), 9)), task, tmp_path / "blind",
                                     n_chained=40, n_mild=20, seed=3, figures=False)
    # zero actions leave every motor at 0: the eye never leaves primary position, and every
    # goal is at least 3 deg (standard) / 5 deg (milder) away from it
    assert blind["accuracy_error_deg"] >= 3.0
    assert blind["mild"]["accuracy_error_deg"] >= 5.0
    assert blind["verdicts"]["standard"]["accuracy_error_deg"] == "outside"
    assert blind["verdicts"]["mild"]["accuracy_error_deg"] == "outside"
    assert "outside" in _accuracy_row((tmp_path / "blind" / "report.md").read_text())

    good = evaluate.evaluate_policy(_matched_pulse_step_policy(task), task, tmp_path / "good",
                                    n_chained=40, n_mild=20, seed=3, figures=False)
    assert good["accuracy_error_deg"] <= 0.64
    assert good["verdicts"]["standard"]["accuracy_error_deg"] == "inside"
    assert good["verdicts"]["mild"]["accuracy_error_deg"] == "inside"
    assert "inside" in _accuracy_row((tmp_path / "good" / "report.md").read_text())
    # its motors get pulses of one fixed B each, so the horizontal component of the Fig. 11
    # saccades does not depend on the vertical one: the independent-generator case
    assert good["cross_coupling"]["nearer"] == "one"
    assert good["verdicts"]["cross_coupling"] == "outside"


# ------------------------------------------------------------------------------- helpers
def test_step_only_command_is_the_integrated_pulse(task):
    """Fig. 8's step-only command equals u0 + k int_0^t p (trapezoid integration of eq. 3)."""
    rng = np.random.default_rng(1)
    u0 = rng.uniform(-10, 10, (4, 3))
    D = rng.uniform(-25, 25, (4, 3))
    B = rng.uniform(20, 150, (4, 3))
    k = rng.uniform(2, 25, (4, 3))
    t = np.linspace(0.0, task.t[-1], 20001)
    p = pulse.pulse(t, u0, B, D, k)  # (4, T, 3), deg
    integral = integrate.cumulative_trapezoid(p, t, axis=1, initial=0.0)
    expected = u0[:, None] + k[:, None] * integral
    got = np.degrees(evaluate.step_only_commands(task, u0, B, D, k))
    idx = np.searchsorted(t, task.t)
    np.testing.assert_allclose(got, expected[:, idx], atol=1e-4)
    np.testing.assert_allclose(got[:, -1], D, atol=0.05)  # the step still ends at D


def test_reward_preset_names_the_table_row():
    assert reward_preset(RewardWeights()) == "full"
    assert reward_preset(RewardWeights(lambda_f=0.0)) == "no_force"
    assert reward_preset(RewardWeights(lambda_o=0.0)) == "no_overshoot"
    assert reward_preset(RewardWeights(lambda_e=0.0)) == "no_energy"
    assert reward_preset(RewardWeights(lambda_a=7.0)) is None


def test_reward_preset_finds_a_fitted_preset_outside_table1():
    """conf/reward/human.yaml keeps its weights under ``reward:`` (a global package): not a row
    of Table I, but a preset, and report.md names it."""
    doc = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "reward" / "human.yaml"))
    human = RewardWeights(**doc["reward"])
    assert reward_preset(human) is None
    assert reward_preset(human, table1_only=False) == "human"
    assert reward_preset(RewardWeights(), table1_only=False) == "full"
    assert reward_preset(RewardWeights(lambda_a=7.0), table1_only=False) is None
