"""Reward weights under which the human saccades of ``bench.human_saccade`` are optimal:
inverse optimal control by constraint generation (:mod:`eyesim.ioc`; docs/ioc.md).

Round 0 is the reference weighting (``--preset`` with the overrides). Each round searches the
figure-set optimum of its weighting (CMA-ES, warm-started from the best of the demonstrations
and every earlier round's optimum under this weighting), scores it (S, the human-likeness
score of the fit) and adds its non-human saccades as alternatives; then one linear programme
per beta of ``--betas`` gives the next weighting, the one under which the demonstrations lose
least reward to their alternatives. The rounds go on to ``--rounds``; a killed run resumes
from its last finished round (``DIR/ioc_state.npz``, written atomically).

    python -m bench.ioc --demos DIR --out OUT [--preset human] [--rounds 8] [--budget 1500]
        [--betas 1,2.905,6] [--prox 0.05] [--seed 0] [--against OPT] [--nthread N]
        [HYDRA OVERRIDES]

``--demos DIR`` is a ``bench.human_saccade --out`` of the same plant and pulse (its
``optimum.npz``): only its human saccades (distance 0) are demonstrations. ``--against OPT``
gives round 0's optimum instead of searching it (an optimum of the reference weighting,
e.g. ``bench.optimum_budget --best-out``). The free weights' bounds are ``make fit``'s
(``conf/fit.yaml``). ``OUT/ioc.json`` holds every round: weights, S and its terms, how many
optima are human, the demonstrations' price.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from eyesim import fit, human_saccade, ioc
from eyesim.atomic import write_atomic
from eyesim.env import SaccadeTask
from eyesim.jsonio import jsonable, write_json

STATE_FILE = "ioc_state.npz"
RESULT_FILE = "ioc.json"


def fit_bounds(fit_yaml: Path) -> dict[str, tuple[float, float]]:
    """``make fit``'s bounds (lo, hi) of every free weight (:data:`eyesim.ioc.FREE`)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import IntervalSweep
    from omegaconf import OmegaConf

    params = OmegaConf.load(fit_yaml).hydra.sweeper.params
    out = {}
    for name in ioc.FREE:
        text = params.get(f"reward.{name}")
        if text is None:
            raise ValueError(f"{fit_yaml}: no search bounds for reward.{name}")
        (o,) = OverridesParser.create().parse_overrides([f"reward.{name}={text}"])
        v = o.value()
        if not isinstance(v, IntervalSweep):
            raise ValueError(f"{fit_yaml}: reward.{name} is not an interval ({text})")
        out[name] = (float(v.start), float(v.end))
    return out


def parse_betas(text: str | None, beta0: float) -> list[float]:
    if not text:
        return [beta0]
    betas = [float(s) for s in text.split(",") if s.strip()]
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


