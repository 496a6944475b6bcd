"""The Table I sweep: Hydra multirun (joblib, submitit_local), pre-launch checks, ablation table.

The sweeps run the real CLI (``python -m agents.train --multirun``) with a tiny training budget
in a temporary directory; training and evaluation (table1.json) really run. The aggregator is
also tested alone on synthetic run directories whose statistics are known by hand.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from agents import ablation

ROOT = Path(__file__).resolve().parent.parent
CONF = ROOT / "conf"
PY = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() \
    else sys.executable
TINY = [
    "train.episodes=256",
    "train.batch_envs=64",
    "train.eval_every=256",
    "train.learning_starts=128",
    "train.random_episodes=128",
    "train.eval_chains=2",
    "train.eval_saccades=2",
    "eval.n_chained=20",
    "eval.n_mild=10",
    "record.enabled=false",
    "train.progress=false",
]
# The default run directory name joins every override; with TINY's it is about 255 bytes, the
# longest file name Linux allows (test_too_long_run_directory_name_stops_before_launch), so
# the sweeps here name their runs by job number.
BY_NUMBER = "hydra.sweep.subdir=${hydra.job.num}"
# Table I of the paper, typed in from docs/reference/human.md (not from the code).
PAPER_ACCURACY = {"full": 0.64, "no_force": 0.27}
PAPER_LISTING_SD = {"full": 0.58, "no_force": 0.76}


def multirun(tmp_path: Path, *overrides: str, timeout: float = 240.0):
    """Run the sweep CLI with ``hydra.sweep.dir=<tmp_path>/sweep``; (process, sweep dir)."""
    sweep_dir = tmp_path / "sweep"
    cmd = [PY, "-m", "agents.train", "--multirun", *overrides, f"hydra.sweep.dir={sweep_dir}"]
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=timeout,
                          env=env)
    return proc, sweep_dir


def run_dirs(sweep_dir: Path) -> list[Path]:
    """Job directories (holding .hydra/overrides.yaml), by job number."""
    dirs = [p.parent.parent for p in sweep_dir.rglob(".hydra/overrides.yaml")
            if ".submitit" not in p.parts]
    return sorted(dirs, key=lambda d: int(d.name))


def read_csv(path: Path) -> dict[str, dict]:
    with open(path, newline="") as fh:
        return {row["group"]: row for row in csv.DictReader(fh)}


def overrides_of(run_dir: Path) -> dict[str, str]:
    lines = OmegaConf.load(run_dir / ".hydra" / "overrides.yaml")
    return dict(str(x).split("=", 1) for x in lines)


# ---------------------------------------------------------------- aggregator, synthetic runs
def _reward_preset(name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF / "reward" / f"{name}.yaml"))


def _fake_run(run_dir: Path, overrides: list[str], reward: dict, seed: int,
              table1: dict | None, error: str | None = None) -> None:
    (run_dir / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create(overrides), run_dir / ".hydra" / "overrides.yaml")
    OmegaConf.save(OmegaConf.create({"seed": seed, "reward": reward}),
                   run_dir / ".hydra" / "config.yaml")
    if table1 is not None:
        (run_dir / "table1.json").write_text(json.dumps(table1))
    if error is not None:
        (run_dir / "error.txt").write_text(f"Traceback (most recent call last):\n{error}\n")


def _fake_sweep(sweep_dir: Path, task: list[str], params: dict | None = None) -> None:
    sweep_dir.mkdir(parents=True)
    cfg = {"hydra": {"overrides": {"task": task}, "sweeper": {"params": params}}}
    OmegaConf.save(OmegaConf.create(cfg), sweep_dir / "multirun.yaml")


def test_aggregator_mean_sd_paper_row_and_missing_runs(tmp_path):
    sweep = tmp_path / "sweep"
    _fake_sweep(sweep, ["reward=full,no_force", "seed=0,1,2"], {"env.nthread": "1"})
    acc = {("full", 0): 1.0, ("full", 1): 2.0, ("full", 2): 6.0, ("no_force", 0): 0.5}
    sd_er = {("full", 0): 0.2, ("full", 1): None, ("full", 2): 0.4, ("no_force", 0): 0.3}
    num = 0
    for preset, seed in itertools.product(["full", "no_force"], [0, 1, 2]):
        if (preset, seed) == ("no_force", 2):
            continue  # the job never started: no directory
        table = None
        if (preset, seed) in acc:
            table = {"accuracy_error_deg": acc[preset, seed],
                     "listing_sd_er_deg": sd_er[preset, seed], "energy_unit": "deg^2/s"}
        _fake_run(sweep / str(num), ["env.nthread=1", f"reward={preset}", f"seed={seed}"],
                  _reward_preset(preset), seed, table,
                  error="RuntimeError: boom in job 4" if table is None else None)
        num += 1

    groups = ablation.write_ablation(sweep)
    assert [g.label for g in groups] == ["reward=full", "reward=no_force"]
    rows = read_csv(sweep / "ablation.csv")
    full, nof = rows["reward=full"], rows["reward=no_force"]
    # full: accuracy 1, 2, 6 -> mean 3, sample SD sqrt((4 + 1 + 9) / 2) = sqrt(7)
    assert float(full["accuracy_error_deg_mean"]) == pytest.approx(3.0)
    assert float(full["accuracy_error_deg_sd"]) == pytest.approx(math.sqrt(7.0))
    assert full["seeds"] == "0 1 2" and full["n_done"] == "3" and full["n_missing"] == "0"
    # a null figure (NaN in table1.json) is left out: 0.2 and 0.4 -> 0.3 +- sqrt(0.02)
    assert full["listing_sd_er_deg_n"] == "2"
    assert float(full["listing_sd_er_deg_mean"]) == pytest.approx(0.3)
    assert float(full["listing_sd_er_deg_sd"]) == pytest.approx(math.sqrt(0.02))
    # one seed: the mean, no SD; two runs missing (one failed, one never started)
    assert float(nof["accuracy_error_deg_mean"]) == pytest.approx(0.5)
    assert nof["accuracy_error_deg_sd"] == ""
    assert nof["n_runs"] == "3" and nof["n_done"] == "1" and nof["n_missing"] == "2"
    # the paper's row beside ours; its Listing SD (ER units) under listing_sd_er_deg
    for name, row in (("full", full), ("no_force", nof)):
        assert row["preset"] == name
        assert float(row["paper_accuracy_error_deg"]) == PAPER_ACCURACY[name]
        assert float(row["paper_listing_sd_er_deg"]) == PAPER_LISTING_SD[name]
        assert row["paper_listing_sd_deg"] == ""

    md = (sweep / "ablation.md").read_text()
    assert "| paper: full |" in md and "| paper: no_force |" in md
    assert "## Missing runs (2)" in md
    assert "RuntimeError: boom in job 4" in md  # the failed job's own error
    assert "reward=no_force seed=2" in md and "never started" in md
    assert "3 ± 2.65" in md  # full's accuracy cell, 3 significant digits


def test_aggregator_groups_a_swept_weight_and_finds_its_paper_row(tmp_path):
    sweep = tmp_path / "sweep"
    _fake_sweep(sweep, ["reward.lambda_f=0,2,4", "seed=0,1"])
    num = 0
    for lam, seed in itertools.product([0, 2, 4], [0, 1]):
        reward = {**_reward_preset("full"), "lambda_f": float(lam)}
        _fake_run(sweep / str(num), [f"reward.lambda_f={lam}", f"seed={seed}"], reward, seed,
                  {"accuracy_error_deg": 10.0 * lam + seed})
        num += 1
    ablation.write_ablation(sweep)
    rows = read_csv(sweep / "ablation.csv")
    assert list(rows) == ["reward.lambda_f=0", "reward.lambda_f=2", "reward.lambda_f=4"]
    # lambda_f = 0 on the full preset is the paper's "lambda_f = 0" row; 2 is the full reward
    assert rows["reward.lambda_f=0"]["preset"] == "no_force"
    assert rows["reward.lambda_f=2"]["preset"] == "full"
    assert rows["reward.lambda_f=4"]["preset"] == ""
    assert rows["reward.lambda_f=4"]["paper_accuracy_error_deg"] == ""
    for lam in (0, 2, 4):  # seeds 0 and 1: 10 lam + 0.5 +- 1/sqrt(2)
        row = rows[f"reward.lambda_f={lam}"]
        assert float(row["accuracy_error_deg_mean"]) == pytest.approx(10.0 * lam + 0.5)
        assert float(row["accuracy_error_deg_sd"]) == pytest.approx(math.sqrt(0.5))


def test_expand_sweep_is_the_cartesian_product():
    jobs = ablation.expand_sweep(["reward=full,no_force", "seed=range(0,3)", "train.episodes=9"],
                                 {"env.nthread": "1"})
    want = [["env.nthread=1", f"reward={r}", f"seed={s}", "train.episodes=9"]
            for r, s in itertools.product(["full", "no_force"], [0, 1, 2])]
    assert sorted(map(sorted, jobs)) == sorted(map(sorted, want))
    # a later override of the same key replaces the param
    jobs = ablation.expand_sweep(["env.nthread=3"], {"env.nthread": "1"})
    assert jobs == [["env.nthread=3"]]


def test_ablation_cli_exit_status(tmp_path):
    assert ablation.main([]) == 2
    assert ablation.main([f"sweep_dir={tmp_path / 'nowhere'}"]) == 2
    assert ablation.main(["bogus=1"]) == 2
    sweep = tmp_path / "sweep"
    _fake_sweep(sweep, ["seed=0,1"])
    _fake_run(sweep / "0", ["seed=0"], _reward_preset("full"), 0, {"accuracy_error_deg": 1.0})
    out = tmp_path / "out"
    assert ablation.main([f"sweep_dir={sweep}", f"out_dir={out}"]) == 1  # seed 1 missing
    assert (out / "ablation.md").is_file() and (out / "ablation.csv").is_file()
    _fake_run(sweep / "1", ["seed=1"], _reward_preset("full"), 1, {"accuracy_error_deg": 3.0})
    assert ablation.main([f"sweep_dir={sweep}"]) == 0
    row = read_csv(sweep / "ablation.csv")["all runs"]
    assert float(row["accuracy_error_deg_mean"]) == pytest.approx(2.0)


# --------------------------------------------------------------------- SLURM launcher config
def test_slurm_config_renders_an_sbatch_script(tmp_path, monkeypatch):
    """conf/hydra/launcher/slurm.yaml composes, and submitit accepts every parameter."""
    import submitit
    from hydra import compose, initialize_config_dir
    from hydra.core.utils import setup_globals

    from agents.sweep_checks import SweepChecks, sweep_jobs

    setup_globals()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["hydra/launcher=slurm", "seed=3",
                                           "hydra.launcher.partition=cpu_short",
                                           "hydra.launcher.account=eyeproj"],
                      return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("SlurmLauncher")
    # each job simulates on the cores SLURM gives it
    n = SweepChecks()._set_nthread(cfg, sweep_jobs(cfg))
    assert n == launcher.cpus_per_task
    assert f"env.nthread={launcher.cpus_per_task}" in sweep_jobs(cfg)[0]

    # SlurmExecutor wants an srun on PATH; a stub is enough to render the script
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "srun").write_text("#!/bin/sh\nexit 0\n")
    (bindir / "srun").chmod(stat.S_IRWXU)
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    params = OmegaConf.to_container(launcher, resolve=True)
    executor = submitit.AutoExecutor(folder=tmp_path / "submitit", cluster="slurm")
    # as hydra_submitit_launcher passes them: shared keys plain, the others prefixed slurm_
    shared = {"timeout_min", "cpus_per_task", "gpus_per_node", "tasks_per_node", "mem_gb",
              "nodes", "name", "stderr_to_stdout"}
    executor.update_parameters(**{k if k in shared else f"slurm_{k}": v
                                  for k, v in params.items()
                                  if k not in ("_target_", "submitit_folder", "max_num_timeout")})
    text = executor._executor._make_submission_file_text("python -m agents.train", "uid")
    assert "#SBATCH --partition=cpu_short" in text
    assert "#SBATCH --account=eyeproj" in text
    assert f"#SBATCH --cpus-per-task={launcher.cpus_per_task}" in text
    assert f"#SBATCH --time={launcher.timeout_min}" in text
    assert ".venv/bin/activate" in text


# ------------------------------------------------------------ bad overrides: nothing starts
@pytest.mark.parametrize(
    "overrides, needle",
    [
        (["reward=full,bogus"], "reward/bogus"),  # unknown preset
        (["train.bogus=3"], "train.bogus"),  # unknown key
        (["reward.lambda_f=2,-1"], "lambda_f"),  # a negative weight (only build_configs knows)
        (["+reward.lambda_z=1"], "lambda_z"),  # an unknown weight added with +
    ],
)
def test_bad_override_fails_before_any_job_starts(tmp_path, overrides, needle):
    proc, sweep = multirun(tmp_path, *overrides, "seed=0", *TINY, BY_NUMBER, timeout=120)
    assert proc.returncode != 0
    assert needle in proc.stderr
    assert "Launching" not in proc.stdout + proc.stderr
    assert not sweep.exists() or run_dirs(sweep) == []


def test_too_long_run_directory_name_stops_before_launch(tmp_path):
    long_name = "m" * 260 + ".xml"  # one override alone longer than a file name may be
    proc, sweep = multirun(tmp_path, "seed=0,1", f"env.model_path={long_name}", *TINY,
                           timeout=120)  # the default subdir: every override in the name
    assert proc.returncode == 2
    assert "longer than the file system" in proc.stderr and "hydra.job.num" in proc.stderr
    assert not sweep.exists() or run_dirs(sweep) == []


# --------------------------------------------------------------------------- real sweeps
@pytest.mark.slow
def test_joblib_sweep_2x2_runs_two_at_once_and_writes_the_table(tmp_path):
    proc, sweep = multirun(tmp_path, "reward=full,no_force", "seed=0,1",
                           "hydra.launcher.n_jobs=2", *TINY, BY_NUMBER)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Joblib.Parallel(n_jobs=2" in proc.stdout + proc.stderr
    dirs = run_dirs(sweep)
    assert len(dirs) == 4
    spans, acc = [], {}
    for d in dirs:
        table = json.loads((d / "table1.json").read_text())
        ov = overrides_of(d)
        acc[ov["reward"], ov["seed"]] = table["accuracy_error_deg"]
        # no env.nthread given: the sweep callback gives each parallel job one thread
        assert OmegaConf.load(d / ".hydra" / "config.yaml").env.nthread == 1
        spans.append(((d / ".hydra" / "config.yaml").stat().st_mtime,
                      (d / "report.md").stat().st_mtime))
    assert set(acc) == set(itertools.product(["full", "no_force"], ["0", "1"]))
    # two jobs at once: the first two overlap, and never more than two run together
    assert max(spans[0][0], spans[1][0]) < min(spans[0][1], spans[1][1])
    starts = sorted(s for s, _ in spans)
    assert max(sum(s <= t < e for s, e in spans) for t in starts) <= 2

    rows = read_csv(sweep / "ablation.csv")
    assert list(rows) == ["reward=full", "reward=no_force"]
    for name, row in rows.items():
        preset = name.split("=")[1]
        a, b = acc[preset, "0"], acc[preset, "1"]
        assert row["seeds"] == "0 1" and row["n_done"] == "2" and row["n_missing"] == "0"
        assert float(row["accuracy_error_deg_mean"]) == pytest.approx((a + b) / 2)
        assert float(row["accuracy_error_deg_sd"]) == pytest.approx(abs(a - b) / math.sqrt(2))
        assert float(row["paper_accuracy_error_deg"]) == PAPER_ACCURACY[preset]
    md = (sweep / "ablation.md").read_text()
    assert "## Missing runs (0)" in md and "| paper: no_force |" in md


@pytest.mark.slow
def test_submitit_local_sweep_2x2_completes(tmp_path):
    proc, sweep = multirun(tmp_path, "hydra/launcher=submitit_local",
                           "hydra.launcher.timeout_min=10", "reward=full,no_force", "seed=0,1",
                           "env.nthread=1", *TINY, BY_NUMBER)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (sweep / ".submitit").is_dir()  # the jobs went through submitit
    dirs = run_dirs(sweep)
    assert len(dirs) == 4 and all((d / "table1.json").is_file() for d in dirs)
    rows = read_csv(sweep / "ablation.csv")
    assert list(rows) == ["reward=full", "reward=no_force"]
    assert all(r["n_done"] == "2" and r["seeds"] == "0 1" for r in rows.values())


@pytest.mark.slow
def test_failing_job_keeps_the_others_and_is_reported_missing(tmp_path):
    proc, sweep = multirun(tmp_path, "seed=0", "env.model_path=null,missing_eye.xml",
                           "hydra.launcher.n_jobs=2", *TINY, BY_NUMBER)
    assert proc.returncode != 0  # Hydra re-raises the job's exception after all jobs
    assert "missing_eye.xml" in proc.stderr
    dirs = {overrides_of(d)["env.model_path"]: d for d in run_dirs(sweep)}
    assert (dirs["null"] / "table1.json").is_file()  # the good run finished
    bad = dirs["missing_eye.xml"]
    assert not (bad / "table1.json").exists()
    assert "missing_eye.xml" in (bad / "error.txt").read_text()
    md = (sweep / "ablation.md").read_text()
    assert "## Missing runs (1)" in md
    missing = md.split("## Missing runs (1)")[1]
    assert "env.model_path=missing_eye.xml" in missing and "model not found" in missing
    rows = read_csv(sweep / "ablation.csv")
    assert rows["env.model_path=null"]["n_done"] == "1"
    assert rows["env.model_path=missing_eye.xml"]["n_missing"] == "1"
    assert ablation.main([f"sweep_dir={sweep}"]) == 1  # the CLI also reports it missing
