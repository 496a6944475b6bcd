"""The best pulse-step of each saccade that the reward allows, found directly by CMA-ES.

The paper's reference [1] optimised each saccade's commands for the costs of eq. 7; the paper
learns a policy instead. This module measures how far a learned policy is from that optimum
on the same plant and the same reward:

* :func:`optimise`: for one start state and goal, maximise the reward of eq. 7 over the nine
  pulse-step parameters of eq. 6 (the env's normalised action in [-1, 1]^9) with CMA-ES
  (Hansen's ``cma`` package), each generation evaluated as ONE batched rollout
  (``SaccadeTask.step`` with N = population size). Restarts (IPOP: the same start with a
  larger population; or a new uniformly drawn start) share one fixed evaluation budget.
* :func:`test_set` / :func:`compare`: a fixed test set (Figs. 7 and 8 goals from primary
  position, plus chained saccades of docs/reference/human.md), the policy, a freshly initialised
  (untrained) policy and the optimum on the very same start states; the gap is
  ``R_optimum - R_policy`` and its fraction of the untrained policy's gap.
* :func:`saccade_properties` / :func:`coupling`: whether saccades (optimal or learned) show
  the main sequence, component cross-coupling (Fig. 11) and Listing's law, which puts the
  reward itself to the test, not only the learner.
* :func:`report_section` / :func:`write_report_section`: the section of ``report.md``
  between ``<!-- optimal:begin -->`` and ``<!-- optimal:end -->``; a training run is
  compared by ``python -m agents.optimal run_dir=PATH [key=value ...]`` (``make optimal``),
  which writes ``optimal.json`` and that section.

A negative gap (the policy beats the optimiser) means the optimiser did not converge; it is
counted and listed in the report, never clipped.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import cma
import numpy as np

from eyesim import analysis, numfmt, report, rotations, testsets
from eyesim.atomic import write_atomic
from eyesim.env import SaccadeResult, SaccadeTask
from eyesim.evaluate import trajectory_figures
from eyesim.jsonio import jsonable
from eyesim.reward import COST_NAMES
from eyesim.trajectory import Trajectory

START_MODES = ("zero", "policy", "random")
RESTART_MODES = ("ipop", "random")
REPORT_BEGIN = report.OPTIMAL_BEGIN  # report.md's section of this module, between these
REPORT_END = report.OPTIMAL_END


# ---------------------------------------------------------------------------------------
# One saccade
# ---------------------------------------------------------------------------------------


#: what an unsettled candidate loses in the search's ranking (CMAConfig.settled_only)
UNSETTLED_PENALTY = 1000.0


#: CMA-ES evaluations per saccade of a full search (``make optimal``, ``agents.fit``'s
#: confirmation, ``bench.learning``'s yardstick). On the fit's figure set on eye3 at 1500, one
#: search left 8-16 of 30 saccades more than 0.5 % below the best of three searches at 4000;
#: at 4000, 1-7 (``python -m bench.optimum_budget``, docs/fit.md "How many evaluations"). On
#: eye3v 4000 is not enough either.
FULL_BUDGET = 4000
#: a search stopped by its budget counts as still improving (``Optimum.budget_limited``) when
#: its best rose by more than this share of its size over its last quarter of evaluations
STILL_IMPROVING = 1e-3


@dataclass
class CMAConfig:
    """Settings of the CMA-ES search in the normalised action space [-1, 1]^(3M) (eq. 6)."""

    budget: int = FULL_BUDGET  # reward evaluations per saccade, all restarts together
    popsize: int = 12  # population of the first run (one batched rollout per generation)
    sigma0: float = 0.4  # initial step size, in action units (the box is 2 wide)
    restarts: int = 2  # further runs after the first while budget is left
    restart_mode: str = "ipop"  # "ipop": same start, popsize * popsize_factor; "random": new x0
    popsize_factor: float = 2.0  # IPOP population growth per restart
    tolfun: float = 1e-6  # a run stops when recent rewards span less than this (reward units)
    tolx: float = 1e-5  # ... or when its steps shrink below this (action units)
    seed: int = 0  # seeds every run (cma seeds are drawn from it; cma's seed 0 is "random")
    #: only saccades whose command has reached D by the end of the horizon count
    #: (SaccadeTask.command_settled): the others rank below every settled one (reward - 1000)
    #: and are the optimum only if no settled one was found (Optimum.settled False)
    settled_only: bool = True

    def __post_init__(self) -> None:
        if self.popsize < 2:
            raise ValueError(f"popsize must be >= 2, got {self.popsize}")
        if self.budget < self.popsize:
            raise ValueError(f"budget ({self.budget}) must hold one generation ({self.popsize})")
        if not 0 < self.sigma0 <= 2:
            raise ValueError(f"sigma0 must be in (0, 2] (action units), got {self.sigma0}")
        if self.restarts < 0:
            raise ValueError(f"restarts must be >= 0, got {self.restarts}")
        if self.restart_mode not in RESTART_MODES:
            raise ValueError(f"restart_mode must be one of {RESTART_MODES}, "
                             f"got {self.restart_mode!r}")
        if self.popsize_factor < 1:
            raise ValueError(f"popsize_factor must be >= 1, got {self.popsize_factor}")
        if self.tolfun < 0 or self.tolx < 0:
            raise ValueError("tolfun and tolx must be >= 0")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")


@dataclass
class Optimum:
    """The best saccade CMA-ES found for one start state and goal."""

    action: np.ndarray  # (9,) normalised action of eq. 6 (paper order L, H, R)
    params: dict[str, np.ndarray]  # B (1/s), D (deg), k (1/s), each (3,) motors H, R, L
    reward: float  # eq. 7
    costs: dict[str, float]  # the five unweighted costs (reward.py units)
    metrics: dict[str, float]  # metrics.saccade_metrics of the best saccade
    result: SaccadeResult  # the best saccade's batch result (N = 1), trajectory included
    first_generation_best: float  # reward of the first generation's best-ranked candidate
    # (its best reward; with CMAConfig.settled_only its best settled one, if any)
    n_evaluations: int
    history: dict[str, np.ndarray]  # per generation: run, evaluations, best, ... (see optimise)
    runs: list[dict]  # per run: popsize, evaluations, best_reward, stop
    eval_time_s: float  # time spent in the batched rollouts (task.step)
    wall_s: float  # total time
    settled: bool = True  # its command reached D by the end of the horizon (CMAConfig)
    best_run: int = 0  # the run (index into ``runs``) that found ``action``

    @property
    def budget_limited(self) -> bool:
        """The search was still improving when the budget stopped it: the run that found the
        best was stopped by the budget, not by CMA-ES's own criteria (``tolfun``, ``tolx``,
        ...), and the best rose by more than ``STILL_IMPROVING`` of its size over the last
        quarter of the evaluations. This is not yet the optimum (raise ``CMAConfig.budget``)."""
        if "budget" not in self.runs[self.best_run]["stop"]:
            return False
        ev, best = self.history["evaluations"], self.history["best"]
        i = int(np.searchsorted(ev, 0.75 * ev[-1], side="right")) - 1
        before = best[i] if i >= 0 else -math.inf
        return bool(self.reward - before > STILL_IMPROVING * abs(self.reward))


def _tile(x, n: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.repeat(x.reshape(1, -1), n, axis=0)


def _select(res: SaccadeResult, i) -> SaccadeResult:
    """Saccade ``i`` (an int: a batch of one, copied) or the slice ``i`` of a batch result (its
    trajectory as views: a generation's share of one batched rollout, read and let go)."""
    if isinstance(i, slice):
        sl, traj = i, res.trajectory.rows(i)
    else:
        sl = slice(i, i + 1)
        traj = res.trajectory[sl]
    return SaccadeResult(
        trajectory=traj, reward=res.reward[sl],
        costs={k: v[sl] for k, v in res.costs.items()},
        metrics={k: v[sl] for k, v in res.metrics.items()},
        params={k: v[sl] for k, v in res.params.items()}, goal_deg=res.goal_deg[sl],
        n_clipped=res.n_clipped[sl], diverged=res.diverged[sl],
    )


def optimise(
    task: SaccadeTask,
    quat0,
    omega0,
    u0_deg,
    goal_deg,
    config: CMAConfig | None = None,
    x0=None,
    seed=None,
) -> Optimum:
    """Maximise the reward of eq. 7 of one saccade over the pulse-step action (eq. 6).

    The start state is ``quat0`` (4,), ``omega0`` (3,) rad/s head frame, ``u0_deg`` (3,) motors
    H, R, L; ``goal_deg`` is (r_y, r_z). CMA-ES minimises ``-R`` in [-1, 1]^9 (``cma``'s bound
    transform keeps every candidate feasible). ``x0`` (9,) starts the first run (default: the
    centre, 0) and is injected into its first generation, so the result is never worse than
    ``x0``. IPOP restarts begin at ``x0`` again with a larger population; random restarts at
    a uniform draw. Every run stops by cma's criteria (``tolfun``, ``tolx``, flat fitness ...)
    or when the next generation no longer fits the budget. ``seed`` (int or sequence of
    ints; default ``config.seed``) fixes everything: the same seed gives the same optimum.

    ``history`` holds one entry per generation: ``run``, ``evaluations`` (cumulative),
    ``best`` (best reward so far, all runs), ``best_action`` (its action), ``generation_best``,
    ``generation_median`` and ``sigma`` (step size after the update). A smaller budget
    stops the same search earlier, so ``best_action`` at ``evaluations`` <= b is what budget b
    would have found (``bench.optimum_budget``).
    """
    return optimise_many(task, [(quat0, omega0, u0_deg, goal_deg)], config,
                         x0=[x0], seeds=[seed])[0]


def optimise_many(task: SaccadeTask, starts, config: CMAConfig | None = None, x0=None,
                  seeds=None, on_evaluations=None) -> list[Optimum]:
    """:func:`optimise` for many saccades at once: every generation of all of them is ONE
    batched rollout (the searches stay independent; each gives what :func:`optimise` gives).

    ``starts``: a sequence of ``(quat0, omega0, u0_deg, goal_deg)``; ``x0`` and ``seeds``
    sequences of the same length (or None). ``on_evaluations(n)``, if given, is called after
    each generation with the budget it used up: the evaluations simulated, plus the unused
    budget of each search that stopped (so the calls add up to ``len(starts) * budget``).
    """
    n = len(starts)
    cfg = config or CMAConfig()
    x0 = [None] * n if x0 is None else list(x0)
    seeds = [None] * n if seeds is None else list(seeds)
    searches = [_search(task, *s, cfg, x, sd)
                for s, x, sd in zip(starts, x0, seeds, strict=True)]
    pending = {i: next(g) for i, g in enumerate(searches)}  # each: (X, q, w, u, g)
    out: dict[int, Optimum] = {}
    while pending:
        idx = list(pending)
        parts = [pending[i] for i in idx]
        sizes = [len(p[0]) for p in parts]
        t0 = time.perf_counter()
        res = task.step(*(np.concatenate([p[j] for p in parts]) for j in range(5)))
        dt = time.perf_counter() - t0
        offset = used = 0
        for i, m in zip(idx, sizes, strict=True):
            sub = _select(res, slice(offset, offset + m))
            offset += m
            try:
                pending[i] = searches[i].send((sub, dt * m / res.reward.shape[0]))
            except StopIteration as stop:
                out[i] = stop.value
                del pending[i]
                used += cfg.budget - out[i].n_evaluations
            used += m
        if on_evaluations is not None:
            on_evaluations(used)
    return [out[i] for i in range(n)]


def _search(task, quat0, omega0, u0_deg, goal_deg, cfg: CMAConfig, x0, seed):
    """The CMA-ES search of :func:`optimise` as a generator: yields each generation's
    (actions, starts...) to simulate, receives (SaccadeResult, seconds), returns an Optimum."""
    rng = np.random.default_rng(cfg.seed if seed is None else seed)
    dim = task.act_dim
    x_start = np.zeros(dim) if x0 is None else np.clip(np.asarray(x0, float), -1, 1)
    if x_start.shape != (dim,):
        raise ValueError(f"x0 must have shape ({dim},), got {x_start.shape}")
    t_wall = time.perf_counter()
    eval_time = 0.0
    used = 0
    best_reward, best_action, best_res = -math.inf, None, None
    best_settled = False
    best_run = 0
    first_gen_best = None
    hist = {k: [] for k in ("run", "evaluations", "best", "best_action", "generation_best",
                            "generation_median", "sigma")}
    runs = []
    for run in range(cfg.restarts + 1):
        if cfg.restart_mode == "ipop":
            popsize = int(round(cfg.popsize * cfg.popsize_factor**run))
            mean0 = x_start
        else:
            popsize = cfg.popsize
            mean0 = x_start if run == 0 else rng.uniform(-1.0, 1.0, task.act_dim)
        if cfg.budget - used < popsize:
            break
        # each run samples from its own generator, not cma's default (numpy's global one,
        # which it reseeds and which every search of a batch would share): so a saccade's
        # search is the same whatever else optimise_many runs beside it
        draw = np.random.default_rng(rng.integers(1, 2**31 - 1))
        es = cma.CMAEvolutionStrategy(mean0, cfg.sigma0, {
            "bounds": [-1.0, 1.0], "popsize": popsize, "seed": np.nan,
            "randn": lambda *shape, draw=draw: draw.standard_normal(shape),
            "tolfun": cfg.tolfun, "tolx": cfg.tolx, "verbose": -9,
        })
        if run == 0 and x0 is not None:
            es.inject([x_start], force=True)
        n_start = used
        run_best = -math.inf
        stop = {}
        q, w, u, g = (_tile(x, popsize) for x in (quat0, omega0, u0_deg, goal_deg))
        while True:
            stop = dict(es.stop())
            if stop:
                break
            if cfg.budget - used < popsize:
                stop = {"budget": cfg.budget}
                break
            X = np.asarray(es.ask(), dtype=float)
            res, seconds = yield (X, q, w, u, g)
            eval_time += seconds
            used += popsize
            r = res.reward
            ok = (task.command_settled(u, res.params["B"], res.params["D"], res.params["k"])
                  if cfg.settled_only else np.ones(len(r), dtype=bool))
            fitness = np.where(ok, r, r - UNSETTLED_PENALTY)
            es.tell(list(X), list(-fitness))
            i = int(np.argmax(fitness))
            if first_gen_best is None:
                first_gen_best = float(r[i])
            if (ok[i], r[i]) > (best_settled, best_reward):
                best_reward, best_action, best_res = float(r[i]), X[i].copy(), _select(res, i)
                best_settled = bool(ok[i])
                best_run = len(runs)
            run_best = max(run_best, float(r[i]))
            for key, val in (("run", run), ("evaluations", used), ("best", best_reward),
                             ("best_action", best_action),
                             ("generation_best", float(r[i])),
                             ("generation_median", float(np.median(r))), ("sigma", es.sigma)):
                hist[key].append(val)
        runs.append({"popsize": popsize, "evaluations": used - n_start,
                     "best_reward": run_best, "stop": {k: jsonable(v) for k, v in stop.items()}})
    return Optimum(
        action=best_action,
        params={k: v[0] for k, v in best_res.params.items()},
        reward=best_reward,
        costs={k: float(v[0]) for k, v in best_res.costs.items()},
        metrics={k: float(v[0]) for k, v in best_res.metrics.items()},
        result=best_res,
        first_generation_best=first_gen_best,
        n_evaluations=used,
        history={k: np.asarray(v) for k, v in hist.items()},
        runs=runs,
        eval_time_s=eval_time,
        wall_s=time.perf_counter() - t_wall,
        settled=best_settled,
        best_run=best_run,
    )


# ---------------------------------------------------------------------------------------
# The test set
# ---------------------------------------------------------------------------------------


#: a saccade counts as oblique when both components of its start -> goal displacement exceed
#: this (deg): the obliques the score's straightness and the human bands read
OBLIQUE_MIN_DEG = 1.0


def goal_displacement_deg(quat0, goal_deg) -> np.ndarray:
    """(N, 2) goal minus start gaze (r_y, r_z) of start orientations ``quat0`` (N, 4), deg
    axis * angle."""
    start = np.degrees(rotations.quat_to_rotvec(np.asarray(quat0, dtype=float)))[:, 1:3]
    return np.asarray(goal_deg, dtype=float) - start


def is_oblique(displacement_deg) -> np.ndarray:
    """(N,) both components of :func:`goal_displacement_deg` above :data:`OBLIQUE_MIN_DEG`."""
    return np.all(np.abs(np.asarray(displacement_deg, dtype=float)) > OBLIQUE_MIN_DEG, axis=1)


@dataclass
class SaccadeSet:
    """Start states and goals of a fixed set of saccades (arrays over the set)."""

    names: list[str]
    quat0: np.ndarray  # (N, 4)
    omega0: np.ndarray  # (N, 3) rad/s, head frame
    u0_deg: np.ndarray  # (N, 3) motors H, R, L
    goal_deg: np.ndarray  # (N, 2) (r_y, r_z)

    def __len__(self) -> int:
        return len(self.names)

    def observation(self, task: SaccadeTask) -> np.ndarray:
        return task.observation(self.quat0, self.u0_deg, self.goal_deg)

    @property
    def amplitude_deg(self) -> np.ndarray:
        """(N,) distance of each goal from its start gaze (r_y, r_z), deg axis * angle."""
        return np.linalg.norm(goal_displacement_deg(self.quat0, self.goal_deg), axis=1)

    @property
    def oblique(self) -> np.ndarray:
        """(N,) :func:`is_oblique` of each saccade's start -> goal displacement."""
        return is_oblique(goal_displacement_deg(self.quat0, self.goal_deg))

    def step(self, task: SaccadeTask, action) -> SaccadeResult:
        return task.step(action, self.quat0, self.omega0, self.u0_deg, self.goal_deg)

    @staticmethod
    def concatenate(sets: list[SaccadeSet]) -> SaccadeSet:
        return SaccadeSet(
            names=[n for s in sets for n in s.names],
            **{k: np.concatenate([getattr(s, k) for s in sets])
               for k in ("quat0", "omega0", "u0_deg", "goal_deg")},
        )


def primary_set(goals_deg, prefix: str, primary_deg=(0.0, 0.0, 0.0)) -> SaccadeSet:
    """Saccades from primary position (at rest, motors at the plant's ``primary_deg``: a
    task's ``primary_deg``; eye3: 0) to ``goals_deg`` (N, 2)."""
    goals = np.atleast_2d(np.asarray(goals_deg, dtype=float))
    n = len(goals)
    return SaccadeSet(
        names=[f"{prefix} ({g[0]:g}, {g[1]:g})" for g in goals],
        quat0=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), omega0=np.zeros((n, 3)),
        u0_deg=np.tile(np.asarray(primary_deg, dtype=float), (n, 1)), goal_deg=goals.copy(),
    )


