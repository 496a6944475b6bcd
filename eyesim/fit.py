"""Reward weights chosen by their optimum's likeness to human saccades (inverse optimal control).

``make tune`` scores a *trained policy*, so it tunes what the learner fails to do as much as what
the reward asks for. This module scores the reward itself: for one weighting, every saccade of a
fixed :func:`figure_set` is optimised by CMA-ES (:func:`eyesim.optimal.optimise_many`) and the
human-likeness score ``S`` (:func:`eyesim.analysis.human_likeness`) is computed on those optimal
saccades (:func:`optimum_score`). No policy enters anywhere. ``python -m agents.fit --multirun``
(``make fit``) searches the weights that minimise it.

* :func:`figure_set`: the saccades each score term needs: the main sequence and durations over
  2-56 deg in the four cardinal directions and obliques, from primary position and from settled
  eccentric starts on Listing's plane (:func:`listing_starts`); the Fig. 11 cross-coupling set;
  small saccades (skewness A <= 10 deg) and large ones (A >= 50 deg).
* :func:`warm_start`: an earlier trial's optimal actions, re-scored under this reward, start
  each search (with a smaller step size): a fit's trials are neighbours, so most of the CMA-ES
  budget of a cold start is not needed. :data:`FitSearch` sets the search budget, and the
  confirmation of the winner runs the full one.
* :func:`best_of`: the per-saccade best of several searches (``confirm=... searches=N``), nearer
  the reward's optimum than any one search.
* :func:`held_out`: peak velocities from primary against a normative table the score never
  reads (:data:`HOPF_2018`), the check on data the fit did not see.

Only plain numpy and the simulation: the Hydra sweep lives in ``agents/fit.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from eyesim import analysis, rotations
from eyesim.env import SaccadeTask, equilibrium_quat
from eyesim.evaluate import trajectory_figures
from eyesim.jsonio import jsonable
from eyesim.optimal import (
    CMAConfig,
    Optimum,
    SaccadeSet,
    coupling,
    optimise_many,
    primary_set,
)
from eyesim.smoothing import SmoothedTask
from eyesim.trajectory import Trajectory

# ---------------------------------------------------------------------------------------
# The figure set
# ---------------------------------------------------------------------------------------

#: Fig. 11 (paper; Smit, Van Opstal & Van Gisbergen 1990): a 20 deg leftward horizontal
#: component with these vertical components, from primary position.
FIG11_HORIZONTAL_DEG = 20.0
FIG11_VERTICAL_DEG = (-20.0, -10.0, 0.0, 10.0, 20.0)

#: Goals (r_y, r_z) deg from primary position: +r_z is leftward, +r_y downward. Horizontal
#: saccades of 2-40 deg (both ways), vertical 5-30 deg (both ways), and obliques.
PRIMARY_GOALS_DEG: tuple[tuple[float, float], ...] = (
    (0.0, 2.0), (0.0, 5.0), (0.0, 10.0), (0.0, 30.0), (0.0, 40.0),
    (0.0, -5.0), (0.0, -20.0),
    (5.0, 0.0), (10.0, 0.0), (20.0, 0.0), (30.0, 0.0),
    (-2.0, 0.0), (-5.0, 0.0), (-10.0, 0.0), (-20.0, 0.0), (-30.0, 0.0),
    (30.0, 30.0), (-15.0, -15.0), (7.0, 7.0),
)

#: (start, goal) pairs (r_y, r_z) deg from settled eccentric starts on Listing's plane: the
#: large saccades (A >= 50 deg, skewness_large) and centripetal / off-axis ones.
ECCENTRIC_DEG: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = (
    ((0.0, -25.0), (0.0, 25.0)),
    ((0.0, 25.0), (0.0, -25.0)),
    ((-25.0, 0.0), (25.0, 0.0)),
    ((20.0, -20.0), (-20.0, 20.0)),
    ((0.0, 20.0), (0.0, 10.0)),
    ((-20.0, 0.0), (-20.0, 15.0)),
)


def listing_starts(task: SaccadeTask, gaze_deg, iterations: int = 6,
                   settle_s: float = 4.0, tol_deg: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Motor angles (S, M) deg and settled orientations (S, 4) that hold the eye at rest at
    ``gaze_deg`` (S, 2) (r_y, r_z) with no torsion (r_x = 0: on Listing's plane)."""
    g = np.atleast_2d(np.asarray(gaze_deg, dtype=float))
    return equilibrium_motors(task, np.column_stack([np.zeros(len(g)), g]), iterations,
                              settle_s, tol_deg)


