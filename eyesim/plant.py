"""The eye plant: load ``models/eye3.xml``, hold motor angles, simulate, read the eye.

Physics only (dm_control's Physics/Task split): nothing here knows about rewards.
Frame, units and figures: ``models/README.md`` and ``../shared/design/PLANT.md``.
Motor angles are in radians, in the order :data:`eyesim.trajectory.MOTORS` = (H, R, L).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from eyesim import rotations
from eyesim.trajectory import MOTORS, STRINGS

#: The MJCF models: package data of an installed eyesim (``eyesim/models``), else the checkout's
#: ``models/`` folder beside the package.
MODELS_DIR = next(p for p in (Path(__file__).resolve().parent / "models",
                              Path(__file__).resolve().parent.parent / "models") if p.is_dir())
MODEL_PATH = MODELS_DIR / "eye3" / "eye3.xml"

#: Rotation axis of each motor's rod in the head frame (PLANT.md: H about +z, R and L about +y).
MOTOR_AXES = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
_MOTOR_AXIS_INDEX = tuple(int(np.argmax(a)) for a in MOTOR_AXES)


class ModelLoadError(RuntimeError):
    """The MJCF file is missing or MuJoCo rejected it; the message names the file."""


def load_model(path: str | Path = MODEL_PATH) -> mujoco.MjModel:
    """Load the MJCF eye model; errors name the file and MuJoCo's reason."""
    path = Path(path)
    if not path.is_file():
        raise ModelLoadError(f"eye model not found: {path}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with its parser's message
        raise ModelLoadError(f"MuJoCo could not load {path}: {exc}") from exc
    missing = missing_names(model)
    if missing:
        raise ModelLoadError(f"{path} lacks what the eye plant needs: {', '.join(missing)}")
    return model


def required_names() -> dict[str, tuple[str, ...]]:
    """Names the plant, the rollout and the recorder read from a model, by object kind."""
    return {
        "joint": ("eye",),
        "body": ("eyeball", *(f"rod_{m}" for m in MOTORS)),
        "tendon": STRINGS,
        "sensor": (*(f"len_{s}" for s in STRINGS), "eye_quat", "eye_angvel"),
        "geom": ("globe", "line_of_sight"),
    }


def missing_names(model: mujoco.MjModel) -> list[str]:
    """``"kind name"`` for every required name the model lacks, and rods that are not mocap."""
    kinds = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "body": mujoco.mjtObj.mjOBJ_BODY,
             "tendon": mujoco.mjtObj.mjOBJ_TENDON, "sensor": mujoco.mjtObj.mjOBJ_SENSOR,
             "geom": mujoco.mjtObj.mjOBJ_GEOM}
    missing = []
    for kind, names in required_names().items():
        for name in names:
            i = mujoco.mj_name2id(model, kinds[kind], name)
            if i < 0:
                missing.append(f"{kind} {name!r}")
            elif name.startswith("rod_") and model.body_mocapid[i] < 0:
                missing.append(f"mocap body {name!r} (it is not mocap)")
    return missing


