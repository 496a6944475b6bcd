"""The held-out check of one reward's optimum, without any policy (Hopf et al. 2018).

The fit's score never reads :data:`eyesim.fit.HOPF_2018` (peak velocity by direction from
primary position, a normative study). ``agents.fit confirm`` searches its 12 saccades
(:func:`eyesim.fit.held_out_set`) for the two rewards it confirms; this does the same for any
reward: a preset with Hydra overrides, ``fit.noise_sigma`` included (then every search and
ranking is of R_sigma, ``eyesim.smoothing``, and the peak velocities are the noise-free
saccades' of that optimum). It runs the fit's search once per seed, as
``bench.optimum_budget`` does (``N`` from the box centre, ``rN`` from random actions, ``lN``
from each goal's equilibrium on Listing's plane, ``wN`` from ``--warm-from DIR``'s held-out
optimum), pools the seeds per saccade and prints the
table: the optimum's peak velocity beside the human mean and SD, z, and how many rows lie
within 2 SD.

    python -m bench.held_out [--preset human] [--budget 4000] [--seeds 0] [--save DIR]
        [--out DIR] [--warm-from DIR] [--fresh K [--fresh-sigma S]] [--tol T] [--nthread N]
        [HYDRA OVERRIDES]

With more than one seed it also prints each seed's own optimum row by row (how firm the pooled
table is: the spread of a row over the seeds, each seed's count within 2 SD) and how many
saccades each seed leaves more than ``--tol`` below the best of the seeds in the searched
reward (R, or R_sigma on the search's draws).

``--fresh K`` also scores the pooled optimum's R_sigma on K antithetic draws no search used
(noise seed ``fit.noise_seed + 1``; SD ``fit.noise_sigma``, or ``--fresh-sigma`` for a
noise-free optimum): optima searched on different draws, or none, compare on those.

``--save DIR`` keeps each seed's search in ``DIR/held_out`` (read back instead of searching
again). ``--out DIR`` writes ``DIR/held_out.json`` (the table, the rewards, what was run) and
the pooled actions in ``DIR/held_out/optimum.npz`` (a later ``wN`` seed's start). With ``DIR``
the folder of a figure set's optimum (``bench.optimum_budget --best-out DIR``), ``python -m
agents.fit policy=RUN against=DIR`` shows the optimum's held-out column beside the policy's.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from bench.optimum_budget import (
    add_fresh_arguments,
    compose_search,
    fresh_line,
    fresh_task,
    parse_seed,
    search_seeds,
)
from eyesim import fit, optimal
from eyesim.env import SaccadeTask
from eyesim.jsonio import jsonable, write_json


def held_out_table(rows: list[dict]) -> str:
    """Markdown of :func:`eyesim.fit.held_out`'s rows, with the count within 2 SD."""
    lines = ["| direction | target (deg) | human (deg/s) | optimum (deg/s) | z | within 2 SD |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r['direction']} | {r['amplitude_deg']:g} | {r['human_mean_deg_s']:.0f} +- "
              f"{r['human_sd_deg_s']:.0f} | {r['sim_deg_s']:.0f} | {r['z']:+.1f} | "
              f"{'yes' if r['within_2sd'] else 'no'} |" for r in rows]
    lines.append(f"| within 2 SD | | | | | {sum(r['within_2sd'] for r in rows)} of {len(rows)} |")
    return "\n".join(lines)


