"""The eye plant: load an MJCF eye, read its description, hold motor angles, simulate.

Physics only (dm_control's Physics/Task split): nothing here knows about rewards. What the
rest of eyesim needs of a model (motors, their strings, antagonist pairs, sensors) is read
from the model itself (:class:`PlantDescription`), so a new plant is a new model file.
Frame, units and figures: ``models/<plant>/README.md``. Motor angles are in radians, in the
model's motor order (eye3: H, R, L).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from eyesim import rotations

#: The MJCF models: package data of an installed eyesim (``eyesim/models``), else the checkout's
#: ``models/`` folder beside the package.
MODELS_DIR = next(p for p in (Path(__file__).resolve().parent / "models",
                              Path(__file__).resolve().parent.parent / "models") if p.is_dir())
MODEL_PATH = MODELS_DIR / "eye3" / "eye3.xml"



def plants() -> tuple[str, ...]:
    """The plants shipped with eyesim: folders ``models/<name>/`` holding ``<name>.xml``."""
    return tuple(sorted(p.name for p in MODELS_DIR.iterdir() if (p / f"{p.name}.xml").is_file()))


def model_file(plant: str) -> Path:
    """The MJCF file of the plant ``plant`` (``models/<plant>/<plant>.xml``); ValueError
    naming the plants there are when it does not exist."""
    if not isinstance(plant, str) or not plant or "/" in plant or plant.startswith("."):
        raise ValueError(f"plant must be the name of one of {plants()}, got {plant!r}")
    path = MODELS_DIR / plant / f"{plant}.xml"
    if not path.is_file():
        raise ValueError(f"unknown plant {plant!r}: no {path}; plants: {plants()}")
    return path


#: Prefix of the MJCF ``<custom>`` entries that describe the plant (:class:`PlantDescription`).
PREFIX = "eyesim:"
#: The motor kinds of a ``eyesim:motor:NAME`` text and the words its data holds.
MOTOR_WORDS = {"rotary": 5, "linear": 6}  # BODY KIND AX AY AZ [GAIN]
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


class ModelLoadError(RuntimeError):
    """The MJCF file is missing, MuJoCo rejected it, or it lacks what the plant needs; the
    message names the file and every missing part."""


@dataclass(frozen=True)
class Motor:
    """One motor: a mocap body whose pose *is* the command (an ideal, exact servo).

    ``rotary``: the body turns by the motor angle (rad) about the head-frame unit ``axis``
    (orientation = rotation(axis, angle) * ``rest_quat``). ``linear``: it moves from
    ``rest_pos`` by ``gain`` * angle (gain in m/rad, e.g. a spindle's radius) along ``axis``.
    """

    name: str
    body: str
    mocap_id: int
    kind: str
    axis: np.ndarray
    gain: float
    rest_pos: np.ndarray
    rest_quat: np.ndarray
    strings: tuple[int, ...]  # indices into PlantDescription.strings


@dataclass(frozen=True)
class PlantDescription:
    """What eyesim reads from an MJCF eye: motors, strings, antagonists, sensors, the eye.

    Declared in the model's ``<custom>`` block (``models/eye3/eye3.xml`` shows it):

    * ``<text name="eyesim:motor:NAME" data="BODY rotary AX AY AZ"/>`` or
      ``data="BODY linear DX DY DZ GAIN"``, one per motor, in the order of every motor axis;
    * ``<text name="eyesim:action_order" data="..."/>`` (optional): motor names in the order of
      the state and the action (default: the motor order);
    * ``<numeric name="eyesim:primary_motors" data="..."/>`` (optional): motor angles (rad)
      that hold the eye at primary position (default 0).

    A motor's strings are the spatial tendons whose first path point is a site on its body;
    each needs a ``tendonpos`` sensor. Two strings on one motor are an antagonist pair. The eye
    is the body ``eyeball`` with the ball joint ``eye``, the geom ``globe`` and the sensors
    ``eye_quat`` (framequat) and ``eye_angvel`` (frameangvel).
    """

    name: str
    motors: tuple[Motor, ...]
    strings: tuple[str, ...]  # tendon names, in the model's tendon order
    string_motor: tuple[int, ...]  # the motor (index into motors) that drives each string
    tendon_ids: np.ndarray
    length_sensor_adr: np.ndarray  # sensordata address of each string's length
    antagonists: tuple[tuple[int, int], ...]  # string index pairs driven by one motor
    action_order: tuple[str, ...]
    primary_u: np.ndarray  # (M,) rad
    qpos_adr: int
    dof_adr: int
    quat_sensor_adr: int
    angvel_sensor_adr: int
    nmocap: int
    mocap_rest_pos: np.ndarray  # (nmocap, 3) every mocap body's rest pose
    mocap_rest_quat: np.ndarray  # (nmocap, 4)
    #: motor-name pairs that anatomy names antagonists but the model does not build in (for
    #: the analysis of emergent pairing; ``eyesim:nominal_antagonists`` "A B C D ..." in pairs)
    nominal_antagonists: tuple[tuple[str, str], ...] = ()

    # ---------------------------------------------------------------- reading
    @classmethod
    def from_model(cls, model: mujoco.MjModel, source: str = "model") -> PlantDescription:
        """Read the description; :class:`ModelLoadError` lists everything that is missing."""
        problems: list[str] = []
        texts = _custom_texts(model)
        motor_texts = [(k[len(PREFIX + "motor:"):], v) for k, v in texts.items()
                       if k.startswith(PREFIX + "motor:")]
        if not motor_texts:
            problems.append(f"custom text '{PREFIX}motor:NAME' (no motor declared)")
        for kind, names in (("joint", ("eye",)), ("body", ("eyeball",)), ("geom", ("globe",)),
                            ("sensor", ("eye_quat", "eye_angvel"))):
            for name in names:
                if _id(model, kind, name) < 0:
                    problems.append(f"{kind} {name!r}")
        motors_raw = []
        for name, data in motor_texts:
            words = data.split()
            n_expected = MOTOR_WORDS.get(words[1] if len(words) > 1 else "", 0)
            if len(words) != n_expected or not n_expected:
                problems.append(f"motor {name!r}: data must be 'BODY rotary AX AY AZ' or "
                                f"'BODY linear DX DY DZ GAIN', got {data!r}")
                continue
            body, kind = words[0], words[1]
            try:
                numbers = [float(w) for w in words[2:]]
            except ValueError:
                problems.append(f"motor {name!r}: non-numeric axis or gain in {data!r}")
                continue
            b = _id(model, "body", body)
            if b < 0:
                problems.append(f"body {body!r} (motor {name})")
                continue
            if model.body_mocapid[b] < 0:
                problems.append(f"mocap body {body!r} (it is not mocap)")
                continue
            axis = np.array(numbers[:3])
            if not np.isclose(np.linalg.norm(axis), 1.0, atol=1e-9):
                problems.append(f"motor {name!r}: axis {numbers[:3]} is not a unit vector")
                continue
            gain = numbers[3] if kind == "linear" else 1.0
            motors_raw.append((name, body, b, kind, axis, gain))
        joint = _id(model, "joint", "eye")
        if joint >= 0 and model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_BALL:
            problems.append("joint 'eye' must be a ball joint")

        # strings: spatial tendons that start at a site on a motor body, with a length sensor
        body_motor = {b: i for i, (_, _, b, _, _, _) in enumerate(motors_raw)}
        strings, string_motor, tendon_ids, sensor_adr = [], [], [], []
        length_sensors = {int(model.sensor_objid[s]): int(model.sensor_adr[s])
                          for s in range(model.nsensor)
                          if model.sensor_type[s] == mujoco.mjtSensor.mjSENS_TENDONPOS}
        for t in range(model.ntendon):
            w = int(model.tendon_adr[t])
            if model.tendon_num[t] < 2 or model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_SITE:
                continue
            body = int(model.site_bodyid[model.wrap_objid[w]])
            if body not in body_motor:
                continue
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, t) or f"tendon{t}"
            if t not in length_sensors:
                problems.append(f"tendonpos sensor of string {name!r}")
                continue
            strings.append(name)
            string_motor.append(body_motor[body])
            tendon_ids.append(t)
            sensor_adr.append(length_sensors[t])
        for i, (name, *_rest) in enumerate(motors_raw):
            if i not in string_motor:
                problems.append(f"string of motor {name!r} (a spatial tendon starting at a "
                                "site on its body)")

        names = [m[0] for m in motors_raw]
        order = texts.get(PREFIX + "action_order")
        action_order = tuple(order.split()) if order is not None else tuple(names)
        if len(names) == len(motor_texts) and sorted(action_order) != sorted(names):
            problems.append(f"action_order {action_order} must list the motors {tuple(names)}")
        primary = np.zeros(len(motors_raw))
        pid = _id(model, "numeric", PREFIX + "primary_motors")
        if pid >= 0:
            adr, size = int(model.numeric_adr[pid]), int(model.numeric_size[pid])
            if size != len(motors_raw):
                problems.append(f"numeric {PREFIX}primary_motors must hold {len(motors_raw)} "
                                f"angles, holds {size}")
            else:
                primary = model.numeric_data[adr: adr + size].astype(float).copy()
        nominal = tuple(texts.get(PREFIX + "nominal_antagonists", "").split())
        if len(nominal) % 2 or not set(nominal) <= set(names):
            problems.append(f"{PREFIX}nominal_antagonists must list pairs of the motors "
                            f"{tuple(names)}, got {nominal}")
        if problems:
            raise ModelLoadError(f"{source} lacks what the eye plant needs: "
                                 + ", ".join(problems))

        motors = tuple(
            Motor(name=name, body=body, mocap_id=int(model.body_mocapid[b]), kind=kind,
                  axis=axis, gain=float(gain), rest_pos=model.body_pos[b].copy(),
                  rest_quat=model.body_quat[b].copy(),
                  strings=tuple(j for j, m in enumerate(string_motor) if m == i))
            for i, (name, body, b, kind, axis, gain) in enumerate(motors_raw)
        )
        antagonists = tuple(m.strings for m in motors if len(m.strings) == 2)
        mocap_bodies = [b for b in range(model.nbody) if model.body_mocapid[b] >= 0]
        mocap_bodies.sort(key=lambda b: model.body_mocapid[b])
        return cls(
            name=bytes(model.names).split(b"\0", 1)[0].decode() or source,
            motors=motors, strings=tuple(strings), string_motor=tuple(string_motor),
            tendon_ids=np.array(tendon_ids, int), length_sensor_adr=np.array(sensor_adr, int),
            antagonists=antagonists, action_order=action_order, primary_u=primary,
            qpos_adr=int(model.jnt_qposadr[joint]), dof_adr=int(model.jnt_dofadr[joint]),
            quat_sensor_adr=int(model.sensor_adr[model.sensor("eye_quat").id]),
            angvel_sensor_adr=int(model.sensor_adr[model.sensor("eye_angvel").id]),
            nmocap=int(model.nmocap),
            mocap_rest_pos=np.array([model.body_pos[b] for b in mocap_bodies]).reshape(-1, 3),
            mocap_rest_quat=np.array([model.body_quat[b] for b in mocap_bodies]).reshape(-1, 4),
            nominal_antagonists=tuple(zip(nominal[::2], nominal[1::2], strict=True)),
        )

    # ---------------------------------------------------------------- motors
    @property
    def motor_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.motors)

    @property
    def n_motors(self) -> int:
        return len(self.motors)

    @property
    def n_strings(self) -> int:
        return len(self.strings)

    @property
    def control_spec(self) -> int:
        """``mjtState`` bits of a rollout's control: mocap orientations and/or positions."""
        spec = 0
        if any(m.kind == "linear" for m in self.motors):
            spec |= int(mujoco.mjtState.mjSTATE_MOCAP_POS)
        if any(m.kind == "rotary" for m in self.motors):
            spec |= int(mujoco.mjtState.mjSTATE_MOCAP_QUAT)
        return spec

    @property
    def control_dim(self) -> int:
        spec = self.control_spec
        pos = bool(spec & int(mujoco.mjtState.mjSTATE_MOCAP_POS))
        quat = bool(spec & int(mujoco.mjtState.mjSTATE_MOCAP_QUAT))
        return self.nmocap * (3 * pos + 4 * quat)

    def controls(self, u: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Mocap controls (..., :attr:`control_dim`) for motor angles ``u`` (..., M) rad.

        The layout is MuJoCo's state order (mocap positions, then orientations, every mocap
        body in id order; bodies that are not motors keep their rest pose). ``out`` is filled
        in place and returned.
        """
        u = np.asarray(u, dtype=float)
        lead = u.shape[:-1]
        if out is None:
            out = np.empty(lead + (self.control_dim,))
        spec = self.control_spec
        pos_n = 3 * self.nmocap if spec & int(mujoco.mjtState.mjSTATE_MOCAP_POS) else 0
        if pos_n:
            pos = out[..., :pos_n].reshape(lead + (self.nmocap, 3))
            pos[...] = self.mocap_rest_pos
            for m, motor in enumerate(self.motors):
                if motor.kind == "linear":
                    pos[..., motor.mocap_id, :] += (motor.gain * u[..., m])[..., None] * motor.axis
        if spec & int(mujoco.mjtState.mjSTATE_MOCAP_QUAT):
            quat = out[..., pos_n:].reshape(lead + (self.nmocap, 4))
            rotary = [(m, mo) for m, mo in enumerate(self.motors) if mo.kind == "rotary"]
            if len(rotary) < self.nmocap:
                quat[...] = self.mocap_rest_quat
            for m, motor in rotary:
                _rotary_quat(motor, u[..., m], quat[..., motor.mocap_id, :])
        return out

    def motor_frames(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Orientations (..., M, 4) of the motor bodies for angles ``u`` (..., M) rad, and
        their displacements from rest (..., M, 3) (None when no motor is linear)."""
        u = np.asarray(u, dtype=float)
        quat = np.empty(u.shape + (4,))
        shift = None
        for m, motor in enumerate(self.motors):
            if motor.kind == "rotary":
                _rotary_quat(motor, u[..., m], quat[..., m, :])
                continue
            quat[..., m, :] = motor.rest_quat
            if shift is None:
                shift = np.zeros(u.shape + (3,))
            shift[..., m, :] = (motor.gain * u[..., m])[..., None] * motor.axis
        return quat, shift

    def motor_angles(self, mocap_pos: np.ndarray, mocap_quat: np.ndarray) -> np.ndarray:
        """Motor angles (M,) rad read back from the mocap poses (inverse of :meth:`controls`)."""
        u = np.empty(self.n_motors)
        for m, motor in enumerate(self.motors):
            if motor.kind == "linear":
                u[m] = (mocap_pos[motor.mocap_id] - motor.rest_pos) @ motor.axis / motor.gain
            else:
                q = rotations.quat_mul(mocap_quat[motor.mocap_id],
                                            motor.rest_quat * np.array([1.0, -1.0, -1.0, -1.0]))
                u[m] = rotations.quat_to_rotvec(q) @ motor.axis
        return u

    def action_index(self) -> np.ndarray:
        """Index into the motor order of each motor of :attr:`action_order`."""
        return np.array([self.motor_names.index(m) for m in self.action_order], int)


def _rotary_quat(motor: Motor, u: np.ndarray, q: np.ndarray) -> None:
    """Fill ``q`` (..., 4) with the orientation of a rotary motor's body at angles ``u`` (...)
    rad: rotation(axis, u) * rest orientation."""
    half = 0.5 * u
    onehot = np.flatnonzero(motor.axis)
    if len(onehot) == 1 and motor.axis[onehot[0]] == 1.0:
        axis = 1 + int(onehot[0])  # a coordinate axis: two components, the rest exactly zero
        for j in range(1, 4):
            if j != axis:
                q[..., j] = 0.0
        np.cos(half, out=q[..., 0])
        np.sin(half, out=q[..., axis])
    else:
        q[..., 0] = np.cos(half)
        q[..., 1:] = np.sin(half)[..., None] * motor.axis
    if not np.array_equal(motor.rest_quat, _IDENTITY):
        q[...] = rotations.quat_mul(q, motor.rest_quat)


def _custom_texts(model: mujoco.MjModel) -> dict[str, str]:
    out = {}
    for i in range(model.ntext):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i) or ""
        adr, size = int(model.text_adr[i]), int(model.text_size[i])
        raw = model.text_data[adr: adr + size]
        out[name] = (raw.decode() if isinstance(raw, bytes) else bytes(raw).decode()).rstrip("\0")
    return out


