"""The saccade task on the six-cable eye (models/eye6): the same env, reward and checks as eye3.

Expected values come from the model file (read with MuJoCo directly) or are computed here.
"""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from eyesim import metrics
from eyesim.env import SaccadeConfig, SaccadeEnv, SaccadeTask, SaccadeVectorEnv
from eyesim.plant import ModelLoadError, load_model, model_file

CABLES = ("IR", "MR", "SR", "LR", "IO", "SO")  # docs/reference/eye6.md's order
# conf/plant/eye6.yaml's task numbers
EYE6 = dict(plant="eye6", D_range_deg=(-100.0, 100.0), motor_reset_limit_deg=110.0,
            obs_scale_motor_deg=100.0, energy_scale=0.04, nthread=1)


@pytest.fixture(scope="module")
def env():
    return SaccadeEnv(**EYE6)


def test_eye6_task_has_18_actions_and_starts_at_the_reference_equilibrium(env):
    assert env.action_space.shape == (18,) and env.observation_space.shape == (11,)
    model = mujoco.MjModel.from_xml_path(str(model_file("eye6")))
    primary = model.numeric("eyesim:primary_motors").data
    np.testing.assert_array_equal(env.task.primary_deg, np.degrees(primary))
    assert env.task.plant.motor_names == CABLES and env.task.plant.antagonists == ()
    # the eye held at primary by those angles: the chain's start state is at rest there
    obs, _ = env.reset(seed=0, options={"goal": (0.0, 0.0)})
    np.testing.assert_allclose(obs[:9], 0.0, atol=1e-12)
    _, _, *_, info = env.step(env.task.params_to_action(
        np.full((1, 6), 50.0), env.task.primary_deg[None], np.full((1, 6), 10.0))[0])
    assert info["accuracy_error_deg"] < 1e-3 and info["cost_force"] < 1e-12


def test_check_env_passes_and_the_vector_env_equals_the_single_env(env):
    check_env(SaccadeEnv(**EYE6), skip_render_check=True)
    venv = SaccadeVectorEnv(2, **EYE6)
    obs_v, _ = venv.reset(seed=7)
    acts = np.random.default_rng(1).uniform(-1, 1, (2, 2, 18))
    rewards = [venv.step(a)[1] for a in acts]
    for i in range(2):
        single = SaccadeEnv(**EYE6)
        obs, _ = single.reset(seed=7 + i)
        np.testing.assert_array_equal(obs, obs_v[i])
        for step, a in enumerate(acts):
            if step:
                single.reset()
            # a batch of 1 against a batch of 2: numpy's vectorised loops may round a row by its
            # place in the batch in the last ulp; 1e-12 relative is thousands of ulp
            assert single.step(a[i])[1] == pytest.approx(rewards[step][i], rel=1e-12, abs=1e-12)


