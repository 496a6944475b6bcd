"""Saccades per second: a naive per-step Python loop, the batched rollout, and raw MuJoCo.

One saccade is the env's: ``horizon_s = 0.8`` at 1 ms, 800 steps on 801 samples. Timed:

(a) naive: :class:`eyesim.plant.Plant`, ``set_motors`` + ``step`` once per sample in Python,
    reading orientation, velocity and string tensions each sample (a few saccades only);
(b) batched, ``nthread=1``: :meth:`SaccadeTask.step` on a batch (pulse-step commands,
    ``BatchRollout.simulate``, metrics and the five-term reward), the env's whole step;
(c) the same with ``os.cpu_count()`` threads;
(d) raw: ``mujoco.rollout`` of the same model, same batch and step count, constant mocap
    controls, nothing else (the limit; steps/s over 801 steps per saccade), at 1 and all threads.

Each figure is the best of ``--repeats`` after one warm-up run (batched and raw runs
interleaved). Ratios printed: batched/raw at
the same thread count (target >= 0.8) and batched/naive (target >= 10).

    python -m bench.rollout [--batch 256] [--naive 4] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import mujoco.rollout
import numpy as np

from bench import count, positive
from eyesim.env import SaccadeConfig, SaccadeTask
from eyesim.plant import Plant, describe, load_model

TARGET_RAW = 0.8  # batched / raw
TARGET_NAIVE = 10.0  # batched / naive


def best_rates(fns: dict, n_items: int, repeats: int) -> dict[str, tuple[float, float]]:
    """(best, worst) items per second of each ``fn()`` over ``repeats`` timed runs.

    Each function is warmed up once; the timed runs are interleaved (a, b, c, a, b, c, ...) so
    that load from other jobs on a shared machine hits the compared figures alike.
    """
    for fn in fns.values():
        fn()
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: (n_items / min(ts), n_items / max(ts)) for name, ts in times.items()}


def workload(task: SaccadeTask, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Random actions and goals from primary position (the first saccade of a chain)."""
    rng = np.random.default_rng(seed)
    return {
        "action": rng.uniform(-1.0, 1.0, (n, 9)),
        "quat0": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        "omega0": np.zeros((n, 3)),
        "u0_deg": np.zeros((n, 3)),
        "goal_deg": rng.uniform(-40.0, 40.0, (n, 2)),
    }


def naive_loop(plant: Plant, u: np.ndarray) -> list[np.ndarray]:
    """Per-sample Python loop over saccades ``u`` (N, T+1, 3) rad; returns quaternion traces."""
    out = []
    for cmd in u:
        plant.reset()
        quat = np.empty((len(cmd), 4))
        omega = np.empty((len(cmd), 3))
        tension = np.empty((len(cmd), 6))
        for k, u_k in enumerate(cmd):
            plant.set_motors(u_k)
            quat[k], omega[k], tension[k] = plant.quat, plant.omega, plant.tensions
            plant.step()
        out.append(quat)
    return out


def raw_rollout(model, nthread: int, n: int, steps: int):
    """A closure running ``mujoco.rollout`` on ``n`` saccades of ``steps`` constant controls."""
    pool = mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0)
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros((n, mujoco.mj_stateSize(model, spec)))
    data = mujoco.MjData(model)
    mujoco.mj_getState(model, data, state0[0], spec)
    state0[:] = state0[0]
    plant = describe(model)
    u = np.radians(np.random.default_rng(1).uniform(-10.0, 10.0, (n, plant.n_motors)))
    control = np.repeat(plant.controls(u).reshape(n, 1, -1), steps, axis=1)
    ctrl_spec = plant.control_spec

    def run():
        pool.rollout(model, datas, state0, control, control_spec=ctrl_spec, nstep=steps)

    return run, pool


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=count(1), default=256, help="saccades per batched call")
    p.add_argument("--naive", type=count(1), default=4, help="saccades of the naive loop")
    p.add_argument("--repeats", type=count(1), default=3, help="timed runs (best is kept)")
    p.add_argument("--horizon", type=positive, default=0.8, help="simulated time per saccade, s")
    args = p.parse_args(argv)

    n_all = os.cpu_count() or 1
    model = load_model()
    cfg = SaccadeConfig(horizon_s=args.horizon, nthread=1)
    task1 = SaccadeTask(cfg)
    task_all = SaccadeTask(SaccadeConfig(horizon_s=args.horizon, nthread=n_all))
    samples = task1.steps + 1
    work = workload(task1, args.batch)
    print(f"mujoco {mujoco.__version__}, {n_all} cores (os.cpu_count), batch {args.batch}, "
          f"{task1.steps} steps ({samples} samples, dt {task1.dt * 1e3:g} ms) per saccade, "
          f"best of {args.repeats}")

    # (a) naive per-step loop on a few saccades
    params, _ = task1.action_to_params(work["action"][: args.naive])
    u_naive = task1.commands(work["u0_deg"][: args.naive], params["B"], params["D"], params["k"])
    plant = Plant(model)
    naive, naive_lo = best_rates({"naive": lambda: naive_loop(plant, u_naive)}, args.naive,
                                 args.repeats)["naive"]

    # (b), (c) batched task step; and its simulate-only part
    def batched(task):
        return lambda: task.step(work["action"], work["quat0"], work["omega0"],
                                 work["u0_deg"], work["goal_deg"])

    params_b, _ = task1.action_to_params(work["action"])
    u_b = task1.commands(work["u0_deg"], params_b["B"], params_b["D"], params_b["k"])

    def simulate_only(task):
        return lambda: task.rollout.simulate(u_b, work["quat0"], work["omega0"])

    rows = []
    ratios = []
    for label, nthread, task in (("1 thread", 1, task1), (f"{n_all} threads", n_all, task_all)):
        run, pool = raw_rollout(model, nthread, args.batch, samples)
        rates = best_rates(
            {"batched": batched(task), "simulate": simulate_only(task), "raw": run},
            args.batch, args.repeats,
        )
        pool.close()
        (b, b_lo), (s, s_lo), (r, r_lo) = rates["batched"], rates["simulate"], rates["raw"]
        rows += [
            (f"(b/c) batched step, {label}", b, b_lo),
            (f"      simulate only, {label}", s, s_lo),
            (f"(d)   raw mujoco.rollout, {label}", r, r_lo),
        ]
        ratios.append((label, b / r, b / naive))
        if n_all == 1:
            break
    task1.rollout.close()
    task_all.rollout.close()

    print(f"\n{'':38s}{'saccades/s':>12s}{'worst run':>12s}{'steps/s':>14s}")
    for name, best, worst in [("(a)   naive per-step loop", naive, naive_lo), *rows]:
        print(f"{name:38s}{best:12.1f}{worst:12.1f}{best * samples:14.3g}")
    print()
    for label, vs_raw, vs_naive in ratios:
        ok_raw = "ok" if vs_raw >= TARGET_RAW else "BELOW TARGET"
        ok_naive = "ok" if vs_naive >= TARGET_NAIVE else "BELOW TARGET"
        print(f"{label:12s} batched/raw {vs_raw:5.2f} (target >= {TARGET_RAW}, {ok_raw}); "
              f"batched/naive {vs_naive:6.1f}x (target >= {TARGET_NAIVE:g}x, {ok_naive})")


if __name__ == "__main__":
    main()
