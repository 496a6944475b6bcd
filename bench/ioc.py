"""Reward weights under which the human saccades of ``bench.human_saccade`` are optimal:
inverse optimal control by constraint generation (:mod:`eyesim.ioc`; docs/ioc.md).

Round 0 is the reference weighting (``--preset`` with the overrides). Each round searches the
figure-set optimum of its weighting (CMA-ES, warm-started from the best of the demonstrations
and every earlier round's optimum under this weighting), scores it (S, the human-likeness
score of the fit) and adds its non-human saccades as alternatives; then one linear programme
per beta of ``--betas`` gives the next weighting, the one under which the demonstrations lose
least reward to their alternatives. The rounds go on to ``--rounds``; a killed run resumes
from its last finished round (``DIR/ioc_state.npz``, written atomically).

With ``--refresh N`` the demonstrations are not fixed: each round, after its optimum, the
human saccades are searched again under the round's weights (``N`` evaluations per saccade,
:class:`eyesim.human_saccade.HumanSaccadeTask`, warm-started from the current demonstrations
and the round's optimum), and per saccade the better of old and new (nearer the bands, then
the higher reward) is the demonstration from then on. That makes the rounds a
difference-of-convex descent on what the fit wants, the reward the best human saccade loses
to the optimum (docs/ioc.md, "Refreshing the demonstrations").

    python -m bench.ioc --demos DIR --out OUT [--preset human] [--rounds 8] [--budget 1500]
        [--betas 1,2.905,6] [--prox 0.05] [--trust 3] [--margin 0] [--seed 0] [--against OPT]
        [--refresh N] [--nthread N] [HYDRA OVERRIDES]

``--demos DIR`` is a ``bench.human_saccade --out`` of the same plant and pulse (its
``optimum.npz``): only its human saccades (distance 0) are demonstrations. ``--against OPT``
gives round 0's optimum instead of searching it (an optimum of the reference weighting,
e.g. ``bench.optimum_budget --best-out``). The free weights' bounds are ``make fit``'s
(``conf/fit.yaml``). ``OUT/ioc.json`` holds every round: weights, S and its terms, how many
optima are human, the demonstrations' price; with ``--refresh``, ``OUT/demos/optimum.npz``
holds the last round's demonstrations.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from bench.human_saccade import nearest, selected
from eyesim import fit, human_saccade, ioc
from eyesim.atomic import write_atomic
from eyesim.env import SaccadeTask
from eyesim.jsonio import jsonable, write_json
from eyesim.reward import COST_NAMES

STATE_FILE = "ioc_state.npz"
RESULT_FILE = "ioc.json"
FIGURE_FILE = "ioc.png"
BEST_DIR = "best"  # OUT/best/optimum.npz: the best round's optimum
DEMOS_DIR = "demos"  # OUT/demos/optimum.npz: the last refreshed demonstrations


#: the config key of each of the paper's costs' weights; a registered cost's is extra.<name>
LAMBDA = dict(zip(COST_NAMES, ("lambda_a", "lambda_e", "lambda_d", "lambda_f", "lambda_o"),
                  strict=True))
#: the files whose sweeper params bound the weights (make fit's, and the noise fits' extra)
BOUND_FILES = ("fit.yaml", "fit_noise.yaml", "fit_relative_noise.yaml", "fit_noise_sources.yaml")


def weight_key(cost: str) -> str:
    """``reward.<this>`` sets the weight of ``cost``."""
    return LAMBDA.get(cost, f"extra.{cost}")


def fit_bounds(conf_dir: Path, costs) -> np.ndarray:
    """(K, 2) bounds (lo, hi) of each cost's weight from ``make fit``'s search space
    (:data:`BOUND_FILES`); the fixed cost's row is (nan, nan). ValueError naming a weight the
    files do not bound."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import IntervalSweep
    from omegaconf import OmegaConf

    params = {}
    for name in BOUND_FILES:
        params |= dict(OmegaConf.load(conf_dir / name).hydra.sweeper.get("params") or {})
    out = np.full((len(costs), 2), np.nan)
    for j, c in enumerate(costs):
        if c == ioc.FIXED:
            continue
        key = f"reward.{weight_key(c)}"
        if key not in params:
            raise ValueError(f"no search bounds for {key} in conf/{' or conf/'.join(BOUND_FILES)}")
        (o,) = OverridesParser.create().parse_overrides([f"{key}={params[key]}"])
        v = o.value()
        if not isinstance(v, IntervalSweep):
            raise ValueError(f"{key} is not an interval in make fit's search ({params[key]})")
        out[j] = (float(v.start), float(v.end))
    return out


