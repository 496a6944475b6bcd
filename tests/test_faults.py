"""Fault injection (issue 27): nothing a run wrote is lost, a run directory belongs to one run.

Each phase of a run is killed with SIGKILL (``kill -9``) in a real training process: in the
middle of training (between checkpoints), inside the checkpoint write (the new file written,
not yet renamed) and inside the final evaluation. The same command with ``resume=true`` then
finishes the run, and what it holds is compared with an uninterrupted run of the same command.
Both are separate processes of the same interpreter, machine and thread settings
(``train.torch_threads=1``, ``env.nthread=1``), so the results are compared exactly: the
training is deterministic within one machine and one process configuration (not across
machines, see issue 25). Only ``wall_s`` (a clock) and the absolute run directory may differ.

Also: two runs on one directory (a finished one, and one that runs), a stale lock, a full disk
(a checkpoint write that fails with ENOSPC) and a test per defect of the issue's "Where it
stands" (recordings, item 2, are tested with eyesim/recording.py).
"""

from __future__ import annotations

import csv
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from agents import checkpoint as ckpt_mod
from agents import rundir
from agents import train as train_mod
from agents.config import ConfigError

# every case trains, kills and resumes real runs (20-30 s each): the slow suite (make test-all, CI)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
PY = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() \
    else sys.executable
TINY = [
    "train.episodes=256", "train.batch_envs=32", "train.eval_every=64", "train.eval_chains=2",
    "train.eval_saccades=2", "train.learning_starts=64", "train.random_episodes=64",
    "eval.n_chained=8", "eval.n_mild=0", "record.enabled=false", "train.progress=false",
    "env.nthread=1", "train.torch_threads=1",
]
NO_EVAL = ["eval.enabled=false"]

#: A training process that kills itself (SIGKILL: no cleanup, no atexit) at one phase.
DRIVER = """
import os, signal, sys
phase, n = sys.argv[1], int(sys.argv[2])
import agents.train as T

def die():
    os.kill(os.getpid(), signal.SIGKILL)

if phase == "training":  # after the n-th gradient update, between two checkpoints
    real_update, count = T.SAC.update, [0]
    def update(self, *a, **k):
        out = real_update(self, *a, **k)
        count[0] += 1
        if count[0] == n:
            die()
        return out
    T.SAC.update = update
elif phase == "checkpoint":  # the n-th checkpoint.pt.tmp is written, not yet renamed
    real_replace, count = os.replace, [0]
    def replace(src, dst, *a, **k):
        if str(src).endswith("checkpoint.pt.tmp"):
            count[0] += 1
            if count[0] == n:
                die()
        return real_replace(src, dst, *a, **k)
    os.replace = replace
elif phase == "evaluation":  # the figures are written, table1.json is not
    import eyesim.evaluate as E
    real_write = E.write_json
    def write_json(path, *a, **k):
        if str(path).endswith("table1.json"):
            die()
        return real_write(path, *a, **k)
    E.write_json = write_json
sys.argv = ["agents.train", *sys.argv[3:]]
T.main()
"""


def train_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "agents.train", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, "HYDRA_FULL_ERROR": "0"})


def killed_at(phase: str, n: int, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-c", DRIVER, phase, str(n), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def metrics(run: Path) -> list[dict]:
    with open(run / "metrics.csv", newline="") as fh:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(fh)]


def agent_state(run: Path) -> dict:
    return torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=False)["agent"]