def test_force_term_is_the_tension_change_from_primary(env):
    env.reset(seed=3, options={"goal": (5.0, 15.0)})
    _, r, *_, info = env.step(np.random.default_rng(2).uniform(-1, 1, 18))
    tr = env.last_result.trajectory
    model = load_model(model_file("eye6"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("primary").id)
    mujoco.mj_forward(model, data)
    ids = [model.tendon(c).id for c in CABLES]
    t0 = model.tendon_stiffness[ids] * np.maximum(
        data.ten_length[ids] - model.tendon_lengthspring[ids, 1], 0.0)
    assert info["cost_force"] == pytest.approx(np.sum((tr.tension[0, -1] - t0) ** 2), rel=1e-9)


def test_slack_is_measured(env):
    """Motors 130 deg below primary (beyond the action's range, which keeps a stretch of ~6 mm):
    every cable's length falls below its rest length, so each exerts exactly 0."""
    task = env.task
    u = np.radians(np.tile(task.primary_deg - 130.0, (1, 51, 1)))
    u[:, :10] = np.radians(task.primary_deg)  # 10 ms at primary, then released
    tr = task.rollout.simulate(u, np.array([[1.0, 0, 0, 0]]))
    assert np.all(tr.tension[0, :10] > 5.0) and np.all(tr.tension[0, 10:] == 0.0)
    m = metrics.saccade_metrics(tr, np.zeros((1, 2)))
    assert m["slack_time_s"][0] == pytest.approx(41 * tr.dt)
    # the mid-range action keeps every cable stretched: no slack
    env.reset(seed=0)
    _, _, *_, info = env.step(np.zeros(18))
    assert info["slack_time_s"] == 0.0


def test_fuzzed_actions_never_crash_and_the_chain_stays_bounded():
    venv = SaccadeVectorEnv(16, **EYE6)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs, r, *_ = venv.step(rng.uniform(-1, 1, (16, 18)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
        off = venv.batch.u_deg - venv.task.primary_deg
        assert np.all(np.abs(off) <= 110.0)


def test_a_model_without_a_needed_name_stops_at_load(tmp_path):
    xml = model_file("eye6").read_text().replace('<tendonpos name="len_LR" tendon="LR"/>', "")
    xml = xml.replace('name="eye_angvel"', 'name="eye_angular_velocity"')
    path = tmp_path / "eye6_broken.xml"
    path.write_text(xml)
    with pytest.raises(ModelLoadError) as info:
        SaccadeEnv(config=SaccadeConfig(model_path=str(path)))
    assert "tendonpos sensor of string 'LR'" in str(info.value)
    assert "eye_angvel" in str(info.value)


def test_a_diverging_saccade_gets_the_penalty_and_the_chain_restarts_at_primary(tmp_path):
    xml = model_file("eye6").read_text()
    xml, n = re.subn(r'stiffness="[0-9.e+-]+"', 'stiffness="1e300"', xml)
    assert n > 0
    path = tmp_path / "eye6_stiff.xml"
    path.write_text(xml)
    cfg = {**EYE6, "model_path": str(path)}
    env = SaccadeEnv(**cfg)
    env.reset(seed=0)
    obs, r, *_, info = env.step(np.random.default_rng(0).uniform(-1, 1, 18))
    assert info["diverged"] and r == -cfg.get("divergence_penalty", 100.0)
    np.testing.assert_allclose(obs[:9], 0.0, atol=1e-12)  # back at primary, motors too


def test_evaluation_reports_slack_and_motor_pairing(tmp_path):
    """A policy that shortens MR and lengthens LR by the goal's horizontal component (and so
    pairs them reciprocally by construction) shows r(MR-LR) = -1 in table1.json and report.md."""
    import json

    from eyesim.evaluate import evaluate_policy

    task = SaccadeTask(SaccadeConfig(**EYE6))
    mr, lr = CABLES.index("MR"), CABLES.index("LR")

    def policy(obs):
        goal_z = obs[:, -1] * 40.0  # deg (obs_scale_goal_deg)
        D = np.tile(task.primary_deg, (len(obs), 1))
        D[:, mr] += 0.5 * goal_z
        D[:, lr] -= 0.5 * goal_z
        return task.params_to_action(np.full_like(D, 60.0), D, np.full_like(D, 10.0))

    out = evaluate_policy(policy, task, tmp_path, n_chained=24, n_mild=0)
    table = json.loads((tmp_path / "table1.json").read_text())
    assert table["slack"]["fraction"] == 0.0
    assert table["motor_pairing"]["pairs"]["MR-LR"] < -0.99
    assert set(table["motor_pairing"]["pairs"]) == {"MR-LR", "SR-IR", "SO-IO"}
    text = (tmp_path / "report.md").read_text()
    assert "## Motor pairing" in text and "| MR-LR |" in text
    assert (tmp_path / "fig13_motor_pairing.png").is_file() and out["motor_pairing"]


def test_the_optimiser_runs_on_eye6_from_primary_and_chained():
    from eyesim import optimal

    task = SaccadeTask(SaccadeConfig(**EYE6))

    def policy(obs):
        return np.zeros((len(obs), 18))

    saccades = optimal.test_set(policy, task, 2, 2024, fig_goals=True)
    np.testing.assert_array_equal(saccades.u0_deg[0], task.primary_deg)  # Fig. 7 from primary
    comp = optimal.compare(task, saccades, policy, policy,
                           optimal.CMAConfig(budget=48, popsize=8, restarts=0), "policy", False)
    assert np.all(comp.gap >= -1e-12)  # started at the policy: never below it


def test_the_recorder_draws_eye6_where_mujoco_puts_it():
    """Cable points of the drawing (eye turned, spindles moved) equal MuJoCo's site positions."""
    from eyesim.recording import SceneGeometry

    model = load_model(model_file("eye6"))
    geometry = SceneGeometry.from_model(model)
    assert geometry.rod_motors == () and len(geometry.string_points) == 6
    rng = np.random.default_rng(5)
    data = mujoco.MjData(model)
    plant = geometry.plant
    for _ in range(3):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        u = plant.primary_u + rng.uniform(-0.5, 0.5, 6)
        pts = geometry.world_points(q, u)
        data.qpos[model.joint("eye").qposadr[0]:][:4] = q
        mujoco.mj_setState(model, data, plant.controls(u), plant.control_spec)
        mujoco.mj_kinematics(model, data)
        for name, x in zip(geometry.names, pts, strict=True):
            np.testing.assert_allclose(x, data.site_xpos[model.site(name).id], atol=1e-12)