class _StartRecorder:
    """A SaccadeTask stand-in that records the start state and goal of every ``step``."""

    def __init__(self, task: SaccadeTask):
        self._task = task
        self.starts: list[tuple[np.ndarray, ...]] = []

    def __getattr__(self, name):
        return getattr(self._task, name)

    def step(self, action, quat0, omega0, u0_deg, goal_deg) -> SaccadeResult:
        self.starts.append(tuple(np.array(x, dtype=float) for x in (quat0, omega0, u0_deg,
                                                                      goal_deg)))
        return self._task.step(action, quat0, omega0, u0_deg, goal_deg)


def chained_set(policy, task: SaccadeTask, n: int, seed: int, mild: bool = False) -> SaccadeSet:
    """The first ``n`` saccades of the chained test set (docs/reference/human.md; one chain).

    Each starts where ``policy``'s previous saccade ended (the chain depends on the policy),
    so the set is fixed by the policy that is evaluated; the others are scored on the same
    starts. The start states are the exact ones ``testsets.chained`` simulated.
    """
    if n < 1:
        return SaccadeSet([], *(np.zeros((0, d)) for d in (4, 3, 3, 2)))
    recorder = _StartRecorder(task)
    testsets.chained(policy, recorder, n_saccades=n, seed=seed, n_chains=1, mild=mild,
                     keep_trajectories=False)
    quat0, omega0, u0_deg, goal_deg = (np.concatenate(x) for x in zip(*recorder.starts,
                                                                        strict=True))
    return SaccadeSet([f"chained {i}" for i in range(n)], quat0, omega0, u0_deg, goal_deg)


