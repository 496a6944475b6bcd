"""Time to write a batch of saccades to a Rerun ``.rrd`` file (target: 1000 x 1000 in < 2 s).

Timed on synthetic trajectories of the right shapes (no simulation): ``--saccades`` saccades
of ``--steps`` steps, with goals and pulses, written by :func:`eyesim.recording.record_saccades`
(column-wise ``send_columns``; scene geometry computed with numpy): the scene and the chain
plots on the ``chain`` timeline, the per-saccade overlay (rotation, speed) on ``time`` and the
main sequence. Baselines, same run:

(a) naive: eye transform, strings, rods and 13 series (no pulses, no colours) logged with one
    ``rr.log`` per step and entity (``set_time`` per step), on ``--naive`` saccades,
    extrapolated linearly to the full batch;
(b) raw: ``np.save`` of the trajectory's arrays (the I/O floor for the same data).

(c) with ``--baseline FILE``: ``record_saccades`` of another version of
    ``eyesim/recording.py`` (e.g. ``git show <commit>:eyesim/recording.py > FILE``), timed
    interleaved with this one, so a change is measured under the same machine load.

Figures are the best of ``--repeats`` timed runs after one warm-up. File sizes are also given
in MB per 100 saccades (the unit of docs/recordings.md).

``--sizes``: no timing; the size of ``saccades.rrd`` as the evaluation writes it (the task's
own rollouts: seeded random actions from primary position, so real dynamics and pulses; the
task's horizon, not ``--steps``) in MB per 100 saccades for ``record.every`` 1, 2, 4, 8, as
written (Rerun's scalars are float64) and with the scalars rewritten as float32 (what a float32
scalar column would store: chunks read back, cast, written again), the temporal resolution
each ``every`` leaves (frame interval in plant time, the worst fraction of a saccade's peak
speed that the logged steps keep, logged steps in the shortest phase above half the peak
speed) and, at ``--every``, each entity's share of the file; with ``--baseline``, the size
that version writes too.

    python -m bench.recording [--saccades 1000] [--steps 1000] [--naive 2] [--repeats 3]
                              [--every 1] [--baseline FILE]
    python -m bench.recording --sizes [--saccades 100] [--every 2] [--baseline FILE]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from bench import count
from eyesim import recording, rotations
from eyesim.plant import load_model
from eyesim.trajectory import Trajectory

TARGET_S = 2.0


def synthetic(n: int, steps: int, dt: float = 1e-3, seed: int = 0):
    """Saccade-like trajectories: exponential approach to random goals, shapes of a rollout."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps + 1) * dt
    goals = rng.uniform(-30.0, 30.0, (n, 2))
    shape = 1.0 - np.exp(-t / 0.02)
    rotvec = np.zeros((n, steps + 1, 3))
    rotvec[..., 1:] = np.radians(goals)[:, None, :] * shape[None, :, None]
    quat = rotations.rotvec_to_quat(rotvec)
    omega = np.gradient(rotvec, dt, axis=1)
    u = rng.uniform(-0.3, 0.3, (n, 1, 3)) * shape[None, :, None]
    length = 0.3 + 0.01 * rng.standard_normal((n, steps + 1, 6))
    tension = np.maximum(length - 0.28, 0.0) * 20.0
    traj = Trajectory(t=t, quat=quat, omega=omega, u=u, length=length, tension=tension)
    pulses = np.gradient(u, dt, axis=1) * 0.01
    return traj, goals, pulses


