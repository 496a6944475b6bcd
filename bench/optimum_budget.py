"""How many CMA-ES evaluations a saccade's optimum needs: the fit's figure set, several seeds.

Every score of an optimum (``make fit``'s trials and confirmation, ``make optimal``'s gap,
``bench.learning``'s yardstick) is only as good as the search behind it. This benchmark runs
the fit's search (``eyesim.fit.optimum``: CMA-ES per saccade with the fit's popsize, step size
and restarts, cold) on the 30 saccades of ``eyesim.fit.figure_set`` once per seed at
``--budget`` evaluations a saccade. A smaller budget stops the same search earlier
(``Optimum.history["best_action"]``), so each ``--marks`` budget is read off the same runs
and re-simulated, not searched again. Per budget it prints:

* the mean reward over the set for each seed, and the mean of each saccade's best over the
  seeds at that budget;
* how many saccades each seed leaves more than ``--tol`` (relative) below the best any seed
  found at the largest budget (``behind``: what one search at that budget misses);
* the human-likeness score S of each seed and of the per-saccade best of the seeds
  (``agents.fit`` confirms with that best), and how many searches the budget stopped while
  still improving (``Optimum.budget_limited``, at the largest budget only);
* which seed holds each saccade's best at the largest budget and, when both kinds of start
  are given (below), on how many saccades the best of one kind beats the other's by ``--tol``.

    python -m bench.optimum_budget [--preset human] [--budget 4000] [--marks 1500,3000]
        [--seeds 0,1,2] [--save DIR] [--best-out DIR] [--warm-from DIR] [--nthread N]
        [HYDRA OVERRIDES, e.g. plant=eye3v, fit.noise_sigma=0.0067]

A seed written ``rN`` starts its searches from uniform random actions (seed N) with the cold
step size instead of the box centre: the reward may have more than one basin, and the best of
searches from one start does not show it. ``lN`` starts them, with the cold step size, at the
command that holds each goal on Listing's plane (B and k at the box centre). A seed written
``wN`` starts them from the actions of ``--warm-from DIR`` (an ``optimum.npz`` of the figure
set, e.g. another ``--best-out``) with the fit's warm step size: e.g. the optimum of R_sigma
(below) searched from the noise-free optimum, pooled with cold searches in one ``--save``
folder.

``--fresh K`` (with ``--fresh-sigma S`` for a noise-free search) also scores the per-saccade
best at ``--budget`` in R_sigma on K antithetic draws no search used (noise seed
``fit.noise_seed + 1``): the fair comparison of optima searched on different draws, or on none.

``--save DIR`` keeps each seed's optima (``budget_s<seed>.npz``: actions at every mark, the
rewards) and reads them back instead of searching again. ``--best-out DIR`` writes the
per-saccade best of the seeds at ``--budget`` as an optimum a policy is held to
(``python -m agents.fit policy=RUN against=DIR``), and the best at each smaller mark ``M`` in
``DIR/atM`` (how a policy's gap depends on the optimum's budget).

With the override ``fit.noise_sigma=S`` (``agents.fit.FitConfig``) every search, ranking and
reward here is of R_sigma, the reward averaged over the learner's action noise
(``eyesim.smoothing``; ``fit.noise_copies`` draws), and S of the noise-free saccades: the
optimum a stochastic learner can hold, measured without any policy.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from eyesim import fit, optimal
from eyesim.env import SaccadeTask


def action_at(opt: optimal.Optimum, budget: int) -> np.ndarray:
    """The best action the search had found within ``budget`` evaluations (what a search with
    that budget returns: the same seed draws the same candidates up to there)."""
    h = opt.history
    i = int(np.searchsorted(h["evaluations"], budget, side="right")) - 1
    if i < 0:
        raise ValueError(f"budget {budget} is below the first generation "
                         f"({h['evaluations'][0]} evaluations)")
    return np.asarray(h["best_action"][i], dtype=float)


def parse_seed(token: str) -> tuple[int, str]:
    """(number, start): ``"3"``: seed 3 from the box centre (the fit's cold start, start
    ``""``); ``"r3"``: from uniform random actions, with the cold step size (another basin of
    the reward); ``"l3"``: from each goal's equilibrium on Listing's plane
    (:func:`eyesim.fit.listing_start`), with the cold step size; ``"w3"``: from
    ``--warm-from``'s actions, with the warm step size."""
    token = token.strip()
    start = token[0] if token[:1] in ("r", "l", "w") else ""
    return int(token[len(start):]), start