def listing_start(task: SaccadeTask, saccades) -> np.ndarray:
    """(N, A) actions whose step ends each saccade's command at the motor angles that hold
    its goal at rest on Listing's plane (``D``, :func:`listing_starts`), with B and k at the
    box centre: a cold CMA-ES start that is already accurate (3-motor plants only)."""
    u, _ = listing_starts(task, saccades.goal_deg)
    mid, _ = task.action_to_params(np.zeros((len(u), task.act_dim)))
    return task.params_to_action(mid["B"], u, mid["k"])


def equilibrium_motors(task: SaccadeTask, rotvec_deg, iterations: int = 6,
                       settle_s: float = 4.0, tol_deg: float = 0.02
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Motor angles (S, M) deg and settled orientations (S, 4) of the eye at rest at
    ``rotvec_deg`` (S, 3) (r_x, r_y, r_z), axis * angle.

    Newton's method on the static equilibrium of :func:`eyesim.env.equilibrium_quat`, the
    Jacobian by forward differences (one batched settle of S (M + 1) eyes per iteration). Only
    for a three-motor plant (three unknowns for three rotation components); ValueError when it
    does not reach ``tol_deg``.
    """
    target = np.atleast_2d(np.asarray(rotvec_deg, dtype=float))
    s, m = len(target), task.n_motors
    if m != 3:
        raise ValueError(f"equilibrium_motors needs a 3-motor plant, this one has {m}")
    g = target[:, 1:]
    u = np.tile(task.primary_deg, (s, 1)).astype(float)
    h = 0.5  # deg: a finite-difference step well above the settling residue (< 0.01 deg)

    def settle(u_deg):
        q = equilibrium_quat(u_deg, task.rollout, settle_s)
        return q, np.degrees(rotations.quat_to_rotvec(q))

    for _ in range(iterations):
        probes = np.concatenate([u[:, None, :], u[:, None, :] + h * np.eye(m)[None]], axis=1)
        _, r = settle(probes.reshape(-1, m))
        r = r.reshape(s, m + 1, 3)
        err = target - r[:, 0]
        if np.max(np.abs(err)) < tol_deg:
            break
        jac = (r[:, 1:] - r[:, :1]).transpose(0, 2, 1) / h  # (S, 3 rot, M)
        u = u + np.linalg.solve(jac, err[..., None])[..., 0]
    q, r = settle(u)
    worst = float(np.max(np.abs(target - r)))
    if worst > tol_deg:
        raise ValueError(f"no equilibrium within {tol_deg} deg of rotation vector "
                         f"{target.tolist()} deg (worst {worst:.3f} deg after {iterations} "
                         f"steps; gaze {g.tolist()})")
    return u, q


#: the human plant's dominant (slow) time constant, s: 0.15-0.25 s in every direction in
#: Robinson's two-pole model of the orbit (Robinson 1964, J Physiol 174: 245-264)
HUMAN_PLANT_TAU_S = (0.15, 0.25)


def step_time_constants(task: SaccadeTask, step_deg: float = 5.0,
                        duration_s: float = 1.5) -> dict[str, float]:
    """The plant's step response per axis: the motors step at t = 0, from primary, to the
    angles that hold the eye ``step_deg`` away about one axis (:func:`equilibrium_motors`);
    the time (s) at which the rotation about that axis reaches 1 - 1/e of its final value
    (a first-order plant's time constant). Keys ``torsion``, ``vertical``, ``horizontal``."""
    axes = ("torsion", "vertical", "horizontal")
    u, _ = equilibrium_motors(task, step_deg * np.eye(3))
    steps = int(round(duration_s / task.rollout.dt))
    cmd = np.repeat(np.radians(u)[:, None], steps + 1, axis=1)
    traj = task.rollout.simulate(cmd, np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)))
    r = np.degrees(traj.rotvec)
    out = {}
    for i, name in enumerate(axes):
        x = r[i, :, i]
        k = int(np.argmax(x >= (1 - 1 / math.e) * x[-1]))
        out[name] = float(traj.t[k])
    return out