def naive_log(path: Path, traj: Trajectory, goals: np.ndarray, model, every: int = 1) -> None:
    """Per-step ``rr.log`` of the same scene and series, every ``every``-th step (the baseline)."""
    geo = recording.SceneGeometry.from_model(model)
    rec = rr.RecordingStream("eyesim-bench-naive", recording_id=uuid.uuid4())
    rec.save(path)
    strings = [list(s) for s in geo.string_points]
    rods = [list(r) for r in geo.rod_points]
    rotvec = np.degrees(traj.rotvec)
    speed = traj.speed_deg
    u = traj.u_deg
    for i in range(traj.n):
        rec.set_time(recording.SACCADE, sequence=i)
        d = recording.goal_direction(goals[i])
        reach = np.linalg.norm(geo.line_of_sight[1]) - geo.globe_radius
        rec.log(recording.GOAL, rr.Arrows3D(origins=[geo.globe_radius * d], vectors=[reach * d]))
        for k in range(0, len(traj.t), every):
            t = traj.t[k]
            rec.set_time(recording.TIME, duration=float(t))
            q = traj.quat[i, k]
            rec.log(recording.EYE, rr.Transform3D(quaternion=rr.Quaternion(xyzw=q[[1, 2, 3, 0]])))
            pts = geo.world_points(q, traj.u[i, k])
            rec.log(recording.STRINGS_PATH, rr.LineStrips3D([pts[s] for s in strings]))
            rec.log(recording.RODS, rr.LineStrips3D([pts[r] for r in rods]))
            for c, name in enumerate(("r_x", "r_y", "r_z")):
                rec.log(f"plots/rotation/{name}", rr.Scalars(rotvec[i, k, c]))
            rec.log("plots/speed", rr.Scalars(speed[i, k]))
            for m, name in enumerate(geo.plant.motor_names):
                rec.log(f"plots/motors/u_{name}", rr.Scalars(u[i, k, m]))
            for s, name in enumerate(geo.plant.strings):
                rec.log(f"plots/tension/{name}", rr.Scalars(traj.tension[i, k, s]))
    rec.flush()
    rec.disconnect()


def raw_save(folder: Path, traj: Trajectory, goals: np.ndarray, pulses: np.ndarray) -> None:
    np.savez(folder / "raw.npz", t=traj.t, quat=traj.quat, omega=traj.omega, u=traj.u,
             length=traj.length, tension=traj.tension, goals=goals, pulses=pulses)


def rollouts(n: int, seed: int = 0):
    """``n`` saccades of the task (its model, horizon and pulse shape): seeded random actions
    from primary position to random goals within +-20 deg; (trajectory, goals, pulses rad)."""
    from eyesim.env import SaccadeConfig, SaccadeTask

    task = SaccadeTask(SaccadeConfig(nthread=1))
    try:
        rng = np.random.default_rng(seed)
        params, _ = task.action_to_params(rng.uniform(-1.0, 1.0, (n, task.act_dim)))
        goals = rng.uniform(-20.0, 20.0, (n, 2))
        u0 = np.tile(task.primary_deg, (n, 1))
        quat0 = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        res = task.run(params, quat0, np.zeros((n, 3)), u0, goals)
        pulses = np.radians(task.pulses(u0, params["B"], params["D"], params["k"]))
        return res.trajectory, goals, pulses, task.rollout.model
    finally:
        task.rollout.close()


def _write_chunks(chunks, path: Path) -> float:
    """MB of an ``.rrd`` file holding ``chunks`` (no blueprint)."""
    rec = rr.RecordingStream("eyesim-bench-sizes", recording_id=uuid.uuid4())
    rec.save(path)
    rec.send_chunks(chunks)
    rec.flush()
    rec.disconnect()
    return os.path.getsize(path) / 1e6


