"""Restarts at rest without simulating (issue 26): the static-equilibrium solver
(``BatchRollout.rest_quat``, ``eyesim.env.rest_quat``) against the simulated settle.

Tolerances: against a long settle (20 s of plant time, where the slow torsional mode has
died out) the solved rest is the same orientation to 1e-6 deg; against the 2.4 s settle that
``Restarts(settle="simulate")`` uses it is within 0.015 deg (that settle's own residue, which
reaches 0.012 deg). The motor angles a restart draws are the same either way, and the chains'
RNGs end in the same state.
"""

from __future__ import annotations

import numpy as np
import pytest

from eyesim import rotations
from eyesim.env import (
    Restarts,
    SaccadeBatch,
    SaccadeConfig,
    SaccadeTask,
    equilibrium_quat,
    rest_quat,
)

LONG_TOL_DEG = 1e-6
SETTLE_TOL_DEG = 0.015


@pytest.fixture(scope="module")
def task():
    return SaccadeTask(SaccadeConfig(nthread=1))


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (deg) of the rotations between the orientations ``a`` and ``b`` (N, 4)."""
    rel = rotations.quat_mul(a * np.array([1.0, -1.0, -1.0, -1.0]), b)
    return np.degrees(2.0 * np.arcsin(np.clip(np.linalg.norm(rel[:, 1:], axis=1), 0.0, 1.0)))


@pytest.fixture(scope="module")
def motors(task):
    rng = np.random.default_rng(7)
    return task.primary_deg + rng.uniform(-15.0, 15.0, (24, task.n_motors))


def test_the_solved_rest_is_the_settled_eye(task, motors):
    q, ok = task.rollout.rest_quat(np.radians(motors))
    assert ok.all()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert angle_deg(q, equilibrium_quat(motors, task.rollout, 20.0)).max() < LONG_TOL_DEG
    short = angle_deg(q, equilibrium_quat(motors, task.rollout, 2.4))
    assert short.max() < SETTLE_TOL_DEG
    # at rest there: no net torque of the strings, so holding the motors leaves it still
    held = task.rollout.simulate(np.repeat(np.radians(motors)[:, None], 201, axis=1), q)
    assert angle_deg(held.quat[:, 0], held.quat[:, -1]).max() < 1e-7


def test_each_eye_is_solved_alone(task, motors):
    batch, _ = task.rollout.rest_quat(np.radians(motors))
    alone = np.array([task.rollout.rest_quat(np.radians(u[None]))[0][0] for u in motors[:6]])
    np.testing.assert_array_equal(alone, batch[:6])
    shuffled, _ = task.rollout.rest_quat(np.radians(motors[::-1]))
    np.testing.assert_array_equal(shuffled[::-1], batch)


def test_an_eye_the_solver_does_not_bring_to_rest_is_simulated(task, motors, monkeypatch):
    solved, _ = task.rollout.rest_quat(np.radians(motors))
    failed = np.arange(len(motors)) % 3 == 0
    monkeypatch.setattr(task.rollout, "rest_quat",
                        lambda u: (np.tile([1.0, 0, 0, 0], (len(u), 1)), ~failed))
    q = rest_quat(motors, task.rollout, 2.4)
    np.testing.assert_array_equal(q[~failed], [[1.0, 0, 0, 0]] * int((~failed).sum()))
    np.testing.assert_array_equal(q[failed], equilibrium_quat(motors[failed], task.rollout, 2.4))
    assert angle_deg(q[failed], solved[failed]).max() < SETTLE_TOL_DEG


def test_solving_draws_the_same_restarts_as_simulating(task):
    """The same chains restart at the same motor angles, RNG for RNG; only the settling
    differs, by less than the tolerance."""
    n = 40
    batches = {}
    for settle in ("solve", "simulate"):
        b = SaccadeBatch(task, n, restarts=Restarts(0.5, 15.0, settle=settle))
        b.seed(11)
        us, quats = [], []
        for _ in range(3):
            b._restart()
            us.append(b.u_deg.copy())
            quats.append(b.quat.copy())
        batches[settle] = (b, np.array(us), np.array(quats))
    (bs, us_s, qs_s), (bm, us_m, qs_m) = batches["solve"], batches["simulate"]
    np.testing.assert_array_equal(us_s, us_m)
    assert np.any(us_s != task.primary_deg)
    for a, b in zip(bs.rngs, bm.rngs, strict=True):
        assert a.bit_generator.state == b.bit_generator.state
    np.testing.assert_array_equal(bs.omega, 0.0)
    assert angle_deg(qs_s.reshape(-1, 4), qs_m.reshape(-1, 4)).max() < SETTLE_TOL_DEG


def test_the_settle_is_checked():
    assert Restarts().settle == "solve"
    with pytest.raises(ValueError, match="restart settle"):
        Restarts(0.25, settle="bank")


def test_the_config_switch_reaches_the_restarts():
    from agents.config import ConfigError
    from agents.train import build_configs
    from bench.train_speed import compose

    assert build_configs(compose([]))[2]["restart_settle"] == "solve"
    assert build_configs(compose(["train.restart_settle=simulate"]))[2]["restart_settle"] == \
        "simulate"
    with pytest.raises(ConfigError, match="restart_settle"):
        build_configs(compose(["train.restart_settle=bank"]))