def test_set(policy, task: SaccadeTask, n_chained: int = 50, seed: int = testsets.EVAL_SEED,
             fig_goals: bool = True, mild: bool = False) -> SaccadeSet:
    """Figs. 7 and 8 goals from primary position (if ``fig_goals``) plus ``n_chained``."""
    sets = []
    if fig_goals:
        sets += [primary_set(testsets.FIG7_GOALS, "fig7", task.primary_deg),
                 primary_set(testsets.FIG8_GOALS, "fig8", task.primary_deg)]
    sets.append(chained_set(policy, task, n_chained, seed, mild))
    return SaccadeSet.concatenate(sets)


# ---------------------------------------------------------------------------------------
# Policy against optimum
# ---------------------------------------------------------------------------------------


@dataclass
class Comparison:
    """A policy, an untrained policy and the optimum on one :class:`SaccadeSet`."""

    saccades: SaccadeSet
    policy: SaccadeResult
    untrained: SaccadeResult
    optima: list[Optimum]

    @property
    def optimum_reward(self) -> np.ndarray:
        return np.array([o.reward for o in self.optima])

    @property
    def gap(self) -> np.ndarray:
        """Optimum minus policy reward, per saccade (negative: optimiser not converged)."""
        return self.optimum_reward - self.policy.reward

    @property
    def gap_untrained(self) -> np.ndarray:
        return self.optimum_reward - self.untrained.reward

    @property
    def gap_fraction(self) -> np.ndarray:
        """Policy gap over untrained gap, per saccade (NaN where the latter is not > 0)."""
        gu = self.gap_untrained
        return np.where(gu > 0, self.gap / np.where(gu > 0, gu, 1.0), np.nan)

    @property
    def not_converged(self) -> np.ndarray:
        """True where the policy beats the optimiser (the optimum is not the optimum)."""
        return self.gap < 0

    def optimum_trajectory(self) -> Trajectory:
        return Trajectory.concatenate([o.result.trajectory for o in self.optima])

    def optimum_metrics(self) -> dict[str, np.ndarray]:
        return {k: np.array([o.metrics[k] for o in self.optima]) for k in self.optima[0].metrics}

    def summary(self) -> dict:
        """Means over the set; ``gap_fraction`` = mean policy gap / mean untrained gap."""
        gu = float(np.mean(self.gap_untrained))
        out = {
            "n": len(self.saccades),
            "reward_policy": float(np.mean(self.policy.reward)),
            "reward_untrained": float(np.mean(self.untrained.reward)),
            "reward_optimum": float(np.mean(self.optimum_reward)),
            "gap": float(np.mean(self.gap)),
            "gap_untrained": gu,
            "gap_fraction": float(np.mean(self.gap)) / gu if gu > 0 else float("nan"),
            "gap_fraction_median": float(np.nanmedian(self.gap_fraction))
            if np.any(np.isfinite(self.gap_fraction)) else float("nan"),
            "n_not_converged": int(np.count_nonzero(self.not_converged)),
            "not_converged": [self.saccades.names[i] for i in np.flatnonzero(self.not_converged)],
            "n_evaluations": int(sum(o.n_evaluations for o in self.optima)),
            "n_unsettled": int(sum(not o.settled for o in self.optima)),
            "n_budget_limited": int(sum(o.budget_limited for o in self.optima)),
            "budget_limited": [self.saccades.names[i] for i, o in enumerate(self.optima)
                               if o.budget_limited],
            "gap_by_amplitude": amplitude_bins(self.saccades.amplitude_deg, self.gap,
                                               self.optimum_reward),
        }
        for who, costs in self._costs().items():
            out[f"costs_{who}"] = {k: float(np.mean(v)) for k, v in costs.items()}
        return out

    def _costs(self) -> dict[str, dict[str, np.ndarray]]:
        return {
            "policy": self.policy.costs,
            "untrained": self.untrained.costs,
            "optimum": {k: np.array([o.costs[k] for o in self.optima]) for k in COST_NAMES},
        }

    def records(self) -> list[dict]:
        """One JSON-ready record per saccade: start, goal, the three rewards, gaps and costs."""
        s, costs = self.saccades, self._costs()
        out = []
        for i, name in enumerate(s.names):
            o = self.optima[i]
            out.append({
                "name": name,
                "start": {"quat": s.quat0[i], "omega_rad_s": s.omega0[i], "u_deg": s.u0_deg[i]},
                "goal_deg": s.goal_deg[i],
                "reward_policy": float(self.policy.reward[i]),
                "reward_untrained": float(self.untrained.reward[i]),
                "reward_optimum": o.reward,
                "gap": float(self.gap[i]),
                "gap_untrained": float(self.gap_untrained[i]),
                "gap_fraction": float(self.gap_fraction[i]),
                "not_converged": bool(self.not_converged[i]),
                "budget_limited": o.budget_limited,
                "costs": {who: {k: float(v[i]) for k, v in c.items()}
                          for who, c in costs.items()},
                "metrics_policy": {k: float(v[i]) for k, v in self.policy.metrics.items()},
                "metrics_optimum": o.metrics,
                "optimum": {
                    "action": o.action, "B": o.params["B"], "D_deg": o.params["D"],
                    "k": o.params["k"], "n_evaluations": o.n_evaluations,
                    "first_generation_best": o.first_generation_best, "runs": o.runs,
                    "history": {k: o.history[k] for k in ("evaluations", "best", "sigma")},
                },
            })
        return out