def _scalars_float32(chunk):
    """``chunk`` with its temporal ``Scalars:scalars`` column cast to float32 (else as is)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    from rerun.chunk import Chunk

    name = rr.Scalars.descriptor_scalars().component
    rb = chunk.to_record_batch()
    if chunk.is_static or name not in rb.schema.names:
        return chunk
    i = rb.schema.get_field_index(name)
    col = rb.column(i)
    cast = pa.ListArray.from_arrays(col.offsets, pc.cast(col.values, pa.float32()))
    rb = rb.set_column(i, rb.schema.field(i).with_type(cast.type), cast)
    return Chunk.from_record_batch(rb)[0]


def _entity_group(chunk) -> str:
    entity = chunk.entity_path.lstrip("/")
    if chunk.is_static:
        return "static (scene, styles)"
    if entity.startswith(recording.PLOTS + "/"):
        return "plots/ (overlay)"
    if entity.startswith((recording.GOAL, recording.MAIN_SEQUENCE, recording.CHAIN_GOAL)):
        return "goals, main sequence"
    return entity


def sizes(folder: Path, n: int, every: int, everies=(1, 2, 4, 8), baseline=None) -> None:
    """Print the ``--sizes`` tables (module doc) for ``n`` rollouts; with ``baseline`` (another
    version of eyesim/recording.py) its size too."""
    from rerun.chunk import RrdReader

    traj, goals, pulses, model = rollouts(n)
    per100 = 100.0 / n
    speed = traj.speed_deg
    peak = speed.max(axis=1)
    fast = int((speed > 0.5 * peak[:, None]).sum(axis=1).min())  # steps above half the peak
    dt_ms = 1e3 * traj.dt
    print(f"rerun-sdk {rr.__version__}; {n} task rollouts x {len(traj.t)} samples "
          f"(dt {dt_ms:g} ms), peak speed median {np.median(peak):.0f} deg/s, max "
          f"{peak.max():.0f} deg/s, shortest phase above half the peak {fast * dt_ms:g} ms")
    print("MB per 100 saccades of saccades.rrd (record_saccades with goals and pulses):")
    print("  every  frame (ms plant time)  as written (float64 scalars)  float32 scalars"
          "  peak speed kept (worst)  logged steps in the shortest fast phase"
          + ("  baseline as written" if baseline is not None else ""))
    shares = None
    for k in everies:
        path = folder / f"sizes_every{k}.rrd"
        recording.record_saccades(path, traj, goals, pulses, model=model, every=k)
        written = os.path.getsize(path) / 1e6
        chunks = list(RrdReader(path).stream().to_chunks())
        f64 = _write_chunks(chunks, folder / "rewritten.rrd")
        f32 = _write_chunks([_scalars_float32(c) for c in chunks], folder / "rewritten.rrd")
        kept = float(np.min(speed[:, ::k].max(axis=1) / peak))
        base = ""
        if baseline is not None:
            baseline.record_saccades(folder / "baseline.rrd", traj, goals, pulses, model=model,
                                     every=k)
            base = f"{os.path.getsize(folder / 'baseline.rrd') / 1e6 * per100:21.2f}"
        print(f"  {k:5d}  {k * dt_ms:21g}  {written * per100:28.2f}  "
              f"{(written - f64 + f32) * per100:15.2f}  {kept:23.3f}  {fast / k:41.1f}{base}")
        if k == every:
            groups: dict[str, list] = {}
            for c in chunks:
                groups.setdefault(_entity_group(c), []).append(c)
            empty = _write_chunks([], folder / "part.rrd")
            shares = {g: _write_chunks(cs, folder / "part.rrd") - empty
                      for g, cs in groups.items()}
    if shares:
        total = sum(shares.values())
        print(f"  each entity's share at every {every} (its chunks alone in a file, LZ4 as "
              f"written; sum {total * per100:.2f} MB per 100 saccades):")
        for g, mb in sorted(shares.items(), key=lambda x: -x[1]):
            print(f"    {g:26s} {mb * per100:6.2f} MB  {100 * mb / total:4.1f} %")


def best_times(fns: dict, repeats: int) -> dict[str, tuple[float, float]]:
    """Best (wall, CPU) seconds of each ``fn()`` over ``repeats`` interleaved runs.

    One warm-up each first. CPU is this process's time over all its threads (Rerun encodes
    and writes on its own threads), which other jobs on a shared machine disturb less.
    """
    for fn in fns.values():
        fn()
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            times[name].append((time.perf_counter() - t0, time.process_time() - c0))
    return {name: (min(w for w, _ in ts), min(c for _, c in ts)) for name, ts in times.items()}


def load_module(path: Path):
    """A module from a source file (another version of eyesim/recording.py)."""
    spec = importlib.util.spec_from_file_location("recording_baseline", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"error: --baseline {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--saccades", type=count(1), default=1000)
    ap.add_argument("--steps", type=count(1), default=1000)
    ap.add_argument("--naive", type=count(1), default=2, help="saccades in the per-step baseline")
    ap.add_argument("--repeats", type=count(1), default=3)
    ap.add_argument("--every", type=count(1), default=1)
    ap.add_argument("--dir", type=Path, default=None, help="where to write (default: a temp dir)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="another eyesim/recording.py to time against, interleaved")
    ap.add_argument("--sizes", action="store_true",
                    help="file sizes against record.every and the scalars' dtype (no timing)")
    args = ap.parse_args(argv)
    if args.baseline is not None and not args.baseline.is_file():
        ap.error(f"--baseline {args.baseline}: no such file")
    baseline = load_module(args.baseline) if args.baseline is not None else None
    if args.sizes:
        with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
            sizes(Path(tmp), args.saccades, args.every, baseline=baseline)
        return

    model = load_model()
    traj, goals, pulses = synthetic(args.saccades, args.steps)
    small = traj[: args.naive]
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        folder = Path(tmp)
        out = folder / "bench.rrd"
        fns = {
            "columns": lambda: recording.record_saccades(
                out, traj, goals, pulses, model=model, every=args.every),
            "naive": lambda: naive_log(folder / "naive.rrd", small, goals, model, args.every),
            "np.savez": lambda: raw_save(folder, traj, goals, pulses),
        }
        if baseline is not None:
            fns["baseline"] = lambda: baseline.record_saccades(
                folder / "baseline.rrd", traj, goals, pulses, model=model, every=args.every)
        best = best_times(fns, args.repeats)
        size = os.path.getsize(out) / 1e6
        base_size = (os.path.getsize(folder / "baseline.rrd") / 1e6
                     if baseline is not None else float("nan"))
        raw = os.path.getsize(folder / "raw.npz") / 1e6

    wall, cpu = best["columns"]
    naive_wall = best["naive"][0] * args.saccades / args.naive
    raw_wall = best["np.savez"][0]
    logged = len(range(0, args.steps + 1, args.every))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"rerun-sdk {rr.__version__}, {os.cpu_count()} CPUs (load average {load:.1f}); "
          f"{args.saccades} saccades x {args.steps + 1} samples, every {args.every} "
          f"({args.saccades * logged:,} logged steps), best of {args.repeats}")
    print(f"  record_saccades (send_columns): {wall:7.2f} s wall, {cpu:.2f} s CPU   "
          f"{size:7.1f} MB ({size / wall:.0f} MB/s, {100 * size / args.saccades:.2f} MB per 100 "
          f"saccades)   target < {TARGET_S:.1f} s: {'met' if wall < TARGET_S else 'NOT met'}")
    print(f"  naive rr.log per step:          {naive_wall:7.2f} s wall   "
          f"(measured {best['naive'][0]:.2f} s on {args.naive} saccades, extrapolated)")
    print(f"  np.savez of the same arrays:    {raw_wall:7.2f} s wall   {raw:7.1f} MB")
    print(f"  ratios: naive / columns = {naive_wall / wall:.0f}x, "
          f"columns / np.savez = {wall / raw_wall:.1f}x")
    if baseline is not None:
        b_wall, b_cpu = best["baseline"]
        print(f"  baseline {args.baseline.name}:    {b_wall:7.2f} s wall, {b_cpu:.2f} s CPU   "
              f"{base_size:7.1f} MB ({100 * base_size / args.saccades:.2f} MB per 100 saccades)")
        print(f"  this / baseline: {wall / b_wall:.3f} wall, {cpu / b_cpu:.3f} CPU, "
              f"{size / base_size:.3f} size")


if __name__ == "__main__":
    main()