def _id(model: mujoco.MjModel, kind: str, name: str) -> int:
    return mujoco.mj_name2id(model, getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}"), name)


def load_model(path: str | Path = MODEL_PATH) -> mujoco.MjModel:
    """Load an MJCF eye model; errors name the file and MuJoCo's reason or what is missing."""
    path = Path(path)
    if not path.is_file():
        raise ModelLoadError(f"eye model not found: {path}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with its parser's message
        raise ModelLoadError(f"MuJoCo could not load {path}: {exc}") from exc
    PlantDescription.from_model(model, source=str(path))  # ModelLoadError naming what is missing
    return model


def describe(model: mujoco.MjModel) -> PlantDescription:
    """The plant description of a loaded model (:meth:`PlantDescription.from_model`)."""
    return PlantDescription.from_model(model)


class StringLaw:
    """Tension-only string law T = k max(L - L0, 0), k and L0 read from the model."""

    def __init__(self, model: mujoco.MjModel, description: PlantDescription | None = None):
        desc = description or describe(model)
        self.ids = desc.tendon_ids
        self.stiffness = model.tendon_stiffness[self.ids].copy()
        self.rest_length = model.tendon_lengthspring[self.ids, 1].copy()

    def tension(self, length: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Tensions (N) of strings of path length ``length`` (..., S) m (into ``out`` if given)."""
        out = np.subtract(np.asarray(length), self.rest_length, out=out)
        np.maximum(out, 0.0, out=out)
        return np.multiply(out, self.stiffness, out=out)

    def slack(self, length: np.ndarray) -> np.ndarray:
        """Whether each string is slack, ``L <= L0`` (..., S) bool: its tension is exactly 0
        (or a string without stiffness), without computing the tension."""
        return (np.asarray(length) <= self.rest_length) | (self.stiffness <= 0.0)


class Plant:
    """One simulated eye: set motors, step, read orientation, velocity and string forces."""

    def __init__(self, model: mujoco.MjModel | str | Path | None = None):
        if model is None or isinstance(model, (str, Path)):
            model = load_model(model if model is not None else MODEL_PATH)
        self.model = model
        self.data = mujoco.MjData(model)
        self.description = desc = describe(model)
        self.strings = StringLaw(model, desc)
        self.qpos_adr = desc.qpos_adr
        self.dof_adr = desc.dof_adr
        self.sensor_adr = desc.length_sensor_adr
        self.quat_sensor_adr = desc.quat_sensor_adr
        self.angvel_sensor_adr = desc.angvel_sensor_adr
        mujoco.mj_forward(model, self.data)

    # ---------------------------------------------------------------- state
    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self, quat: np.ndarray | None = None, u: np.ndarray | None = None) -> None:
        """Eye at ``quat`` (default primary) at rest, motors at ``u`` (default: the plant's
        primary angles)."""
        mujoco.mj_resetData(self.model, self.data)
        if quat is not None:
            self.data.qpos[self.qpos_adr : self.qpos_adr + 4] = np.asarray(quat, float)
        self.set_motors(self.description.primary_u if u is None else u)

    def set_motors(self, u: np.ndarray) -> None:
        """Hold the motors at angles ``u`` (M,) rad: the mocap bodies move at once (ideal servo)."""
        desc = self.description
        ctrl = desc.controls(np.asarray(u, dtype=float))
        mujoco.mj_setState(self.model, self.data, ctrl, desc.control_spec)
        mujoco.mj_forward(self.model, self.data)

    @property
    def motors(self) -> np.ndarray:
        """Current motor angles (M,) rad, read back from the mocap bodies."""
        return self.description.motor_angles(self.data.mocap_pos, self.data.mocap_quat)

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)

    def settle(self, u: np.ndarray, duration: float = 5.0) -> np.ndarray:
        """Hold motors at ``u`` for ``duration`` s of simulated time; return the final quat."""
        self.set_motors(u)
        self.step(int(round(duration / self.dt)))
        mujoco.mj_forward(self.model, self.data)
        return self.quat

    def primary_tensions(self) -> np.ndarray:
        """String tensions (S,) N with the eye at primary and the motors at their primary
        angles (the state is left there, at rest)."""
        self.reset()
        return self.tensions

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
        """String path lengths (S,) m, in the order of ``description.strings``."""
        return self.data.ten_length[self.strings.ids].copy()

    @property
    def tensions(self) -> np.ndarray:
        """String tensions, N (tension-only law)."""
        return self.strings.tension(self.lengths)

    def spring_torque(self) -> np.ndarray:
        """Net torque of the strings on the eye in the head frame, N m (velocity ignored).

        MuJoCo's passive spring force (``qfrc_spring``: the passive force without the joint's
        and the strings' damping, eye3v's viscous strings included), mapped from the ball
        joint's local generalised coordinates to a head-frame torque.
        """
        mujoco.mj_forward(self.model, self.data)
        local = self.data.qfrc_spring[self.dof_adr : self.dof_adr + 3].copy()
        return rotations.quat_rotate(self.quat, local)
