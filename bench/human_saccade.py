"""The nearest human saccade to each saccade of the fit's figure set, and what a reward charges
for it (:mod:`eyesim.human_saccade`; docs/human_saccade.md).

CMA-ES searches ``R - penalty * distance`` per saccade, with ``distance`` the sum of the
per-saccade band distances (peak speed, duration, skewness, accuracy, overshoot, torsion,
straightness and drift). With ``--against DIR`` (a figure-set optimum of the same reward, e.g.
``bench.optimum_budget --best-out DIR``) every search starts at that optimum's action and the
table gives the reward's optimum beside the human saccade: its distance, the reward both get
(the price of being human), the costs the human saccade is cheaper in, and the weighted costs
that make up the price.

    python -m bench.human_saccade [--preset human] [--budget 2000] [--penalty 10] [--seed 0]
        [--against DIR] [--cost NAME] [--only I,J,...] [--pool DIR,DIR,...] [--out DIR]
        [--nthread N] [HYDRA OVERRIDES]

``--cost NAME`` searches the human saccade cheapest in that one cost of the reward instead of
the one the whole reward prefers. ``--pool`` searches nothing: it takes, per saccade, the
nearest of the human saccades that earlier runs wrote (``--out``; the smallest distance, then
the higher reward) and prints the same table for them.

``--out DIR`` writes ``DIR/optimum.npz`` (the human saccades' actions and their reward R),
``DIR/human_saccade.json`` (the table, the scores, what was run) and ``DIR/human_saccade.png``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from eyesim import fit, human_saccade
from eyesim.env import SaccadeTask
from eyesim.jsonio import jsonable, write_json
from eyesim.optimal import SaccadeSet

RESULT_FILE = "human_saccade.json"
FIGURE_FILE = "human_saccade.png"
#: the saccades whose speed profiles the figure draws (when in the set)
PROFILES = ("primary (5, 0)", "primary (20, 0)", "primary (0, 10)")


def subset(saccades: SaccadeSet, idx: list[int]) -> SaccadeSet:
    return SaccadeSet(names=[saccades.names[i] for i in idx],
                      **{k: getattr(saccades, k)[idx]
                         for k in ("quat0", "omega0", "u0_deg", "goal_deg")})


def parse_only(text: str | None, n: int) -> list[int]:
    if not text:
        return list(range(n))
    idx = [int(s) for s in text.split(",") if s.strip()]
    bad = [i for i in idx if not 0 <= i < n]
    if bad or not idx:
        raise ValueError(f"--only takes indices 0..{n - 1} of the figure set, got {text!r}")
    return idx


def selected(task: SaccadeTask, only: str | None) -> tuple[SaccadeSet, list[int], SaccadeSet]:
    """(the figure set, the indices ``--only`` names, their subset); ValueError naming
    ``--only`` for indices outside it."""
    full = fit.figure_set(task)
    idx = parse_only(only, len(full))
    return full, idx, subset(full, idx)


def outside(terms: dict[str, np.ndarray], i: int) -> str:
    """The terms of saccade ``i`` outside their band, with their distance."""
    return ", ".join(f"{k} {terms[k][i]:.2f}" for k in human_saccade.TERMS
                     if terms[k][i] > 0) or "none"


#: a human saccade is cheaper than the optimum in a cost by more than this share of the larger
CHEAPER_RTOL = 1e-3


def cheaper(c_h: float, c_o: float, rtol: float = CHEAPER_RTOL) -> bool:
    """``c_h`` below ``c_o`` by more than ``rtol`` of the larger magnitude."""
    return c_o - c_h > rtol * max(abs(c_o), abs(c_h))


def cheaper_in(costs_h: dict, costs_o: dict, i: int, rtol: float = CHEAPER_RTOL) -> str:
    """The costs (unweighted) in which saccade ``i``'s human saccade is :func:`cheaper` than
    the optimum; "none" means the optimum is no worse in any, so no weighting of them (the
    same beta and pulse) ranks this human saccade above it."""
    names = [k for k in costs_h if cheaper(costs_h[k][i], costs_o[k][i], rtol)]
    return ", ".join(names) or "none"


def table(names, amp, dist_h, terms_h, r_h, dist_o=None, r_o=None, costs_h=None,
          costs_o=None) -> str:
    head = "| saccade | A (deg) | distance | outside |  R |"
    rule = "|---|---|---|---|---|"
    if r_o is not None:
        head = ("| saccade | A (deg) | optimum: distance | human: distance | human: outside | "
                "optimum R | human R | price | human cheaper in |")
        rule = "|---|---|---|---|---|---|---|---|---|"
    lines = [head, rule]
    for i, n in enumerate(names):
        if r_o is None:
            lines.append(f"| {n} | {amp[i]:.1f} | {dist_h[i]:.3f} | {outside(terms_h, i)} | "
                         f"{r_h[i]:.4f} |")
        else:
            lines.append(f"| {n} | {amp[i]:.1f} | {dist_o[i]:.2f} | {dist_h[i]:.3f} | "
                         f"{outside(terms_h, i)} | {r_o[i]:.4f} | {r_h[i]:.4f} | "
                         f"{(r_o[i] - r_h[i]) / abs(r_o[i]):+.0%} | "
                         f"{cheaper_in(costs_h, costs_o, i)} |")
    return "\n".join(lines)


def pooled(htask, saccades: SaccadeSet, dirs: list[Path], load_optima) -> np.ndarray | None:
    """Per saccade, the action of ``dirs``' runs with the smallest distance, then the
    higher reward (their ``optimum.npz``; all of ``saccades``), or None after an error line."""
    found = []
    for d in dirs:
        a = load_optima(d, saccades.names)
        if a is None:
            print(f"error: --pool {d}: no optimum.npz of these saccades there", file=sys.stderr)
            return None
        found.append(a)
    if not found:
        print("error: --pool names no directory", file=sys.stderr)
        return None
    return nearest(htask.task, saccades, found, htask.threshold_deg_s)


def nearest(task, saccades: SaccadeSet, candidates, threshold_deg_s: float) -> np.ndarray:
    """Per saccade, the action of ``candidates`` (C, N, A) with the smallest human distance,
    then the higher reward under ``task``: (N, A)."""
    cand = np.asarray(candidates, dtype=float)
    res = [saccades.step(task, a) for a in cand]
    dist = np.stack([human_saccade.distance(r, saccades.quat0, saccades.goal_deg,
                                            threshold_deg_s) for r in res])
    rew = np.stack([r.reward for r in res])
    best = np.lexsort((-rew, dist), axis=0)[0]  # smallest distance, then the higher reward
    return cand[best, np.arange(len(saccades))]


def weighted_costs(task: SaccadeTask, res) -> dict[str, np.ndarray]:
    """Each cost times its weight (N,): the reward is minus their sum."""
    return {k: task.reward.weights[k] * np.asarray(res.costs[k], dtype=float)
            for k in task.reward.weights}


def figure(saccades: SaccadeSet, res, opt_res, path: Path) -> Path:
    """Three panels: peak speed over the main-sequence envelope, the 2-D paths of the
    obliques, speed profiles of :data:`PROFILES`; the human saccades solid, the optimum's
    (``opt_res``, may be None) grey."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from eyesim.metrics import speed

    fig = Figure(figsize=(13, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 3)
    amp, ob = human_saccade.intended(saccades.quat0, saccades.goal_deg)
    a = np.linspace(0.5, 60, 200)
    lo, hi = human_saccade.bands(a, np.zeros_like(a, bool))["peak_velocity"]
    ax[0].fill_between(a, lo, hi, color="tab:green", alpha=0.15, label="human envelope")
    pairs = [("human saccade", res, "tab:blue", "-")]
    if opt_res is not None:
        pairs.insert(0, ("optimum", opt_res, "0.55", "--"))
    for label, r, c, _ in pairs:
        ax[0].plot(amp, r.metrics["peak_velocity_deg_s"], "o", color=c, ms=4, label=label)
    ax[0].set(xlabel="amplitude (deg)", ylabel="peak speed (deg/s)", title="main sequence")
    ax[0].legend(fontsize=8)
    for i in np.flatnonzero(ob):
        for _, r, c, ls in pairs:
            p = r.trajectory.rotvec_deg[i, :, 1:3]
            ax[1].plot(p[:, 0], p[:, 1], ls, color=c, lw=1)
        ax[1].plot(*saccades.goal_deg[i], "x", color="k", ms=5)
    ax[1].set(xlabel="r_y (deg)", ylabel="r_z (deg)", aspect="equal",
              title="obliques (grey dashed: optimum)")
    shown = [n for n in PROFILES if n in saccades.names]
    for j, n in enumerate(shown):
        i = saccades.names.index(n)
        for label, r, c, ls in pairs:
            t = 1e3 * r.trajectory.t
            v = np.degrees(speed(r.trajectory.omega[i]))
            ax[2].plot(t, v, ls, color=f"C{j}", lw=1.2 if c != "0.55" else 0.9,
                       label=f"{n} ({label})")
    ax[2].set(xlim=(0, 250), xlabel="time (ms)", ylabel="speed (deg/s)",
              title="speed profiles (dashed: optimum)")
    ax[2].legend(fontsize=7)
    fig.savefig(path, dpi=110)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="human", help="conf/reward/<preset>.yaml")
    ap.add_argument("--budget", type=int, default=2000, help="evaluations per saccade")
    ap.add_argument("--penalty", type=float, default=human_saccade.DEFAULT_PENALTY,
                    help="reward units per unit of distance")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", type=Path, default=None, metavar="DIR",
                    help="a figure-set optimum (DIR/optimum.npz) of the same reward: the "
                         "searches start at it and the table compares with it")
    ap.add_argument("--cost", default=None, metavar="NAME",
                    help="search the human saccade cheapest in this one cost of the reward "
                         "(weighted), not the one the whole reward prefers")
    ap.add_argument("--only", default=None, help="indices into the figure set (default all)")
    ap.add_argument("--pool", default=None, metavar="DIR,DIR",
                    help="no search: the per-saccade nearest of these runs' human saccades")
    ap.add_argument("--out", type=Path, default=None, help="write DIR/optimum.npz and "
                    f"DIR/{RESULT_FILE}")
    ap.add_argument("--nthread", type=int, default=None, help="rollout threads (default all)")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args(argv)
    from hydra.errors import HydraException

    from agents.fit import _commit, compose_fit, load_optima, write_actions

    if args.seed < 0 or not (np.isfinite(args.penalty) and args.penalty > 0):
        print("error: --seed must be >= 0 and --penalty a number > 0", file=sys.stderr)
        return 2
    if args.against is not None and not (args.against / "optimum.npz").is_file():
        print(f"error: --against {args.against}: no optimum.npz there", file=sys.stderr)
        return 2
    try:
        env_cfg, fc = compose_fit([f"reward={args.preset}", *args.overrides])
        cma = replace(fc.search(args.budget).cma, budget=args.budget, seed=args.seed)
    except (ValueError, HydraException) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    task = SaccadeTask(replace(env_cfg, nthread=args.nthread))
    try:
        try:
            full, idx, fs = selected(task, args.only)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        x0 = opt_res = None
        if args.against is not None:
            got = load_optima(args.against, full.names)
            if got is None:
                print(f"error: --against {args.against}: its optimum.npz is not of this "
                      f"figure set", file=sys.stderr)
                return 2
            x0 = got[idx]
            opt_res = fs.step(task, x0)
        try:
            htask = human_saccade.HumanSaccadeTask(task, args.penalty, args.cost)
        except ValueError as exc:
            print(f"error: --cost: {exc}", file=sys.stderr)
            return 2
        if args.pool is not None:
            act = pooled(htask, fs, [Path(d) for d in args.pool.split(",") if d.strip()],
                         load_optima)
            if act is None:
                return 2
        else:
            search = fit.FitSearch(cma=cma, warm_sigma0=cma.sigma0)
            with tqdm(total=len(fs) * args.budget, desc="human saccades", unit="eval",
                      unit_scale=True, file=sys.stdout, dynamic_ncols=True) as bar:
                found = fit.optimum(htask, fs, search, x0=x0, seed=args.seed,
                                    on_evaluations=bar.update)
            act = np.stack([o.action for o in found])
        res = fs.step(task, act)
    finally:
        task.rollout.close()
    thr = task.config.weights.duration_threshold_deg_s
    amp, _ = human_saccade.intended(fs.quat0, fs.goal_deg)
    terms_h = human_saccade.terms(res, fs.quat0, fs.goal_deg, thr)
    dist_h = np.sum(list(terms_h.values()), axis=0)
    dist_o = None if opt_res is None else human_saccade.distance(opt_res, fs.quat0,
                                                                 fs.goal_deg, thr)
    print(f"\nreward={' '.join([args.preset, *args.overrides])}: the nearest human saccade, "
          + (f"pooled from {args.pool}" if args.pool is not None else
             f"{args.budget} evaluations, seed {args.seed}") + f", penalty {args.penalty:g}"
          + ("" if x0 is None else f", from {args.against}")
          + ("" if args.cost is None else f"; searched: the cheapest in {args.cost}") + "\n")
    print(table(fs.names, amp, dist_h, terms_h, res.reward, dist_o,
                None if opt_res is None else opt_res.reward, res.costs,
                None if opt_res is None else opt_res.costs))
    n_human = int(np.sum(dist_h == 0))
    print(f"\nhuman by every band: {n_human} of {len(fs)}"
          + ("" if dist_o is None else f" (the optimum: {int(np.sum(dist_o == 0))})")
          + f"; mean R {res.reward.mean():.4f}"
          + ("" if opt_res is None else f" against the optimum's {opt_res.reward.mean():.4f}"))
    doc = {"command": "python -m bench.human_saccade " + shlex.join(argv or sys.argv[1:]),
           "commit": _commit(), "preset": args.preset, "overrides": args.overrides,
           "budget": None if args.pool else args.budget, "pool": args.pool,
           "penalty": args.penalty, "seed": args.seed, "cost": args.cost,
           "names": fs.names, "amplitude_deg": amp, "distance": dist_h,
           "terms": terms_h, "values": human_saccade.values(res, thr), "reward": res.reward,
           "weighted_costs": weighted_costs(task, res)}
    if opt_res is not None:
        changed = [i for i in range(len(fs)) if dist_h[i] == 0 and dist_o[i] > 0]
        dominated = [i for i in changed if cheaper_in(res.costs, opt_res.costs, i) == "none"]
        print(f"human saccades where the optimum is not human: {len(changed)}; of them no "
              f"cheaper than the optimum in any cost: {len(dominated)}"
              + ("" if not dominated else " (" + ", ".join(fs.names[i] for i in dominated)
                 + ")"))
        doc["dominated"] = [fs.names[i] for i in dominated]
        if changed:
            price = (opt_res.reward[changed] - res.reward[changed]) / np.abs(
                opt_res.reward[changed])
            print(f"their price (reward below the optimum's): median {np.median(price):+.0%}, "
                  f"{np.min(price):+.0%} to {np.max(price):+.0%}")
        wc_h, wc_o = doc["weighted_costs"], weighted_costs(task, opt_res)
        if args.cost is not None:
            c_h, c_o = np.asarray(res.costs[args.cost]), np.asarray(opt_res.costs[args.cost])
            below = [i for i in changed if cheaper(c_h[i], c_o[i])]
            print(f"\n{args.cost} (unweighted), where the optimum is not human: "
                  + ", ".join(f"{fs.names[i]} {c_h[i]:.4g} / {c_o[i]:.4g}" for i in changed)
                  + f" (human / optimum); human cheaper: {len(below)} of {len(changed)}"
                  + ("" if not below else " (" + ", ".join(fs.names[i] for i in below) + ")"))
            doc["cheaper_in_cost"] = [fs.names[i] for i in below]
        print("\nthe price by cost (mean weighted cost, human saccade minus optimum): "
              + ", ".join(f"{k} {np.mean(wc_h[k] - wc_o[k]):+.4f}" for k in wc_h))
        doc.update(against=str(args.against), optimum_distance=dist_o,
                   optimum_values=human_saccade.values(opt_res, thr),
                   optimum_reward=opt_res.reward, optimum_weighted_costs=wc_o)
    if len(fs) == len(full):
        score = fit.result_score(task, fs, res)["human_likeness"]
        line = f"\nS of the human saccades {score['score']:.2f}"
        doc["score"] = score
        if opt_res is not None:
            so = fit.result_score(task, fs, opt_res)["human_likeness"]
            doc["optimum_score"] = so
            line += f" (the optimum's {so['score']:.2f})"
        print(line + "; terms outside: " + (", ".join(
            f"{k} {v:.2f}" for k, v in score["terms"].items() if v > 0) or "none"))
    if args.out is not None:
        path = write_actions(args.out, fs.names, act, res.reward)
        write_json(args.out / RESULT_FILE, jsonable(doc), indent=1)
        png = figure(fs, res, opt_res, args.out / FIGURE_FILE)
        print(f"\nwrote {path}, {args.out / RESULT_FILE} and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
