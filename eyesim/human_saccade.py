"""Is a human saccade in the command space? The nearest one per saccade (issue 24, item 4).

The fit (:mod:`eyesim.fit`) asks which reward's optimum is human. This asks the question
before it: does any pulse-step command (eq. 6) of this plant and pulse shape make a saccade
that is human by every per-saccade band of the score (docs/score.md) at once?

* peak speed inside the main-sequence envelope ``Vmax (1 - exp(-A / C))`` over the bands of
  Vmax and C;
* velocity-threshold duration inside ``D0 + d A`` over the bands of D0 and d;
* skewness in the small-saccade band for A <= 10 deg, in the large one for A >= 50 deg;
* accuracy, overshoot and transient torsion within the score's limits;
* for an oblique, a straight path (max deviation / amplitude <= 0.1, issue 24's target);
* an end: the gaze moves at most the accuracy limit (0.64 deg) after the speed first falls
  back below the threshold. Without it a search games the threshold as the ``movement``
  duration can be gamed (issue 24): a small saccade stops short, its threshold duration and
  skewness human, and creeps the rest of the way at or under 30 deg/s.

A is the intended amplitude (start gaze to goal), so the bands do not move with the saccade's
own error. :class:`HumanSaccadeTask` wraps a task so that its reward is
``R - penalty * distance``, the distance being the sum of the band distances
(:func:`eyesim.analysis.band_distance`'s normalisation). With a penalty far above the
reward's range, CMA-ES on it (:func:`eyesim.fit.optimum`) finds, per saccade, the human
saccade that reward prefers, or, if it finds none, the nearest one. Where the distance stays
above 0, no weighting of the reward can make that saccade human on this plant and pulse shape.
Where it is 0, the reward's price of a human saccade is how far its reward lies below the
reward's own optimum, and the costs say which term charges it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from eyesim import analysis, optimal
from eyesim.env import SaccadeResult
from eyesim.metrics import speed

#: the per-saccade terms, in the order of :func:`terms`
TERMS = ("peak_velocity", "duration", "skewness", "accuracy", "overshoot", "torsion",
         "straightness", "drift")
#: straightness of an oblique (max deviation / amplitude): issue 24's target (no human band)
STRAIGHTNESS_LIMIT = 0.1
#: how far the gaze may move after the velocity offset (deg): this project's tolerance (the
#: score's accuracy limit reused), not a published band; a human saccade ends abruptly
DRIFT_LIMIT_DEG = analysis.SCORE_ACCURACY_LIMIT_DEG
#: tolerance of the skewness bands' amplitude limits (deg)
AMPLITUDE_TOL_DEG = 0.01
#: reward units per unit of distance: far above any saccade's reward (-0.05 to -1 at the
#: weights this project ships), so a search ranks by distance first and by reward only among
#: saccades equally near
DEFAULT_PENALTY = 10.0


def bands(amplitude_deg, oblique) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per-saccade (low, high) of every term for intended amplitudes ``amplitude_deg`` (N,)
    and ``oblique`` flags (N,); NaN bounds where a term does not apply (no skewness band
    between 10 and 50 deg, no straightness for a saccade along one axis)."""
    a = np.asarray(amplitude_deg, dtype=float)
    ob = np.asarray(oblique, dtype=bool)
    hb = analysis.HUMAN_BAND
    (v_lo, v_hi), (c_lo, c_hi) = hb["vmax_deg_s"], hb["c_deg"]
    (d0_lo, d0_hi), (d_lo, d_hi) = hb["d0_ms"], hb["d_ms_per_deg"]
    nan = np.full_like(a, np.nan)
    # the score's A <= 10 and A >= 50 deg, with a tolerance: an eccentric start is a settled
    # equilibrium found by Newton's method, 1e-4 deg from its nominal gaze
    small, large = a <= 10.0 + AMPLITUDE_TOL_DEG, a >= 50.0 - AMPLITUDE_TOL_DEG
    sk_lo = np.where(small, hb["skewness_small"][0], np.where(large, hb["skewness_large"][0], nan))
    sk_hi = np.where(small, hb["skewness_small"][1], np.where(large, hb["skewness_large"][1], nan))
    zero = np.zeros_like(a)
    return {
        "peak_velocity": (v_lo * (1 - np.exp(-a / c_hi)), v_hi * (1 - np.exp(-a / c_lo))),
        "duration": (d0_lo + d_lo * a, d0_hi + d_hi * a),  # ms
        "skewness": (sk_lo, sk_hi),
        "accuracy": (zero, zero + analysis.SCORE_ACCURACY_LIMIT_DEG),
        "overshoot": (zero, zero + analysis.SCORE_OVERSHOOT_LIMIT_PCT),
        "torsion": (zero, zero + hb["transient_torsion_deg"][1]),
        "straightness": (np.where(ob, 0.0, nan), np.where(ob, STRAIGHTNESS_LIMIT, nan)),
        "drift": (zero, zero + DRIFT_LIMIT_DEG),
    }


def band_distances(x, low, high) -> np.ndarray:
    """:func:`eyesim.analysis.band_distance` over arrays: 0 where the bound is NaN (the term
    does not apply), :data:`eyesim.analysis.SCORE_NA_TERM` where ``x`` is NaN."""
    x, low, high = (np.asarray(v, dtype=float) for v in (x, low, high))
    width = np.where(low > 0, high - low, high)
    d = np.maximum(np.maximum(low - x, x - high), 0.0) / np.where(width > 0, width, 1.0)
    d = np.where(np.isfinite(x), d, analysis.SCORE_NA_TERM)
    return np.where(np.isfinite(low) & np.isfinite(high), d, 0.0)