def per_seed_table(rows: list[dict], by_seed: dict[str, list[dict]]) -> str:
    """Markdown: each seed's own optimum's peak velocity per held-out row beside the pooled
    one's, the row's spread over the seeds (max - min, deg/s) and each count within 2 SD."""
    seeds = list(by_seed)
    lines = ["| direction | target (deg) | human (deg/s) | "
             + " | ".join(f"seed {s}" for s in seeds) + " | pooled | spread (deg/s) |",
             "|---|---|---|" + "---|" * (len(seeds) + 2)]
    for i, r in enumerate(rows):
        v = [by_seed[s][i]["sim_deg_s"] for s in seeds]
        lines.append(f"| {r['direction']} | {r['amplitude_deg']:g} | {r['human_mean_deg_s']:.0f}"
                     f" +- {r['human_sd_deg_s']:.0f} | " + " | ".join(f"{x:.0f}" for x in v)
                     + f" | {r['sim_deg_s']:.0f} | {max(v) - min(v):.0f} |")
    lines.append("| within 2 SD | | | " + " | ".join(
        f"{sum(x['within_2sd'] for x in by_seed[s])} of {len(rows)}" for s in seeds)
        + f" | {sum(r['within_2sd'] for r in rows)} of {len(rows)} | |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="human", help="conf/reward/<preset>.yaml")
    ap.add_argument("--budget", type=int, default=optimal.FULL_BUDGET,
                    help="evaluations per saccade")
    ap.add_argument("--seeds", default="0",
                    help="comma-separated; rN: from random actions; lN: from each goal's "
                         "equilibrium on Listing's plane; wN: from --warm-from")
    ap.add_argument("--save", type=Path, default=None,
                    help="keep each seed's search in DIR/held_out and read it back")
    ap.add_argument("--out", type=Path, default=None,
                    help="write DIR/held_out.json and DIR/held_out/optimum.npz")
    ap.add_argument("--warm-from", type=Path, default=None, metavar="DIR",
                    help="a folder --out wrote: wN seeds start from its held-out optimum")
    ap.add_argument("--nthread", type=int, default=None, help="rollout threads (default all)")
    ap.add_argument("--tol", type=float, default=0.005,
                    help="relative shortfall below the best of the seeds that counts as behind")
    add_fresh_arguments(ap)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args(argv)
    try:
        seeds = [s.strip() for s in args.seeds.split(",") if s.strip()]
        for s in seeds:
            parse_seed(s)
    except ValueError as exc:
        print(f"error: --seeds are integers, r<integer>, l<integer> or w<integer> ({exc})",
              file=sys.stderr)
        return 2
    if not seeds or args.budget < 1 or not args.tol >= 0:
        print("error: --seeds must name one seed, --budget be >= 1 and --tol >= 0", file=sys.stderr)
        return 2
    if any(parse_seed(s)[1] == "w" for s in seeds) and args.warm_from is None:
        print("error: a wN seed starts from --warm-from, which is not given", file=sys.stderr)
        return 2
    if args.warm_from is not None and not args.warm_from.is_dir():
        print(f"error: --warm-from {args.warm_from}: no such directory", file=sys.stderr)
        return 2
    from agents.fit import HELD_OUT_FILE, _commit, load_optima, write_actions

    composed = compose_search(args)
    if composed is None:
        return 2
    env_cfg, fc, fresh_sd = composed
    task = SaccadeTask(replace(env_cfg, nthread=args.nthread))
    rtask = fc.search_task(task)  # R_sigma under fit.noise_sigma
    try:
        held = fit.held_out_set(task)
        warm = None
        if args.warm_from is not None:
            warm = load_optima(args.warm_from / "held_out", held.names)
            if warm is None:
                print(f"error: --warm-from {args.warm_from} holds no held-out optimum "
                      f"(held_out/optimum.npz, written by --out)", file=sys.stderr)
                return 2
        save = None if args.save is None else args.save / "held_out"
        runs = search_seeds(rtask, held, fc, args.budget, [args.budget], seeds, save, warm)
        act = fit.warm_start(rtask, held, np.stack([runs[s][0][-1] for s in seeds]))
        res = held.step(rtask, act)  # under noise: R_sigma; the metrics are noise-free
        free = held.step(task, act).reward if fc.noise() is not None else res.reward
        rows = fit.held_out(held, res.metrics["peak_velocity_deg_s"])
        own = {}  # each seed's own optimum: (searched reward, held-out rows)
        if len(seeds) > 1:
            for s in seeds:
                r = held.step(rtask, runs[s][0][-1])
                own[s] = (r.reward, fit.held_out(held, r.metrics["peak_velocity_deg_s"]))
        fresh = None
        if fresh_sd is not None:  # R_sigma on draws no search used
            fresh = held.step(fresh_task(task, fc, args.fresh, fresh_sd), act).reward
    finally:
        task.rollout.close()
    noise = fc.noise()
    print(f"\nreward={' '.join([args.preset, *args.overrides])}: the optimum of "
          + ("R" if noise is None else f"R_sigma (pre-tanh SD {fc.noise_sigma:g}, "
             f"{fc.noise_copies} draws)")
          + f" on the {len(held)} held-out saccades, {args.budget} evaluations, seeds "
          f"{args.seeds}; mean reward {free.mean():.4f}"
          + ("" if noise is None else f", R_sigma {res.reward.mean():.4f}")
          + ("" if fresh is None else "; " + fresh_line(fc, args.fresh, fresh_sd, fresh))
          + "\n")
    print(held_out_table(rows))
    behind = {}
    if own:
        best = np.max([own[s][0] for s in seeds], axis=0)
        behind = {s: int(np.sum(own[s][0] < best - args.tol * np.abs(best))) for s in seeds}
        print("\neach seed's own optimum (how firm the table is):\n")
        print(per_seed_table(rows, {s: own[s][1] for s in seeds}))
        print(f"\nsaccades more than {args.tol:.1%} below the best of the seeds in "
              + ("R" if noise is None else "R_sigma (the search's draws)") + ": "
              + ", ".join(f"seed {s} {behind[s]}" for s in seeds) + f" of {len(held)}")
    if args.out is not None:
        path = write_actions(args.out / "held_out", held.names, act, res.reward)
        doc = {"command": "python -m bench.held_out " + shlex.join(argv or sys.argv[1:]),
               "commit": _commit(), "preset": args.preset, "overrides": args.overrides,
               "budget": args.budget, "seeds": seeds, "noise": noise, "names": held.names,
               "reward": free, "reward_sigma": None if noise is None else res.reward,
               "peak_velocity_deg_s": res.metrics["peak_velocity_deg_s"], "held_out": rows,
               "per_seed": {s: {"reward_searched": own[s][0], "held_out": own[s][1],
                                "behind": behind[s]} for s in own} or None, "tol": args.tol,
               "fresh": None if fresh is None else {
                   "copies": args.fresh, "sigma": fresh_sd, "seed": fc.noise_seed + 1,
                   "reward_sigma": fresh}}
        write_json(args.out / HELD_OUT_FILE, jsonable(doc), indent=1)
        print(f"\nwrote {args.out / HELD_OUT_FILE} and {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