def same_tensors(a, b) -> bool:
    """Nested dicts/lists of tensors and numbers equal exactly (one machine, one config)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_tensors(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same_tensors(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, torch.Tensor):
        return torch.equal(a, b)
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b or (a != a and b != b)  # NaN == NaN here


def table(run: Path) -> dict:
    doc = json.loads((run / "table1.json").read_text())
    return {k: v for k, v in doc.items() if k not in ("files",)}


def snapshot_names(run: Path) -> list[str]:
    return sorted(p.name for p in (run / "snapshots").glob("actor_*.pt"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted run of the TINY command, with its final evaluation."""
    run = tmp_path_factory.mktemp("reference") / "run"
    proc = train_cli(*TINY, f"hydra.run.dir={run}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run


# --------------------------------------------------------------- kill -9, then resume
@pytest.mark.parametrize("phase, n", [
    ("training", 150),  # the 150th of 448 updates: after the checkpoint at 64 saccades
    ("checkpoint", 3),  # inside the third checkpoint write (at 192 saccades)
])
def test_kill_during_training_then_resume_equals_an_uninterrupted_run(reference, tmp_path,
                                                                       phase, n):
    run = tmp_path / "run"
    proc = killed_at(phase, n, *TINY, *NO_EVAL, f"hydra.run.dir={run}")
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    assert (run / "checkpoint.pt").is_file() and rundir.read_lock(run) is not None  # stale
    held = ckpt_mod.load_checkpoint(run / "checkpoint.pt")["state"]["episodes"]
    assert 0 < held < 256
    proc = train_cli(*TINY, *NO_EVAL, "resume=true", f"hydra.run.dir={run}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert metrics(run) == metrics(reference)
    assert same_tensors(agent_state(run), agent_state(reference))
    assert snapshot_names(run) == snapshot_names(reference)
    assert not (run / "checkpoint.pt.tmp").exists() and rundir.read_lock(run) is None


def test_kill_during_the_final_evaluation_then_resume_completes_it(reference, tmp_path):
    run = tmp_path / "run"
    proc = killed_at("evaluation", 0, *TINY, f"hydra.run.dir={run}")
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    assert not (run / "table1.json").exists() and not (run / "report.md").exists()
    proc = train_cli(*TINY, "resume=true", f"hydra.run.dir={run}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert metrics(run) == metrics(reference)
    assert same_tensors(agent_state(run), agent_state(reference))
    assert table(run) == table(reference)
    assert (run / "report.md").is_file()


# ------------------------------------------------------------- two runs, one directory
def test_a_fresh_run_refuses_a_finished_run_and_leaves_it_as_it_was(reference, tmp_path):
    # the defect: a fresh run replaced every result of the finished one and exited 0
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    proc = train_cli(*TINY, *NO_EVAL, "seed=1", f"hydra.run.dir={run}")
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert str(run) in lines[0] and "resume=true" in lines[0]
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before


def test_overwrite_replaces_the_old_run_without_mixing(reference, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    cfg = make_cfg([*TINY, *NO_EVAL, "train.episodes=128", "train.snapshot_fractions=[1.0]",
                    "overwrite=true"])
    train_mod.train(cfg, run)
    assert snapshot_names(run) == ["actor_00000128.pt"]  # none of the old run's
    assert not (run / "table1.json").exists()  # the old run's evaluation is gone
    assert [r["episodes"] for r in metrics(run)] == ["0", "64", "128"]
    prev = ckpt_mod.load_checkpoint(ckpt_mod.previous_path(run / "checkpoint.pt"))
    assert prev["state"]["episodes"] == 64  # this run's own previous checkpoint


def test_a_second_run_on_a_running_directory_is_refused_naming_the_holder(tmp_path):
    # the defect: two trainings 4 s apart both exited 0, checkpoint and snapshots mixed
    run = tmp_path / "run"
    first = subprocess.Popen([PY, "-m", "agents.train", *TINY, *NO_EVAL,
                              "train.episodes=1000000", f"hydra.run.dir={run}"], cwd=ROOT,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while rundir.read_lock(run) is None:
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        proc = train_cli(*TINY, *NO_EVAL, f"hydra.run.dir={run}")
        assert proc.returncode == 2, proc.stderr[-2000:]
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and f"in use by PID {first.pid}" in lines[0], proc.stderr
        # an evaluation or optimum of the running directory is refused the same way
        for module in ("agents.evaluate", "agents.optimal"):
            while not (run / "checkpoint.pt").is_file():
                assert first.poll() is None
                time.sleep(0.2)
            other = subprocess.run([PY, "-m", module, f"run_dir={run}"], cwd=ROOT,
                                   capture_output=True, text=True, timeout=120)
            assert other.returncode == 2 and f"PID {first.pid}" in other.stderr, other.stderr
        assert first.poll() is None  # the first run goes on
    finally:
        first.kill()
        first.wait()


def test_a_stale_lock_is_taken_over_and_the_lock_is_released_at_the_end(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a PID that no longer runs
    (run / rundir.LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "host": os.uname()[1]}))
    cfg = make_cfg([*TINY, *NO_EVAL, "train.episodes=64"])
    train_mod.train(cfg, run)
    assert (run / "checkpoint.pt").is_file()
    assert not (run / rundir.LOCK_NAME).exists()


def make_cfg(overrides=()):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


# --------------------------------------------------------------------------- full disk
def test_a_full_disk_leaves_the_previous_checkpoint_usable(reference, tmp_path, monkeypatch):
    run = tmp_path / "run"
    real_save, count = ckpt_mod.torch.save, {"n": 0}

    def save(obj, f, *a, **k):  # the third checkpoint.pt write finds the disk full
        if str(f).endswith("checkpoint.pt.tmp"):
            count["n"] += 1
            if count["n"] == 3:
                Path(f).write_bytes(b"\0" * 100)  # what was written before the disk filled
                raise OSError(errno.ENOSPC, "No space left on device", str(f))
        return real_save(obj, f, *a, **k)

    monkeypatch.setattr(ckpt_mod.torch, "save", save)
    with pytest.raises(OSError, match="No space left"):
        train_mod.train(make_cfg([*TINY, *NO_EVAL]), run)
    monkeypatch.undo()
    ck = ckpt_mod.load_checkpoint(run / "checkpoint.pt")  # the second one, whole
    assert ck["state"]["episodes"] == 128
    assert not (run / "checkpoint.pt.tmp").exists()
    assert rundir.read_lock(run) is None  # released on the way out
    train_mod.train(make_cfg([*TINY, *NO_EVAL, "resume=true"]), run)
    # in-process here, a subprocess there: same machine, same thread settings, same kernels
    assert metrics(run) == metrics(reference)
    assert same_tensors(agent_state(run), agent_state(reference))


# ------------------------------------------------------------ the other defects, each
def test_num_envs_zero_is_refused_not_a_segfault():
    # the defect: make_vec(num_envs=0) then step(zeros((0, 9))) killed the interpreter (139)
    code = ("import gymnasium as gym, numpy as np, eyesim\n"
            "for n in (0, -3):\n"
            "    try:\n"
            "        env = gym.make_vec('eyesim/Saccade-v0', num_envs=n)\n"
            "        env.reset(seed=0)\n"
            "        env.step(np.zeros((n if n > 0 else 0, 9)))\n"
            "    except ValueError as exc:\n"
            "        print(exc)\n")
    proc = subprocess.run([PY, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert proc.stdout.splitlines() == ["num_envs must be an integer >= 1, got 0",
                                        "num_envs must be an integer >= 1, got -3"]


def test_an_empty_batch_never_reaches_mujoco():
    from eyesim.env import SaccadeTask

    task = SaccadeTask()
    try:
        with pytest.raises(ValueError, match="at least one row"):
            task.step(np.zeros((0, task.act_dim)), np.zeros((0, 4)), np.zeros((0, 3)),
                      np.zeros((0, task.n_motors)), np.zeros((0, 2)))
    finally:
        task.rollout.close()


@pytest.mark.parametrize("module, arg, key", [
    ("agents.optimal", "n_chained=-1", "n_chained"),  # was: 3 min of CMA-ES, "-1 saccades"
    ("agents.optimal", "chain_seed=-5", "chain_seed"),
    ("agents.evaluate", "n_chained=0", "n_chained"),
    ("agents.evaluate", "n_mild=-1", "n_mild"),
])
def test_bad_counts_of_the_commands_exit_2_naming_the_key(tmp_path, module, arg, key):
    proc = subprocess.run([PY, "-m", module, f"run_dir={tmp_path / 'none'}", arg], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[0].startswith(f"error: {key} must be"), proc.stderr


@pytest.mark.parametrize("override, needle", [
    ("train.episodes=128", "below train.random_episodes"),  # was: trained nothing, silently
    ("eval.n_chained=0", "eval.n_chained must be >= 1"),
    ("record.every=0", "record.every must be >= 1"),
    ("agent.batch_size=0", "batch_size"),
])
def test_bad_sizes_of_the_training_config_are_refused(tmp_path, override, needle):
    base = [o for o in TINY if not o.startswith(("train.random_episodes",
                                                 "train.learning_starts"))]
    if not override.startswith("train.episodes"):
        base += ["train.random_episodes=64", "train.learning_starts=64"]
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
        train_mod.train(make_cfg([*base, override]), tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_unknown_plant_exits_2_with_one_line_listing_the_plants(tmp_path):
    # the defect: exit 1 and Hydra's 11-line message
    proc = train_cli("plant=nope", f"hydra.run.dir={tmp_path / 'run'}")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "eye3" in lines[0] and "eye6" in lines[0], proc.stderr
    assert not (tmp_path / "run").exists()


def test_a_bad_model_path_leaves_no_run_directory(tmp_path):
    # the defect: a stub run directory (.hydra/, an empty train.log) was left behind
    run = tmp_path / "run"
    proc = train_cli(*TINY, f"env.model_path={tmp_path / 'missing.xml'}", f"hydra.run.dir={run}")
    assert proc.returncode == 2 and "env.model_path" in proc.stderr, proc.stderr
    assert not run.exists()


def test_a_model_of_another_plant_is_refused_naming_both(tmp_path):
    # the defect: eye6's +-100 deg ranges drove eye3's rods without a word
    eye3 = ROOT / "models" / "eye3" / "eye3.xml"
    run = tmp_path / "run"
    proc = train_cli(*TINY, "plant=eye6", f"env.model_path={eye3}", f"hydra.run.dir={run}")
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert "['H', 'R', 'L']" in line and "'eye6'" in line and "'IR'" in line, line
    assert not run.exists()


def test_report_and_table1_name_the_plant_and_the_model_file(reference):
    doc = json.loads((reference / "table1.json").read_text())
    model = str(ROOT / "models" / "eye3" / "eye3.xml")
    assert doc["plant"] == "eye3" and Path(doc["model_file"]) == Path(model)
    assert f"Plant: `eye3`, model `{doc['model_file']}`" in (reference / "report.md").read_text()