def add_fresh_arguments(ap: argparse.ArgumentParser) -> None:
    """``--fresh K`` and ``--fresh-sigma S`` (:func:`fresh_task`)."""
    ap.add_argument("--fresh", type=int, default=0, metavar="K",
                    help="also score the optimum's R_sigma on K fresh antithetic draws (noise "
                         "seed fit.noise_seed + 1, which no search used)")
    ap.add_argument("--fresh-sigma", type=float, default=None, metavar="S",
                    help="pre-tanh SD of --fresh (default fit.noise_sigma; give it to score a "
                         "noise-free optimum under noise)")


def fresh_sigma(fc, copies: int, sigma: float | None) -> float | None:
    """The pre-tanh SD of ``--fresh`` (``sigma``, else ``fc.noise_sigma``), checked before any
    search; None when ``copies`` is 0. ValueError for an odd or negative count, or an SD
    outside (0, 1]."""
    if copies < 0 or copies % 2:
        raise ValueError(f"--fresh is an even number of draws >= 0, got {copies}")
    if copies == 0:
        return None
    sd = fc.noise_sigma if sigma is None else sigma
    if not (np.isfinite(sd) and 0 < sd <= 1):
        raise ValueError("--fresh scores R_sigma at a pre-tanh SD in (0, 1]: give "
                         f"fit.noise_sigma or --fresh-sigma (got {sd})")
    return float(sd)


def fresh_task(task: SaccadeTask, fc, copies: int, sd: float):
    """R_sigma at pre-tanh SD ``sd`` on ``copies`` antithetic draws that no search used (noise
    seed ``fc.noise_seed + 1``): how optima searched on different draws, or on none, compare
    under the noise."""
    from eyesim.smoothing import SmoothedTask

    return SmoothedTask(task, sd, copies, fc.noise_seed + 1)


def fresh_line(fc, copies: int, sd: float, reward) -> str:
    """The printed line of a :func:`fresh_task` score: the mean of ``reward``."""
    return (f"R_sigma on {copies} fresh draws (SD {sd:g}, noise seed {fc.noise_seed + 1}): "
            f"{np.mean(reward):.4f}")


def searched(task, figs, fc, budget: int, marks: list[int], seed: str,
             save: Path | None, warm: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, float]:
    """(actions (marks, N, A), budget-limited flags (N,), seconds) of one seed's search of
    ``task``'s reward (``fc.search_task``: R_sigma under ``fit.noise_sigma``; ``seed`` as
    :func:`parse_seed` reads it; ``warm``: the start of a ``wN`` seed)."""
    number, start = parse_seed(seed)
    path = None if save is None else save / f"budget_s{seed}.npz"
    noise = np.array([fc.noise_sigma, fc.noise_copies, fc.noise_seed], dtype=float)
    if path is not None and path.is_file():
        with np.load(path) as z:
            cached = z["noise"] if "noise" in z else np.array([0.0, noise[1], noise[2]])
            same_noise = cached[0] == noise[0] == 0 or np.array_equal(cached, noise)
            same_start = start != "w" or ("x0" in z and np.array_equal(z["x0"], warm))
            if list(z["marks"]) == marks and int(z["budget"]) == budget and same_noise and (
                    same_start and [str(n) for n in z["names"]] == list(figs.names)):
                return z["actions"], z["budget_limited"], float(z["seconds"])
    t0 = time.perf_counter()
    search = fc.search(budget)
    x0 = None
    if start == "r":  # from random actions, with the cold step size (not a warm start's)
        x0 = np.random.default_rng([number, 99]).uniform(-1.0, 1.0, (len(figs), task.act_dim))
        search = replace(search, warm_sigma0=search.cma.sigma0)
    elif start == "l":  # from the goals' equilibria on Listing's plane, cold step size
        x0 = fit.listing_start(getattr(task, "task", task), figs)
        search = replace(search, warm_sigma0=search.cma.sigma0)
    elif start == "w":  # from --warm-from, with the warm step size
        x0 = np.asarray(warm, dtype=float)
    opts = fit.optimum(task, figs, search, x0=x0, seed=number)
    seconds = time.perf_counter() - t0
    acts = np.stack([[action_at(o, m) for o in opts] for m in marks])
    limited = np.array([o.budget_limited for o in opts])
    if path is not None:
        save.mkdir(parents=True, exist_ok=True)
        np.savez(path, names=np.array(figs.names), marks=np.array(marks), budget=budget,
                 actions=acts, budget_limited=limited, seconds=seconds, noise=noise,
                 **({"x0": x0} if start in ("l", "w") else {}))
    return acts, limited, seconds