#: amplitude bins (deg) of the relative gap (:func:`amplitude_bins`)
AMPLITUDE_BINS_DEG = (2.0, 5.0, 10.0, 20.0, 40.0, 60.0)


def amplitude_masks(amplitude_deg, edges=AMPLITUDE_BINS_DEG
                    ) -> list[tuple[float, float, np.ndarray]]:
    """(lo, hi, mask) of each amplitude bin: the saccades with ``lo <= A < hi``, the last bin
    closed (``lo <= A <= hi``)."""
    a = np.asarray(amplitude_deg, float)
    last = len(edges) - 2
    return [(lo, hi, (a >= lo) & ((a < hi) if i < last else (a <= hi)))
            for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True))]


def amplitude_bins(amplitude_deg, gap, optimum_reward,
                   edges=AMPLITUDE_BINS_DEG) -> list[dict]:
    """Gap to the optimum relative to the optimum's reward per amplitude bin: ``mean(gap) /
    mean(|R_optimum|)`` of the saccades in each bin (:func:`amplitude_masks`): small
    saccades have small rewards, so their absolute gap hides in any mean over all amplitudes."""
    g = np.asarray(gap, float)
    r = np.abs(np.asarray(optimum_reward, float))
    out = []
    for lo, hi, sel in amplitude_masks(amplitude_deg, edges):
        n = int(np.count_nonzero(sel))
        rel = float(np.mean(g[sel]) / np.mean(r[sel])) if n and np.mean(r[sel]) > 0 \
            else float("nan")
        out.append({"bin_deg": [lo, hi], "n": n,
                    "gap": float(np.mean(g[sel])) if n else float("nan"),
                    "relative_gap": rel})
    return out


