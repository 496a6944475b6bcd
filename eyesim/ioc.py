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
    subject to sum_k w0_k m_k (C_k(h_i) - C_k(a)) + mu min(d_a, 1) s_i <= xi_i   (every i, a),
               sum_i sum_k w0_k m_k C_k(h_i) / s_i = N,        xi_i >= 0,
               lo_k m_a <= w0_k m_k <= hi_k m_a,

over multipliers ``m`` of a reference weighting ``w0`` (``w = w0 * m``): each slack ``xi_i`` is
how much reward the demonstration lies below its best alternative, relative to ``s_i``, its
cost under ``w0``. The equality fixes the weights' scale by the demonstrations' own cost
(:func:`solve_weights` says why not by ``lambda_a``); the answer is then scaled back to
``lambda_a`` = the reference's, as in the fit, and the box holds at that scale. The costs
are any of the reward's (the paper's five, and registered ones such as
``endpoint_variance``). The proximal term (``m'``: the last weighting) and a trust region
keep one round's step from jumping to a vertex of the box. With a margin ``mu`` an
alternative must lose to the demonstration by ``mu min(d_a, 1) s_i`` (``d_a`` its distance
from the human bands): a weighting under which every saccade costs the same (accuracy alone,
when all are accurate) ties them and no longer counts as a fit. Then the optimum of the new
weighting is searched (:func:`eyesim.fit.optimum`); its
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

#: the cost whose weight the answer is scaled back to (lambda_a = 100: the scale, as in the fit)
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
    """One programme's answer: the weights (K,), scaled so that the fixed one is the
    reference's; each demonstration's loss (N,), the reward it lies below its best
    alternative relative to its own cost (:func:`solve_weights`); their sum."""

    weights: np.ndarray
    loss: np.ndarray
    objective: float
    n_constraints: int


def solve_weights(c_demo: np.ndarray, c_alt: list[np.ndarray], w0, scale, bounds,
                  fixed: int = 0, previous=None, prox: float = 0.0,
                  trust: float | None = None, margin: float = 0.0,
                  d_alt: list[np.ndarray] | None = None) -> Solution:
    """The linear programme of the module docstring.

    ``c_demo`` (N, K) the demonstrations' costs, ``c_alt`` per saccade an (M_i, K) array of
    its alternatives' costs (M_i may be 0), ``w0`` (K,) > 0 the reference weights, ``scale``
    (N,) > 0 each demonstration's cost under ``w0`` (the magnitude of its reward), ``bounds``
    (K, 2) the (lo, hi) of every weight when the ``fixed`` one is ``w0``'s (the fixed row is
    ignored), ``previous`` (K,) the last weights (default ``w0``) for the proximal term and
    ``trust`` > 1, which keeps every weight within that factor of ``previous`` (relative to
    the fixed one: one round's handful of alternatives cannot send the weights to a corner).
    ``margin`` (with ``d_alt``, per saccade the (M_i,) human distances of its alternatives)
    asks each alternative to lose by ``margin min(d, 1)`` of the demonstration's cost.

    The weights' scale is set by ``sum_i w.C(h_i) / scale_i = N`` (true at ``w0``), not by the
    fixed weight: with the fixed weight held instead, shrinking every other weight shrinks
    every loss with it, and the programme would drive them to the box's floor whatever the
    demonstrations. The fixed weight is free inside the programme and the answer is scaled
    back to it, which leaves every ranking of saccades as it is.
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
    if trust is not None and not (np.isfinite(trust) and trust > 1):
        raise ValueError(f"trust must be a factor > 1, got {trust}")
    norm = w0 * np.sum(c_demo / scale[:, None], axis=0)  # (K,): sum_i w.C(h_i)/s_i = norm.m
    prev = w0 if previous is None else np.asarray(previous, dtype=float)
    m_prev = prev / w0
    m_prev = m_prev * n / float(norm @ m_prev)  # the last weights at this programme's scale
    # variables: m (k multipliers of w0), xi (n), t (k: |m - m_prev| for the proximal term)
    nv = k + n + k
    rows, rhs = [], []

    def row(entries: dict[int, float]) -> np.ndarray:
        r = np.zeros(nv)
        for idx, v in entries.items():
            r[idx] += v
        return r

    if margin and d_alt is None:
        raise ValueError("a margin needs the alternatives' distances (d_alt)")
    for i in range(n):
        alt = np.asarray(c_alt[i], dtype=float).reshape(-1, k)
        gap = (margin * np.minimum(np.asarray(d_alt[i], dtype=float), 1.0) * scale[i]
               if margin else np.zeros(len(alt)))
        for a, g in zip(alt, gap, strict=True):
            r = np.zeros(nv)
            r[:k] = w0 * (c_demo[i] - a)  # w.C(h_i) - w.C(a) + gap <= xi_i
            r[k + i] = -1.0
            rows.append(r)
            rhs.append(-g)
    n_alt = len(rows)
    ratio_prev = m_prev / m_prev[fixed]
    f = fixed
    for j in free:
        # the box at the fixed weight's reference value: lo_j <= w_j w0_f / w_f <= hi_j,
        # i.e. lo_j m_f <= w0_j m_j <= hi_j m_f
        lo, hi = bounds[j]
        rows += [row({j: -w0[j], f: lo}), row({j: w0[j], f: -hi})]
        rhs += [0.0, 0.0]
        if trust is not None:  # m_j / m_f within the factor of the last weights' ratio
            rows += [row({j: 1.0, f: -trust * ratio_prev[j]}),
                     row({j: -1.0, f: ratio_prev[j] / trust})]
            rhs += [0.0, 0.0]
    for j in range(k):  # t_j >= +-(m_j - m_prev_j)
        for sign in (1.0, -1.0):
            rows.append(row({j: sign, k + n + j: -1.0}))
            rhs.append(sign * m_prev[j])
    objective = np.concatenate([np.zeros(k), 1.0 / scale, prox / np.maximum(m_prev, 1e-12)])
    a_eq = np.concatenate([norm, np.zeros(n + k)])[None]
    out = linprog(objective, A_ub=np.array(rows), b_ub=np.array(rhs), A_eq=a_eq, b_eq=[n],
                  bounds=[(0, None)] * nv, method="highs")
    if out.status != 0:
        raise RuntimeError(f"the weight programme failed: {out.message}")
    m = out.x[:k]
    loss = out.x[k:k + n] / scale
    w = w0 * m
    w = w * (w0[fixed] / w[fixed])
    w[fixed] = w0[fixed]
    return Solution(weights=w, loss=loss, objective=float(np.sum(loss)), n_constraints=n_alt)


def price(r_demo, r_opt) -> np.ndarray:
    """(N,) the demonstrations' reward below the optimum's, relative to the optimum's
    magnitude (0 where the demonstration is no worse)."""
    r_demo, r_opt = np.asarray(r_demo, dtype=float), np.asarray(r_opt, dtype=float)
    return np.maximum(r_opt - r_demo, 0.0) / np.abs(r_opt)
