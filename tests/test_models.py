"""models/eye3: the Menagerie-style restructure (model-named default class, keyframe, scene.xml)
compiles to exactly the physics of the model before it (git commit 9fa4be0)."""
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EYE3 = ROOT / "models" / "eye3" / "eye3.xml"
SCENE = ROOT / "models" / "eye3" / "scene.xml"
# the flat eye3.xml of commit 9fa4be0 (root defaults, lights in the model), frozen
BEFORE = ROOT / "tests" / "data" / "eye3_before_menagerie.xml"

# every compiled array that carries physics or kinematics (names, visuals and lights excluded)
PHYSICS_FIELDS = [
    "body_parentid", "body_pos", "body_quat", "body_ipos", "body_iquat", "body_mass",
    "body_inertia", "body_mocapid", "body_subtreemass",
    "jnt_type", "jnt_bodyid", "jnt_pos", "jnt_axis", "jnt_stiffness", "jnt_range",
    "dof_damping", "dof_armature", "dof_frictionloss", "dof_invweight0", "qpos0", "qpos_spring",
    "geom_type", "geom_bodyid", "geom_size", "geom_pos", "geom_quat", "geom_contype",
    "geom_conaffinity",
    "site_bodyid", "site_pos", "site_quat", "site_type", "site_size",
    "tendon_adr", "tendon_num", "tendon_stiffness", "tendon_lengthspring", "tendon_damping",
    "tendon_frictionloss", "tendon_limited", "tendon_range", "tendon_length0",
    "wrap_type", "wrap_objid", "wrap_prm",
    "sensor_type", "sensor_objtype", "sensor_objid", "sensor_dim", "sensor_adr",
]
OPT_FIELDS = ["timestep", "gravity", "integrator", "disableflags", "enableflags", "cone",
              "jacobian", "solver", "iterations", "tolerance", "impratio", "wind", "density",
              "viscosity"]
SIZES = ["nq", "nv", "nu", "nbody", "njnt", "ngeom", "nsite", "ntendon", "nwrap", "nsensor",
         "nsensordata", "nmocap", "ntext"]


@pytest.fixture(scope="module")
def before() -> mujoco.MjModel:
    """eye3.xml as it was before the restructure (commit 9fa4be0), kept as a test fixture."""
    return mujoco.MjModel.from_xml_path(str(BEFORE))


@pytest.fixture(scope="module")
def after() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(EYE3))


def _assert_same_physics(a: mujoco.MjModel, b: mujoco.MjModel) -> None:
    for name in SIZES:
        assert getattr(a, name) == getattr(b, name), name
    for name in PHYSICS_FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in OPT_FIELDS:
        assert np.array_equal(getattr(a.opt, name), getattr(b.opt, name)), f"opt.{name}"
    for i in range(a.nbody):
        assert a.body(i).name == b.body(i).name
    for i in range(a.ntendon):
        assert a.tendon(i).name == b.tendon(i).name
    for i in range(a.nsensor):
        assert a.sensor(i).name == b.sensor(i).name
    assert _texts(a) == _texts(b)


def _texts(model: mujoco.MjModel) -> list[tuple[str, bytes]]:
    """The custom text elements (eyesim's plant description): (name, data) in order."""
    return [(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i),
             bytes(model.text_data[model.text_adr[i]:model.text_adr[i] + model.text_size[i]]))
            for i in range(model.ntext)]


def _rollout(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """300 steps from primary with the three rods stepped, ramped and reversed (mocap_quat)."""
    nstep = 300
    t = np.arange(nstep) * model.opt.timestep
    u = np.stack([np.radians(12.0) * np.minimum(t / 0.05, 1.0),   # H: ramp
                  np.radians(6.0) * (t > 0.02) - np.radians(3.0) * (t > 0.2),  # R: steps
                  np.radians(-4.0) * np.sin(20 * t)], axis=1)     # L: oscillation
    axes = np.array([[0, 0, 1], [0, 1, 0], [0, 1, 0]], dtype=float)
    quat = np.zeros((1, nstep, 3, 4))
    quat[0, :, :, 0] = np.cos(u / 2)
    quat[0, :, :, 1:] = np.sin(u / 2)[..., None] * axes
    spec = mujoco.mjtState.mjSTATE_MOCAP_QUAT
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    state0 = np.zeros((1, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    mujoco.mj_getState(model, data, state0[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state, sensordata = mujoco.rollout.rollout(
        model, data, state0, quat.reshape(1, nstep, -1), control_spec=spec)
    return state, sensordata


def test_eye3_physics_unchanged(before, after):
    _assert_same_physics(before, after)


def test_eye3_rollout_bit_identical(before, after):
    s0, y0 = _rollout(before)
    s1, y1 = _rollout(after)
    assert np.array_equal(s0, s1) and np.array_equal(y0, y1)
    assert np.abs(y1[0, -1, -7:-3] - [1, 0, 0, 0]).max() > 1e-3  # the eye did move


def test_eye3_scene_loads_with_lights_and_cameras(after):
    scene = mujoco.MjModel.from_xml_path(str(SCENE))
    assert scene.nlight >= 1
    assert {scene.camera(i).name for i in range(scene.ncam)} == {"side", "front"}
    assert scene.vis.global_.offwidth == 1280 and scene.vis.global_.offheight == 960
    _assert_same_physics(after, scene)
    # the model alone has no lights, cameras or visual settings of its own
    assert after.nlight == 0 and after.ncam == 0
    assert ET.parse(EYE3).getroot().find("visual") is None


def test_eye3_primary_keyframe(after):
    key = after.key("primary")
    assert np.array_equal(key.qpos, [1.0, 0.0, 0.0, 0.0]) and not key.qvel.any()
    mocap_bodies = np.flatnonzero(after.body_mocapid >= 0)
    order = after.body_mocapid[mocap_bodies]
    assert np.array_equal(key.mpos.reshape(-1, 3)[order], after.body_pos[mocap_bodies])
    assert np.array_equal(key.mquat.reshape(-1, 4)[order], after.body_quat[mocap_bodies])
    # resetting to the keyframe is resetting to the model's rest state
    d0, d1 = mujoco.MjData(after), mujoco.MjData(after)
    mujoco.mj_resetDataKeyframe(after, d1, after.key("primary").id)
    assert np.array_equal(d0.qpos, d1.qpos) and np.array_equal(d0.mocap_pos, d1.mocap_pos)
    assert np.array_equal(d0.mocap_quat, d1.mocap_quat)


def test_eye3_only_model_named_default_class():
    root = ET.parse(EYE3).getroot()
    defaults = root.findall("default")
    assert len(defaults) == 1
    top = defaults[0]
    # the root <default> holds no attributes of its own, only the one model-named class
    assert all(child.tag == "default" for child in top)
    assert [child.get("class") for child in top] == ["eye3"]
    # nothing in the worldbody falls back to the root class: bodies say childclass, world sites
    # and geoms say class
    world = root.find("worldbody")
    for el in world:
        if el.tag == "body":
            assert el.get("childclass") == "eye3", el.get("name")
        else:
            assert el.get("class") is not None, el.get("name")
    for el in root.find("tendon"):
        assert el.get("class") is not None, el.get("name")
