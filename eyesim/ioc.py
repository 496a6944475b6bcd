"""Reward weights under which given human saccades are optimal: inverse optimal control by
constraint generation (issue 24, item 1; docs/ioc.md).

:mod:`eyesim.fit` searches the weights by the score of their optimum, a black box to Optuna.
:mod:`eyesim.human_saccade` found, on eye3 with a narrow burst, a nearly human saccade for
almost every saccade of the figure set. This module asks for the weights that make those
*demonstrations* optimal, using that the reward is linear in its weights (eq. 7):
``R_w(x) = -sum_k w_k C_k(x)``.

For demonstrations ``h_i`` and, per saccade, a growing set of non-human alternatives ``a``
(the optima of earlier weightings), :func:`solve_weights` solves the linear programme

    minimise   sum_i xi_i / s_i  +  prox * sum_k |m_k - m_k'| / m_k'
    subject to sum_k w0_k m_k (C_k(h_i) - C_k(a)) <= xi_i      for every i and a,
               xi_i >= 0,  lo_k <= w0_k m_k <= hi_k,  m_accuracy = 1,

over multipliers ``m`` of a reference weighting ``w0`` (``w = w0 * m``): each slack ``xi_i`` is
how much reward the demonstration lies below its best alternative, relative to that saccade's
reward scale ``s_i``; ``lambda_a`` stays the scale, as in the fit. The costs are any of the
reward's (the paper's five, and registered ones such as ``endpoint_variance``). The proximal
term (``m'``: the last weighting) keeps one round's step from jumping to a vertex of the
box. Then the optimum of the new weighting is searched (:func:`eyesim.fit.optimum`); its
non-human saccades are the next round's alternatives (Ratliff, Bagnell & Zinkevich 2006,
"Maximum margin planning", ICML; the cutting-plane form of Abbeel & Ng 2004, "Apprenticeship
learning via inverse reinforcement learning", ICML). A round is judged by what the fit
judges: the score S of its optimum (:func:`eyesim.fit.result_score`), not by the programme's
objective.

The duration cost (eq. 10) is not linear in beta, but a saccade's duration cost under another
beta follows from its own (:func:`duration_at`), so beta is chosen from a grid: one programme
per value.

Only numpy, scipy and the simulation; the command is ``bench/ioc.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eyesim.reward import COST_NAMES

#: the cost whose weight stays fixed: lambda_a is the scale, as in the fit
FIXED = "accuracy"


def cost_matrix(costs: dict, names=COST_NAMES) -> np.ndarray:
    """(N, K) unweighted costs, the columns in ``names`` order."""
    return np.column_stack([np.asarray(costs[k], dtype=float) for k in names])


def duration_at(cost, beta_from: float, beta_to: float) -> np.ndarray:
    """Eq. 10's duration cost ``1 - 1 / (1 + beta t_d)`` under ``beta_to`` from its value
    ``cost`` under ``beta_from`` (the same t_d)."""
    c = np.asarray(cost, dtype=float)
    t_d = (1.0 / (1.0 - c) - 1.0) / beta_from
    return 1.0 - 1.0 / (1.0 + beta_to * t_d)


def with_beta(c: np.ndarray, beta_from: float, beta_to: float, names=COST_NAMES) -> np.ndarray:
    """A :func:`cost_matrix` (..., K) with its duration column moved to ``beta_to``."""
    out = np.array(c, dtype=float, copy=True)
    j = list(names).index("duration")
    out[..., j] = duration_at(out[..., j], beta_from, beta_to)
    return out


@dataclass
class Solution:
    """One programme's answer: the weights (K,) (the reference's times the multipliers), the
    slack per demonstration (N,) and the objective (sum of slack / scale)."""

    weights: np.ndarray
    multipliers: np.ndarray
    slack: np.ndarray
    objective: float
    n_constraints: int


def solve_weights(c_demo: np.ndarray, c_alt: list[np.ndarray], w0, scale, bounds,
                  fixed: int = 0, previous=None, prox: float = 0.0,
                  trust: float | None = None) -> Solution:
    """The linear programme of the module docstring.

    ``c_demo`` (N, K) the demonstrations' costs, ``c_alt`` per saccade an (M_i, K) array of
    its alternatives' costs (M_i may be 0), ``w0`` (K,) > 0 the reference weights, ``scale``
    (N,) > 0 the reward scale of each saccade, ``bounds`` (K, 2) the (lo, hi) of every weight
    (absolute units; the ``fixed`` column's are ignored: its weight stays ``w0``'s),
    ``previous`` (K,) the last weights for the proximal term (default ``w0``); ``trust`` > 1
    keeps every weight within that factor of ``previous`` (a trust region: one round's
    handful of alternatives cannot send the weights to a corner of the box).
    """
    from scipy.optimize import linprog

    c_demo = np.asarray(c_demo, dtype=float)
    n, k = c_demo.shape
    scale = np.asarray(scale, dtype=float)
    if len(c_alt) != n or len(scale) != n:
        raise ValueError(f"{n} demonstrations, {len(c_alt)} alternative sets, {len(scale)} "
                         f"scales")
    if not np.all(np.isfinite(scale) & (scale > 0)):
        raise ValueError("every reward scale must be finite and > 0")
    w0 = np.asarray(w0, dtype=float)
    bounds = np.asarray(bounds, dtype=float).reshape(k, 2)
    if not np.all(np.isfinite(w0) & (w0 > 0)):
        raise ValueError("every reference weight must be finite and > 0")
    free = [j for j in range(k) if j != fixed]
    for j in free:
        lo, hi = bounds[j]
        if not (0 <= lo <= hi and np.isfinite(hi)):
            raise ValueError(f"bad bounds of weight {j}: ({lo}, {hi})")
    prev = w0 if previous is None else np.asarray(previous, dtype=float)
    nf = len(free)
    # variables: m (nf multipliers of w0), xi (n), t (nf: |m - prev / w0| for the proximal term)
    nv = nf + n + nf
    rows, rhs = [], []
    for i in range(n):
        for a in np.asarray(c_alt[i], dtype=float).reshape(-1, k):
            d = w0 * (c_demo[i] - a)  # weighted cost difference at multiplier 1
            row = np.zeros(nv)
            row[:nf] = d[free]
            row[nf + i] = -1.0
            rows.append(row)
            rhs.append(-d[fixed])  # the fixed weight's multiplier is 1
    m_prev = prev[free] / w0[free]
    for q in range(nf):  # t_q >= +-(m_q - m_prev_q)
        for sign in (1.0, -1.0):
            row = np.zeros(nv)
            row[q] = sign
            row[nf + n + q] = -1.0
            rows.append(row)
            rhs.append(sign * m_prev[q])
    objective = np.concatenate([np.zeros(nf), 1.0 / scale,
                                prox / np.maximum(m_prev, 1e-12)])
    if trust is not None and not (np.isfinite(trust) and trust > 1):
        raise ValueError(f"trust must be a factor > 1, got {trust}")
    lo, hi = bounds[free, 0] / w0[free], bounds[free, 1] / w0[free]
    if trust is not None:  # within the factor of the last weights, and inside the box
        lo = np.minimum(np.maximum(lo, m_prev / trust), hi)
        hi = np.maximum(np.minimum(hi, m_prev * trust), lo)
    box = list(zip(lo, hi, strict=True))
    box += [(0, None)] * (n + nf)
    out = linprog(objective, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=box,
                  method="highs")
    if out.status != 0:
        raise RuntimeError(f"the weight programme failed: {out.message}")
    m = np.ones(k)
    m[free] = out.x[:nf]
    xi = out.x[nf:nf + n]
    return Solution(weights=w0 * m, multipliers=m, slack=xi,
                    objective=float(np.sum(xi / scale)), n_constraints=len(rows) - 2 * nf)


def price(r_demo, r_opt) -> np.ndarray:
    """(N,) the demonstrations' reward below the optimum's, relative to the optimum's
    magnitude (0 where the demonstration is no worse)."""
    r_demo, r_opt = np.asarray(r_demo, dtype=float), np.asarray(r_opt, dtype=float)
    return np.maximum(r_opt - r_demo, 0.0) / np.abs(r_opt)
