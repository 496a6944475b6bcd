"""Why a trained policy stops short of its optimum: what its critic says off its own actions.

For a training run and a folder holding the fit's figure-set optimum (``optimum.npz``, as
``agents.fit confirm=`` or ``bench.noise_optimum best --out`` write it), on the figure set
(``eyesim.fit.figure_set``) at ``--horizon`` s, per amplitude bin:

1. **the line**: the true critic target -log(cost + train.reward_eps) and the critics' view
   (the min of the twins) at ``--points`` actions on the straight line from the policy's
   action to the optimum's, each less its value at the policy's action. A critic that knew
   the reward would rise with the truth; a critic that knows only where the policy acts
   falls away from it;
2. **the ascent**: ``--steps`` Adam steps of the action itself up the critics' min (in the
   pre-tanh action, from the policy's), the true gap to the optimum per bin every
   ``--every`` steps. If the actor had not yet taken all its critic offers, the gap would
   shrink; if the gap grows, the actor is at its critic's best and the critic is what
   stands between it and the optimum.

    python -m bench.critic_probe RUN_DIR OPTIMUM_DIR [--points 6] [--steps 100] [--lr 0.01]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from agents.fit import FitConfig, load_optima
from agents.runs import load_run
from agents.sac import _frozen
from eyesim import fit
from eyesim.env import SaccadeTask
from eyesim.optimal import amplitude_bins, amplitude_masks


def _bins(amp: np.ndarray, values: np.ndarray) -> list[float]:
    """Mean of ``values`` over the saccades in each amplitude bin (NaN where none is)."""
    return [float(np.mean(values[m])) if m.any() else float("nan")
            for _, _, m in amplitude_masks(amp)]


def probe(run_dir, optimum_dir, horizon_s: float = FitConfig.horizon_s, points: int = 6,
          steps: int = 100, lr: float = 0.01, every: int = 25) -> dict:
    """The line and the ascent (module docstring) as a dict of per-bin lists."""
    run = load_run(run_dir)
    agent, eps = run.agent, float(run.cfg.train.reward_eps)
    task = SaccadeTask(replace(run.env_config, horizon_s=horizon_s, nthread=None))
    try:
        saccades = fit.figure_set(task)
        a_opt = load_optima(Path(optimum_dir), saccades.names)
        if a_opt is None:
            raise ValueError(f"{optimum_dir} holds no optimum of this figure set")
        obs = saccades.observation(task)
        a_pol = agent.act(obs, deterministic=True)
        amp = np.asarray(saccades.amplitude_deg, dtype=float)
        r_opt = saccades.step(task, a_opt).reward

        def target(r):
            return -np.log(np.maximum(-r, 0.0) + eps)

        line = []
        for t in np.linspace(0.0, 1.0, points):
            a = a_pol + t * (a_opt - a_pol)
            q = np.minimum(*agent.q_values(obs, a))
            line.append((t, target(saccades.step(task, a).reward), q))
        true0, q0 = line[0][1], line[0][2]
        line_rows = [{"t": float(t), "true": _bins(amp, tr - true0), "critic": _bins(amp, q - q0)}
                     for t, tr, q in line]

        o = torch.as_tensor(obs, dtype=torch.float32)
        x = torch.atanh(torch.as_tensor(a_pol).clamp(-0.999999, 0.999999)).requires_grad_(True)
        opt = torch.optim.Adam([x], lr=lr)
        ascent = []
        for it in range(steps + 1):
            if it % every == 0 or it == steps:
                a = a_pol if it == 0 else torch.tanh(x).detach().numpy()  # exact at 0
                r = saccades.step(task, a).reward
                ascent.append({"step": it, "gap": float(np.mean(r_opt - r)),
                               "relative_gap": [b["relative_gap"] for b in
                                                amplitude_bins(amp, r_opt - r, r_opt)]})
            if it == steps:
                break
            sa = torch.cat([o, torch.tanh(x)], dim=-1)
            with _frozen(agent.critic_params):
                q = torch.min(agent.critic_values(agent.critic1(sa))[0],
                              agent.critic_values(agent.critic2(sa))[0])
            opt.zero_grad()
            (-q.sum()).backward()
            opt.step()
    finally:
        task.rollout.close()
    masks = amplitude_masks(amp)
    return {"bins_deg": [[lo, hi] for lo, hi, _ in masks],
            "n_per_bin": [int(np.count_nonzero(m)) for _, _, m in masks],
            "line": line_rows, "ascent": ascent}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("optimum_dir")
    ap.add_argument("--horizon", type=float, default=FitConfig.horizon_s)
    ap.add_argument("--points", type=int, default=6, help="actions on the line, ends included")
    ap.add_argument("--steps", type=int, default=100, help="Adam steps up the critic")
    ap.add_argument("--every", type=int, default=25, help="score the ascent every N steps")
    ap.add_argument("--lr", type=float, default=0.01, help="Adam's rate, pre-tanh action")
    args = ap.parse_args(argv)
    if args.points < 2 or args.steps < 0 or args.every < 1 or not args.lr > 0:
        ap.error("--points >= 2, --steps >= 0, --every >= 1 and --lr > 0")
    for d in (args.run_dir, args.optimum_dir):
        if not Path(d).is_dir():
            ap.error(f"{d} is not a directory")
    try:
        doc = probe(args.run_dir, args.optimum_dir, args.horizon, args.points, args.steps,
                    args.lr, args.every)
    except (FileNotFoundError, ValueError) as exc:
        ap.error(str(exc).splitlines()[0])
    head = " / ".join(f"{lo:g}-{hi:g}" for lo, hi in doc["bins_deg"])
    print(f"figure set: {' / '.join(map(str, doc['n_per_bin']))} saccades in {head} deg")
    print("the line policy -> optimum: change from the policy's action, true target / critic")
    for row in doc["line"]:
        pairs = " | ".join(f"{a:+.3f} / {b:+.3f}" for a, b in zip(row["true"], row["critic"],
                                                                  strict=True))
        print(f"  t = {row['t']:.2f}: {pairs}")
    print("the ascent up the critic: mean gap, relative gap per bin (%)")
    for row in doc["ascent"]:
        rel = " / ".join(f"{100 * g:.1f}" for g in row["relative_gap"])
        print(f"  step {row['step']:4d}: gap {row['gap']:.5f}, {rel}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