def compare(task: SaccadeTask, saccades: SaccadeSet, policy, untrained,
            config: CMAConfig | None = None, start: str = "zero",
            progress: bool = False) -> Comparison:
    """Score ``policy`` and ``untrained`` (obs (N, 8) -> action (N, 9)) and optimise each saccade.

    ``start``: where CMA-ES begins: ``"zero"`` (the box centre; the optimum then does not
    depend on the policy, so policy and untrained share it), ``"policy"`` (the policy's own
    action, injected: the optimum is then never below the policy) or ``"random"`` (uniform).
    Saccade ``i`` is optimised with seed ``(config.seed, i)``.
    """
    if start not in START_MODES:
        raise ValueError(f"start must be one of {START_MODES}, got {start!r}")
    cfg = config or CMAConfig()
    obs = saccades.observation(task)
    act_policy = np.asarray(policy(obs), dtype=float)
    res_policy = saccades.step(task, act_policy)
    res_untrained = saccades.step(task, np.asarray(untrained(obs), dtype=float))
    x0 = []
    for i in range(len(saccades)):
        rng = np.random.default_rng([cfg.seed, i])
        x0.append({"zero": None, "policy": act_policy[i],
                   "random": rng.uniform(-1.0, 1.0, task.act_dim)}[start])
    optima = []
    chunk = 32  # saccades optimised together: one rollout per generation of all of them
    starts = list(zip(saccades.quat0, saccades.omega0, saccades.u0_deg, saccades.goal_deg,
                      strict=True))
    bar = _progress(progress, len(saccades) * cfg.budget, f"optimal ({len(saccades)} saccades)")
    for lo in range(0, len(saccades), chunk):
        hi = min(lo + chunk, len(saccades))
        optima += optimise_many(task, starts[lo:hi], cfg, x0=x0[lo:hi],
                                seeds=[[cfg.seed, i] for i in range(lo, hi)],
                                on_evaluations=None if bar is None else bar.update)
    if bar is not None:
        bar.close()
    return Comparison(saccades, res_policy, res_untrained, optima)


