"""A trained policy against its optimum under the noise the learner itself acts with.

SAC's actor learns the optimum of the reward averaged over its own action noise
(``eyesim.smoothing``: R_sigma), and it cannot push that noise below its floor
``exp(agent.log_std_min)`` (pre-tanh). For a training run and a folder holding an optimum of
the fit's figure set (``optimum.npz``: ``agents.fit confirm=``, ``bench.optimum_budget
--best-out``), on the figure set at ``--horizon`` s, per amplitude bin:

1. **the gap**: the optimum's reward R less the policy's, relative to the optimum's (what
   ``agents.fit policy=`` reports);
2. **the optimum under noise**: how much of R the optimum's own action loses under the noise
   (R - R_sigma, relative), and on how many saccades its R_sigma falls below the policy's;
3. **the gap under noise**: the best R_sigma found, less the policy's, relative to the best.
   The best is over the policy's action, the optimum's and, with ``--budget`` > 0, a CMA-ES
   search of R_sigma itself (``--search-copies`` draws, warm-started from the better of the
   two with the fit's warm step size; ``--without-policy``: over the optimum's action and the
   search from it only, a yardstick that owes nothing to the policy; ``--cold``: the search
   starts from the box centre with the fit's cold step size instead). Every R_sigma of the
   table is measured on the same ``--copies`` draws (antithetic, seed ``--seed``), which the
   search never saw;
4. **the price of robustness**: R of the optimum less R of the best action under noise,
   relative: what the reward's sharp optima ask that a learner with that noise cannot give.

``--sigma`` (default: the run's floor) is the pre-tanh SD; the policy's own SD at each
saccade is printed beside it (at the floor it is the least noise the learner can act with, so
the table is the optimum's best case). ``--out DIR`` writes the table (``noise_floor.json``)
and the best actions under noise (``optimum.npz``, as ``agents.fit policy=`` reads it). On
the figure set it also scores S term by term for the optimum, the policy and ``--term-copies``
noisy copies of the optimum. ``--bench-reward PRESET`` measures 1-4 on ``bench.learning``'s
yardstick instead; OPTIMUM_DIR is then that bench's ``--out`` folder, whose cached searches of
PRESET give the optimum (none is started here).

    python -m bench.noise_floor RUN_DIR OPTIMUM_DIR [--sigma S] [--copies 64] [--budget 0]
        [--search-copies 16] [--cold] [--without-policy] [--term-copies 16] [--out DIR]
        [--nthread N]
    python -m bench.noise_floor RUN_DIR BENCH_OUT --bench-reward human [...]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from agents.fit import FitConfig, load_optima, terms_agree, write_actions
from agents.runs import load_run
from eyesim import fit
from eyesim.env import SaccadeConfig, SaccadeTask
from eyesim.jsonio import write_json
from eyesim.optimal import FULL_BUDGET, CMAConfig, amplitude_bins, amplitude_masks
from eyesim.smoothing import SmoothedTask, noise_draws, perturb

OUT_FILE = "noise_floor.json"


def _relative(amp: np.ndarray, better: np.ndarray, worse: np.ndarray) -> list[float]:
    """Per amplitude bin, mean(better - worse) / mean(|better|) (eyesim.optimal.amplitude_bins)."""
    return [b["relative_gap"] for b in amplitude_bins(amp, better - worse, better)]


def _terms(task, saccades, a_opt, a_pol, sigma: float, copies: int, seed: int) -> dict:
    """The score S term by term (``eyesim.fit.result_score``) of the optimum and the policy,
    whether they agree (``agents.fit.terms_agree``), and the 10th-90th percentiles of each
    term over ``copies`` noisy copies of the optimum's whole figure set (one draw each)."""
    def score(a):
        return fit.result_score(task, saccades, saccades.step(task, a))["human_likeness"]

    opt, pol = score(a_opt), score(a_pol)
    noisy = [score(perturb(a_opt, sigma, xi[None])[0])
             for xi in noise_draws(copies, task.act_dim, seed)]
    agree = terms_agree(pol, opt)
    rows = {}
    for term, v_opt in opt["values"].items():
        vals = np.array([np.nan if h["values"][term] is None else h["values"][term]
                         for h in noisy], dtype=float)
        lo, hi = np.nanpercentile(vals, [10, 90]) if np.isfinite(vals).any() else (np.nan,) * 2
        v_pol = pol["values"][term]
        rows[term] = {"optimum": v_opt, "policy": v_pol, "agree": agree[term],
                      "optimum_under_noise_p10": float(lo), "optimum_under_noise_p90": float(hi),
                      "within_optimum_under_noise": bool(v_pol is not None and lo <= v_pol <= hi)}
    s_noisy = np.percentile([h["score"] for h in noisy], [10, 50, 90])
    return {"copies": copies, "score_optimum": opt["score"], "score_policy": pol["score"],
            "score_optimum_under_noise_p10_p50_p90": s_noisy.tolist(), "by_term": rows}


