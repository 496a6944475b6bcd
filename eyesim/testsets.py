"""The test sets of docs/reference/human.md, run for any policy ``obs (N, 8) -> action (N, 9)``.

* :func:`chained`: the standard set: saccades in chains, the first from primary position, each
  next from the end of the previous, goals drawn like the training goals (fixed seed).
* :func:`chained` with ``mild=True``: 5-30 deg saccades in random directions within +-30 deg.
* :func:`from_primary`: fixed goals from primary position (Figs. 7, 8, 9 left, 11).

Each returns a :class:`~eyesim.env.SaccadeResult` (batch concatenated) and the states seen.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from eyesim.env import SaccadeBatch, SaccadeResult, SaccadeTask
from eyesim.trajectory import Trajectory

#: Seed of the test sets' goals: the same chained and milder sets for every run and command
#: (``eval.seed``, ``agents.evaluate``, ``agents.optimal``, the benchmarks).
EVAL_SEED = 2024

Policy = Callable[[np.ndarray], np.ndarray]

#: Goals (r_y, r_z) deg of the paper's figures. docs/reference/human.md lists them as (horizontal,
#: vertical) = (r_z, r_y); +r_z is leftward, +r_y downward.
FIG7_GOALS = [(10.0, 10.0), (20.0, 20.0), (30.0, 30.0)]
FIG8_GOALS = [(7.0, 7.0), (14.1, 14.1), (21.2, 21.2)]


def fig9_goals(amplitudes=(5, 10, 15, 20, 25, 30), direction_deg: float = 45.0) -> np.ndarray:
    """Oblique goals at ``direction_deg`` (from the horizontal) of the given amplitudes."""
    a = np.asarray(amplitudes, float)
    phi = np.radians(direction_deg)
    return np.stack([a * np.sin(phi), a * np.cos(phi)], axis=1)


FIG11_VERTICAL_DEG = tuple(range(-30, 31, 5))


def fig11_goals(horizontal_deg: float = 20.0, vertical=FIG11_VERTICAL_DEG) -> np.ndarray:
    """Fig. 11 protocol: a 20 deg leftward horizontal component, vertical -30..+30 deg."""
    v = np.asarray(vertical, float)
    return np.stack([v, np.full_like(v, horizontal_deg)], axis=1)


def concatenate(results: list[SaccadeResult]) -> SaccadeResult:
    """Join batch results into one (trajectories share the time grid)."""
    cat = np.concatenate
    return SaccadeResult(
        trajectory=Trajectory.concatenate([r.trajectory for r in results]),
        reward=cat([r.reward for r in results]),
        costs={k: cat([r.costs[k] for r in results]) for k in results[0].costs},
        metrics={k: cat([r.metrics[k] for r in results]) for k in results[0].metrics},
        params={k: cat([r.params[k] for r in results]) for k in results[0].params},
        goal_deg=cat([r.goal_deg for r in results]),
        n_clipped=cat([r.n_clipped for r in results]),
        diverged=cat([r.diverged for r in results]),
    )


def from_primary(policy: Policy, task: SaccadeTask, goals_deg) -> tuple[SaccadeResult, np.ndarray]:
    """One saccade from primary position (at rest, motors at the plant's primary angles; eye3:
    0) to each goal (r_y, r_z) deg."""
    goals = np.atleast_2d(np.asarray(goals_deg, float))
    n = len(goals)
    quat0 = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    omega0 = np.zeros((n, 3))
    u0 = np.tile(task.primary_deg, (n, 1))
    obs = task.observation(quat0, u0, goals)
    return task.step(policy(obs), quat0, omega0, u0, goals), obs


def chained(
    policy: Policy,
    task: SaccadeTask,
    n_saccades: int = 1000,
    seed: int = EVAL_SEED,
    n_chains: int = 1,
    mild: bool = False,
    keep_trajectories: bool = True,
) -> tuple[SaccadeResult, np.ndarray]:
    """``n_saccades`` chained saccades in ``n_chains`` parallel chains (sequence-major order).

    ``mild``: goals 5-30 deg from the start, within +-30 deg (docs/reference/human.md's milder set).
    ``keep_trajectories=False`` drops all but the first and last sample of each trajectory
    (enough for accuracy and endpoint figures) to save memory in quick evaluations.
    """
    if n_saccades % n_chains:
        raise ValueError(f"n_saccades ({n_saccades}) must be a multiple of n_chains ({n_chains})")
    cfg = task.config
    if mild:
        cfg = replace(cfg, goal_range_deg=30.0, min_amplitude_deg=5.0, max_amplitude_deg=30.0,
                      reset_limit_deg=30.0)
    batch = SaccadeBatch(task, n_chains, config=cfg)
    batch.seed(seed)
    results, states = [], []
    for _ in range(n_saccades // n_chains):
        batch.draw_goals(range(n_chains))
        obs = batch.observe()
        res = batch.step(policy(obs))
        if not keep_trajectories:
            tr = res.trajectory
            keep = [0, len(tr.t) - 1]
            res.trajectory = Trajectory(
                t=tr.t[keep], quat=tr.quat[:, keep], omega=tr.omega[:, keep], u=tr.u[:, keep],
                length=tr.length[:, keep], tension=tr.tension[:, keep], diverged=tr.diverged,
            )
        results.append(res)
        states.append(obs)
    return concatenate(results), np.concatenate(states)


def start_rotvec_deg(states: np.ndarray, task: SaccadeTask) -> np.ndarray:
    """Start orientations (deg, axis * angle) recovered from scaled states (eq. 1)."""
    return states[:, :3] * task.config.obs_scale_rot_deg


__all__ = [
    "FIG7_GOALS",
    "FIG8_GOALS",
    "chained",
    "concatenate",
    "fig11_goals",
    "fig9_goals",
    "from_primary",
    "start_rotvec_deg",
]