def _progress(enabled: bool, total: int, desc: str):
    """A progress bar over ``total`` reward evaluations (the budget of every search: a search
    that stops early counts its unused budget as done), or None."""
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="eval", unit_scale=True, file=sys.stdout,
                dynamic_ncols=True)


# ---------------------------------------------------------------------------------------
# Properties of a set of saccades
# ---------------------------------------------------------------------------------------


def saccade_properties(traj: Trajectory, amplitude_deg, peak_velocity_deg_s) -> dict:
    """Main sequence (analysis.fit_main_sequence) and Listing's law of a batch of saccades.

    Listing's law: the plane fitted to all samples (thickness = residual SD) in axis * angle
    degrees and Euler-Rodrigues "degrees", and r_x's mean and SD over all samples (distance
    to the fixed plane r_x = 0, the paper's Table I columns). Human bands from
    ``analysis.HUMAN_BAND`` are set beside each.
    """
    ms = analysis.fit_main_sequence(amplitude_deg, peak_velocity_deg_s)
    band = analysis.HUMAN_BAND
    out = {"main_sequence": ms, "main_sequence_verdict": {
        k: analysis.verdict(ms[m], *band[k])
        for k, m in (("vmax_deg_s", "vmax"), ("c_deg", "c"),
                     ("saturation_ratio", "saturation_ratio"))}}
    keep = ~np.asarray(traj.diverged, bool)
    sub = traj[keep]
    listing = {"n_saccades": int(np.count_nonzero(keep))}
    for suffix, unit in (("deg", "rotvec"), ("er_deg", "er")):
        fit = analysis.listing_plane(sub, unit, "all")
        v = sub.rotvec_deg if unit == "rotvec" else np.degrees(sub.er)
        rx = v[..., 0].ravel()
        listing[f"fit_thickness_{suffix}"] = fit["thickness"]
        listing[f"fit_tilt_deg_{suffix}"] = fit["tilt_deg"]
        listing[f"rx_mean_{suffix}"] = float(np.mean(rx)) if rx.size else float("nan")
        listing[f"rx_sd_{suffix}"] = float(np.std(rx, ddof=1)) if rx.size > 1 else float("nan")
    listing["verdict_sd_deg"] = analysis.verdict(listing["rx_sd_deg"], *band["listing_sd_deg"])
    out["listing"] = listing
    return out


def coupling(traj: Trajectory, goals_deg, horizontal_deg: float) -> dict:
    """Component cross-coupling (paper Fig. 11) of saccades to ``goals_deg`` from primary."""
    hv = analysis.component_peak_velocities(traj)["horizontal"]
    return analysis.cross_coupling(hv, np.asarray(goals_deg, float)[:, 0], horizontal_deg)


# ---------------------------------------------------------------------------------------
# Run directory: checkpoint in, optimal.json and report.md out
# ---------------------------------------------------------------------------------------


@dataclass
class OptimalConfig:
    """Options of ``python -m agents.optimal`` (``key=value`` on the command line)."""

    run_dir: str = ""  # training run with checkpoint.pt (required)
    out: str = ""  # JSON output (default: <run_dir>/optimal.json)
    report: bool = True  # write the section of <run_dir>/report.md
    n_chained: int = 50  # chained saccades of docs/reference/human.md's standard set
    chain_seed: int = -1  # seed of the chained goals (-1: the run's eval.seed)
    mild: bool = False  # chained saccades from the milder set instead
    fig_goals: bool = True  # include the Figs. 7 and 8 goals from primary position
    start: str = "zero"  # where CMA-ES starts: zero, policy, random
    horizon_s: float = 0.0  # simulated time per saccade, s (0: horizon_factor x the run's)
    #: with horizon_s = 0, the optimum is searched and policy and optimum are scored at this
    #: many times the run's horizon: a saccade whose eye is at rest at the run's horizon scores
    #: the same, one that passes the goal at the horizon's end with the eye still moving does
    #: not (docs/learner.md); 1: the run's own task
    horizon_factor: float = 2.0
    properties: bool = True  # also test main sequence, cross-coupling, Listing's law
    fig11_horizontal_deg: float = 20.0  # cross-coupling set: this horizontal component ...
    fig11_vertical_deg: list[float] = field(default_factory=lambda: [-20.0, -10.0, 0.0, 10.0,
                                                                     20.0])  # ... and these
    progress: bool = True  # progress bar
    nthread: int = 0  # rollout threads (0: one per core, whatever env.nthread the run trained with)
    cma: CMAConfig = field(default_factory=CMAConfig)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.horizon_s) and self.horizon_s >= 0.0):
            raise ValueError(f"horizon_s must be a finite number >= 0 (0: horizon_factor x "
                             f"the run's), got {self.horizon_s!r}")
        if not (math.isfinite(self.horizon_factor) and self.horizon_factor > 0.0):
            raise ValueError(f"horizon_factor must be a finite number > 0, got "
                             f"{self.horizon_factor!r}")
        if isinstance(self.nthread, bool) or int(self.nthread) != self.nthread \
                or self.nthread < 0:
            raise ValueError(f"nthread must be an integer >= 0 (0: one per core), got "
                             f"{self.nthread!r}")


