"""A second plant without any code change: a toy eye (one motor, two strings) written here.

The toy is an MJCF file declared with eyesim's plant description (``<custom>``, see
:class:`eyesim.plant.PlantDescription`): one rod turning about +z pulls two antagonist strings
on the two sides of a globe, so it turns the eye horizontally. It goes through the same env,
reward (with a cost registered here), goal sampler, optimiser and evaluation as eye3.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from eyesim import optimal, reward, testsets
from eyesim.env import SaccadeConfig, SaccadeEnv, SaccadeTask, SaccadeVectorEnv
from eyesim.evaluate import evaluate_policy
from eyesim.plant import describe, load_model

TOY = """
<mujoco model="toy">
  <compiler angle="radian"/>
  <option timestep="0.001" gravity="0 0 0" integrator="implicitfast">
    <flag contact="disable"/>
  </option>
  <default>
    <default class="toy">
      <geom contype="0" conaffinity="0"/>
      <tendon stiffness="20" springlength="0 0.25"/>
    </default>
  </default>
  <worldbody>
    <body name="eyeball" childclass="toy">
      <joint name="eye" type="ball" damping="0.02"/>
      <inertial pos="0 0 0" mass="0.2" diaginertia="4e-5 4e-5 4e-5"/>
      <geom name="globe" type="sphere" size="0.05"/>
      <geom name="line_of_sight" type="capsule" size="0.002" fromto="0.05 0 0 0.1 0 0"/>
      <site name="ins_left" pos="0 0.05 0"/>
      <site name="ins_right" pos="0 -0.05 0"/>
    </body>
    <body name="arm" mocap="true" pos="-0.3 0 0" childclass="toy">
      <geom type="capsule" size="0.005" fromto="0 -0.1 0 0 0.1 0"/>
      <site name="tip_left" pos="0 0.1 0"/>
      <site name="tip_right" pos="0 -0.1 0"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="left" class="toy"><site site="tip_left"/><site site="ins_left"/></spatial>
    <spatial name="right" class="toy"><site site="tip_right"/><site site="ins_right"/></spatial>
  </tendon>
  <custom>
    <text name="eyesim:motor:A" data="arm rotary 0 0 1"/>
  </custom>
  <sensor>
    <tendonpos name="len_left" tendon="left"/>
    <tendonpos name="len_right" tendon="right"/>
    <framequat name="eye_quat" objtype="body" objname="eyeball"/>
    <frameangvel name="eye_angvel" objtype="body" objname="eyeball"/>
  </sensor>
</mujoco>
"""


class HorizontalGoals:
    """A goal sampler of this test: horizontal goals only (r_y = 0), 5-20 deg from the start."""

    def draw(self, rng, start):
        while True:
            g = np.array([0.0, rng.uniform(-20.0, 20.0)])
            if 5.0 <= abs(g[1] - start[1]) <= 20.0:
                return g


@pytest.fixture(scope="module")
def toy_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("toy") / "toy.xml"
    path.write_text(TOY)
    return str(path)


def test_the_description_is_read_from_the_model(toy_path):
    plant = describe(load_model(toy_path))
    assert plant.motor_names == ("A",) and plant.strings == ("left", "right")
    assert plant.antagonists == ((0, 1),) and plant.string_motor == (0, 0)
    task = SaccadeTask(SaccadeConfig(model_path=toy_path, nthread=1))
    assert (task.act_dim, task.obs_dim) == (3, 6)


def test_toy_env_passes_check_env_and_the_vector_env_equals_it(toy_path):
    env = SaccadeEnv(model_path=toy_path, goal_sampler=HorizontalGoals())
    check_env(env, skip_render_check=True)
    venv = SaccadeVectorEnv(3, model_path=toy_path, nthread=1, goal_sampler=HorizontalGoals())
    obs_v, _ = venv.reset(seed=4)
    actions = np.random.default_rng(0).uniform(-1, 1, (2, 3, 3))
    for i in range(3):
        single = SaccadeEnv(model_path=toy_path, goal_sampler=HorizontalGoals())
        obs, _ = single.reset(seed=4 + i)
        np.testing.assert_array_equal(obs, obs_v[i])
    rewards_v = [venv.step(a)[1] for a in actions]
    for i in range(3):
        single = SaccadeEnv(model_path=toy_path, goal_sampler=HorizontalGoals())
        single.reset(seed=4 + i)
        for step, a in enumerate(actions):
            if step:
                single.reset()  # the next episode: a new goal from the same chain's RNG
            _, r, *_ = single.step(a[i])
            # a batch of 1 against a batch of 3: numpy's vectorised loops may round a row by its
            # place in the batch in the last ulp; 1e-12 relative is thousands of ulp
            assert r == pytest.approx(rewards_v[step][i], rel=1e-12, abs=1e-12)
    assert venv.batch.goal_deg[:, 0].tolist() == [0.0, 0.0, 0.0]  # the injected sampler's


def test_the_reward_uses_the_toys_antagonists_and_a_cost_registered_here(toy_path):
    name = "toy_final_speed"
    if name not in reward.COSTS:
        @reward.register_cost(name)
        def _final_speed(ctx):  # one function: the eye's final speed, rad/s
            return np.linalg.norm(ctx.trajectory.omega[:, -1], axis=-1)
    weights = reward.RewardWeights(extra={name: 3.0})  # ... and one config entry
    env = SaccadeEnv(model_path=toy_path, weights=weights)
    env.reset(seed=1, options={"goal": (0.0, 10.0)})
    _, r, *_, info = env.step(np.array([0.2, 0.4, -0.1]))
    tr = env.last_result.trajectory
    T = tr.tension[0, -1]
    assert info["cost_force"] == pytest.approx((T[0] - T[1]) ** 2, rel=1e-12)
    speed = np.linalg.norm(tr.omega[0, -1])
    assert info[f"cost_{name}"] == pytest.approx(speed, rel=1e-12)
    w = dict(zip(reward.COST_NAMES, weights.as_array(), strict=True)) | {name: 3.0}
    assert r == pytest.approx(-sum(w[k] * info[f"cost_{k}"] for k in w), rel=1e-12)
    assert abs(np.degrees(tr.rotvec[0, -1, 2])) > 1.0  # the toy's motor turns the eye about z


def test_the_optimiser_and_the_evaluation_run_on_the_toy(toy_path, tmp_path):
    task = SaccadeTask(SaccadeConfig(model_path=toy_path, nthread=1))
    goal = np.array([0.0, 12.0])
    quat0, omega0, u0 = np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(1)
    zero = task.step(np.zeros((1, 3)), quat0[None], omega0[None], u0[None], goal[None])
    best = optimal.optimise(task, quat0, omega0, u0, goal,
                            optimal.CMAConfig(budget=120, popsize=8, restarts=0))
    assert best.reward > float(zero.reward[0])

    def policy(obs):  # a fixed action: the evaluation needs only a callable
        return np.tile(best.action, (len(obs), 1))

    res, _ = testsets.from_primary(policy, task, [goal])
    assert res.reward[0] == pytest.approx(best.reward, rel=1e-9)
    out = evaluate_policy(policy, task, tmp_path, n_chained=16, n_mild=0, figures=False)
    table = json.loads((tmp_path / "table1.json").read_text())
    assert table["n_saccades"] == 16 and np.isfinite(table["accuracy_error_deg"])
    assert out is not None and (tmp_path / "report.md").is_file()