def bench_optimum(task: SaccadeTask, bench_dir: Path, reward: str,
                  n_random: int = 24, budget: int = FULL_BUDGET, searches: int = 3):
    """``bench.learning``'s yardstick (``--n-random``) and the per-saccade best of its cached
    searches of ``reward`` at ``task``'s horizon, as actions of ``task`` (its own k scale).
    A ValueError when a search is not cached: they are not started here (an hour each)."""
    from bench import learning

    stick = learning.yardstick(task, n_random)
    h = task.config.horizon_s
    tag = ("" if h == SaccadeConfig.horizon_s else f"_h{h:g}") + f"_{reward}"
    missing = [f.name for i in range(searches)
               if not (f := bench_dir / f"optimum_{len(stick)}_{budget}_settled{tag}_search"
                       f"{i}.npz").is_file()]
    if missing:
        raise ValueError(f"{bench_dir} lacks {', '.join(missing)}: run python -m bench.learning "
                         f"--reward {reward} --out {bench_dir} first")
    _, p, *_ = learning.best_optimum(task, stick, bench_dir, budget, searches, reward)
    return stick, task.params_to_action(p["B"], p["D"], p["k"])


def measure(run_dir, optimum_dir, horizon_s: float = FitConfig.horizon_s,
            sigma: float | None = None, copies: int = 64, budget: int = 0,
            search_copies: int = 16, seed: int = 1, nthread: int | None = None,
            progress: bool = False, with_policy: bool = True, term_copies: int = 16,
            cold: bool = False, bench_reward: str | None = None
            ) -> tuple[dict, np.ndarray, np.ndarray, list[str]]:
    """The table of the module docstring as a dict, the best actions under noise (N, A),
    their R_sigma (N,) and the saccades' names. ``with_policy`` False keeps the policy's own
    action out of the best (and out of the search's start): a yardstick independent of it.
    ``bench_reward``: the saccades are ``bench.learning``'s yardstick and ``optimum_dir`` its
    ``--out`` folder holding the cached searches of that reward preset (:func:`bench_optimum`);
    the terms of the score are then not measured (they need the figure set)."""
    run = load_run(run_dir)
    agent = run.agent
    if sigma is None:
        sigma = math.exp(agent.config.log_std_min)
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a finite number >= 0, got {sigma}")
    task = SaccadeTask(replace(run.env_config, horizon_s=horizon_s, nthread=nthread))
    try:
        if bench_reward is None:
            saccades = fit.figure_set(task)
            a_opt = load_optima(Path(optimum_dir), saccades.names)
            if a_opt is None:
                raise ValueError(f"{optimum_dir} holds no optimum of this figure set")
        else:
            saccades, a_opt = bench_optimum(task, Path(optimum_dir), bench_reward)
        obs = saccades.observation(task)
        a_pol = agent.act(obs, deterministic=True)  # as every evaluation acts
        with torch.no_grad():
            _, log_std = agent.actor(torch.as_tensor(obs, dtype=torch.float32,
                                                     device=agent.device))
        policy_sd = log_std.exp().cpu().numpy()
        amp = np.asarray(saccades.amplitude_deg, dtype=float)
        noisy = SmoothedTask(task, sigma, copies, seed)

        def both(a):  # (R, R_sigma) of actions a (N, A)
            res = saccades.step(noisy, a)
            return saccades.step(task, a).reward, res.reward

        r_opt, rs_opt = both(a_opt)
        r_pol, rs_pol = both(a_pol)
        cands, rs = ([a_pol, a_opt], [rs_pol, rs_opt]) if with_policy else ([a_opt], [rs_opt])
        if budget > 0:
            search_task = SmoothedTask(task, sigma, search_copies, seed=seed + 1)
            x0 = None if cold else fit.warm_start(search_task, saccades, np.stack(cands))
            fc = FitConfig()
            search = fit.FitSearch(cma=CMAConfig(budget=budget, popsize=fc.popsize,
                                                 sigma0=fc.sigma0, restarts=fc.restarts,
                                                 seed=fc.seed),
                                   warm_sigma0=fc.warm_sigma0)
            bar = None
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=budget * len(saccades), desc="search R_sigma", unit="eval",
                           unit_scale=True, dynamic_ncols=True)
            found = fit.optimum(search_task, saccades, search, x0=x0,
                                on_evaluations=bar.update if bar else None)
            if bar:
                bar.close()
            a_found = np.stack([o.action for o in found])
            cands.append(a_found)
            rs.append(saccades.step(noisy, a_found).reward)
        rs_all = np.stack(rs)
        pick = np.argmax(rs_all, axis=0)
        idx = np.arange(len(saccades))
        a_best = np.stack(cands)[pick, idx]
        rs_best = rs_all[pick, idx]
        r_best = saccades.step(task, a_best).reward
        terms = (None if bench_reward is not None else
                 _terms(task, saccades, a_opt, a_pol, sigma, term_copies, seed + 2))
    finally:
        task.rollout.close()
    masks = amplitude_masks(amp)
    source = ("policy", "optimum", "search")[0 if with_policy else 1:]
    doc = {
        "run_dir": str(run_dir), "optimum_dir": str(optimum_dir), "horizon_s": horizon_s,
        "sigma": sigma, "copies": copies, "with_policy": with_policy, "seed": seed,
        "budget": budget, "cold": cold,
        "saccade_set": "figure set" if bench_reward is None else "bench.learning yardstick",
        "search_copies": search_copies if budget > 0 else None,
        "bins_deg": [[lo, hi] for lo, hi, _ in masks],
        "n_per_bin": [int(np.count_nonzero(m)) for _, _, m in masks],
        "policy_sd": {"min": float(policy_sd.min()), "median": float(np.median(policy_sd)),
                      "max": float(policy_sd.max())},
        "gap": float(np.mean(r_opt - r_pol)),
        "relative_gap": _relative(amp, r_opt, r_pol),
        "optimum_loss_under_noise": _relative(amp, r_opt, rs_opt),
        "n_optimum_below_policy_under_noise": int(np.count_nonzero(rs_opt < rs_pol)),
        "gap_under_noise": float(np.mean(rs_best - rs_pol)),
        "relative_gap_under_noise": _relative(amp, rs_best, rs_pol),
        "price_of_robustness": _relative(amp, r_opt, r_best),
        "best_from": {s: int(np.count_nonzero(pick == i)) for i, s in enumerate(source[:len(rs)])},
        "terms": terms,
        "saccades": [{"name": n, "amplitude_deg": float(a), "reward_policy": float(rp),
                      "reward_optimum": float(ro), "under_noise_policy": float(sp),
                      "under_noise_optimum": float(so), "under_noise_best": float(sb),
                      "best_from": source[int(k)]}
                     for n, a, rp, ro, sp, so, sb, k in zip(
                         saccades.names, amp, r_pol, r_opt, rs_pol, rs_opt, rs_best, pick,
                         strict=True)],
    }
    return doc, a_best, rs_best, list(saccades.names)