def figure_set(task: SaccadeTask, primary_goals=PRIMARY_GOALS_DEG,
               eccentric=ECCENTRIC_DEG, fig11_vertical=FIG11_VERTICAL_DEG) -> SaccadeSet:
    """The fixed saccades every score term is measured on (module doc): the Fig. 11 set and
    ``primary_goals`` from primary position, then ``eccentric`` (start, goal) pairs from rest
    on Listing's plane. Names say which is which (``fig11 ...``, ``primary ...``,
    ``eccentric ...``)."""
    fig11 = primary_set([(v, FIG11_HORIZONTAL_DEG) for v in fig11_vertical], "fig11",
                        task.primary_deg)
    sets = [fig11]
    if len(primary_goals):
        sets.append(primary_set(primary_goals, "primary", task.primary_deg))
    if len(eccentric):
        starts = np.array([s for s, _ in eccentric], dtype=float)
        goals = np.array([g for _, g in eccentric], dtype=float)
        u, q = listing_starts(task, starts)
        n = len(goals)
        sets.append(SaccadeSet(
            names=[f"eccentric ({a[0]:g}, {a[1]:g}) -> ({b[0]:g}, {b[1]:g})"
                   for a, b in eccentric],
            quat0=q, omega0=np.zeros((n, 3)), u0_deg=u, goal_deg=goals))
    return SaccadeSet.concatenate(sets)


def fig11_rows(saccades: SaccadeSet) -> np.ndarray:
    """Indices of the Fig. 11 saccades in a :func:`figure_set`."""
    return np.array([i for i, n in enumerate(saccades.names) if n.startswith("fig11")])


# ---------------------------------------------------------------------------------------
# The optimum of one weighting and its score
# ---------------------------------------------------------------------------------------


@dataclass
class FitSearch:
    """The inner optimum of one trial: CMA-ES per saccade (:class:`eyesim.optimal.CMAConfig`),
    warm-started from earlier optima with a smaller step size when there are any."""

    cma: CMAConfig = field(default_factory=lambda: CMAConfig(budget=400, restarts=1))
    warm_sigma0: float = 0.15  # step size of a warm-started search, action units

    def __post_init__(self) -> None:
        if not 0 < self.warm_sigma0 <= 2:
            raise ValueError(f"warm_sigma0 must be in (0, 2] (action units), got "
                             f"{self.warm_sigma0}")


def warm_start(task: SaccadeTask, saccades: SaccadeSet, candidates) -> np.ndarray | None:
    """Per saccade, the best of ``candidates`` (C, N, A) actions under ``task``'s reward
    (settled commands first, as the search ranks them), or None when there are none.

    One batched rollout of C x N saccades: the optima of other weightings are re-scored on
    this one, so a start is never an unscored guess.
    """
    if candidates is None or len(candidates) == 0:
        return None
    cand = np.asarray(candidates, dtype=float)
    c, n = cand.shape[:2]
    if n != len(saccades):
        raise ValueError(f"warm-start candidates hold {n} saccades, the set has {len(saccades)}")
    rep = lambda x: np.tile(x, (c,) + (1,) * (x.ndim - 1))  # noqa: E731
    res = task.step(cand.reshape(c * n, -1), rep(saccades.quat0), rep(saccades.omega0),
                    rep(saccades.u0_deg), rep(saccades.goal_deg))
    ok = task.command_settled(rep(saccades.u0_deg), res.params["B"], res.params["D"],
                              res.params["k"])
    rank = np.where(ok, res.reward, res.reward - 1000.0).reshape(c, n)
    return cand[np.argmax(rank, axis=0), np.arange(n)]