def parse_betas(text: str | None, beta0: float) -> list[float]:
    if not text:
        return [beta0]
    try:
        betas = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        betas = []
    if not betas or not all(np.isfinite(b) and b > 0 for b in betas):
        raise ValueError(f"--betas takes numbers > 0 (1/s), got {text!r}")
    return betas


def load_state(out: Path) -> dict | None:
    try:
        with np.load(out / STATE_FILE, allow_pickle=False) as z:
            return {k: z[k].copy() for k in z.files}
    except (OSError, KeyError, ValueError):
        return None


def save_state(out: Path, state: dict) -> None:
    def save(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **state)

    write_atomic(out / STATE_FILE, save, mkdir=True)


def with_weights(weights, costs, w, beta: float):
    """``weights`` (:class:`eyesim.reward.RewardWeights`) with each cost's weight from ``w``
    (K,) and ``beta``."""
    paper = {LAMBDA[c]: float(x) for c, x in zip(costs, w, strict=True) if c in LAMBDA}
    extra = {c: float(x) for c, x in zip(costs, w, strict=True) if c not in LAMBDA}
    return replace(weights, **paper, beta=float(beta), extra={**weights.extra, **extra})


def programmes(c_demo, beta_demo, use, alt_costs, alt_beta, alt_distance, names, betas,
               w0, scale, bounds, **solve) -> list[tuple[float, ioc.Solution]]:
    """The programme once per beta of ``betas``: (beta, solution) each.

    ``c_demo`` (len(use), K) the demonstrations' costs under ``beta_demo``, ``use`` the
    saccade index of each; ``alt_costs`` (R, N, K) every round's optimum under ``alt_beta``
    (R,), ``alt_distance`` (R, N) its human distance: demonstration ``j`` is held against the
    rounds whose saccade ``use[j]`` was not human. ``solve``: :func:`eyesim.ioc.solve_weights`'s
    keywords (previous, prox, trust, margin)."""
    fixed = list(names).index(ioc.FIXED)
    out = []
    for beta in betas:
        alts, dist = [], []
        for i in use:
            kept = np.flatnonzero(alt_distance[:, i] > 0)
            alts.append(np.array([ioc.with_beta(alt_costs[r, i], alt_beta[r], beta, names)
                                  for r in kept]).reshape(-1, len(names)))
            dist.append(alt_distance[kept, i])
        out.append((beta, ioc.solve_weights(ioc.with_beta(c_demo, beta_demo, beta, names), alts,
                                            w0, scale, bounds, fixed, d_alt=dist, **solve)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--demos", type=Path, required=True, metavar="DIR",
                    help="a bench.human_saccade --out directory (its optimum.npz)")
    ap.add_argument("--out", type=Path, required=True, metavar="OUT")
    ap.add_argument("--preset", default="human", help="conf/reward/<preset>.yaml: round 0")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--budget", type=int, default=1500, help="evaluations per saccade")
    ap.add_argument("--betas", default=None, help="beta grid, 1/s (default: the preset's)")
    ap.add_argument("--prox", type=float, default=0.05,
                    help="weight of the proximal term (relative steps of the weights)")
    ap.add_argument("--trust", type=float, default=3.0,
                    help="each round moves every weight by at most this factor (> 1)")
    ap.add_argument("--margin", type=float, default=0.0,
                    help="each non-human alternative must lose by this share of the "
                         "demonstration's cost per unit of its distance (at most 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", type=Path, default=None, metavar="OPT",
                    help="round 0's optimum (OPT/optimum.npz), not searched")
    ap.add_argument("--only", default=None, help="indices into the figure set (default all; "
                    "S is scored on the whole set only)")
    ap.add_argument("--any-demos", action="store_true",
                    help="every saccade of --demos is a demonstration, human or not")
    ap.add_argument("--least-loss", action="store_true",
                    help="no search: the least loss any weighting in the box allows against "
                         "OUT's alternatives, with this reward's costs (e.g. the noise cost "
                         "added: reward.extra.endpoint_variance=W)")
    ap.add_argument("--alternatives", default=None, metavar="DIR,DIR",
                    help="with --least-loss: other runs' states whose optima are "
                         "alternatives too")
    ap.add_argument("--refresh", type=int, default=0, metavar="N",
                    help="search the human saccades again under each round's weights, N "
                         "evaluations per saccade (default 0: the demonstrations stay fixed)")
    ap.add_argument("--nthread", type=int, default=None)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args(argv)
    from hydra.errors import HydraException

    from agents.fit import (
        CONF_DIR,
        OPTIMA_FILE,
        _commit,
        compose_fit,
        load_optima,
        write_actions,
    )

    if args.rounds < 1 or args.seed < 0 or args.refresh < 0 \
            or not (np.isfinite(args.prox) and args.prox >= 0) \
            or not (np.isfinite(args.trust) and args.trust > 1) \
            or not (np.isfinite(args.margin) and args.margin >= 0):
        print("error: --rounds must be >= 1, --seed and --refresh >= 0, --prox and --margin "
              "numbers >= 0 and --trust a factor > 1", file=sys.stderr)
        return 2
    for flag, d in (("--demos", args.demos), ("--against", args.against)):
        if d is not None and not (d / OPTIMA_FILE).is_file():
            print(f"error: {flag} {d}: no {OPTIMA_FILE} there", file=sys.stderr)
            return 2
    try:
        env_cfg, fc = compose_fit([f"reward={args.preset}", *args.overrides])
        search = fc.search(args.budget)
        refresh = fc.search(args.refresh) if args.refresh else None
        betas = parse_betas(args.betas, env_cfg.weights.beta)
    except (ValueError, HydraException) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    task = SaccadeTask(replace(env_cfg, nthread=args.nthread))
    try:
        costs = list(task.reward.weights)  # the paper's five, then the registered extras
        w_ref = np.array([task.reward.weights[c] for c in costs], dtype=float)
        try:
            bounds = fit_bounds(CONF_DIR, costs)
            if not np.all(w_ref > 0):
                raise ValueError("every weight of the reference reward must be > 0 (the "
                                 "programme moves multipliers of it): "
                                 + ", ".join(f"{weight_key(c)}={x:g}"
                                             for c, x in zip(costs, w_ref, strict=True)))
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        try:
            full, idx, fs = selected(task, args.only)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        loaded = {}
        for flag, d in (("--demos", args.demos), ("--against", args.against)):
            if d is None:
                continue
            got = load_optima(d, full.names)
            if got is None:
                print(f"error: {flag} {d}: its optimum.npz is not of this figure set",
                      file=sys.stderr)
                return 2
            loaded[flag] = got[idx]
        demos, opt0 = loaded["--demos"], loaded.get("--against")
        state = load_state(args.out)
        if state is not None and "demo_actions" in state and \
                list(state["names"]) == list(fs.names):  # a refreshing run: its last ones
            demos = state["demo_actions"][-1]
        use, c_demo, scale = demonstrations(task, fs, demos, costs, args.any_demos)
    finally:
        task.rollout.close()
    thr = env_cfg.weights.duration_threshold_deg_s
    if len(use) == 0:
        print(f"error: --demos {args.demos}: none of its saccades is human", file=sys.stderr)
        return 2
    if args.least_loss:
        return least_loss(args, env_cfg, fs, use, c_demo, scale, state, costs, w_ref, bounds,
                          betas, argv)
    if state is not None and (list(state["names"]) != list(fs.names)
                              or list(state["cost_names"]) != costs):
        print(f"error: --out {args.out}: its state is of another figure set or reward",
              file=sys.stderr)
        return 2
    if state is not None and int(state.get("refresh", 0)) != args.refresh:
        print(f"error: --out {args.out}: its rounds ran with --refresh "
              f"{int(state.get('refresh', 0))}; resume it with the same", file=sys.stderr)
        return 2
    human = np.isin(np.arange(len(fs)), use)
    print(f"demonstrations: all {len(fs)} (--any-demos)" if args.any_demos else
          f"{len(use)} of {len(fs)} demonstrations are human"
          + ("" if len(use) == len(fs) else
             "; left out: " + ", ".join(n for i, n in enumerate(fs.names) if not human[i])))
    done = 0 if state is None else len(state["beta"])
    rows = [round_row(state, r, use) for r in range(done)]
    if done:
        print(f"resuming {args.out}: {done} rounds done")
    with tqdm(total=max(args.rounds - done, 0) * len(fs) * (args.budget + args.refresh),
              desc="ioc",
              unit="eval", unit_scale=True, file=sys.stdout, dynamic_ncols=True) as bar:
        for r in range(done, args.rounds):
            w, beta = ((w_ref, env_cfg.weights.beta) if r == 0 else
                       (state["next_weights"][-1], float(state["next_beta"][-1])))
            task = SaccadeTask(replace(env_cfg, nthread=args.nthread,
                                       weights=with_weights(env_cfg.weights, costs, w, beta)))
            try:
                if r == 0 and opt0 is not None:
                    act = opt0
                    bar.update(len(fs) * args.budget)
                else:
                    cands = [demos] + ([] if state is None else list(state["actions"]))
                    x0 = fit.warm_start(task, fs, np.stack(cands))
                    found = fit.optimum(task, fs, search, x0=x0, seed=args.seed + r,
                                        on_evaluations=bar.update)
                    act = np.stack([o.action for o in found])
                res = fs.step(task, act)
                if refresh is not None:  # the human saccades this weighting prefers
                    demos = refreshed(task, fs, refresh, demos, act, args.seed + r, bar)
                res_d = fs.step(task, demos)
                r_demo = res_d.reward
                score = (fit.result_score(task, fs, res)["human_likeness"]
                         if len(fs) == len(full) else {"score": float("nan"), "terms": {}})
            finally:
                task.rollout.close()
            new = {"actions": act, "costs": ioc.cost_matrix(res.costs, costs),
                   "beta": beta, "weights": w,
                   "distance": human_saccade.distance(res, fs.quat0, fs.goal_deg, thr),
                   "reward": res.reward, "demo_reward": r_demo, "score": score["score"],
                   "term_values": np.array(list(score["terms"].values()), dtype=float)}
            if refresh is not None:
                new |= {"demo_actions": demos,
                        "demo_distance": human_saccade.distance(res_d, fs.quat0, fs.goal_deg,
                                                                thr)}
                ref = SaccadeTask(replace(env_cfg, nthread=args.nthread))
                try:
                    use, c_demo, scale = demonstrations(ref, fs, demos, costs, args.any_demos)
                finally:
                    ref.rollout.close()
                new["demo_use"] = np.isin(np.arange(len(fs)), use)
            if state is None:
                state = {"names": np.array(fs.names), "cost_names": np.array(costs),
                         "term_names": np.array(list(score["terms"])),
                         "refresh": np.array(args.refresh)}
            for k, v in new.items():
                state[k] = np.concatenate([state[k], [v]]) if k in state else np.array([v])
            b_next, sol = min(programmes(
                c_demo, env_cfg.weights.beta, use, state["costs"], state["beta"],
                state["distance"], costs, betas, w_ref, scale, bounds, previous=w,
                prox=args.prox, trust=args.trust, margin=args.margin),
                key=lambda found: found[1].objective)
            for k, v in (("next_weights", sol.weights), ("next_beta", b_next),
                         ("objective", sol.objective)):
                state[k] = np.concatenate([state[k], [v]]) if k in state else np.array([v])
            save_state(args.out, state)  # the round is kept from here on
            rows.append(round_row(state, r, use))
            tqdm.write(line(rows[-1]))
    sc = state["score"][:args.rounds]
    best = int(np.nanargmin(sc)) if np.isfinite(sc).any() else len(sc) - 1
    doc = {"command": "python -m bench.ioc " + shlex.join(argv or sys.argv[1:]),
           "commit": _commit(), "preset": args.preset, "overrides": args.overrides,
           "budget": args.budget, "betas": betas, "prox": args.prox, "trust": args.trust,
           "margin": args.margin,
           "bounds": {weight_key(c): b for c, b in zip(costs, bounds.tolist(), strict=True)
                      if c != ioc.FIXED},
           "refresh": args.refresh, "demonstrations": [fs.names[i] for i in use],
           "rounds": rows[:args.rounds], "best_round": best}
    write_json(args.out / RESULT_FILE, jsonable(doc), indent=1)
    if refresh is not None:
        write_actions(args.out / DEMOS_DIR, fs.names, demos, state["demo_reward"][-1])
    best_dir = write_actions(args.out / BEST_DIR, fs.names, state["actions"][best],
                             state["reward"][best]).parent
    png = figure(rows[:args.rounds], args.out / FIGURE_FILE)
    print("\n" + table(rows[:args.rounds]))
    b = rows[best]
    print(f"\nbest round {best}: S {b['score']:.2f}; its reward: reward={args.preset} "
          + " ".join(f"reward.{k}={v:.4g}" for k, v in b["weights"].items()
                     if k != LAMBDA[ioc.FIXED])
          + (" " + " ".join(args.overrides) if args.overrides else ""))
    print(f"wrote {args.out / RESULT_FILE}, {png}, {args.out / STATE_FILE} and the best "
          f"round's optimum {best_dir / OPTIMA_FILE}")
    return 0


def refreshed(task, fs, search, demos, act, seed: int, bar=None) -> np.ndarray:
    """``--refresh``: the human saccades ``task``'s weighting prefers. CMA-ES on
    ``R - penalty * distance`` (:class:`eyesim.human_saccade.HumanSaccadeTask`) from the better
    of ``demos`` and the round's optimum ``act``; then per saccade the one of ``demos`` and
    what it found that is nearer the human bands, and of two human ones the higher reward:
    a demonstration never moves away from the bands, and a human one never gets worse under
    this weighting."""
    htask = human_saccade.HumanSaccadeTask(task)
    x0 = fit.warm_start(htask, fs, np.stack([demos, act]))
    found = fit.optimum(htask, fs, search, x0=x0, seed=seed,
                        on_evaluations=None if bar is None else bar.update)
    return nearest(task, fs, [demos, np.stack([o.action for o in found])],
                   htask.threshold_deg_s)


def demonstrations(task, fs, demos, costs, every: bool = False):
    """(the human ones' indices (``every``: all), their costs (H, K) and their cost under
    ``task``'s reward, the reference) of the actions ``demos``: what the programme holds them
    to."""
    res = fs.step(task, demos)
    use = np.flatnonzero(every | (human_saccade.distance(
        res, fs.quat0, fs.goal_deg, task.config.weights.duration_threshold_deg_s) == 0))
    return use, ioc.cost_matrix(res.costs, costs)[use], np.abs(res.reward[use])


def least_loss(args, env_cfg, fs, use, c_demo, scale, state, costs, w_ref, bounds, betas,
               argv=None) -> int:
    """``--least-loss``: every round's optimum in ``state`` simulated again under this reward
    (its costs may be others than the rounds': the noise cost added, say), then the programme
    per beta, with no proximal term and no trust region: the least total loss of the
    demonstrations that any weighting in the box allows against those alternatives. More
    alternatives can only raise it, so it is a floor for the loss against the true optima."""
    dirs = [args.out] + [Path(d) for d in (args.alternatives or "").split(",") if d.strip()]
    states = [state] + [load_state(d) for d in dirs[1:]]
    bad = [str(d) for d, st in zip(dirs, states, strict=True)
           if st is None or list(st["names"]) != list(fs.names)]
    if bad:
        print(f"error: --least-loss: no state of this figure set in {', '.join(bad)}",
              file=sys.stderr)
        return 2
    actions = np.concatenate([st["actions"] for st in states])
    distance = np.concatenate([st["distance"] for st in states])
    task = SaccadeTask(replace(env_cfg, nthread=args.nthread))
    try:
        alts = [ioc.cost_matrix(fs.step(task, a).costs, costs) for a in actions]
    finally:
        task.rollout.close()
    beta0 = env_cfg.weights.beta
    print(f"\nthe least loss against the {len(alts)} rounds' non-human optima in "
          f"{', '.join(map(str, dirs))}, margin {args.margin:g}, "
          f"costs {', '.join(costs)} (sum over {len(use)} demonstrations of the reward each "
          f"loses, relative to its cost):")
    found = []
    for beta, sol in programmes(c_demo, beta0, use, np.stack(alts), np.full(len(alts), beta0),
                                distance, costs, betas, w_ref, scale, bounds,
                                margin=args.margin):
        found.append({"beta": beta, "objective": sol.objective,
                      "mean_loss": float(np.mean(sol.loss)),
                      "loss": {fs.names[i]: float(x) for i, x in zip(use, sol.loss,
                                                                     strict=True)},
                      "weights": {weight_key(c): float(x)
                                  for c, x in zip(costs, sol.weights, strict=True)}})
        print(f"  beta {beta:g}: {sol.objective:.3f} (mean {np.mean(sol.loss):.1%}, "
              f"{int(np.sum(sol.loss > 1e-9))} demonstrations lose) at "
              + " ".join(f"{k}={v:.3g}" for k, v in found[-1]["weights"].items()))
    write_json(args.out / "least_loss.json", jsonable(
        {"command": "python -m bench.ioc " + shlex.join(argv or sys.argv[1:]), "costs": costs,
         "overrides": args.overrides, "states": [str(d) for d in dirs], "rounds": len(alts),
         "margin": args.margin,
         "betas": found}), indent=1)
    return 0


def round_row(state: dict, r: int, use) -> dict:
    """Round ``r`` of ``state`` as ``ioc.json`` holds it (``use``: the demonstrations; a
    refreshing run's are the human ones of the round's refreshed set)."""
    if "demo_use" in state:
        use = np.flatnonzero(state["demo_use"][r])
    pr = ioc.price(state["demo_reward"][r][use], state["reward"][r][use])
    w = {weight_key(str(c)): float(x) for c, x in zip(state["cost_names"], state["weights"][r],
                                                      strict=True)}
    return {"round": r, "weights": {**w, "beta": float(state["beta"][r])},
            "score": float(state["score"][r]),
            "n_human": int(np.sum(state["distance"][r] == 0)),
            "n": int(state["distance"].shape[1]), "n_demos": len(use),
            "price_median": float(np.median(pr)), "price_max": float(np.max(pr)),
            "objective": float(state["objective"][r]),
            "terms": {str(k): float(v) for k, v in
                      zip(state["term_names"], state["term_values"][r], strict=True) if v > 0}}


def line(row: dict) -> str:
    w = row["weights"]
    return (f"round {row['round']}: S {row['score']:.2f}, human {row['n_human']}/{row['n']}, "
            f"{row['n_demos']} demos, price median {row['price_median']:.1%} "
            f"max {row['price_max']:.1%}; "
            + " ".join(f"{k} {v:.3g}" for k, v in w.items()) + "; terms: "
            + (", ".join(f"{k} {v:.2f}" for k, v in row["terms"].items()) or "none"))


def figure(rows: list[dict], path: Path) -> Path:
    """Three panels over the rounds: S of the optimum and how many of its saccades are human;
    the demonstrations' price against it (median and max); each free weight relative to round
    0's (log scale)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(14, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 3)
    r = [row["round"] for row in rows]
    ax[0].plot(r, [row["score"] for row in rows], "o-", color="k", label="S of the optimum")
    ax[0].axhline(3.0, color="tab:green", ls=":", lw=1, label="issue 24's target S <= 3")
    ax[0].set(xlabel="round", ylabel="S", title="the optimum of each round's weights")
    twin = ax[0].twinx()
    twin.plot(r, [row["n_human"] for row in rows], "s--", color="tab:blue", ms=4)
    twin.set_ylabel("human saccades in it", color="tab:blue")
    ax[0].legend(fontsize=8)
    for key, style, label in (("price_median", "o-", "median"), ("price_max", "s--", "max")):
        ax[1].plot(r, [100 * max(row[key], 1e-4) for row in rows], style, color="tab:red",
                   ms=4, label=label)
    ax[1].set(xlabel="round", ylabel="reward below the optimum's (%)", yscale="log",
              title="the demonstrations' price")
    ax[1].legend(fontsize=8)
    keys = [k for k in rows[0]["weights"] if k != LAMBDA[ioc.FIXED]]
    for k in keys:
        ax[2].plot(r, [row["weights"][k] / rows[0]["weights"][k] if rows[0]["weights"][k]
                       else np.nan for row in rows], "o-", ms=3, label=k)
    ax[2].set(xlabel="round", ylabel="weight / round 0's", yscale="log",
              title="the weights (lambda_a fixed)")
    ax[2].legend(fontsize=8)
    for a in ax:
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.savefig(path, dpi=110)
    return path


def table(rows: list[dict]) -> str:
    keys = [k for k in rows[0]["weights"] if k != LAMBDA[ioc.FIXED]]
    out = ["| round | " + " | ".join(keys) + " | S | human optima | demo price (median, max) "
           "| LP objective | terms outside |", "|" + "---|" * (len(keys) + 6)]
    for r in rows:
        out.append(f"| {r['round']} | " + " | ".join(f"{r['weights'][k]:.3g}" for k in keys)
                   + f" | {r['score']:.2f} | {r['n_human']}/{r['n']} | "
                   f"{r['price_median']:.1%}, {r['price_max']:.1%} | {r['objective']:.3g} | "
                   + (", ".join(f"{k} {v:.2f}" for k, v in r["terms"].items()) or "none")
                   + " |")
    return "\n".join(out)


if __name__ == "__main__":
    sys.exit(main())