def intended(quat0, goal_deg) -> tuple[np.ndarray, np.ndarray]:
    """(amplitude (N,) deg, oblique (N,) bool) of start gaze -> goal, axis * angle
    (:func:`eyesim.optimal.goal_displacement_deg`, :func:`eyesim.optimal.is_oblique`, as the
    score counts obliques)."""
    d = optimal.goal_displacement_deg(quat0, goal_deg)
    return np.linalg.norm(d, axis=1), optimal.is_oblique(d)


def values(res: SaccadeResult, threshold_deg_s: float = 30.0) -> dict[str, np.ndarray]:
    """Every term's value (N,) for one batch result: peak speed deg/s, duration ms (velocity
    threshold), skewness, accuracy deg, overshoot %, transient torsion deg, straightness,
    drift deg (:func:`drift`)."""
    traj, met = res.trajectory, res.metrics
    spd = np.degrees(speed(traj.omega))
    # the crossings of analysis.velocity_threshold_duration, once for duration and drift
    onset, offset = analysis.threshold_crossings(traj.t, spd, threshold_deg_s)
    return {
        "drift": _drift_after(traj.t, traj.rotvec_deg[..., 1:3], offset),
        "peak_velocity": np.asarray(met["peak_velocity_deg_s"], dtype=float),
        "duration": 1e3 * (offset - onset),
        "skewness": analysis.skewness(traj.t, spd, threshold_deg_s),
        "accuracy": np.asarray(met["accuracy_error_deg"], dtype=float),
        "overshoot": np.asarray(met["overshoot_pct"], dtype=float),
        "torsion": np.asarray(met["torsion_transient_deg"], dtype=float),
        "straightness": analysis.straightness(traj),
    }


def drift(t, gaze_deg, speed_deg_s, threshold_deg_s: float = 30.0) -> np.ndarray:
    """(N,) distance (deg) from the gaze (N, T, 2) at the first velocity offset
    (:func:`eyesim.analysis.threshold_crossings`, interpolated) to the final gaze; NaN where
    the speed never rises above the threshold or never falls back."""
    _, offset = analysis.threshold_crossings(t, speed_deg_s, threshold_deg_s)
    return _drift_after(t, gaze_deg, offset)


def _drift_after(t, gaze_deg, offset) -> np.ndarray:
    """:func:`drift` from the offset times (N,) (NaN: none): the gaze at each offset,
    linearly interpolated on the grid ``t``, to the final gaze."""
    t = np.asarray(t, dtype=float)
    g = np.asarray(gaze_deg, dtype=float)
    ok = np.isfinite(offset)
    off = np.where(ok, offset, t[0])
    k = np.clip(np.searchsorted(t, off, side="right"), 1, len(t) - 1)
    frac = ((off - t[k - 1]) / (t[k] - t[k - 1]))[:, None]
    rows = np.arange(len(g))
    at = g[rows, k - 1] + frac * (g[rows, k] - g[rows, k - 1])
    return np.where(ok, np.linalg.norm(g[:, -1] - at, axis=-1), np.nan)


def terms(res: SaccadeResult, quat0, goal_deg,
          threshold_deg_s: float = 30.0) -> dict[str, np.ndarray]:
    """Band distance of every term (N,) of :data:`TERMS` (0: inside its band, or no band)."""
    b = bands(*intended(quat0, goal_deg))
    v = values(res, threshold_deg_s)
    return {k: band_distances(v[k], *b[k]) for k in TERMS}


def distance(res: SaccadeResult, quat0, goal_deg, threshold_deg_s: float = 30.0) -> np.ndarray:
    """(N,) sum of :func:`terms`: 0 for a saccade human by every per-saccade band."""
    return np.sum(list(terms(res, quat0, goal_deg, threshold_deg_s).values()), axis=0)


class HumanSaccadeTask:
    """A :class:`eyesim.env.SaccadeTask` whose reward is ``R - penalty * distance`` (module
    docstring); everything else in its result (trajectory, costs, metrics, parameters) is the
    task's own, so an optimum of it scores as any optimum does (:func:`eyesim.fit.optimum_score`).

    With ``cost`` (a term of the task's reward) ``R`` is that one weighted cost, negated: the
    search then finds the human saccade cheapest in it. If even that one costs more than a
    non-human saccade does, in every cost, no weighting of the costs ranks any human saccade
    above that one (for the duration cost, whatever beta: it grows with t_d for every beta).
    """

    def __init__(self, task, penalty: float = DEFAULT_PENALTY, cost: str | None = None):
        if not (np.isfinite(penalty) and penalty > 0):
            raise ValueError(f"penalty must be a finite number > 0, got {penalty}")
        if cost is not None and cost not in task.reward.weights:
            raise ValueError(f"cost {cost!r} is not a term of this reward; its terms: "
                             f"{list(task.reward.weights)}")
        self.task, self.penalty, self.cost = task, float(penalty), cost
        self.act_dim = task.act_dim
        self.threshold_deg_s = task.config.weights.duration_threshold_deg_s

    def command_settled(self, *args, **kwargs):
        return self.task.command_settled(*args, **kwargs)

    def step(self, action, quat0, omega0, u0_deg, goal_deg) -> SaccadeResult:
        res = self.task.step(action, quat0, omega0, u0_deg, goal_deg)
        dist = distance(res, quat0, goal_deg, self.threshold_deg_s)
        r = res.reward if self.cost is None else (
            -self.task.reward.weights[self.cost] * np.asarray(res.costs[self.cost], dtype=float))
        return replace(res, reward=r - self.penalty * dist)
