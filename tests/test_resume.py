"""Resume and checkpoints (issue 13): a resumed run stays the run it was.

A changed config is refused before training, naming each key with both values, and leaves the
run directory (``.hydra/`` included) as it was; a damaged checkpoint gives one line naming the
file; the checkpoint before the last is kept; a kill inside the checkpoint write leaves a
loadable checkpoint; the fractional update debt survives a resume.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from agents import checkpoint as ckpt_mod
from agents import evaluate
from agents import train as train_mod
from agents.checkpoint import CheckpointError, load_checkpoint, resume_changes, save_atomic
from eyesim import atomic as atomic_mod

ROOT = Path(__file__).resolve().parent.parent
PY = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() \
    else sys.executable
TINY = [
    "train.episodes=512", "train.batch_envs=64", "train.eval_every=256", "train.eval_chains=4",
    "train.eval_saccades=4", "train.learning_starts=128", "train.random_episodes=128",
    "eval.enabled=false", "record.enabled=false", "train.progress=false", "env.nthread=1",
]


def make_cfg(overrides=()):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def snapshot(run_dir: Path) -> dict:
    """Every file below ``run_dir``: (bytes, mtime)."""
    return {p.relative_to(run_dir): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(run_dir.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> tuple[Path, dict]:
    """A finished TINY run (checkpoints after 256 and 512 saccades) and its summary."""
    run = tmp_path_factory.mktemp("base") / "run"
    return run, train_mod.train(make_cfg(TINY), run)


def copy_run(base_run, tmp_path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(base_run[0], run)
    return run


def kill_at_checkpoint(monkeypatch, n: int, before_rename: bool = False):
    """Make the ``n``-th checkpoint write raise KeyboardInterrupt (after it, or inside it)."""
    real_save, real_replace = train_mod.save_atomic, atomic_mod.os.replace
    count = {"n": 0}

    def replace(src, dst):
        if str(src).endswith("checkpoint.pt.tmp") and count["n"] == n:
            raise KeyboardInterrupt("killed between write and rename")
        return real_replace(src, dst)

    def save(obj, path, **kw):
        if Path(path).name == "checkpoint.pt":
            count["n"] += 1
        real_save(obj, path, **kw)
        if Path(path).name == "checkpoint.pt" and count["n"] == n:
            raise KeyboardInterrupt("killed after the checkpoint")

    monkeypatch.setattr(train_mod, "save_atomic", save)
    if before_rename:
        monkeypatch.setattr(atomic_mod.os, "replace", replace)


# ------------------------------------------------------------------ defect 1: changed config
@pytest.mark.parametrize("override", [
    "reward.lambda_a=5", "seed=5",
    "train.batch_envs=32",  # was a zip() ValueError
    "agent.critic_lr=0.0123", "env.horizon_s=0.5", "train.eval_every=128",
])
def test_resume_refuses_a_changed_config(base_run, tmp_path, override):
    key, new = override.split("=")
    old = OmegaConf.select(make_cfg(TINY), key)
    run = copy_run(base_run, tmp_path)
    before = snapshot(run)
    cfg = make_cfg([*TINY, "resume=true", "train.episodes=1024", override])
    with pytest.raises(train_mod.ConfigError) as info:
        train_mod.train(cfg, run)
    msg = str(info.value)
    assert f"{key}: {old} in the checkpoint, {new} now" in msg, msg
    assert "\n" not in msg and "train.episodes" in msg  # one line, says what may change
    assert snapshot(run) == before


def test_resume_may_change_budget_evaluation_recording_and_threads(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    cfg = make_cfg([*TINY, "resume=true", "train.episodes=768", "eval.n_chained=50",
                    "eval.seed=7", "record.every=3", "train.progress=true"])
    out = train_mod.train(cfg, run)
    assert out["episodes"] == 768
    assert load_checkpoint(run / "checkpoint.pt")["state"]["episodes"] == 768


def test_resume_changes_lists_every_disallowed_difference():
    old = {"seed": 0, "resume": False, "train": {"episodes": 10, "batch_envs": 64, "x": 1.0},
           "eval": {"seed": 1}, "env": {"nthread": None, "B_range": [1.0, 150.0]}}
    new = {"seed": 0, "resume": True, "train": {"episodes": 20, "batch_envs": 64, "x": 1},
           "eval": {"seed": 2}, "env": {"nthread": 4, "B_range": [1.0, 100.0]},
           "agent": {"tau": 0.1}}
    old["train"]["torch_threads"], new["train"]["torch_threads"] = 1, 2
    old["train"]["progress"], new["train"]["progress"] = True, False
    old["record"], new["record"] = {"enabled": True}, {"enabled": False, "every": 3}
    assert resume_changes(old, new) == [("agent.tau", ckpt_mod._ABSENT, 0.1),
                                        ("env.B_range", [1.0, 150.0], [1.0, 100.0])]


def test_a_key_added_later_resumes_a_checkpoint_without_it_at_its_neutral_value():
    """A checkpoint written before ``train.explore_*`` existed resumes when they have the
    value that means what their absence did, and is refused otherwise."""
    old = {"train": {"episodes": 10}}
    new = {"train": {"episodes": 10}}
    for key, value in ckpt_mod.ADDED_KEYS.items():
        group, name = key.split(".")
        new.setdefault(group, {})[name] = value
    assert resume_changes(old, new) == []
    new["train"]["explore_fraction"] = 0.5
    assert resume_changes(old, new) == [("train.explore_fraction", 0.0, 0.5)]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory) -> Path:
    """A run made by the CLI, so it has Hydra's .hydra/ and train.log."""
    run = tmp_path_factory.mktemp("cli") / "R"
    proc = cli("train.episodes=256", f"hydra.run.dir={run}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (run / ".hydra" / "config.yaml").is_file()
    return run


def cli(*overrides: str, module: str = "agents.train") -> subprocess.CompletedProcess:
    args = [*TINY, *overrides] if module == "agents.train" else list(overrides)
    return subprocess.run([PY, "-m", module, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=180, env={**os.environ, "HYDRA_FULL_ERROR": "0"})


@pytest.mark.parametrize("overrides", [
    ("reward.lambda_a=5", "train.episodes=512"),  # the command
    ("train.episodes=abc",),  # a failed resume of any kind
])
def test_refused_cli_resume_leaves_the_run_directory_as_it_was(cli_run, tmp_path, overrides):
    run = tmp_path / "R"
    shutil.copytree(cli_run, run)
    before = snapshot(run)
    proc = cli("resume=true", *overrides, f"hydra.run.dir={run}")
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert overrides[0].split("=")[0] in lines[0]
    assert snapshot(run) == before  # .hydra/config.yaml, overrides.yaml, train.log untouched


def test_multirun_resume_with_a_changed_config_stops_before_launch(base_run, tmp_path):
    sweep = tmp_path / "sweep"
    shutil.copytree(base_run[0], sweep / "0")  # job 0 of the sweep below, already trained
    before = snapshot(sweep)
    proc = subprocess.run(
        [PY, "-m", "agents.train", "--multirun", *TINY, "resume=true", "seed=5",
         "hydra.sweep.subdir=${hydra.job.num}", f"hydra.sweep.dir={sweep}"],
        cwd=ROOT, capture_output=True, text=True, timeout=180,
        env={**os.environ, "HYDRA_FULL_ERROR": "0"})
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "seed: 0 in the checkpoint, 5 now" in proc.stderr
    assert "Launching" not in proc.stdout + proc.stderr
    assert {k: v for k, v in snapshot(sweep).items() if k.parts[0] == "0"} == before


# -------------------------------------------------------------- defect 2: damaged checkpoint
@pytest.mark.parametrize("damage", ["half", "random"])
def test_damaged_checkpoint_gives_one_line_naming_the_file(base_run, tmp_path, damage, capsys):
    run = copy_run(base_run, tmp_path)
    path = run / "checkpoint.pt"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if damage == "half" else os.urandom(len(data)))
    before = snapshot(run)
    with pytest.raises(CheckpointError) as info:
        train_mod.train(make_cfg([*TINY, "resume=true"]), run)
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg
    assert "checkpoint.prev.pt (after 256 episodes) is intact" in msg
    assert snapshot(run) == before
    assert evaluate.main([f"run_dir={run}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0], err


def test_damaged_checkpoint_cli_exits_2_with_one_line(cli_run, tmp_path):
    run = tmp_path / "R"
    shutil.copytree(cli_run, run)
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    for proc in (cli("resume=true", f"hydra.run.dir={run}"),
                 cli(f"run_dir={run}", module="agents.evaluate")):
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert str(run / "checkpoint.pt") in lines[0]


def test_previous_checkpoint_is_kept_and_resumes(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    prev = run / "checkpoint.prev.pt"
    assert load_checkpoint(prev)["state"]["episodes"] == 256
    assert load_checkpoint(run / "checkpoint.pt")["state"]["episodes"] == 512
    shutil.copyfile(prev, run / "checkpoint.pt")  # what the error message advises
    out = train_mod.train(make_cfg([*TINY, "resume=true"]), run)
    assert out == {**base_run[1], "wall_s": out["wall_s"]}


# ----------------------------------------------------- also: a kill inside the checkpoint write
@pytest.mark.parametrize("phase", ["write", "prev_rename", "final_rename"])
def test_fault_inside_the_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch, phase):
    path = tmp_path / "checkpoint.pt"
    save_atomic({"v": 1}, path, keep_previous=True)
    save_atomic({"v": 2}, path, keep_previous=True)
    real_replace = atomic_mod.os.replace

    def replace(src, dst):
        target = "checkpoint.prev.pt.tmp" if phase == "prev_rename" else "checkpoint.pt.tmp"
        if Path(src).name == target:
            raise KeyboardInterrupt(phase)
        return real_replace(src, dst)

    def save(obj, f, *a, **k):
        Path(f).write_bytes(b"partial")
        raise KeyboardInterrupt(phase)

    if phase == "write":
        monkeypatch.setattr(ckpt_mod.torch, "save", save)
    else:
        monkeypatch.setattr(atomic_mod.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        save_atomic({"v": 3}, path, keep_previous=True)
    monkeypatch.undo()
    assert torch.load(path, weights_only=False) == {"v": 2}
    assert torch.load(ckpt_mod.previous_path(path), weights_only=False)["v"] in (1, 2)
    save_atomic({"v": 4}, path, keep_previous=True)  # the next write cleans up after it
    assert torch.load(path, weights_only=False) == {"v": 4}
    assert torch.load(ckpt_mod.previous_path(path), weights_only=False) == {"v": 2}


@pytest.mark.slow
def test_kill_between_write_and_rename_then_resume_is_exact(base_run, tmp_path, monkeypatch):
    run = tmp_path / "run"
    kill_at_checkpoint(monkeypatch, 2, before_rename=True)  # the 512-saccade checkpoint
    with pytest.raises(KeyboardInterrupt):
        train_mod.train(make_cfg(TINY), run)
    monkeypatch.undo()
    assert load_checkpoint(run / "checkpoint.pt")["state"]["episodes"] == 256
    out = train_mod.train(make_cfg([*TINY, "resume=true"]), run)
    assert out == {**base_run[1], "wall_s": out["wall_s"]}


# ------------------------------------------------------------- also: the update debt resumes
def test_fractional_update_debt_survives_a_resume(tmp_path, monkeypatch):
    frac = [*TINY, "train.updates_per_saccade=0.3"]  # 19.2 updates per batch of 64
    straight = train_mod.train(make_cfg(frac), tmp_path / "straight")
    kill_at_checkpoint(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt):
        train_mod.train(make_cfg(frac), tmp_path / "resumed")
    monkeypatch.undo()
    ck = load_checkpoint(tmp_path / "resumed" / "checkpoint.pt")
    resumed = train_mod.train(make_cfg([*frac, "resume=true"]), tmp_path / "resumed")
    assert resumed == {**straight, "wall_s": resumed["wall_s"]}  # same number of updates
    assert ck["state"]["debt"] == pytest.approx(0.6)  # 3 batches x 19.2 = 57.6