def compose_search(args):
    """``conf/fit.yaml`` with ``reward=<--preset>`` and the overrides, checked against
    ``--budget`` and ``--fresh`` before any search: (env config, fit config, the SD of
    ``--fresh`` or None), or None after one error line (an unknown preset or key, a bad
    ``fit.*`` value, a budget below one generation, a bad ``--fresh``)."""
    from hydra.errors import HydraException

    from agents.fit import compose_fit

    try:
        env_cfg, fc = compose_fit([f"reward={args.preset}", *args.overrides])
        fc.search(args.budget)
        return env_cfg, fc, fresh_sigma(fc, args.fresh, args.fresh_sigma)
    except (ValueError, HydraException) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None


def search_seeds(task, saccades, fc, budget: int, marks: list[int], seeds: list[str],
                 save: Path | None, warm: np.ndarray | None) -> dict:
    """:func:`searched` for each of ``seeds`` in turn, a line for each as it ends."""
    runs = {}
    for s in seeds:
        runs[s] = searched(task, saccades, fc, budget, marks, s, save, warm)
        print(f"seed {s}: {runs[s][2]:.0f} s, {int(runs[s][1].sum())} of {len(saccades)} "
              f"searches stopped by the budget still improving", flush=True)
    return runs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="human", help="conf/reward/<preset>.yaml")
    ap.add_argument("--budget", type=int, default=optimal.FULL_BUDGET,
                    help="evaluations per saccade")
    ap.add_argument("--marks", default="1500,3000",
                    help="smaller budgets read off the same searches (comma-separated)")
    ap.add_argument("--seeds", default="0,1,2",
                    help="comma-separated; rN: seed N from uniform random actions, not the "
                         "box centre; lN: from each goal's equilibrium on Listing's plane; wN: "
                         "from --warm-from")
    ap.add_argument("--tol", type=float, default=0.005,
                    help="relative shortfall below the best found that counts as behind")
    ap.add_argument("--save", type=Path, default=None)
    ap.add_argument("--nthread", type=int, default=None, help="rollout threads (default all)")
    ap.add_argument("--best-out", type=Path, default=None,
                    help="write the per-saccade best of the seeds at --budget here "
                         "(optimum.npz: agents.fit policy=RUN against=DIR reads it), and at "
                         "each smaller mark M in DIR/atM")
    ap.add_argument("--warm-from", type=Path, default=None, metavar="DIR",
                    help="optimum.npz of the figure set that wN seeds start from")
    add_fresh_arguments(ap)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args(argv)
    try:
        marks = sorted({int(m) for m in args.marks.split(",") if m} | {args.budget})
        seeds = [s.strip() for s in args.seeds.split(",") if s.strip()]
        start_of = {s: parse_seed(s)[1] for s in seeds}
    except ValueError as exc:
        print(f"error: --marks are comma-separated integers, --seeds integers, r<integer>, "
              f"l<integer> or w<integer> ({exc})", file=sys.stderr)
        return 2
    if any(parse_seed(s)[1] == "w" for s in seeds) and args.warm_from is None:
        print("error: a wN seed starts from --warm-from, which is not given", file=sys.stderr)
        return 2
    if marks[-1] != args.budget or marks[0] < 1 or not seeds:
        print("error: every mark must be in 1..--budget, and --seeds must name one seed",
              file=sys.stderr)
        return 2
    composed = compose_search(args)
    if composed is None:
        return 2
    env_cfg, fc, fresh_sd = composed
    task = SaccadeTask(replace(env_cfg, nthread=args.nthread))
    rtask = fc.search_task(task)  # the reward every search, ranking and mean here is of
    try:
        figs = fit.figure_set(task)
        warm = None
        if args.warm_from is not None:
            from agents.fit import load_optima

            warm = load_optima(args.warm_from, figs.names)
            if warm is None:
                print(f"error: --warm-from {args.warm_from} holds no optimum of the figure set",
                      file=sys.stderr)
                return 2
        runs = search_seeds(rtask, figs, fc, args.budget, marks, seeds, args.save, warm)
        # every mark's optima re-simulated once: rewards (seeds, marks, N) and each S
        reward = np.empty((len(seeds), len(marks), len(figs)))
        score = {}
        for a, s in enumerate(seeds):
            for b, m in enumerate(marks):
                res = figs.step(rtask, runs[s][0][b])
                reward[a, b] = res.reward
                score[s, m] = fit.result_score(task, figs, res)["human_likeness"]
        # the per-saccade best of the seeds at each mark (a settled command first, then the
        # higher reward: as agents.fit's confirmation and eyesim.fit.warm_start rank)
        pooled = []
        for b in range(len(marks)):
            act = fit.warm_start(rtask, figs, np.stack([runs[s][0][b] for s in seeds]))
            res = figs.step(rtask, act)
            hl = fit.result_score(task, figs, res)["human_likeness"]
            pooled.append((res.reward, hl["score"], act))
        best = pooled[-1][0]  # the best any seed found at the full budget
        behind = reward < best - args.tol * np.abs(best)
        print(f"\nreward={args.preset} {' '.join(args.overrides)}: {len(figs)} saccades, "
              f"seeds {args.seeds}, popsize {fc.popsize}, sigma0 {fc.sigma0}, restarts "
              f"{fc.restarts}; behind = more than {args.tol:.1%} below the best found")
        if fc.noise() is not None:
            free = figs.step(task, pooled[-1][2]).reward.mean()
            print(f"every reward is R_sigma: the mean over {fc.noise_copies} antithetic draws "
                  f"of pre-tanh action noise SD {fc.noise_sigma:g} (seed {fc.noise_seed}); S "
                  f"of the noise-free saccades. Noise-free reward of the per-saccade best at "
                  f"{args.budget}: {free:.4f}")
        if fresh_sd is not None:  # on draws no search used
            r = figs.step(fresh_task(task, fc, args.fresh, fresh_sd), pooled[-1][2]).reward
            print(f"per-saccade best at {args.budget}: "
                  + fresh_line(fc, args.fresh, fresh_sd, r))
        print()
        print("| budget | mean reward per seed | mean of the per-saccade best | saccades behind, "
              "per seed | S per seed | S of the per-saccade best |")
        print("|---|---|---|---|---|---|")
        for b, m in enumerate(marks):
            print(f"| {m} | " + " / ".join(f"{x:.4f}" for x in reward[:, b].mean(axis=1))
                  + f" | {pooled[b][0].mean():.4f} | "
                  + " / ".join(str(int(x)) for x in behind[:, b].sum(axis=1)) + " | "
                  + " / ".join(f"{score[s, m]['score']:.2f}" for s in seeds)
                  + f" | {pooled[b][1]:.2f} |")
        short = (best - reward[:, 0].min(axis=0)) / np.abs(best)  # worst seed, first mark
        print(f"\nfurthest behind at {marks[0]} evaluations (worst seed, relative to the best "
              "found): " + ", ".join(f"{figs.names[i]} {short[i]:.1%}"
                                     for i in np.argsort(-short)[:5]))
        last = reward[:, -1]  # (seeds, N) at the full budget
        print(f"per-saccade best at {args.budget} held by: " + ", ".join(
            f"seed {s} {int(n)}" for s, n in zip(seeds, np.bincount(
                last.argmax(axis=0), minlength=len(seeds)), strict=True)))
        kinds = [[i for i, s in enumerate(seeds) if start_of[s] == k] for k in ("", "r")]
        if all(kinds):  # both starts: what each kind finds that the other misses
            bc, br = (last[k].max(axis=0) for k in kinds)
            for who, a, b in (("random starts", br, bc), ("the box centre", bc, br)):
                n = int(np.sum(a - b > args.tol * np.abs(a)))
                print(f"saccades where the best from {who} beats the other kind's best by more "
                      f"than {args.tol:.1%}: {n}")
        if args.best_out is not None:
            from agents.fit import write_actions

            path = write_actions(args.best_out, figs.names, pooled[-1][2], pooled[-1][0])
            print(f"wrote the per-saccade best at {args.budget} evaluations to {path}")
            for b, m in enumerate(marks[:-1]):  # the same searches stopped earlier
                path = write_actions(args.best_out / f"at{m}", figs.names, pooled[b][2],
                                     pooled[b][0])
                print(f"wrote the per-saccade best at {m} evaluations to {path}")
    finally:
        task.rollout.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