def optimum(task: SaccadeTask, saccades: SaccadeSet, search: FitSearch | None = None,
            x0=None, seed: int = 0, on_evaluations=None) -> list[Optimum]:
    """CMA-ES optimum of every saccade of ``saccades`` under ``task``'s reward (one batched
    rollout per generation of all of them); ``x0`` (N, A) warm starts (None: cold, from the
    box centre with ``cma.sigma0``); ``on_evaluations`` as :func:`optimise_many`'s. A
    :class:`eyesim.smoothing.SmoothedTask` is searched on ``R_sigma`` alone (its noisy copies)
    and each optimum then given its noise-free saccade (:meth:`~SmoothedTask.complete`)."""
    search = search or FitSearch()
    cfg = search.cma if x0 is None else replace(search.cma, sigma0=search.warm_sigma0)
    starts = list(zip(saccades.quat0, saccades.omega0, saccades.u0_deg, saccades.goal_deg,
                      strict=True))
    x0s = [None] * len(starts) if x0 is None else list(np.asarray(x0, dtype=float))
    seeds = [[seed, i] for i in range(len(starts))]
    if isinstance(task, SmoothedTask):  # R_sigma: search without the noise-free saccade
        found = optimise_many(task.reward_only(), starts, cfg, x0=x0s, seeds=seeds,
                              on_evaluations=on_evaluations)
        return task.complete(found, starts)
    return optimise_many(task, starts, cfg, x0=x0s, seeds=seeds, on_evaluations=on_evaluations)


def best_of(searches: list[list[Optimum]]) -> list[Optimum]:
    """Per saccade, the best of several searches' optima of the same saccade set: a settled
    command first (as each search ranks its candidates, :class:`eyesim.optimal.CMAConfig`),
    then the higher reward (eq. 7). One CMA-ES search's S moves with its seed by more than
    the differences a fit ranks by (docs/fit.md); the per-saccade best is nearer the reward's
    own optimum."""
    if not searches:
        raise ValueError("best_of needs at least one search")
    n = len(searches[0])
    if any(len(s) != n for s in searches):
        raise ValueError(f"searches hold {[len(s) for s in searches]} saccades, not one set")
    return [max((s[i] for s in searches), key=lambda o: (o.settled, o.reward))
            for i in range(n)]


def saccades_score(task: SaccadeTask, saccades: SaccadeSet, traj: Trajectory,
                   met: dict, energy) -> dict:
    """The human-likeness score of any simulated :func:`figure_set` (optimum or policy):
    ``figures`` as ``table1.json`` has them (main sequence, duration, skewness, Listing's
    plane, torsion, accuracy, overshoot), the Fig. 11 ``cross_coupling``, ``straightness`` of
    the obliques and ``human_likeness`` (S and its terms)."""
    figures, _ = trajectory_figures(traj, met, energy, traj.diverged,
                                    task.config.weights.duration_threshold_deg_s)
    rows = fig11_rows(saccades)
    cc = coupling(traj[rows], saccades.goal_deg[rows], FIG11_HORIZONTAL_DEG)
    oblique = saccades.oblique
    straight = analysis.straightness(traj[np.flatnonzero(oblique)]) if oblique.any() else []
    figures = jsonable(figures)
    return {
        "figures": figures,
        "cross_coupling": jsonable(cc),
        "straightness_max": float(np.max(straight)) if len(straight) else float("nan"),
        "human_likeness": analysis.human_likeness(figures, cc),
    }


def result_score(task: SaccadeTask, saccades: SaccadeSet, res) -> dict:
    """:func:`saccades_score` of ``res``, the :class:`eyesim.env.SaccadeResult` of
    ``saccades.step(task, actions)`` (any actions: an optimum's, a policy's)."""
    return saccades_score(task, saccades, res.trajectory, res.metrics, res.costs["energy"])