def next_weights(c_demo, beta_demo, state, w0, scale, bounds, betas, prox, previous):
    """The programme over every beta of ``betas``: (weights dict incl. beta, objective,
    slack) of the best, the alternatives being every round's non-human optima."""
    best = None
    for beta in betas:
        c_h = ioc.with_beta(c_demo, beta_demo, beta)
        alts = []
        for i in range(len(c_h)):
            rows = [ioc.with_beta(state["costs"][r, i], state["beta"][r], beta)
                    for r in range(len(state["beta"])) if state["distance"][r, i] > 0]
            alts.append(np.array(rows).reshape(-1, 5))
        sol = ioc.solve_weights(c_h, alts, w0, scale, bounds, previous, prox)
        if best is None or sol.objective < best[1]:
            best = ({**sol.weights(w0), "beta": beta}, sol.objective, sol.slack)
    return best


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
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", type=Path, default=None, metavar="OPT",
                    help="round 0's optimum (OPT/optimum.npz), not searched")
    ap.add_argument("--only", default=None, help="indices into the figure set (default all; "
                    "S is scored on the whole set only)")
    ap.add_argument("--any-demos", action="store_true",
                    help="every saccade of --demos is a demonstration, human or not")
    ap.add_argument("--nthread", type=int, default=None)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args(argv)
    from hydra.errors import HydraException

    from agents.fit import CONF_DIR, _commit, compose_fit, load_optima
    from bench.human_saccade import parse_only, subset

    if args.rounds < 1 or args.seed < 0 or not (np.isfinite(args.prox) and args.prox >= 0):
        print("error: --rounds must be >= 1, --seed >= 0 and --prox a number >= 0",
              file=sys.stderr)
        return 2
    for flag, d in (("--demos", args.demos), ("--against", args.against)):
        if d is not None and not (d / "optimum.npz").is_file():
            print(f"error: {flag} {d}: no optimum.npz there", file=sys.stderr)
            return 2
    try:
        env_cfg, fc = compose_fit([f"reward={args.preset}", *args.overrides])
        search = fc.search(args.budget)
        bounds = fit_bounds(CONF_DIR / "fit.yaml")
        betas = parse_betas(args.betas, env_cfg.weights.beta)
    except (ValueError, HydraException) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    w_ref = asdict(env_cfg.weights)
    task = SaccadeTask(replace(env_cfg, nthread=args.nthread))
    try:
        full = fit.figure_set(task)
        try:
            idx = parse_only(args.only, len(full))
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        fs = subset(full, idx)
        demos = load_optima(args.demos, full.names)
        if demos is None:
            print(f"error: --demos {args.demos}: its optimum.npz is not of this figure set",
                  file=sys.stderr)
            return 2
        demos = demos[idx]
        opt0 = None
        if args.against is not None:
            opt0 = load_optima(args.against, full.names)
            if opt0 is None:
                print(f"error: --against {args.against}: not of this figure set",
                      file=sys.stderr)
                return 2
            opt0 = opt0[idx]
        thr = env_cfg.weights.duration_threshold_deg_s
        res_h = fs.step(task, demos)
    finally:
        task.rollout.close()
    human = human_saccade.distance(res_h, fs.quat0, fs.goal_deg, thr) == 0
    if args.any_demos:
        human[:] = True
    use = np.flatnonzero(human)
    if len(use) == 0:
        print(f"error: --demos {args.demos}: none of its saccades is human", file=sys.stderr)
        return 2
    c_demo = ioc.cost_matrix(res_h.costs)[use]
    scale = np.abs(res_h.reward[use])  # the reference reward of each demonstration
    state = load_state(args.out)
    if state is not None and list(state["names"]) != list(fs.names):
        print(f"error: --out {args.out}: its state is of another figure set", file=sys.stderr)
        return 2
    print(f"{len(use)} of {len(fs)} demonstrations are human: {', '.join(fs.names[i] for i in use)}"
          if len(use) < len(fs) else f"all {len(fs)} demonstrations are human")
    done = 0 if state is None else len(state["beta"])
    rows = [round_row(state, r, use) for r in range(done)]
    if done:
        print(f"resuming {args.out}: {done} rounds done")
    left = args.rounds - done
    with tqdm(total=max(left, 0) * len(fs) * args.budget, desc="ioc", unit="eval",
              unit_scale=True, file=sys.stdout, dynamic_ncols=True) as bar:
        for r in range(done, args.rounds):
            w = ({k: w_ref[k] for k in (*ioc.WEIGHT_OF.values(), "beta")} if r == 0 else
                 {k: float(state["next_weights"][-1][j]) for j, k in
                  enumerate((*ioc.WEIGHT_OF.values(), "beta"))})
            task = SaccadeTask(replace(env_cfg, nthread=args.nthread,
                                       weights=replace(env_cfg.weights, **w)))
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
                r_demo = fs.step(task, demos).reward
                score = (fit.result_score(task, fs, res)["human_likeness"]
                         if len(fs) == len(full) else {"score": float("nan"), "terms": {}})
            finally:
                task.rollout.close()
            dist = human_saccade.distance(res, fs.quat0, fs.goal_deg, thr)
            new = {"actions": act[None], "costs": ioc.cost_matrix(res.costs)[None],
                   "beta": np.array([w["beta"]]), "distance": dist[None],
                   "reward": res.reward[None], "demo_reward": r_demo[None],
                   "weights": np.array([[w[k] for k in (*ioc.WEIGHT_OF.values(), "beta")]]),
                   "score": np.array([score["score"]]),
                   "term_values": np.array([list(score["terms"].values())], dtype=float)}
            state = new | {"names": np.array(fs.names),
                           "term_names": np.array(list(score["terms"]))} if state is None else {
                **state, **{k: np.concatenate([state[k], v]) for k, v in new.items()}}
            prev = np.array([w[ioc.WEIGHT_OF[k]] / w_ref[ioc.WEIGHT_OF[k]]
                             for k in ioc.COST_NAMES])
            w_next, obj, _ = next_weights(c_demo, w_ref["beta"], state, w_ref, scale, bounds,
                                          betas, args.prox, prev)
            nw = np.array([[w_next[k] for k in (*ioc.WEIGHT_OF.values(), "beta")]])
            state["next_weights"] = nw if r == 0 else np.concatenate([state["next_weights"], nw])
            state["objective"] = np.concatenate([state.get("objective", np.zeros(0)), [obj]])
            save_state(args.out, state)
            row = round_row(state, r, use)
            rows.append(row)
            tqdm.write(line(row))
    sc = state["score"][:args.rounds]
    best = int(np.nanargmin(sc)) if np.isfinite(sc).any() else len(sc) - 1
    doc = {"command": "python -m bench.ioc " + shlex.join(argv or sys.argv[1:]),
           "commit": _commit(), "preset": args.preset, "overrides": args.overrides,
           "budget": args.budget, "betas": betas, "prox": args.prox, "bounds": bounds,
           "demonstrations": [fs.names[i] for i in use], "rounds": rows, "best_round": best}
    write_json(args.out / RESULT_FILE, jsonable(doc), indent=1)
    print("\n" + table(rows))
    b = rows[best]
    print(f"\nbest round {best}: S {b['score']:.2f}; reproduce its weights with: "
          + " ".join(f"reward.{k}={v:.4g}" for k, v in b["weights"].items() if k != "lambda_a")
          + (" " + " ".join(args.overrides) if args.overrides else ""))
    print(f"wrote {args.out / RESULT_FILE} and {args.out / STATE_FILE}")
    return 0


