"""Batched open-loop saccades through ``mujoco.rollout`` (persistent thread pool).

A saccade is open loop, so its whole motor command u(t) is known before it is simulated:
the batch's commands become one mocap control array (``mjSTATE_MOCAP_QUAT`` for rotary
motors, ``mjSTATE_MOCAP_POS`` for linear ones: :meth:`eyesim.plant.PlantDescription.controls`)
and MuJoCo steps all saccades in C on ``nthread`` threads, one ``MjData`` per thread.

Time alignment (MuJoCo's rollout): ``state[:, k]`` is the state *after* step k and
``sensordata[:, k]`` is computed from the state *before* it with control k applied. We run
``T + 1`` steps with control k = u(k dt) and read the trajectory from the model's sensors
(``eye_quat``, ``eye_angvel``, ``len_*``), so sample k of the returned
:class:`~eyesim.trajectory.Trajectory` is the state at ``t_k = k dt`` with the rods at u(t_k);
the extra last step is simulated but not returned.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import mujoco
import mujoco.rollout
import numpy as np

from eyesim.plant import Plant, load_model
from eyesim.rotations import quat_rotate
from eyesim.trajectory import Trajectory

#: A state with eye speed above this (rad/s, ~570,000 deg/s) is taken as diverged.
DIVERGENCE_SPEED = 1e4


class BatchRollout:
    """Simulate many saccades at once. Reuse one instance: its thread pool persists."""

    def __init__(self, model=None, nthread: int | None = None):
        self.plant = Plant(model if model is not None else load_model())
        self.model = self.plant.model
        self.nthread = int(nthread) if nthread is not None else (os.cpu_count() or 1)
        if self.nthread < 1:
            raise ValueError(f"nthread must be >= 1, got {nthread}")
        self._pool = mujoco.rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        # the numpy work before and after MuJoCo (commands, tensions, metrics) in row
        # chunks on the same number of threads: numpy releases the GIL on large arrays
        self._workers = ThreadPoolExecutor(self.nthread) if self.nthread > 1 else None
        self._datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self._spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self._nstate = mujoco.mj_stateSize(self.model, self._spec)
        self.description = self.plant.description
        self._ctrl_spec = self.description.control_spec
        self._qpos = slice(1 + self.plant.qpos_adr, 1 + self.plant.qpos_adr + 4)
        nq = self.model.nq
        self._qvel = slice(1 + nq + self.plant.dof_adr, 1 + nq + self.plant.dof_adr + 3)
        adr = np.asarray(self.plant.sensor_adr)
        consecutive = len(adr) > 0 and np.array_equal(adr, np.arange(adr[0], adr[0] + len(adr)))
        # consecutive string sensors are read as a view of sensordata, not a fancy-index copy
        self._sensor = slice(int(adr[0]), int(adr[0]) + len(adr)) if consecutive else adr
        rest = mujoco.MjData(self.model)  # the model's reset state: mocap poses at rest
        self._rest_state = np.empty(self._nstate)
        mujoco.mj_getState(self.model, rest, self._rest_state, self._spec)
        self._rest_state[1 + nq: 1 + nq + self.model.nv] = 0.0  # velocities come from omega0
        self._rest_state[0] = 0.0

    @property
    def dt(self) -> float:
        return self.plant.dt

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None
        if self._workers is not None:
            self._workers.shutdown()
            self._workers = None

    def map_rows(self, fn, n: int, min_rows: int = 16) -> list:
        """``[fn(rows) for rows in chunks]`` over contiguous slices of ``range(n)``, one chunk
        per thread (in order). Each row's result is the same however the rows are chunked;
        small batches (under ``min_rows`` rows a thread) run as one chunk here."""
        k = min(self.nthread, n // max(min_rows, 1)) if self._workers is not None else 1
        if k <= 1:
            return [fn(slice(0, n))]
        edges = np.linspace(0, n, k + 1).astype(int)
        chunks = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        return list(self._workers.map(fn, chunks))

    def __del__(self):  # pragma: no cover - interpreter shutdown order varies
        try:
            self.close()
        except Exception:
            pass

    def initial_state(self, quat0: np.ndarray, omega0: np.ndarray | None = None) -> np.ndarray:
        """Full-physics start states (N, nstate): time 0, eye at ``quat0``, body-frame velocity."""
        quat0 = np.atleast_2d(np.asarray(quat0, dtype=float))
        n = quat0.shape[0]
        state = np.zeros((n, self._nstate))
        state[:] = self._rest_state  # mocap bodies at rest (the controls move them at step 0)
        state[:, self._qpos] = quat0 / np.linalg.norm(quat0, axis=1, keepdims=True)
        if omega0 is not None:
            # head-frame -> body-frame velocity: rotate by the inverse orientation
            inv = quat0 * np.array([1.0, -1.0, -1.0, -1.0])
            state[:, self._qvel] = quat_rotate(inv, np.atleast_2d(omega0))
        return state

    def simulate(
        self,
        u: np.ndarray,
        quat0: np.ndarray,
        omega0: np.ndarray | None = None,
    ) -> Trajectory:
        """Simulate saccades driven by motor commands ``u`` (N, T+1, M) rad from ``quat0`` (N, 4).

        ``u[:, k]`` is the command at ``t_k = k dt``. Returns a :class:`Trajectory` on that grid.
        """
        u = np.asarray(u, dtype=float)
        m = self.description.n_motors
        if u.ndim != 3 or u.shape[2] != m:
            raise ValueError(f"u must have shape (N, T+1, {m}), got {u.shape}")
        if not np.all(np.isfinite(u)):
            bad = np.argwhere(~np.isfinite(u))[:5].tolist()
            raise ValueError(f"non-finite motor command at (saccade, step, motor) {bad}")
        n, steps, _ = u.shape
        state0 = self.initial_state(quat0, omega0)
        if state0.shape[0] != n:
            raise ValueError(f"{n} commands but {state0.shape[0]} start orientations")
        control = np.empty((n, steps, self.description.control_dim))

        def fill(rows):
            self.description.controls(u[rows], out=control[rows])

        self.map_rows(fill, n)
        # every input already has its full shape and dtype (checked above): skip_checks spares
        # mujoco.rollout's np.tile copies of the controls, and the outputs are allocated here
        state = np.empty((n, steps, self._nstate))
        sensordata = np.empty((n, steps, self.model.nsensordata))
        self._pool.rollout(
            [self.model] * n,
            self._datas,
            state0,
            control,
            control_spec=self._ctrl_spec,
            skip_checks=True,
            nstep=steps,
            initial_warmstart=np.zeros((n, self.model.nv)),
            state=state,
            sensordata=sensordata,
        )
        # sensordata[:, k] is computed from the state at t_k (before step k): orientation,
        # head-frame angular velocity and string lengths all come from MuJoCo's sensors
        q_adr, w_adr = self.plant.quat_sensor_adr, self.plant.angvel_sensor_adr
        quat = sensordata[:, :, q_adr : q_adr + 4]
        omega = sensordata[:, :, w_adr : w_adr + 3]
        length = sensordata[:, :, self._sensor]
        time = state[:, :, 0]
        diverged = ~np.all(np.isfinite(sensordata), axis=(1, 2))
        # rollout pads a diverged run with its last state: time stops increasing
        diverged |= np.any(np.diff(time, axis=1) <= 0, axis=1)
        diverged |= np.any(np.abs(omega) > DIVERGENCE_SPEED, axis=(1, 2))
        if diverged.any():  # keep the arrays finite and the quaternions unit for the caller
            quat, omega, length = quat.copy(), omega.copy(), length.copy()
            bad = diverged
            quat[bad] = np.nan_to_num(quat[bad])
            norm = np.linalg.norm(quat[bad], axis=-1, keepdims=True)
            quat[bad] = np.where(norm > 1e-9, quat[bad] / np.maximum(norm, 1e-9),
                                 [1.0, 0.0, 0.0, 0.0])
            omega[bad] = np.nan_to_num(omega[bad], posinf=0.0, neginf=0.0)
            length[bad] = np.nan_to_num(length[bad], posinf=0.0, neginf=0.0)
        return Trajectory(  # tensions on first use (Trajectory.tension): most callers
            t=np.arange(steps) * self.dt,  # read only the last sample's
            quat=quat,
            omega=omega,
            u=u,
            length=length,
            diverged=diverged,
            string_law=self.plant.strings,
        )
