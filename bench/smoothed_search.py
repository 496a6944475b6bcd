"""A search of R_sigma without the noise-free saccade: its time against the search with it.

``eyesim.fit.optimum`` searches a :class:`eyesim.smoothing.SmoothedTask` on its noisy copies
alone (:meth:`~eyesim.smoothing.SmoothedTask.reward_only`, ``copies`` simulations an
evaluation) and simulates each optimum's noise-free saccade once at the end. The baseline,
run here on the same saccades in the same process, is the search of the full task
(``copies + 1`` simulations an evaluation). Both rank the same rewards, so they must find the
same optimum; the benchmark says so, or exits 1.

    python -m bench.smoothed_search [--budget 200] [--copies 2] [--sigma 0.006738]
        [--nthread N]

Saccades: the 12 of the held-out set (``eyesim.fit.held_out_set``) under ``reward=human``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import numpy as np

from bench import count
from eyesim import fit
from eyesim.env import SaccadeTask
from eyesim.optimal import optimise_many
from eyesim.smoothing import SmoothedTask


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=count(1), default=200, help="evaluations per saccade")
    ap.add_argument("--copies", type=count(2), default=2, help="antithetic noise draws (even)")
    ap.add_argument("--sigma", type=float, default=0.006738, help="pre-tanh action noise SD")
    ap.add_argument("--nthread", type=count(1), default=None,
                    help="rollout threads (default: one per core)")
    args = ap.parse_args(argv)
    if args.copies % 2:
        ap.error("--copies must be even")
    if not 0 < args.sigma <= 1:
        ap.error(f"--sigma must be a pre-tanh SD in (0, 1], got {args.sigma}")
    from agents.fit import compose_fit

    env_cfg, fc = compose_fit(["reward=human"])
    task = SaccadeTask(replace(env_cfg, nthread=args.nthread))
    try:
        held = fit.held_out_set(task)
        noisy = SmoothedTask(task, args.sigma, args.copies, seed=0)
        search = fc.search(args.budget)
        starts = list(zip(held.quat0, held.omega0, held.u0_deg, held.goal_deg, strict=True))
        seeds = [[0, i] for i in range(len(held))]
        held.step(task, np.zeros((len(held), task.act_dim)))  # warm-up, not timed
        t0 = time.perf_counter()
        full = optimise_many(noisy, starts, search.cma, seeds=seeds)
        t_full = time.perf_counter() - t0
        t0 = time.perf_counter()
        lean = fit.optimum(noisy, held, search, seed=0)
        t_lean = time.perf_counter() - t0
    finally:
        task.rollout.close()
    same = all(np.array_equal(a.action, b.action) for a, b in zip(lean, full, strict=True))
    n = len(held) * args.budget
    print(f"R_sigma search of {len(held)} saccades, {args.budget} evaluations each, "
          f"{args.copies} draws at SD {args.sigma:g}:")
    print(f"  with the noise-free saccade (baseline): {t_full:7.1f} s, "
          f"{n / t_full:6.0f} evaluations/s")
    print(f"  without it (eyesim.fit.optimum):         {t_lean:7.1f} s, "
          f"{n / t_lean:6.0f} evaluations/s, {t_full / t_lean:.2f}x the baseline "
          f"(simulations an evaluation: {args.copies + 1} -> {args.copies})")
    print(f"  the same optimum on every saccade: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