def round_row(state: dict, r: int, use) -> dict:
    """Round ``r`` of ``state`` as ``ioc.json`` holds it (``use``: the demonstrations)."""
    names = (*ioc.WEIGHT_OF.values(), "beta")
    pr = ioc.price(state["demo_reward"][r][use], state["reward"][r][use])
    row = {"round": r, "weights": dict(zip(names, map(float, state["weights"][r]), strict=True)),
           "score": float(state["score"][r]),
           "n_human": int(np.sum(state["distance"][r] == 0)),
           "n": int(state["distance"].shape[1]),
           "price_median": float(np.median(pr)), "price_max": float(np.max(pr)),
           "objective": float(state["objective"][r])}
    row["terms"] = {str(k): float(v) for k, v in
                    zip(state["term_names"], state["term_values"][r], strict=True) if v > 0}
    return row


def line(row: dict) -> str:
    w = row["weights"]
    return (f"round {row['round']}: S {row['score']:.2f}, human {row['n_human']}/{row['n']}, "
            f"demo price median {row['price_median']:.1%} max {row['price_max']:.1%}; "
            + " ".join(f"{k} {v:.3g}" for k, v in w.items()) + "; terms: "
            + (", ".join(f"{k} {v:.2f}" for k, v in row.get("terms", {}).items()) or "none"))


def table(rows: list[dict]) -> str:
    head = ("| round | lambda_e | lambda_d | lambda_f | lambda_o | beta | S | human optima | "
            "demo price (median, max) | terms outside |")
    out = [head, "|" + "---|" * 10]
    for r in rows:
        w = r["weights"]
        out.append(f"| {r['round']} | {w['lambda_e']:.3g} | {w['lambda_d']:.3g} | "
                   f"{w['lambda_f']:.3g} | {w['lambda_o']:.3g} | {w['beta']:.3g} | "
                   f"{r['score']:.2f} | {r['n_human']}/{r['n']} | {r['price_median']:.1%}, "
                   f"{r['price_max']:.1%} | "
                   + (", ".join(f"{k} {v:.2f}" for k, v in r.get("terms", {}).items())
                      or "none") + " |")
    return "\n".join(out)


if __name__ == "__main__":
    sys.exit(main())