def motor_quat(u: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Rod orientations (mocap quaternions) for motor angles ``u`` (..., 3) rad -> (..., 3, 4).

    Each rod turns about a coordinate axis (:data:`MOTOR_AXES`), so its quaternion is
    ``(cos(u/2), sin(u/2) e_axis)``: two components filled, the rest zero. ``out`` (the
    result's shape) is filled in place and returned, e.g. a view of a rollout's controls.
    """
    half = 0.5 * np.asarray(u, dtype=float)
    if out is None:
        out = np.zeros(half.shape + (4,))
    else:
        out.fill(0.0)
    np.cos(half, out=out[..., 0])
    sin = np.sin(half)
    for m, axis in enumerate(_MOTOR_AXIS_INDEX):
        out[..., m, 1 + axis] = sin[..., m]
    return out


class StringLaw:
    """Tension-only string law T = k max(L - L0, 0), k and L0 read from the model."""

    def __init__(self, model: mujoco.MjModel):
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, s) for s in STRINGS]
        if min(ids) < 0:
            raise ModelLoadError(f"model lacks one of the strings {STRINGS}")
        self.ids = np.array(ids)
        self.stiffness = model.tendon_stiffness[self.ids].copy()
        self.rest_length = model.tendon_lengthspring[self.ids, 1].copy()

    def tension(self, length: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Tensions (N) of strings of path length ``length`` (..., 6) m (into ``out`` if given)."""
        out = np.subtract(np.asarray(length), self.rest_length, out=out)
        np.maximum(out, 0.0, out=out)
        return np.multiply(out, self.stiffness, out=out)


class Plant:
    """One simulated eye: set motors, step, read orientation, velocity and string forces."""

    def __init__(self, model: mujoco.MjModel | str | Path | None = None):
        if model is None or isinstance(model, (str, Path)):
            model = load_model(model if model is not None else MODEL_PATH)
        self.model = model
        self.data = mujoco.MjData(model)
        self.strings = StringLaw(model)
        self.mocap_ids = np.array(
            [model.body_mocapid[model.body(f"rod_{m}").id] for m in MOTORS]
        )
        if min(self.mocap_ids) < 0:
            raise ModelLoadError("rods rod_H, rod_R, rod_L must be mocap bodies")
        jnt = model.joint("eye")
        self.qpos_adr = int(jnt.qposadr[0])
        self.dof_adr = int(jnt.dofadr[0])
        sensor_ids = [model.sensor(f"len_{s}").id for s in STRINGS]
        self.sensor_adr = np.array([model.sensor_adr[i] for i in sensor_ids])
        self.quat_sensor_adr = int(model.sensor_adr[model.sensor("eye_quat").id])
        self.angvel_sensor_adr = int(model.sensor_adr[model.sensor("eye_angvel").id])
        mujoco.mj_forward(model, self.data)

    # ---------------------------------------------------------------- state
    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self, quat: np.ndarray | None = None, u: np.ndarray | None = None) -> None:
        """Eye at ``quat`` (default primary) at rest, motors at ``u`` (default 0)."""
        mujoco.mj_resetData(self.model, self.data)
        if quat is not None:
            self.data.qpos[self.qpos_adr : self.qpos_adr + 4] = np.asarray(quat, float)
        self.set_motors(np.zeros(3) if u is None else u)

    def set_motors(self, u: np.ndarray) -> None:
        """Hold the motors at angles ``u`` (H, R, L) rad: the rods turn at once (ideal servo)."""
        self.data.mocap_quat[self.mocap_ids] = motor_quat(u)
        mujoco.mj_forward(self.model, self.data)

    @property
    def motors(self) -> np.ndarray:
        """Current motor angles (H, R, L), rad, read back from the rods."""
        q = self.data.mocap_quat[self.mocap_ids]
        v = rotations.quat_to_rotvec(q)
        return np.einsum("mi,mi->m", v, MOTOR_AXES)

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)

    def settle(self, u: np.ndarray, duration: float = 5.0) -> np.ndarray:
        """Hold motors at ``u`` for ``duration`` s of simulated time; return the final quat."""
        self.set_motors(u)
        self.step(int(round(duration / self.dt)))
        mujoco.mj_forward(self.model, self.data)
        return self.quat

    # ------------------------------------------------------------- readings
    @property
    def quat(self) -> np.ndarray:
        """Eye orientation from primary, quaternion (w, x, y, z)."""
        return self.data.qpos[self.qpos_adr : self.qpos_adr + 4].copy()

    @property
    def er(self) -> np.ndarray:
        """Euler-Rodrigues vector tan(theta/2) n (the paper's r)."""
        return rotations.quat_to_er(self.quat)

    @property
    def rotvec(self) -> np.ndarray:
        """Rotation vector theta n (axis * angle), rad."""
        return rotations.quat_to_rotvec(self.quat)

    @property
    def omega(self) -> np.ndarray:
        """Angular velocity in the head frame, rad/s (MuJoCo's ball-joint qvel is body-local)."""
        local = self.data.qvel[self.dof_adr : self.dof_adr + 3]
        return rotations.quat_rotate(self.quat, local)

    @property
    def lengths(self) -> np.ndarray:
        """String path lengths (MR, LR, SO, IR, SR, IO), m."""
        return self.data.ten_length[self.strings.ids].copy()

    @property
    def tensions(self) -> np.ndarray:
        """String tensions, N (tension-only law)."""
        return self.strings.tension(self.lengths)

    def spring_torque(self) -> np.ndarray:
        """Net torque of the strings on the eye in the head frame, N m (velocity ignored).

        MuJoCo's passive force minus the joint damping term, mapped from the ball joint's
        local generalised coordinates to a head-frame torque.
        """
        mujoco.mj_forward(self.model, self.data)
        local = self.data.qfrc_passive[self.dof_adr : self.dof_adr + 3].copy()
        damping = self.model.dof_damping[self.dof_adr : self.dof_adr + 3]
        local += damping * self.data.qvel[self.dof_adr : self.dof_adr + 3]
        return rotations.quat_rotate(self.quat, local)
