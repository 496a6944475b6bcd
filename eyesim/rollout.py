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
        self._rest_data = None  # rest_quat's own MjData, made on first use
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

    def rest_quat(self, u: np.ndarray, iterations: int = 12, tol_rad: float = 1e-9,
                  fd_rad: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """Static equilibria of the eye for motors held at ``u`` (N, M) rad: orientations
        (N, 4) and whether each converged (N,) bool.

        At rest the joint damping exerts nothing and the model has no constraints (no
        contacts, no limits), so the eye is in equilibrium where the strings' net torque, the
        ball joint's ``qfrc_passive`` after ``mj_forward``, vanishes. Newton's method on that
        torque over the joint's own rotation parameter (body-local rotation vector, as
        ``mju_quatIntegrate``), from primary, the 3 x 3 Jacobian by forward differences of
        ``fd_rad``; each eye is solved alone (the result does not depend on the batch). An
        eye converges when a Newton step is below ``tol_rad`` and the strings' stiffness there
        is positive definite (a stable rest, not a saddle); one that does not within
        ``iterations`` (a slack string's kink, a far equilibrium) is flagged for the caller.
        """
        u = np.atleast_2d(np.asarray(u, dtype=float))
        n = len(u)
        m, desc = self.model, self.description
        if self._rest_data is None:
            self._rest_data = mujoco.MjData(m)
        d = self._rest_data
        ctrl = desc.controls(u)
        qa = self.plant.qpos_adr
        da = self.plant.dof_adr
        qpos = d.qpos[qa:qa + 4]  # views into the data
        torque = d.qfrc_passive[da:da + 3]
        out = np.empty((n, 4))
        ok = np.zeros(n, bool)
        jac = np.empty((3, 3))
        probe = np.empty(4)
        unit = np.eye(3) * fd_rad
        for i in range(n):
            mujoco.mj_resetData(m, d)
            mujoco.mj_setState(m, d, ctrl[i], desc.control_spec)
            q = np.array([1.0, 0.0, 0.0, 0.0])
            for _ in range(iterations):
                qpos[:] = q
                mujoco.mj_forward(m, d)
                f = torque.copy()
                for j in range(3):
                    probe[:] = q
                    mujoco.mju_quatIntegrate(probe, unit[j], 1.0)
                    qpos[:] = probe
                    mujoco.mj_forward(m, d)
                    jac[:, j] = (torque - f) / fd_rad
                try:
                    step = -np.linalg.solve(jac, f)
                except np.linalg.LinAlgError:
                    break
                if not np.all(np.isfinite(step)):
                    break
                mujoco.mju_quatIntegrate(q, step, 1.0)
                q /= np.linalg.norm(q)
                if np.max(np.abs(step)) < tol_rad:  # converged; a stable rest: stiff
                    ok[i] = bool(np.all(np.linalg.eigvalsh(-(jac + jac.T)) > 0.0))
                    break
            out[i] = q
        return out, ok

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