def optimum_score(task: SaccadeTask, saccades: SaccadeSet, optima: list[Optimum]) -> dict:
    """:func:`saccades_score` of the optimal saccades, plus their mean reward, how many
    searches found no settled command and how many were stopped by the budget while still
    improving (:attr:`eyesim.optimal.Optimum.budget_limited`)."""
    traj = Trajectory.concatenate([o.result.trajectory for o in optima])
    met = {k: np.array([o.metrics[k] for o in optima]) for k in optima[0].metrics}
    energy = np.array([o.costs["energy"] for o in optima])
    out = saccades_score(task, saccades, traj, met, energy)
    out["reward_mean"] = float(np.mean([o.reward for o in optima]))
    out["n_unsettled"] = int(sum(not o.settled for o in optima))
    out["n_budget_limited"] = int(sum(o.budget_limited for o in optima))
    out["n_evaluations"] = int(sum(o.n_evaluations for o in optima))
    out["peak_velocity_deg_s"] = met["peak_velocity_deg_s"].tolist()
    out["amplitude_deg"] = met["amplitude_deg"].tolist()
    return out


# ---------------------------------------------------------------------------------------
# Held out: a normative table the score never reads
# ---------------------------------------------------------------------------------------

#: Peak velocity (mean, SD) deg/s of reflexive saccades from primary position to targets at
#: these displacements, 100 healthy participants aged 6-76 (infrared video-oculography,
#: 220 Hz): Hopf, Liesenfeld, Schmidtmann, Ashayer & Pitz (2018), "Age dependent normative
#: data of vertical and horizontal reflexive saccades", PLoS ONE 13(9) (PMC6143243),
#: abstract. Keys: (direction, target displacement deg). The fit's score uses the main
#: sequence bands of Bahill et al. 1975 / Collewijn et al. 1988 pooled over directions; this
#: table, split by direction, is not used by it.
HOPF_2018: dict[tuple[str, float], tuple[float, float]] = {
    ("horizontal", 5.0): (213.0, 29.0),
    ("horizontal", 15.0): (352.0, 50.0),
    ("horizontal", 30.0): (455.0, 67.0),
    ("vertical", 5.0): (208.0, 36.0),
    ("vertical", 10.0): (303.0, 50.0),
    ("vertical", 20.0): (391.0, 71.0),
}


def held_out_set(task: SaccadeTask) -> SaccadeSet:
    """The saccades of :data:`HOPF_2018` from primary: each target displacement both ways
    (left and right, up and down)."""
    goals = []
    for (direction, a) in HOPF_2018:
        goals += [(0.0, a), (0.0, -a)] if direction == "horizontal" else [(a, 0.0), (-a, 0.0)]
    return primary_set(goals, "held-out", task.primary_deg)


def held_out(saccades: SaccadeSet, peak_velocity_deg_s) -> list[dict]:
    """Per row of :data:`HOPF_2018`: the mean simulated peak velocity of its two saccades
    (:func:`held_out_set` order), the table's mean and SD, and the distance in SDs."""
    v = np.asarray(peak_velocity_deg_s, dtype=float)
    out = []
    for j, ((direction, a), (mean, sd)) in enumerate(HOPF_2018.items()):
        sim = float(np.mean(v[2 * j:2 * j + 2]))
        out.append({"direction": direction, "amplitude_deg": a, "human_mean_deg_s": mean,
                    "human_sd_deg_s": sd, "sim_deg_s": sim, "z": (sim - mean) / sd,
                    "within_2sd": bool(abs(sim - mean) <= 2 * sd)})
    return out


def relative_gap_ok(bins: list[dict], limit: float = 0.05) -> bool:
    """Every bin with saccades at most ``limit`` relative gap (issue target: 5 %)."""
    return all(b["n"] == 0 or (math.isfinite(b["relative_gap"]) and b["relative_gap"] <= limit)
               for b in bins)