def _trained_at(settings: dict) -> str:
    """`` (the run trained at T s)`` when the optimum's horizon is not the run's."""
    t = settings.get("train_horizon_s")
    return "" if t is None or t == settings["horizon_s"] else (
        f" (the run trained at {t} s; policy and optimum are both scored at the longer horizon, "
        f"where a saccade whose eye still moves at {t} s pays for it)")


def properties(task: SaccadeTask, comp: Comparison, policy, untrained,
               cfg: OptimalConfig) -> dict:
    """Main sequence, cross-coupling and Listing's law of the optimal and the policy's saccades.

    The cross-coupling set (Fig. 11 goals with ``fig11_vertical_deg``) is optimised too; the
    main sequence and Listing's plane use the test set and that set together.
    """
    goals = testsets.fig11_goals(cfg.fig11_horizontal_deg, np.asarray(cfg.fig11_vertical_deg))
    fig11 = compare(task, primary_set(goals, "fig11", task.primary_deg), policy, untrained,
                    replace(cfg.cma, seed=cfg.cma.seed + 1), cfg.start, cfg.progress)
    out = {"fig11_goals_deg": goals, "fig11": fig11.summary()}
    for who in ("optimum", "policy"):
        if who == "optimum":
            parts = [(c.optimum_trajectory(), c.optimum_metrics()) for c in (comp, fig11)]
        else:
            parts = [(c.policy.trajectory, c.policy.metrics) for c in (comp, fig11)]
        traj = Trajectory.concatenate([p[0] for p in parts])
        met = {k: np.concatenate([p[1][k] for p in parts]) for k in parts[0][1]}
        props = saccade_properties(traj, met["amplitude_deg"], met["peak_velocity_deg_s"])
        props["cross_coupling"] = coupling(parts[1][0], goals, cfg.fig11_horizontal_deg)
        # the human-likeness score S (docs/score.md) of these saccades, as evaluate computes it
        energy = np.concatenate([c._costs()["optimum" if who == "optimum" else "policy"]
                                 ["energy"] for c in (comp, fig11)])
        figures, _ = trajectory_figures(traj, met, energy, traj.diverged,
                                        task.config.weights.duration_threshold_deg_s)
        props["human_likeness"] = analysis.human_likeness(jsonable(figures),
                                                          props["cross_coupling"])
        out[who] = props
    return out


# ---------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------


_f = numfmt.spec  # "n/a" for a figure that could not be computed


def report_section(doc: dict) -> str:
    """The markdown section of report.md (markers included) from an optimal.json document."""
    doc = jsonable(doc)
    s, st = doc["summary"], doc["settings"]
    c = st["cma"]
    lines = [
        REPORT_BEGIN,
        "## Policy against the reward's optimum (CMA-ES per saccade)",
        "",
        f"Each saccade's 9 pulse-step parameters were optimised for the reward of eq. 7 with "
        f"CMA-ES (start `{st['start']}`, sigma0 {c['sigma0']}, popsize {c['popsize']}, "
        f"{c['restarts']} {c['restart_mode']} restarts, budget {c['budget']} evaluations, seed "
        f"{c['seed']}) on the same plant and weights, simulated for {st['horizon_s']} s"
        f"{_trained_at(st)}. Test set: "
        f"{s['n']} saccades (Figs. 7 and 8 goals from primary position: "
        f"{'yes' if st['fig_goals'] else 'no'}; {st['n_chained']} "
        f"{'mild ' if st['mild'] else ''}chained saccades, seed {st['chain_seed']}, each "
        f"starting where the policy's previous one ended). The untrained policy is a freshly "
        f"initialised SAC of the same seed, scored on the same starts. Gap = optimum - policy "
        f"(reward units); fraction = mean gap / mean untrained gap.",
        "",
    ]
    if s["n_not_converged"]:
        lines += [
            f"**Warning: the optimiser did not converge on {s['n_not_converged']} saccade(s): "
            f"the policy beats it there (negative gap): {', '.join(s['not_converged'])}. "
            f"Those gaps are kept as they are in every mean below; raise the budget.**",
            "",
        ]
    if s.get("n_budget_limited"):
        lines += [
            f"**Warning: on {s['n_budget_limited']} of {s['n']} saccade(s) the search that found "
            f"the optimum was stopped by the budget while still improving (not by CMA-ES's "
            f"own tolerances), so the optimum there may be better than shown and the gap "
            f"larger: raise `cma.budget`.**",
            "",
        ]
    if st.get("cma", {}).get("settled_only", False):
        lines += [
            "Only saccades whose command has reached D by the end of the horizon count as the "
            "optimum (`cma.settled_only`; `SaccadeTask.command_settled`)"
            + (f"; on {s['n_unsettled']} saccade(s) no such saccade was found, and the best "
               f"unsettled one stands." if s.get("n_unsettled") else "."),
            "",
        ]
    lines += [
        "| | policy | untrained | optimum |",
        "|---|---|---|---|",
        f"| mean reward | {_f(s['reward_policy'])} | {_f(s['reward_untrained'])} | "
        f"{_f(s['reward_optimum'])} |",
        f"| mean gap to optimum | {_f(s['gap'])} | {_f(s['gap_untrained'])} | 0 |",
    ]
    lines += [f"| cost {k} | {_f(s['costs_policy'][k], '.4g')} | "
              f"{_f(s['costs_untrained'][k], '.4g')} | {_f(s['costs_optimum'][k], '.4g')} |"
              for k in COST_NAMES]
    lines += [
        "",
        f"Gap fraction (policy gap / untrained gap): **{_f(s['gap_fraction'], '.3f')}** "
        f"(median per saccade {_f(s['gap_fraction_median'], '.3f')}); saccades where the "
        f"policy beats the optimiser: {s['n_not_converged']}. Costs are unweighted "
        f"(reward.py units: accuracy rad^2, energy deg^2/s, duration 1, force N^2, overshoot 1).",
        "",
        *_amplitude_lines(s.get("gap_by_amplitude")),
        "| saccade | goal (r_y, r_z) deg | R policy | R optimum | gap | fraction | "
        + " | ".join(f"{k} pol / opt" for k in COST_NAMES) + " | flag |",
        "|---|---|---|---|---|---|" + "---|" * len(COST_NAMES) + "---|",
    ]
    for r in doc["saccades"]:
        g = r["goal_deg"]
        cells = " | ".join(f"{_f(r['costs']['policy'][k], '.3g')} / "
                           f"{_f(r['costs']['optimum'][k], '.3g')}" for k in COST_NAMES)
        flag = ", ".join(f for f, on in (("optimiser not converged", r["not_converged"]),
                                         ("stopped at the budget", r.get("budget_limited")))
                         if on)
        lines.append(f"| {r['name']} | ({g[0]:.1f}, {g[1]:.1f}) | {_f(r['reward_policy'])} | "
                     f"{_f(r['reward_optimum'])} | {_f(r['gap'])} | "
                     f"{_f(r['gap_fraction'], '.3f')} | {cells} | {flag} |")
    if "properties" in doc:
        lines += ["", *_properties_lines(doc["properties"], st)]
    lines.append(REPORT_END)
    return "\n".join(lines) + "\n"


