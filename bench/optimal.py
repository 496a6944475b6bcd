"""Saccades optimised per minute by eyesim/optimal.py, and where the time goes.

Optimises the Fig. 7 / Fig. 8 goals from primary position (the first ``--saccades`` of
them) with the CMA-ES settings given (defaults: the CLI's), and reports per saccade and in
total: wall time, evaluations per second, the share of the time spent in the batched
evaluation (``SaccadeTask.step``: pulse-step commands, MuJoCo rollout, metrics, reward) and,
within it, in the MuJoCo rollout itself (``BatchRollout.simulate``). The rest is CMA-ES
(``ask``/``tell``) and bookkeeping.

    python -m bench.optimal [--saccades N] [--budget E] [--popsize P] [--nthread T]
"""

from __future__ import annotations

import argparse
import time

from bench import count
from eyesim import optimal, testsets
from eyesim.env import SaccadeConfig, SaccadeTask


class _TimedRollout:
    """Wraps a BatchRollout and adds up the time spent in ``simulate``."""

    def __init__(self, rollout):
        self._rollout = rollout
        self.seconds = 0.0

    def __getattr__(self, name):
        return getattr(self._rollout, name)

    def simulate(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self._rollout.simulate(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0


def main(argv=None) -> None:
    defaults = optimal.CMAConfig()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--saccades", type=count(1, 6), default=3, help="goals optimised (max 6)")
    parser.add_argument("--budget", type=count(1), default=defaults.budget, help="evaluations each")
    parser.add_argument("--popsize", type=count(2), default=defaults.popsize)
    parser.add_argument("--restarts", type=count(0), default=defaults.restarts)
    parser.add_argument("--nthread", type=count(1), default=None, help="rollout threads (default: "
                        "one per core)")
    parser.add_argument("--seed", type=count(0), default=0)
    args = parser.parse_args(argv)
    cfg = optimal.CMAConfig(budget=args.budget, popsize=args.popsize, restarts=args.restarts,
                            seed=args.seed)
    task = SaccadeTask(SaccadeConfig(nthread=args.nthread))
    timed = _TimedRollout(task.rollout)
    task.rollout = timed
    goals = optimal.primary_set([*testsets.FIG7_GOALS, *testsets.FIG8_GOALS], "goal")
    n = min(args.saccades, len(goals))
    # warm-up: one batched rollout (thread pool start, caches), not timed
    optimal.optimise(task, goals.quat0[0], goals.omega0[0], goals.u0_deg[0],
                     goals.goal_deg[0], optimal.CMAConfig(budget=cfg.popsize,
                                                          popsize=cfg.popsize))
    timed.seconds = 0.0
    print(f"CMA-ES per saccade: budget {cfg.budget}, popsize {cfg.popsize}, {cfg.restarts} "
          f"{cfg.restart_mode} restarts; horizon {task.config.horizon_s} s "
          f"({task.steps} steps), rollout threads {task.rollout.nthread or 'per core'}")
    print(f"  {'goal (r_y, r_z) deg':22s} {'reward':>9s} {'evals':>6s} {'wall s':>7s} "
          f"{'evals/s':>8s} {'eval %':>7s} {'mujoco %':>9s}")
    wall = evals = eval_s = 0.0
    for i in range(n):
        sim0 = timed.seconds
        o = optimal.optimise(task, goals.quat0[i], goals.omega0[i], goals.u0_deg[i],
                             goals.goal_deg[i], cfg, seed=[cfg.seed, i])
        sim = timed.seconds - sim0
        g = goals.goal_deg[i]
        print(f"  ({g[0]:5.1f}, {g[1]:5.1f}){'':10s} {o.reward:9.4f} {o.n_evaluations:6d} "
              f"{o.wall_s:7.2f} {o.n_evaluations / o.wall_s:8.0f} "
              f"{100 * o.eval_time_s / o.wall_s:7.1f} {100 * sim / o.wall_s:9.1f}")
        wall += o.wall_s
        evals += o.n_evaluations
        eval_s += o.eval_time_s
    print(f"  total: {n} saccades in {wall:.1f} s = {60 * n / wall:.2f} saccades/min, "
          f"{evals / wall:.0f} evaluations/s; batched evaluation {100 * eval_s / wall:.1f}% "
          f"of the time (MuJoCo rollout {100 * timed.seconds / wall:.1f}%), CMA-ES and "
          f"bookkeeping {100 * (1 - eval_s / wall):.1f}%")
    task.rollout.close()


if __name__ == "__main__":
    main()
