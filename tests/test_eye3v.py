"""models/eye3v: eye3 with viscous horizontal strings (models/eye3v/README.md).

The variant must differ from eye3 only in the strings' damping, keep every static equilibrium
of eye3, have step-response time constants in the human orbit's band horizontally and
vertically (eyesim.fit.HUMAN_PLANT_TAU_S), and load through the same config path
(conf/plant/eye3v.yaml) as eye3.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from eyesim import fit, rotations
from eyesim.env import SaccadeConfig, SaccadeTask, equilibrium_quat
from eyesim.plant import Plant, model_file, plants

#: eye3v's one change: the tendon damping of MR and LR, N s/m (models/eye3v/eye3v.xml)
STRING_DAMPING = {"MR": 4.5, "LR": 4.5, "SO": 0.0, "IR": 0.0, "SR": 0.0, "IO": 0.0}
#: the lower end of each string's dead band, m: 1e-6 keeps MR's and LR's damping linear
DEAD_BAND_START = {"MR": 1e-6, "LR": 1e-6, "SO": 0.0, "IR": 0.0, "SR": 0.0, "IO": 0.0}
CHANGED = ("tendon_damping", "tendon_lengthspring")


def _model(plant: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(model_file(plant)))


def _arrays(model) -> dict[str, np.ndarray]:
    """Every compiled array and size of a model and of its opt and stat structs, except the
    name table (the model's own name differs, so every name address shifts: names are
    compared element by element instead) and the two arrays eye3v changes, tendon_damping and
    tendon_lengthspring (checked on their own)."""
    out = {}
    for owner, prefix in ((model, ""), (model.opt, "opt."), (model.stat, "stat.")):
        for key in dir(owner):
            if key.startswith("_") or key in ("names", "nnames", *CHANGED) or \
                    key.startswith("name_"):
                continue
            try:
                value = getattr(owner, key)
            except Exception:  # noqa: BLE001 - a property MuJoCo cannot give for this model
                continue
            if isinstance(value, (np.ndarray, int, float)) and not isinstance(value, bool):
                out[prefix + key] = np.asarray(value)
    return out


@pytest.fixture(scope="module")
def tasks():
    cfg = replace(SaccadeConfig(), horizon_s=0.8, nthread=1)
    out = {p: SaccadeTask(replace(cfg, plant=p)) for p in ("eye3", "eye3v")}
    yield out
    for task in out.values():
        task.rollout.close()


def test_eye3v_is_eye3_with_only_the_string_damping_changed():
    eye3, eye3v = _model("eye3"), _model("eye3v")
    a, b = _arrays(eye3), _arrays(eye3v)
    assert a.keys() == b.keys() and len(a) > 400  # every array, not a hand-picked few
    differ = [k for k in a if a[k].shape != b[k].shape or not np.array_equal(a[k], b[k],
                                                                             equal_nan=True)]
    assert differ == []
    for objtype, count in ((mujoco.mjtObj.mjOBJ_BODY, eye3.nbody),
                           (mujoco.mjtObj.mjOBJ_JOINT, eye3.njnt),
                           (mujoco.mjtObj.mjOBJ_SITE, eye3.nsite),
                           (mujoco.mjtObj.mjOBJ_TENDON, eye3.ntendon),
                           (mujoco.mjtObj.mjOBJ_SENSOR, eye3.nsensor),
                           (mujoco.mjtObj.mjOBJ_TEXT, eye3.ntext),
                           (mujoco.mjtObj.mjOBJ_KEY, eye3.nkey)):
        assert [mujoco.mj_id2name(eye3, objtype, i) for i in range(count)] == \
            [mujoco.mj_id2name(eye3v, objtype, i) for i in range(count)]
    assert not eye3.tendon_damping.any()
    damping = {eye3v.tendon(i).name: float(eye3v.tendon_damping[i]) for i in range(eye3v.ntendon)}
    assert damping == STRING_DAMPING
    # the spring's rest length L0 is eye3's; only the dead band's lower end moved (no string is
    # ever 1e-6 m short, so the spring force is eye3's at every reachable length)
    assert np.array_equal(eye3v.tendon_lengthspring[:, 1], eye3.tendon_lengthspring[:, 1])
    assert not eye3.tendon_lengthspring[:, 0].any()
    assert {eye3v.tendon(i).name: float(eye3v.tendon_lengthspring[i, 0])
            for i in range(eye3v.ntendon)} == DEAD_BAND_START
    # the same step and integrator: the variant simulates on eye3's clock
    assert eye3v.opt.timestep == eye3.opt.timestep == 0.001
    assert eye3v.opt.integrator == eye3.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_eye3v_scene_has_the_models_physics():
    scene = mujoco.MjModel.from_xml_path(str(model_file("eye3v").parent / "scene.xml"))
    a, b = _arrays(_model("eye3v")), _arrays(scene)
    same = [k for k in a if k.startswith(("body_", "jnt_", "dof_", "tendon_", "site_", "opt."))]
    assert same and all(np.array_equal(a[k], b[k]) for k in same)
    assert np.array_equal(scene.tendon_damping, _model("eye3v").tendon_damping)
    assert scene.nlight >= 1 and scene.ncam == 2


def test_eye3v_time_constants_in_the_human_band(tasks):
    lo, hi = fit.HUMAN_PLANT_TAU_S
    tau = fit.step_time_constants(tasks["eye3v"])
    for axis in ("horizontal", "vertical"):
        assert lo <= tau[axis] <= hi, (axis, tau)
        assert tau[axis] == pytest.approx(0.2, abs=0.01), (axis, tau)  # the design target
    # MR and LR have no moment arm about torsion or vertical at primary: those keep eye3's
    # (torsion stays below the band: models/eye3v/README.md says why it cannot be raised)
    tau3 = fit.step_time_constants(tasks["eye3"])
    assert tau3["horizontal"] < lo  # the asymmetry the variant removes
    for axis in ("torsion", "vertical"):
        assert tau[axis] == pytest.approx(tau3[axis], abs=0.002), (axis, tau, tau3)


def test_eye3v_static_equilibria_are_eye3s(tasks):
    # Newton on the settled equilibrium, both plants: the same motors for the same gaze
    gaze = [(0.0, 0.0, 20.0), (0.0, -20.0, 0.0), (0.0, 15.0, -25.0), (2.0, 10.0, 10.0)]
    u3, q3 = fit.equilibrium_motors(tasks["eye3"], gaze)
    u3v, q3v = fit.equilibrium_motors(tasks["eye3v"], gaze)
    np.testing.assert_allclose(u3v, u3, rtol=0, atol=1e-5)  # deg
    np.testing.assert_allclose(np.degrees(rotations.quat_to_rotvec(q3v)),
                               np.degrees(rotations.quat_to_rotvec(q3)), rtol=0, atol=1e-5)
    # a long settled rollout from random held motors (the reachable range): same end points
    u = np.random.default_rng(0).uniform(-25.0, 25.0, (8, 3))
    e3 = equilibrium_quat(u, tasks["eye3"].rollout, duration=6.0)
    e3v = equilibrium_quat(u, tasks["eye3v"].rollout, duration=6.0)
    r3, r3v = (np.degrees(rotations.quat_to_rotvec(q)) for q in (e3, e3v))
    assert np.abs(r3).max() > 20.0  # far off primary
    np.testing.assert_allclose(r3v, r3, rtol=0, atol=1e-4)  # deg


def test_eye3v_string_damping_is_velocity_only():
    # the viscous force vanishes at rest and stays out of the spring torque and the tensions
    eye3, eye3v = Plant(model_file("eye3")), Plant(model_file("eye3v"))
    for p in (eye3, eye3v):
        p.reset(u=np.radians([12.0, 4.0, -3.0]))
        p.step(40)  # mid-movement
    np.testing.assert_array_equal(eye3.tensions, eye3.strings.tension(eye3.lengths))
    speed = np.linalg.norm(eye3v.omega)
    assert speed > 1.0  # rad/s: moving
    # at eye3v's state, its spring torque is eye3's (the damping is not in it)
    eye3.data.qpos[:] = eye3v.data.qpos
    eye3.data.qvel[:] = eye3v.data.qvel
    eye3.data.mocap_quat[:] = eye3v.data.mocap_quat
    np.testing.assert_allclose(eye3v.spring_torque(), eye3.spring_torque(), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(eye3v.tensions, eye3.tensions)
    # the passive force differs by exactly J^T (-d) dL/dt of MR and LR
    d = eye3v.data
    jac = np.array(d.ten_J).reshape(eye3v.model.ntendon, eye3v.model.nv)
    viscous = jac.T @ (-eye3v.model.tendon_damping * d.ten_velocity)
    np.testing.assert_allclose(d.qfrc_passive - eye3.data.qfrc_passive, viscous, atol=1e-12)
    assert np.abs(viscous).max() > 1e-3


def test_eye3v_string_damping_is_linear_at_saccadic_speeds():
    # F = -d dL/dt at any speed (not MuJoCo >= 4.1's saturating pull-only cable law, which a
    # damped "0 L0" string would get): the same plant in every MuJoCo version eyesim accepts
    model = _model("eye3v")
    data = mujoco.MjData(model)
    for omega in ([0.0, 0.0, 20.0], [3.0, -8.0, -17.0]):  # rad/s: 1150 deg/s and faster
        data.qvel[:] = omega
        mujoco.mj_forward(model, data)
        jac = np.array(data.ten_J).reshape(model.ntendon, model.nv)
        linear = -model.dof_damping * data.qvel + jac.T @ (-model.tendon_damping
                                                           * data.ten_velocity)
        np.testing.assert_allclose(data.qfrc_damper, linear, rtol=1e-12, atol=1e-15)
        # the viscous force of a shortening string exceeds its spring force here: a cable
        # law would have capped it
        tension = model.tendon_stiffness * (data.ten_length - model.tendon_lengthspring[:, 1])
        assert np.max(np.abs(model.tendon_damping * data.ten_velocity)[:2] / tension[:2]) > 1.5


def test_eye3v_saccades_do_not_diverge(tasks):
    # the pulse-step extremes (every action at +-1) and random actions at the 1 ms step
    task = tasks["eye3v"]
    rng = np.random.default_rng(1)
    action = np.concatenate([rng.choice([-1.0, 1.0], (24, task.act_dim)),
                             rng.uniform(-1.0, 1.0, (24, task.act_dim))])
    n = len(action)
    res = task.step(action, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), np.zeros((n, 3)),
                    np.tile(task.primary_deg, (n, 1)), rng.uniform(-20.0, 20.0, (n, 2)))
    assert not res.diverged.any() and np.isfinite(res.reward).all()
    assert np.nanmax(res.metrics["peak_velocity_deg_s"]) > 100.0  # they did move


def test_eye3v_selected_like_eye3_through_conf_plant():
    from hydra import compose, initialize_config_dir

    from agents.config import CONF_DIR, build_configs, check_choices
    from agents.fit import check_config

    assert "eye3v" in plants()
    assert check_choices(["plant=eye3v"]) is None
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        envs = {p: build_configs(compose("config", overrides=[f"plant={p}"]))[0]
                for p in ("eye3", "eye3v")}
        fit_env = check_config(compose("fit", overrides=["plant=eye3v"]))[0]  # make fit
    assert envs["eye3v"].plant == fit_env.plant == "eye3v"
    assert envs["eye3v"].model_file == str(model_file("eye3v"))
    # every task number is eye3's: only the plant's name differs
    assert replace(envs["eye3v"], plant="eye3") == envs["eye3"]
    task = SaccadeTask(replace(envs["eye3v"], nthread=1))
    try:
        assert task.rollout.model.tendon_damping.max() == 4.5
        assert task.plant.motor_names == ("H", "R", "L")
        assert task.plant.antagonists == SaccadeTask(replace(envs["eye3"], nthread=1)
                                                     ).plant.antagonists
    finally:
        task.rollout.close()
