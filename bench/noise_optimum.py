"""The cost of motor noise (eyesim/noise.py): what it costs to compute and what it does.

``estimate``: the ``endpoint_variance`` estimators on random pulse-steps from primary
(uniform actions, the kind CMA-ES and early training try): time per saccade of the plain
task, of ``noise_method=linear``, of ``static`` and of ``mc`` with K copies (interleaved in
one process), and each estimate's relative error against K = ``--ref-copies`` noisy copies.

``optimum``: the CMA-ES optimum (eyesim/optimal.py) of the Fig. 11 saccades (20 deg
horizontal, vertical -20..20 deg) and 5/10/20/40 deg horizontal and vertical saccades from
primary, under the paper's weights and with ``endpoint_variance`` at the given weights: the
Fig. 11 cross-coupling, the main sequence (Vmax, C), small saccades' peak speeds, the
obliques' straightness, Listing's plane, accuracy and the endpoint SD. One markdown row per
weight (docs/noise.md).

    python -m bench.noise_optimum estimate [--saccades 24] [--ref-copies 1024]
    python -m bench.noise_optimum optimum [--weights 0 0.0305 0.3 3] [--budget 800]
        [--amplitudes 5 10 20 40] [--save opt.npz] [--x0 opt.npz]
    python -m bench.noise_optimum fitted [--preset human] [--weights 0 0.0305 0.3 3]
        [--budget 4000] [--refine 600] [--method static] [--save DIR] [HYDRA OVERRIDES ...]

``fitted``: the cost added to a fitted reward (``conf/reward/<preset>.yaml``, the winner of
``make fit``), scored as the fit scores a weighting (``agents.fit``): the CMA-ES optimum of
the fit's figure set (``eyesim.fit.figure_set``, 30 saccades, 1.6 s) and its human-likeness
score S term by term, plus the held-out peak velocities (``eyesim.fit.HOPF_2018``). The
preset's own optimum first (cold, ``--budget``), then every weight (0 included) refined from
it with ``--refine`` evaluations a saccade and the fit's warm step size, so that the rows
differ by their reward, not by where the search began.

``best``: the per-saccade best (a settled command first, then the higher reward: as
``eyesim.fit.warm_start`` and ``eyesim.fit.best_of`` rank) of the optima that several
``fitted --save DIR`` runs (other ``--seed``) wrote for one weight, each search's S and the S of
their best, as ``agents.fit confirm=... searches=N`` scores it (docs/fit.md, "How firm is one
search's S"); ``--out`` writes it as ``optimum.npz``, the reference of ``agents.fit policy=RUN
against=OUT``.

    python -m bench.noise_optimum best --preset human DIR [DIR ...] [--weight 0] [--out OUT]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from tqdm import tqdm

from eyesim import analysis, noise, optimal, reward, testsets
from eyesim.env import SaccadeConfig, SaccadeTask
from eyesim.trajectory import Trajectory


def _num(x, fmt: str = ".3g") -> str:
    """A score value for a table or a line: ``n/a`` where the term could not be measured."""
    return "n/a" if x is None else format(x, fmt)


def _task(horizon_s: float, nthread: int | None, weight: float | None = None,
          **noise_keys) -> SaccadeTask:
    extra = {} if weight is None else {noise.NAME: weight}
    w = reward.RewardWeights(extra=extra, **noise_keys)
    return SaccadeTask(SaccadeConfig(weights=w, horizon_s=horizon_s, nthread=nthread))


def estimate(args) -> None:
    rng = np.random.default_rng(args.seed)
    n = args.saccades
    actions = rng.uniform(-1, 1, (n, 9))
    goals = rng.uniform(-20, 20, (n, 2))  # the goal does not enter the variance
    q0, om = np.tile([1.0, 0, 0, 0], (n, 1)), np.zeros((n, 3))

    def run(task):
        u0 = np.tile(task.primary_deg, (n, 1))
        t0 = time.perf_counter()
        res = task.step(actions, q0, om, u0, goals)
        return res, time.perf_counter() - t0

    kinds = [("plain", None, {}), ("linear", 1.0, {"noise_method": "linear"}),
             ("static", 1.0, {"noise_method": "static"})]
    kinds += [(f"mc K={k}", 1.0, {"noise_method": "mc", "noise_copies": k})
              for k in args.copies]
    tasks = {name: _task(args.horizon, args.nthread, w, **kw) for name, w, kw in kinds}
    times: dict[str, list[float]] = {name: [] for name in tasks}
    for _ in tqdm(range(args.repeats), desc="timing", disable=not args.progress):
        for name, task in tasks.items():  # interleaved: the machine's load hits all alike
            times[name].append(run(task)[1])
    ref_task = _task(args.horizon, args.nthread, 1.0, noise_method="mc",
                     noise_copies=args.ref_copies, noise_seed=10_000)
    res, _ = run(ref_task)
    ref = res.costs[noise.NAME]
    ok = ~res.diverged & (ref > 0)
    print(f"{n} random pulse-steps from primary (seed {args.seed}), horizon {args.horizon} s, "
          f"{int(ok.sum())} usable (moved, not diverged); reference: K = {args.ref_copies} "
          f"copies (its own relative SD <= {np.sqrt(2 / (args.ref_copies - 1)):.3f}); median "
          f"endpoint SD of the reference {np.median(np.sqrt(ref[ok])):.2f} deg")
    plain = np.median(times["plain"]) / n
    print("| estimate | ms per saccade | x plain | relative error: median | 90th pct | max |")
    print("|---|---|---|---|---|---|")
    for name, w, kw in kinds:
        per = np.median(times[name]) / n
        if w is None:
            print(f"| plain task (no noise term) | {1000 * per:.1f} | 1.0 | | | |")
            continue
        deterministic = kw["noise_method"] in ("linear", "static")
        seeds = [0] if deterministic else range(args.seeds)
        errs = []
        for s in seeds:
            est, _ = run(_task(args.horizon, args.nthread, 1.0, **kw, noise_seed=s))
            errs.append(np.abs(est.costs[noise.NAME][ok] / ref[ok] - 1))
        e = np.concatenate(errs)
        label = name if deterministic else f"{name} ({args.seeds} seeds)"
        print(f"| {label} | {1000 * per:.1f} | {per / plain:.1f} | {np.median(e):.3f} | "
              f"{np.quantile(e, 0.9):.3f} | {e.max():.3f} |")


def _saccade_set(amplitudes=(5.0, 10.0, 20.0, 40.0)) -> tuple[np.ndarray, dict]:
    """Goals (r_y, r_z) deg: Fig. 11 (vertical -20..20, 20 left), then horizontal and vertical
    saccades of ``amplitudes`` (20 among them: Fig. 11's vertical 0 is the horizontal one)."""
    fig11 = testsets.fig11_goals(20.0, np.array([-20.0, -10.0, 0.0, 10.0, 20.0]))
    amps = np.asarray(amplitudes, float)
    other = amps[amps != 20.0]
    h = np.stack([np.zeros(len(other)), other], axis=1)
    v = np.stack([amps, np.zeros(len(amps))], axis=1)
    goals = np.concatenate([fig11, h, v])
    h_idx = [5 + list(other).index(a) if a != 20.0 else 2 for a in amps]
    idx = {"fig11": np.arange(5), "h": np.array(h_idx), "amps": amps,
           "v": np.arange(5 + len(other), len(goals)), "oblique": np.array([0, 1, 3, 4])}
    return goals, idx


def optimum(args) -> None:
    goals, idx = _saccade_set(args.amplitudes)
    x0 = None
    if args.x0:
        start = np.load(args.x0)
        if start["goals"].shape != goals.shape or not np.allclose(start["goals"], goals):
            print(f"error: --x0 {args.x0} holds other goals", file=sys.stderr)
            raise SystemExit(2)
        x0 = list(start["actions"][0])
    saved = {}
    print(f"CMA-ES budget {args.budget} (popsize {args.popsize}, sigma0 {args.sigma0}, "
          f"{args.restarts} IPOP "
          f"restarts, from {args.x0 or 'the centre of the box'}), horizon {args.horizon} s, "
          f"{len(goals)} saccades from primary; noise: eyesim.noise.MotorNoise defaults "
          f"({noise.MotorNoise()})")
    print("| endpoint_variance weight | relative horizontal peak speed (cos asks 0.71, 0.89, "
          "1, 0.89, 0.71) | RMS to cos / to 1 | peak speed v5, v10, h5 (deg/s) | main "
          "sequence Vmax (deg/s), C (deg) | duration h5, h10, h20, h40 (ms) | obliques' "
          "curvature | Listing SD (deg) | endpoint SD h20, v20 (deg) | max accuracy error "
          "(deg) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    cfg = optimal.CMAConfig(budget=args.budget, popsize=args.popsize, restarts=args.restarts,
                            sigma0=args.sigma0, seed=args.seed)
    for wgt in args.weights:
        task = _task(args.horizon, args.nthread, wgt if wgt > 0 else None)
        starts = [(np.array([1.0, 0, 0, 0]), np.zeros(3), task.primary_deg, g) for g in goals]
        t0 = time.perf_counter()
        opts = optimal.optimise_many(task, starts, cfg, x0=x0,
                                     seeds=[[args.seed, i] for i in range(len(goals))])
        wall = time.perf_counter() - t0
        traj = Trajectory.concatenate([o.result.trajectory for o in opts])
        met = {k: np.array([o.metrics[k] for o in opts]) for k in opts[0].metrics}
        # the endpoint SD of every optimum under the default noise (also where wgt = 0)
        judge = _task(args.horizon, args.nthread, 1.0)
        act = np.array([o.action for o in opts])
        n = len(goals)
        judged = judge.step(act, np.tile([1.0, 0, 0, 0], (n, 1)), np.zeros((n, 3)),
                            np.tile(judge.primary_deg, (n, 1)), goals)
        sd = np.sqrt(judged.costs[noise.NAME])
        cc = optimal.coupling(traj[idx["fig11"]], goals[idx["fig11"]], 20.0)
        props = optimal.saccade_properties(traj, met["amplitude_deg"],
                                           met["peak_velocity_deg_s"])
        ms = props["main_sequence"]
        saved[wgt] = act
        if args.save:
            np.savez(args.save, goals=goals, weights=np.array(list(saved)),
                     actions=np.array(list(saved.values())))
        pk = met["peak_velocity_deg_s"]
        dur = 1000 * met["settling_time_s"]
        curv = analysis.straightness(traj[idx["oblique"]])
        err = met["accuracy_error_deg"] if "accuracy_error_deg" in met else np.full(n, np.nan)
        rel = ", ".join(f"{x:.2f}" for x in cc["relative"])
        label = "0 (paper)" if wgt == 0 else f"{wgt:g}"
        print(f"| {label} | {rel} | {cc['rms_to_cos']:.3f} / {cc['rms_to_one']:.3f} | "
              f"{', '.join(f'{pk[i]:.0f}' for i in idx['v'][:2])}, {pk[idx['h'][0]]:.0f} | "
              f"{ms['vmax']:.0f}, {ms['c']:.1f} | "
              f"{', '.join(f'{x:.0f}' for x in dur[idx['h']])} | {np.mean(curv):.3f} | "
              f"{props['listing']['rx_sd_deg']:.2f} | {sd[idx['h'][2]]:.2f}, "
              f"{sd[idx['v'][2]]:.2f} | {np.nanmax(err):.2f} |", flush=True)
        print(f"  (weight {wgt:g}: {wall:.0f} s; v durations "
              f"{', '.join(f'{x:.0f}' for x in dur[idx['v']])} ms; mean reward "
              f"{np.mean([o.reward for o in opts]):.4f})", file=sys.stderr, flush=True)
        task.rollout.close()
        judge.rollout.close()


def fitted(args) -> None:
    from dataclasses import replace as dc_replace
    from pathlib import Path

    from agents.fit import compose_fit
    from eyesim import fit

    def config(weight: float):
        over = [f"reward={args.preset}", f"++reward.noise_method={args.method}",
                *args.overrides]
        # always set, 0 included: a preset fitted with the cost has its own weight of it (a
        # zero weight adds exactly 0 to the reward, so the optimum is the one without it)
        over.append(f"++reward.extra.{noise.NAME}={weight}")
        env_cfg, fc = compose_fit(over)
        return dc_replace(env_cfg, nthread=args.nthread), fc

    def solve(weight, budget, x0, held_x0, seed):
        """The figure set's and the held-out set's optima under ``weight``, from ``x0`` and
        ``held_x0`` (None: cold), and the figure set's score."""
        env_cfg, fc = config(weight)
        task = SaccadeTask(env_cfg)
        try:
            figs = fit.figure_set(task)
            search = fit.FitSearch(cma=optimal.CMAConfig(budget=budget, popsize=fc.popsize,
                                                         sigma0=fc.sigma0,
                                                         restarts=fc.restarts, seed=seed),
                                   warm_sigma0=fc.warm_sigma0)
            opts = fit.optimum(task, figs, search, x0=x0, seed=seed)
            score = fit.optimum_score(task, figs, opts)
            held = fit.held_out_set(task)
            hopt = fit.optimum(task, held, search, x0=held_x0, seed=seed + 1)
            score["held_out"] = fit.held_out(held, [o.metrics["peak_velocity_deg_s"]
                                                    for o in hopt])
            judge = SaccadeTask(config(1.0)[0])
            act = np.array([o.action for o in opts])
            res = judge.step(act, figs.quat0, figs.omega0, figs.u0_deg, figs.goal_deg)
            judge.rollout.close()
            score["endpoint_sd"] = np.sqrt(res.costs[noise.NAME])
            score["names"] = list(figs.names)
            return act, np.array([o.action for o in hopt]), score
        finally:
            task.rollout.close()

    t0 = time.perf_counter()
    base, base_held, s0 = solve(0.0, args.budget, None, None, args.seed)
    print(f"reward={args.preset} {' '.join(args.overrides)}: its own optimum, cold, budget "
          f"{args.budget}: S {s0['human_likeness']['score']:.2f}, mean reward "
          f"{s0['reward_mean']:.4f} ({time.perf_counter() - t0:.0f} s); each row below refined "
          f"from it, budget {args.refine}; noise_method={args.method}, "
          f"{noise.MotorNoise(method=args.method)}", flush=True)
    print("| endpoint_variance weight | S | terms outside the band | Vmax (deg/s) | C (deg) | "
          "d (ms/deg) | skewness small | cross-coupling RMS to cos / to 1 | Listing SD (deg) | "
          "transient torsion p95 (deg) | held out within 2 SD (z: h5, h15, h30, v5, v10, v20) "
          "| endpoint SD median, max (deg) | mean reward |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = {}
    for wgt in args.weights:
        t1 = time.perf_counter()
        act, _, sc = solve(wgt, args.refine, base, base_held, args.seed + 10)
        hl = sc["human_likeness"]
        v = hl["values"]
        outside = [k for k in hl["terms"] if hl["terms"][k] > 0]
        cc = sc["cross_coupling"]
        held = sc["held_out"]
        z = ", ".join(f"{h['z']:+.1f}" for h in held)
        sd = sc["endpoint_sd"]
        print(f"| {wgt:g} | {hl['score']:.2f} | {len(outside)}: {', '.join(outside)} | "
              f"{_num(v['vmax_deg_s'], '.0f')} | {_num(v['c_deg'], '.1f')} | "
              f"{_num(v['d_ms_per_deg'], '.2f')} | {_num(v['skewness_small'], '.2f')} | "
              f"{cc['rms_to_cos']:.3f} / {cc['rms_to_one']:.3f} | "
              f"{_num(v['listing_thickness_deg'], '.2f')} | "
              f"{_num(v['transient_torsion_deg'], '.1f')} | "
              f"{sum(h['within_2sd'] for h in held)} of {len(held)} ({z}) | "
              f"{np.median(sd):.2f}, {sd.max():.2f} | {sc['reward_mean']:.4f} |", flush=True)
        print(f"  (weight {wgt:g}: {time.perf_counter() - t1:.0f} s)", file=sys.stderr,
              flush=True)
        rows[wgt] = {"score": hl["score"], "terms": hl["terms"], "values": v,
                     "held_out": held, "cross_coupling": cc, "endpoint_sd": sd.tolist()}
        if args.save:
            out = Path(args.save)
            out.mkdir(parents=True, exist_ok=True)
            np.savez(out / f"optimum_w{wgt:g}.npz", names=np.array(sc["names"]), actions=act)
    if args.save:
        from eyesim.jsonio import write_json
        write_json(Path(args.save) / "fitted.json", {"preset": args.preset, "rows": {
            f"{k:g}": r for k, r in rows.items()}, "base_score": s0["human_likeness"]}, indent=1)


def best(args) -> None:
    from dataclasses import replace as dc_replace
    from pathlib import Path

    from agents.fit import compose_fit
    from eyesim import fit

    env_cfg, _ = compose_fit([f"reward={args.preset}", *args.overrides])
    task = SaccadeTask(dc_replace(env_cfg, nthread=args.nthread))
    try:
        figs = fit.figure_set(task)
        cands = []
        for d in args.dirs:
            path = Path(d) / f"optimum_w{args.weight:g}.npz"
            if not path.is_file():
                raise SystemExit(f"error: {path}: no such file (written by fitted --save {d})")
            with np.load(path) as z:
                names = [str(n) for n in z["names"]]
                if sorted(names) != sorted(figs.names):
                    raise SystemExit(f"error: {path} holds another saccade set than the "
                                     "figure set")
                cands.append(z["actions"][[names.index(n) for n in figs.names]])

        def score(actions):
            res = figs.step(task, actions)
            return res, fit.result_score(task, figs, res)["human_likeness"]

        each = []
        for d, a in zip(args.dirs, cands, strict=True):
            res, hl = score(a)
            each.append(hl)
            print(f"{d}: S {hl['score']:.2f}, mean reward {res.reward.mean():.4f}")
        act = fit.warm_start(task, figs, np.stack(cands))
        res, hl = score(act)
    finally:
        task.rollout.close()
    outside = ", ".join(f"{k} {v:.2f}" for k, v in hl["terms"].items() if v > 0)
    print(f"per-saccade best of {len(cands)}: S {hl['score']:.2f}, mean reward "
          f"{res.reward.mean():.4f}; outside the band: {outside or 'none'}")
    # each search against the best, term by term, by the test a policy is held to
    # (agents.fit.terms_agree): how far one more search of the same reward moves each term
    from agents.fit import TERM_TOLERANCE, terms_agree

    for d, h in zip(args.dirs, each, strict=True):
        agree = terms_agree(h, hl)
        differ = ", ".join(f"{t} {_num(h['values'][t])} (best {_num(hl['values'][t])})"
                           for t, ok in agree.items() if not ok)
        print(f"{d} against the best: {sum(agree.values())} of {len(agree)} terms within "
              f"{TERM_TOLERANCE:.0%}; differ: {differ or 'none'}")
    if args.out:
        from agents.fit import write_actions

        print(f"wrote {write_actions(Path(args.out), figs.names, act, res.reward)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("estimate", help="cost and error of the estimators")
    e.add_argument("--saccades", type=int, default=24)
    e.add_argument("--copies", type=int, nargs="+", default=[4, 8, 16, 32, 64])
    e.add_argument("--seeds", type=int, default=4, help="noise seeds per K")
    e.add_argument("--ref-copies", type=int, default=1024)
    e.add_argument("--repeats", type=int, default=3, help="timing repeats (median)")
    e.add_argument("--horizon", type=float, default=0.8, help="s")
    o = sub.add_parser("optimum", help="the optimum's properties with and without the cost")
    o.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.0305, 0.3, 3.0])
    o.add_argument("--budget", type=int, default=800)
    o.add_argument("--popsize", type=int, default=12)
    o.add_argument("--restarts", type=int, default=2)
    o.add_argument("--sigma0", type=float, default=optimal.CMAConfig.sigma0,
                   help="initial step (action units)")
    o.add_argument("--horizon", type=float, default=1.6, help="s")
    o.add_argument("--amplitudes", type=float, nargs="+", default=[5.0, 10.0, 20.0, 40.0],
                   help="horizontal and vertical saccades from primary, deg")
    o.add_argument("--save", default="", help="write the optimum actions to this .npz")
    o.add_argument("--x0", default="", help="start CMA-ES at the first row of a --save file")
    f = sub.add_parser("fitted", help="the cost added to a fitted reward, scored as the fit does")
    f.add_argument("--preset", default="human", help="conf/reward/<preset>.yaml")
    f.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.0305, 0.3, 3.0])
    f.add_argument("--budget", type=int, default=optimal.FULL_BUDGET,
                   help="the preset's own optimum, cold")
    f.add_argument("--refine", type=int, default=600, help="each weight, from that optimum")
    f.add_argument("--method", default="static", choices=list(noise.METHODS))
    f.add_argument("--save", default="", help="folder for fitted.json and the optima")
    f.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. plant=eye3v")
    b = sub.add_parser("best", help="the per-saccade best of several fitted --save folders")
    b.add_argument("--preset", default="human", help="conf/reward/<preset>.yaml")
    b.add_argument("--weight", type=float, default=0.0, help="whose optimum_w<weight>.npz")
    b.add_argument("--out", default="", help="folder for the best as optimum.npz")
    b.add_argument("dirs", nargs="+", help="fitted --save folders (one per seed)")
    b.add_argument("--override", dest="overrides", action="append", default=[],
                   help="a Hydra override, e.g. plant=eye3v (repeatable)")
    b.add_argument("--nthread", type=int, default=None)
    for p in (e, o, f):
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--nthread", type=int, default=None)
        p.add_argument("--no-progress", dest="progress", action="store_false")
    args = ap.parse_args(argv)
    for name, low in (("saccades", 1), ("ref_copies", 2), ("budget", 1), ("repeats", 1),
                      ("seeds", 1)):
        if getattr(args, name, low) < low:
            print(f"error: --{name.replace('_', '-')} must be >= {low}, got "
                  f"{getattr(args, name)}", file=sys.stderr)
            return 2
    if args.cmd == "estimate" and min(args.copies) < 2:
        print("error: --copies must be >= 2", file=sys.stderr)
        return 2
    {"estimate": estimate, "optimum": optimum, "fitted": fitted, "best": best}[args.cmd](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
