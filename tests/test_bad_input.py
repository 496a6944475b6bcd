"""Bad input gets one clear error (issue 13): reset options, actions, config values.

Each case is a command of the issue (or its in-process equivalent); the fuzz test throws a few
thousand random actions, shapes, dtypes, seeds and reset options at the single and the vector
env and asserts that every call either returns finite observations and rewards or raises a
ValueError/TypeError naming the argument.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from agents import train as train_mod
from eyesim.env import OBS_BOUND, SaccadeEnv, SaccadeVectorEnv

ROOT = Path(__file__).resolve().parent.parent
PY = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() \
    else sys.executable
NAN = float("nan")
TINY = ["train.episodes=128", "train.batch_envs=64", "eval.enabled=false",
        "record.enabled=false", "train.progress=false", "env.nthread=1",
        # a budget below these is refused (issue 27): the policy would never act
        "train.random_episodes=64", "train.learning_starts=64"]


@pytest.fixture(scope="module")
def env():
    e = SaccadeEnv(nthread=1, horizon_s=0.01)
    yield e
    e.close()


@pytest.fixture(scope="module")
def venv():
    v = SaccadeVectorEnv(16, nthread=1, horizon_s=0.01)
    yield v
    v.close()


# ------------------------------------------------------------------- defect 3: reset options
@pytest.mark.parametrize("options, needle", [
    ({"start": {"u_deg": [0, 0, 0], "rotvec_deg": [NAN, 0, 0]}}, "rotvec_deg'] must be finite "
                                                                 "and within +-40 deg"),
    ({"goal": (1e6, 0)}, "options['goal'] must be finite and within +-40 deg"),
    ({"goal": (90, 0)}, "options['goal'] must be finite and within +-40 deg"),
    ({"start": {"u_deg": [1e6, 0, 0]}}, "options['start']['u_deg'] must be finite and within "
                                        "+-45 deg"),
    ({"start": {}}, "options['start'] must hold 'u_deg'"),
    ({"start": 5}, "options['start'] must be 'primary' or a dict"),
    ({"goal": (1 + 1j, 0)}, "options['goal'] must hold real numbers"),
    ({"goal": (1, 2, 3)}, "options['goal'] must have shape (2,)"),
])
def test_reset_rejects_options_that_break_the_observation(env, venv, options, needle):
    for e in (env, venv):
        with pytest.raises(ValueError) as info:
            e.reset(seed=0, options=options)
        assert needle in str(info.value)


def test_reset_accepts_options_within_the_ranges(env):
    obs, _ = env.reset(options={"start": {"u_deg": [45, -45, 0], "rotvec_deg": [0, 40, -40]},
                                "goal": (-40, 40)})
    assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) < OBS_BOUND)


# ------------------------------------------------------------------- defect 4: action shapes
@pytest.mark.parametrize("shape", [(9, 16), (4, 36), (144,), (16, 9, 1), (16, 8), (1, 16, 9)])
def test_vector_env_refuses_actions_of_another_shape(venv, shape):
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(16, 9\), got " +
                       str(shape).replace("(", r"\(").replace(")", r"\)")):
        venv.step(np.zeros(shape))


@pytest.mark.parametrize("action, needle", [
    (np.zeros((3, 3)), "action must have shape (9,), got (3, 3)"),
    (np.zeros((1, 9)), "action must have shape (9,), got (1, 9)"),
    (np.zeros(9, complex), "action must hold real numbers, got dtype complex128"),
    (np.array(["0"] * 9), "action must hold real numbers"),
    ([0.0] * 8 + [[0.0]], "action must be an array of shape (9,)"),
])
def test_single_env_refuses_actions_of_another_shape_or_dtype(env, action, needle):
    env.reset(seed=0)
    with pytest.raises(ValueError) as info:
        env.step(action)
    assert needle in str(info.value)


# ------------------------------------------------------------- defects 5 and 6: config values
@pytest.mark.parametrize("override, needle", [
    ("env.horizon_s=nan", "env.horizon_s must be a finite number, got nan"),
    ("env.model_path=/nonexistent/x.xml", "env.model_path: eye model not found: "
                                          "/nonexistent/x.xml"),
    ("train.episodes=abc", "train.episodes must be an integer, got 'abc'"),
    ("+foo=1", "unknown top-level key(s) ['foo']"),
    ("seed=abc", "seed must be an integer, got 'abc'"),
    ("env.B_range=[1]", "env.B_range must be an increasing (low, high) pair"),
    ("env.B_range=5", "env.B_range must be an increasing (low, high) pair"),
    ("reward.lambda_a=abc", "reward.lambda_a must be a number"),
    ("env.nthread=0", "env.nthread must be null or an integer >= 1"),
    ("resume=maybe", "resume must be true or false"),
    ("train.snapshot_fractions=[0,2]", "train.snapshot_fractions"),
    ("env.horizon_s=0.0001", "env.horizon_s must be at least two time steps"),
])
def test_bad_config_value_names_the_key(tmp_path, override, needle):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[*TINY, override])
    with pytest.raises(train_mod.ConfigError) as info:
        train_mod.train(cfg, tmp_path / "run")
    assert needle in str(info.value) and "\n" not in str(info.value)
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


def test_uncreatable_run_dir_names_hydra_run_dir():
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=TINY)
    with pytest.raises(train_mod.ConfigError, match=r"hydra.run.dir: cannot create the run "
                                                    r"directory /proc/x"):
        train_mod.train(cfg, "/proc/x")


@pytest.mark.parametrize("override, needle", [
    ("hydra.run.dir=/proc/x", "hydra.run.dir"),  # Hydra itself makes the directory
    ("env.model_path=/nonexistent/x.xml", "env.model_path"),
])
def test_cli_config_errors_are_one_line(tmp_path, override, needle):
    proc = subprocess.run([PY, "-m", "agents.train", *TINY, f"hydra.run.dir={tmp_path}/r",
                           override], cwd=ROOT, capture_output=True, text=True, timeout=180,
                          env={**os.environ, "HYDRA_FULL_ERROR": "0"})
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") and needle in lines[0]


# ------------------------------------------------------------------------------- fuzz test
SHAPES = [(), (1,), (8,), (10,), (3, 3), (9, 1), (1, 9), (36,), (4, 9, 1), (9, 4)]
DTYPES = [np.float64, np.float32, np.float16, np.int64, np.int8, np.uint8, np.complex64,
          np.bool_, object, np.str_]


def random_array(rng, shape):
    """Mostly valid values; now and then NaN, inf, huge or out of [-1, 1]."""
    x = rng.uniform(-1, 1, shape)
    kind = rng.integers(6)
    if kind == 0 and x.size:
        x.flat[rng.integers(x.size)] = rng.choice([NAN, np.inf, -np.inf])
    elif kind == 1:
        x = x * rng.choice([3.0, 1e6, 1e300])
    return x


@np.errstate(all="ignore")  # casting NaN or 1e300 to an int dtype is part of the test
def random_action(rng, shape):
    k = rng.integers(12)
    if k < 6:
        return random_array(rng, shape)  # right shape, float64
    if k == 6:
        return random_array(rng, shape).astype(np.float32).tolist()  # a nested list
    if k == 7:
        dt = DTYPES[rng.integers(len(DTYPES))]
        try:
            return random_array(rng, shape).astype(dt)
        except (TypeError, ValueError, OverflowError):
            return random_array(rng, shape)
    if k == 8:
        return random_array(rng, SHAPES[rng.integers(len(SHAPES))])
    return [None, "abc", 3.0, {"a": 1}, [[1.0, 2.0], [3.0]]][rng.integers(5)]


def random_value(rng, n):
    """A reset-option value: a number list of length n (maybe wrong), or junk."""
    k = rng.integers(9)
    if k < 4:
        return rng.uniform(-50, 50, n).tolist()
    if k == 4:
        return rng.uniform(-50, 50, rng.integers(0, 5)).tolist()
    return [NAN, "x", None, 1e9][k - 5]


def random_options(rng):
    k = rng.integers(10)
    if k == 0:
        return None
    if k == 1:
        return [5, "primary", [1, 2]][rng.integers(3)]
    opts = {}
    if rng.random() < 0.7:
        opts["goal"] = random_value(rng, 2)
    if rng.random() < 0.5:
        c = rng.integers(6)
        opts["start"] = ("primary" if c == 0 else "elsewhere" if c == 1 else 5 if c == 2 else
                         {"rotvec_deg": random_value(rng, 3)} if c == 3 else
                         {"u_deg": random_value(rng, 3), "rotvec_deg": random_value(rng, 3)})
    if rng.random() < 0.05:
        opts["bogus"] = 1
    return opts


def call_ok(fn, names, *args, **kwargs):
    """Call; on ValueError/TypeError the message must name one of ``names``; else the result."""
    try:
        return fn(*args, **kwargs)
    except (ValueError, TypeError) as exc:
        assert any(n in str(exc) for n in names), repr(exc)
        return None


def check_outputs(obs, reward=None):
    assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= OBS_BOUND)
    if reward is not None:
        assert np.all(np.isfinite(reward))


@pytest.mark.parametrize("horizon_s, n_calls", [(0.01, 5000), (0.8, 1000)])
def test_fuzz_single_and_vector_env(horizon_s, n_calls):
    rng = np.random.default_rng(13)
    single = SaccadeEnv(nthread=1, horizon_s=horizon_s)
    vector = SaccadeVectorEnv(4, nthread=1, horizon_s=horizon_s)
    calls = {"ok": 0, "refused": 0}
    try:
        for _ in range(n_calls):
            e = single if rng.random() < 0.5 else vector
            act_dim = e.task.act_dim
            shape = (act_dim,) if e is single else (4, act_dim)
            if rng.random() < 0.25:
                seed = [None, 0, 7, -1, 1.5, "s", True][rng.integers(7)]
                out = call_ok(e.reset, ("seed", "option"), seed=seed, options=random_options(rng))
                if out is not None:
                    check_outputs(out[0])
            else:
                out = call_ok(e.step, ("action",), random_action(rng, shape))
                if out is not None:
                    check_outputs(out[0], out[1])
                    if e is vector:
                        check_outputs(out[4]["final_obs"])
            calls["ok" if out is not None else "refused"] += 1
    finally:
        single.close()
        vector.close()
    assert min(calls.values()) > n_calls // 5, calls
