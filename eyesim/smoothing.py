"""The reward of eq. 7 as a stochastic policy meets it: averaged over action noise.

A SAC actor acts with ``a = tanh(mu + sigma xi)``, xi standard normal, and its loss is the
critic's expectation over that noise (``agents.sac.SAC.update``). Its fixed point is therefore
the optimum of the *smoothed* reward

    R_sigma(a) = E_xi[ R(tanh(atanh(a) + sigma xi)) ]                      (eq. 7, smoothed)

not of ``R`` itself. Where ``R`` has a sharp ridge (an optimum that a tiny change of the
command turns into an overshoot), the two optima differ, and no stochastic learner can be
asked for the sharp one. :class:`SmoothedTask` evaluates ``R_sigma`` with a fixed set of
antithetic draws (``xi`` and ``-xi``: common random numbers), so that it is a deterministic
function of the action that ``eyesim.optimal.optimise_many`` can search like the plain task.

The noise is added before the squash, as the actor's is: an action at a bound of the box
barely moves, one in its middle moves by ``sigma``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from eyesim.env import SaccadeResult, SaccadeTask
from eyesim.optimal import _select

#: keeps atanh finite at the box's bounds (an action of exactly +-1 stays within 1e-6 of it)
_EDGE = 1.0 - 1e-6


def noise_draws(copies: int, act_dim: int, seed: int = 0) -> np.ndarray:
    """(copies, act_dim) standard normal draws in antithetic pairs (row 2i + 1 = -row 2i):
    the mean of an odd function of the noise is then exactly zero, halving the variance of
    a smooth reward's estimate. ``copies`` must be even."""
    if copies < 2 or copies % 2:
        raise ValueError(f"copies must be an even number >= 2, got {copies}")
    half = np.random.default_rng(seed).standard_normal((copies // 2, act_dim))
    return np.stack([half, -half], axis=1).reshape(copies, act_dim)


def perturb(action: np.ndarray, sigma: float, xi: np.ndarray) -> np.ndarray:
    """tanh(atanh(a) + sigma xi) for actions (N, A) and draws (K, A): (K, N, A)."""
    x = np.arctanh(np.clip(np.asarray(action, dtype=float), -_EDGE, _EDGE))
    return np.tanh(x[None] + sigma * np.asarray(xi, dtype=float)[:, None, :])


class SmoothedTask:
    """A :class:`SaccadeTask` whose reward is ``R_sigma`` (module docstring) over ``copies``
    antithetic draws fixed by ``seed``; everything else in its result (costs, metrics, the
    pulse-step parameters) is the noise-free action's. Each step simulates ``copies + 1``
    saccades per action, in one batch (a search, :meth:`reward_only`, ``copies``)."""

    def __init__(self, task: SaccadeTask, sigma: float, copies: int = 32, seed: int = 0):
        if not (math.isfinite(sigma) and sigma >= 0):
            raise ValueError(f"sigma must be a finite number >= 0, got {sigma}")
        self.task, self.sigma = task, float(sigma)
        self.act_dim = task.act_dim
        self.xi = noise_draws(copies, task.act_dim, seed)

    def command_settled(self, *args, **kwargs):
        return self.task.command_settled(*args, **kwargs)

    def step(self, action, quat0, omega0, u0_deg, goal_deg) -> SaccadeResult:
        """The noise-free action's result with its reward replaced by ``R_sigma``."""
        res, r_sigma = self._simulate(action, (quat0, omega0, u0_deg, goal_deg), True)
        return replace(_select(res, slice(0, len(r_sigma))), reward=r_sigma)

    def _simulate(self, action, starts, noise_free: bool) -> tuple[SaccadeResult, np.ndarray]:
        """One batched step of each action's ``copies`` noisy versions, after the actions
        themselves when ``noise_free``: (the batch's result, ``R_sigma`` (N,))."""
        action = np.asarray(action, dtype=float)
        n, k = len(action), len(self.xi)
        noisy = perturb(action, self.sigma, self.xi).reshape(k * n, self.act_dim)
        rows = k + 1 if noise_free else k
        starts = [np.asarray(v, dtype=float) for v in starts]
        res = self.task.step(np.concatenate([action, noisy]) if noise_free else noisy,
                             *(np.concatenate([v] * rows) for v in starts))
        return res, res.reward.reshape(rows, n)[rows - k:].mean(axis=0)

    def reward_only(self) -> _SearchView:
        """This task as a search sees it: the same ``R_sigma`` from the ``copies`` noisy
        saccades alone, without the noise-free one (``copies`` simulations an action, not
        ``copies + 1``). Only its reward and pulse-step parameters are the action's; its
        trajectory, costs and metrics are the first noisy copy's. :func:`eyesim.fit.optimum`
        searches this and then :meth:`complete`\\ s the optima."""
        return _SearchView(self)

    def complete(self, optima: list, starts) -> list:
        """``optima`` found on :meth:`reward_only`, each with its noise-free saccade's result,
        costs and metrics (one batched :meth:`step` of the best actions; ``starts``: the
        searches' ``(quat0, omega0, u0_deg, goal_deg)``). The reward is that step's
        ``R_sigma``: the same draws, so the value the search ranked."""
        if not optima:
            return []
        cols = [np.stack([np.asarray(s[j], dtype=float) for s in starts]) for j in range(4)]
        res = self.step(np.stack([o.action for o in optima]), *cols)
        out = []
        for i, o in enumerate(optima):
            one = _select(res, i)
            out.append(replace(
                o, reward=float(one.reward[0]), result=one,
                params={k: v[0] for k, v in one.params.items()},
                costs={k: float(v[0]) for k, v in one.costs.items()},
                metrics={k: float(v[0]) for k, v in one.metrics.items()}))
        return out


class _SearchView:
    """:meth:`SmoothedTask.reward_only`: ``R_sigma`` without the noise-free saccade."""

    def __init__(self, smoothed: SmoothedTask):
        self.smoothed = smoothed
        self.act_dim = smoothed.act_dim

    def command_settled(self, *args, **kwargs):
        return self.smoothed.task.command_settled(*args, **kwargs)

    def step(self, action, quat0, omega0, u0_deg, goal_deg) -> SaccadeResult:
        s = self.smoothed
        res, r_sigma = s._simulate(action, (quat0, omega0, u0_deg, goal_deg), False)
        params, n_clipped = s.task.action_to_params(np.asarray(action, dtype=float))
        return replace(_select(res, slice(0, len(r_sigma))), reward=r_sigma, params=params,
                       n_clipped=n_clipped)