def _pct(values) -> str:
    return " / ".join("n/a" if not math.isfinite(v) else f"{100 * v:.1f}" for v in values)


def _num(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.4g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("optimum_dir")
    ap.add_argument("--horizon", type=float, default=FitConfig.horizon_s)
    ap.add_argument("--sigma", type=float, default=None,
                    help="pre-tanh noise SD (default: exp(agent.log_std_min) of the run)")
    ap.add_argument("--copies", type=int, default=64, help="noise draws of every R_sigma")
    ap.add_argument("--budget", type=int, default=0,
                    help="CMA-ES evaluations per saccade of R_sigma (0: no search)")
    ap.add_argument("--search-copies", type=int, default=16, help="noise draws in the search")
    ap.add_argument("--seed", type=int, default=1, help="seed of the table's noise draws")
    ap.add_argument("--out", default=None, help="write noise_floor.json and optimum.npz here")
    ap.add_argument("--term-copies", type=int, default=16,
                    help="noisy copies of the optimum's figure set for the terms' range")
    ap.add_argument("--bench-reward", default=None, metavar="PRESET",
                    help="on bench.learning's yardstick instead: OPTIMUM_DIR is its --out "
                         "folder with the cached searches of this reward preset")
    ap.add_argument("--cold", action="store_true",
                    help="the search starts from the box centre, as the fit's cold searches")
    ap.add_argument("--without-policy", action="store_true",
                    help="the best under noise from the optimum and the search only")
    ap.add_argument("--nthread", type=int, default=None, help="rollout threads (default all)")
    args = ap.parse_args(argv)
    for name in ("copies", "search_copies", "term_copies"):
        v = getattr(args, name)
        if v < 2 or v % 2:
            ap.error(f"--{name.replace('_', '-')} must be an even number >= 2, got {v}")
    if args.budget < 0 or args.seed < 0:
        ap.error("--budget and --seed must be >= 0")
    if 0 < args.budget < FitConfig.popsize:
        ap.error(f"--budget must hold one generation ({FitConfig.popsize}) or be 0")
    for d in (args.run_dir, args.optimum_dir):
        if not Path(d).is_dir():
            ap.error(f"{d} is not a directory")
    try:
        doc, a_best, rs_best, names = measure(
            args.run_dir, args.optimum_dir, args.horizon, args.sigma, args.copies, args.budget,
            args.search_copies, args.seed, args.nthread, progress=True,
            with_policy=not args.without_policy, term_copies=args.term_copies, cold=args.cold,
            bench_reward=args.bench_reward)
    except (FileNotFoundError, ValueError) as exc:
        ap.error(str(exc).splitlines()[0])
    head = " / ".join(f"{lo:g}-{hi:g}" for lo, hi in doc["bins_deg"])
    sd = doc["policy_sd"]
    print(f"{doc['saccade_set']}: {' / '.join(map(str, doc['n_per_bin']))} saccades in {head} deg")
    print(f"noise: pre-tanh SD {doc['sigma']:.4g}, {doc['copies']} antithetic draws; the "
          f"policy's own SD {sd['min']:.4g} (min) / {sd['median']:.4g} (median) / "
          f"{sd['max']:.4g} (max)")
    print(f"gap {doc['gap']:.5f}; relative gap per bin (%): {_pct(doc['relative_gap'])}")
    print(f"R the optimum loses under noise (%): {_pct(doc['optimum_loss_under_noise'])};"
          f" below the policy on {doc['n_optimum_below_policy_under_noise']} of "
          f"{len(doc['saccades'])}")
    best = ", ".join(f"{k} {v}" for k, v in doc["best_from"].items())
    print(f"gap under noise {doc['gap_under_noise']:.5f}; relative gap per bin (%): "
          f"{_pct(doc['relative_gap_under_noise'])} (best under noise: {best})")
    print(f"price of robustness, R of the optimum less R of the best under noise (%): "
          f"{_pct(doc['price_of_robustness'])}")
    t = doc["terms"] or {}
    if not t:
        return _write(args, doc, a_best, rs_best, names)
    p10, p50, p90 = t["score_optimum_under_noise_p10_p50_p90"]
    print(f"S: optimum {t['score_optimum']:.2f} (under noise, {t['copies']} copies: "
          f"{p10:.2f} / {p50:.2f} / {p90:.2f} at the 10th / 50th / 90th percentile), policy "
          f"{t['score_policy']:.2f}")
    print("  term: optimum [under noise p10, p90] policy; within 20 % of the optimum; within "
          "its noisy range")
    for term, r in t["by_term"].items():
        print(f"  {term}: {_num(r['optimum'])} [{_num(r['optimum_under_noise_p10'])}, "
              f"{_num(r['optimum_under_noise_p90'])}] {_num(r['policy'])}; "
              f"{'yes' if r['agree'] else 'no'}; "
              f"{'yes' if r['within_optimum_under_noise'] else 'no'}")
    return _write(args, doc, a_best, rs_best, names)


def _write(args, doc: dict, a_best, rs_best, names) -> int:
    if args.out:
        out = Path(args.out)
        write_actions(out, names, a_best, rs_best)  # makes the folder
        write_json(out / OUT_FILE, doc)
        print(f"wrote {out / OUT_FILE} and {out / 'optimum.npz'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