def _amplitude_lines(bins: list[dict] | None) -> list[str]:
    """The gap relative to the optimum's reward per amplitude bin (small saccades have small
    rewards: their gap hides in the mean over the set); target at most 5 % in every bin."""
    if not bins:
        return []
    return [
        "Gap relative to the optimum's reward, by amplitude (mean gap / mean |R optimum|; "
        "target <= 5 % in every bin):",
        "",
        "| amplitude (deg) | saccades | mean gap | relative gap |",
        "|---|---|---|---|",
        *[f"| {b['bin_deg'][0]:g}-{b['bin_deg'][1]:g} | {b['n']} | {_f(b['gap'])} | "
          f"{_f(None if b['relative_gap'] is None else 100 * b['relative_gap'], '.1f')} % |"
          for b in bins],
        "",
    ]


def _properties_lines(p: dict, st: dict) -> list[str]:
    o, pol = p["optimum"], p["policy"]
    band = {k: numfmt.band(*v) for k, v in analysis.HUMAN_BAND.items()}
    sd_max = analysis.HUMAN_BAND["listing_sd_deg"][1]

    def row(name, key, fmt, human, getter):
        return (f"| {name} | {_f(getter(o)[key], fmt)} | {_f(getter(pol)[key], fmt)} | "
                f"{human} |")

    ms, li, cc = (lambda d: d["main_sequence"]), (lambda d: d["listing"]), \
        (lambda d: d["cross_coupling"])
    f11 = p["fig11"]
    lines = [
        "### Do the optimal saccades look human? (the reward put to the test)",
        "",
        f"Main sequence and Listing's plane over the test set plus the cross-coupling set "
        f"(horizontal {st['fig11_horizontal_deg']} deg, vertical {st['fig11_vertical_deg']} "
        f"deg from primary; optimised too: mean gap {_f(f11['gap'])}, "
        f"{f11['n_not_converged']} not converged).",
        "",
        "| property | optimum | policy | human |",
        "|---|---|---|---|",
        row("main sequence Vmax (deg/s)", "vmax", ".0f", band["vmax_deg_s"], ms),
        row("main sequence C (deg)", "c", ".1f", band["c_deg"], ms),
        row("saturation V(40)/V(10)", "saturation_ratio", ".2f",
            band["saturation_ratio"] + " (linear: 4)", ms),
        row("main sequence R^2", "r2", ".3f", "", ms),
        row("cross-coupling RMS to cos(direction)", "rms_to_cos", ".3f", "small", cc),
        row("cross-coupling RMS to 1 (independent)", "rms_to_one", ".3f", "large", cc),
        f"| cross-coupling nearer | {o['cross_coupling']['nearer']} | "
        f"{pol['cross_coupling']['nearer']} | cos |",
        row("r_x mean, axis*angle deg", "rx_mean_deg", ".3f", "about 0", li),
        row("r_x SD, axis*angle deg", "rx_sd_deg", ".3f", f"< {sd_max:g}", li),
        row("r_x SD, Euler-Rodrigues deg (paper's Table I unit)", "rx_sd_er_deg", ".3f",
            "paper 0.58", li),
        row("fitted-plane thickness, axis*angle deg", "fit_thickness_deg", ".3f", "", li),
        row("fitted-plane thickness, Euler-Rodrigues deg", "fit_thickness_er_deg", ".3f", "",
            li),
        f"| human-likeness score S (0 = every property in its band) | "
        f"{_f(o.get('human_likeness', {}).get('score'), '.2f')} | "
        f"{_f(pol.get('human_likeness', {}).get('score'), '.2f')} | 0 |",
        "",
        "Verdicts against the human band (optimum): "
        + ", ".join(f"{k} {v}" for k, v in o["main_sequence_verdict"].items())
        + f", Listing SD {o['listing']['verdict_sd_deg']}.",
        "",
    ]
    return lines


def write_report_section(path: str | Path, section: str) -> None:
    """Put ``section`` into report.md: replace the marked one if present, else append."""
    path = Path(path)
    text = path.read_text() if path.is_file() else ""
    write_atomic(path, report.put_section(text, section, REPORT_BEGIN, REPORT_END), mkdir=True)
