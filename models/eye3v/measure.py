"""The measured figures of models/eye3v/README.md, for eye3 and eye3v side by side.

    .venv/bin/python models/eye3v/measure.py

About 1 min of CPU on one core. Prints: the linearised stiffness and damping at primary and
their ratio b/K; the step-response time constants of :func:`eyesim.fit.step_time_constants`;
the static equilibria (:func:`eyesim.fit.equilibrium_motors`) of both plants at a few gazes;
and the cost and the outcome of the Fig. 11 saccades (0.8 s, one thread) with a goal-reaching
default action and with random actions (:func:`fig11_actions`).
"""

from __future__ import annotations

import time
from dataclasses import replace

import mujoco
import numpy as np

from eyesim import fit, rotations
from eyesim.env import SaccadeConfig, SaccadeTask
from eyesim.plant import model_file

PLANTS = ("eye3", "eye3v")
#: gazes (r_x, r_y, r_z) deg whose equilibrium motors both plants must share
GAZES_DEG = ((0.0, 0.0, 20.0), (0.0, -20.0, 0.0), (0.0, 15.0, -25.0), (2.0, 10.0, 10.0))


def linearised(plant: str, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness K and damping B (3, 3) at primary, body axes (torsion x, vertical y,
    horizontal z): K by central differences of MuJoCo's spring force, B = joint damping +
    J^T diag(tendon damping) J."""
    m = mujoco.MjModel.from_xml_path(str(model_file(plant)))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    jac = np.array(d.ten_J).reshape(m.ntendon, m.nv)
    damping = np.diag(m.dof_damping) + jac.T @ np.diag(m.tendon_damping) @ jac
    stiffness = np.zeros((3, 3))
    for i in range(3):
        for s in (1.0, -1.0):
            dd = mujoco.MjData(m)
            v = np.zeros(3)
            v[i] = s * h
            mujoco.mj_integratePos(m, dd.qpos, v, 1.0)
            mujoco.mj_forward(m, dd)
            stiffness[:, i] -= s * dd.qfrc_spring / (2 * h)
    return stiffness, damping


def fig11_actions(task: SaccadeTask, n_random: int, seed: int = 0):
    """The Fig. 11 saccades and their actions: the goal-reaching default (B and k at the middle
    of their ranges, action 0; D the motors that hold the goal on Listing's plane,
    :func:`eyesim.fit.listing_starts`) and ``n_random`` uniform random actions per saccade."""
    s = fit.figure_set(task, primary_goals=(), eccentric=())
    d_deg, _ = fit.listing_starts(task, s.goal_deg)
    params, _ = task.action_to_params(np.zeros((len(d_deg), task.act_dim)))
    default = task.params_to_action(params["B"], d_deg, params["k"])
    rng = np.random.default_rng(seed)
    random = rng.uniform(-1.0, 1.0, (len(d_deg) * n_random, task.act_dim))
    return s, default, random


def step_seconds(tasks: dict, saccades, action: np.ndarray, repeats: int) -> dict:
    """Seconds per ``task.step`` of ``action`` on ``saccades`` (each row repeated to the
    action's length), the plants interleaved; median and min over ``repeats``; and the last
    result per plant."""
    reps = len(action) // len(saccades.names)
    args = tuple(np.repeat(a, reps, axis=0) for a in
                 (saccades.quat0, saccades.omega0, saccades.u0_deg, saccades.goal_deg))
    times = {p: [] for p in tasks}
    results = {p: task.step(action, *args) for p, task in tasks.items()}  # warm-up
    for _ in range(repeats):
        for p, task in tasks.items():
            t0 = time.perf_counter()
            results[p] = task.step(action, *args)
            times[p].append(time.perf_counter() - t0)
    return {p: (float(np.median(t)), float(np.min(t)), results[p]) for p, t in times.items()}


def main() -> None:
    cfg = replace(SaccadeConfig(), horizon_s=0.8, nthread=1)
    tasks = {p: SaccadeTask(replace(cfg, plant=p)) for p in PLANTS}
    for p, task in tasks.items():
        opt = task.rollout.model.opt
        print(f"{p}: timestep {opt.timestep} s, integrator "
              f"{mujoco.mjtIntegrator(opt.integrator).name}, tendon damping "
              f"{task.rollout.model.tendon_damping.tolist()} N s/m")
    print("\nlinearised at primary (torsion, vertical, horizontal)")
    for p in PLANTS:
        k, b = linearised(p)
        print(f"  {p}: K diag {np.round(np.diag(k), 4).tolist()} N m/rad, B diag "
              f"{np.round(np.diag(b), 4).tolist()} N m s/rad, off-diagonal |B| "
              f"{np.abs(b - np.diag(np.diag(b))).max():.1e}, b/K "
              f"{np.round(np.diag(b) / np.diag(k) * 1e3, 1).tolist()} ms")
    print("\nstep_time_constants (5 deg steps from primary), s")
    for p, task in tasks.items():
        print(f"  {p}: {fit.step_time_constants(task)}")
    print("\nequilibrium_motors (r_x, r_y, r_z) deg -> (u_H, u_R, u_L) deg")
    sol = {p: fit.equilibrium_motors(task, GAZES_DEG) for p, task in tasks.items()}
    for i, g in enumerate(GAZES_DEG):
        print(f"  {g}: " + "; ".join(f"{p} {np.round(sol[p][0][i], 4).tolist()}" for p in PLANTS))
    du = np.abs(sol["eye3"][0] - sol["eye3v"][0]).max()
    dr = np.abs(np.degrees(rotations.quat_to_rotvec(sol["eye3"][1]))
                - np.degrees(rotations.quat_to_rotvec(sol["eye3v"][1]))).max()
    print(f"  largest difference: motors {du:.2e} deg, settled orientation {dr:.2e} deg")
    print("\nFig. 11 saccades (20 deg left, -20..20 deg vertical), 0.8 s, one thread")
    saccades, default, random = fig11_actions(tasks["eye3"], n_random=40)
    for label, action, repeats in (("default action", default, 100),
                                   ("200 random actions", random, 5)):
        timing = step_seconds(tasks, saccades, action, repeats)
        for p, (median, fastest, res) in timing.items():
            m = res.metrics
            print(f"  {p}, {label}: task.step median {median * 1e3:.1f} ms (min "
                  f"{fastest * 1e3:.1f} ms); diverged {int(res.diverged.sum())}; "
                  f"largest speed {np.nanmax(m['peak_velocity_deg_s']):.0f} deg/s")
            if len(action) == len(saccades.names):
                print(f"    peak velocity {np.round(m['peak_velocity_deg_s']).tolist()} deg/s; "
                      f"settling time {np.round(m['settling_time_s'], 3).tolist()} s; "
                      f"accuracy error {np.round(m['accuracy_error_deg'], 2).tolist()} deg")
        print(f"  eye3v / eye3 time: {timing['eye3v'][0] / timing['eye3'][0]:.2f} (median), "
              f"{timing['eye3v'][1] / timing['eye3'][1]:.2f} (min)")
    for task in tasks.values():
        task.rollout.close()


if __name__ == "__main__":
    main()
