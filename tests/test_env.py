"""The saccade environments (eyesim/env.py) against independent computations and the Gymnasium API.

Expected figures are typed in from docs/reference/plant.md and human.md (static gain
r_z ~ 1.46 u_H, horizontal 1/T ~ 17.7 1/s, +-40 deg reset, goals 3-60 deg away, action bounds
B 1-150 1/s, D +-30 deg, k 1-25 1/s, state order L, H, R) or computed here (settling time and
overshoot by an inline rule on scipy rotation vectors, a step-only command simulated directly).
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RecordEpisodeStatistics
from scipy.spatial.transform import Rotation

import eyesim  # noqa: F401  (registers eyesim/Saccade-v0)
from eyesim.env import SaccadeConfig, SaccadeEnv, SaccadeTask
from eyesim.plant import MODEL_PATH

ENV_ID = "eyesim/Saccade-v0"
COST_KEYS = ("cost_accuracy", "cost_energy", "cost_duration", "cost_force", "cost_overshoot")
METRIC_KEYS = (
    "amplitude_deg", "settling_time_s", "overshoot_pct", "accuracy_error_deg",
    "peak_velocity_deg_s", "peak_track_velocity_deg_s", "torsion_transient_deg",
    "torsion_final_deg",
)
# State (eq. 1): rotvec/40, motors (L, H, R)/30, goal/40; internal motor order is H, R, L.
ROT_SCALE, MOTOR_SCALE, GOAL_SCALE = 40.0, 30.0, 40.0
L_H_R_FROM_H_R_L = [2, 0, 1]
GAIN_H = 1.46  # deg of r_z per deg of u_H (docs/reference/plant.md)
K_H = 17.7  # 1/s, 1/T of the horizontal axis (docs/reference/plant.md)


def rotvec_deg(quat: np.ndarray) -> np.ndarray:
    """Axis * angle in degrees of scalar-first quaternions (..., 4), by scipy."""
    q = np.asarray(quat, dtype=float)
    return np.degrees(Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_rotvec()).reshape(
        q.shape[:-1] + (3,)
    )


def settle_and_overshoot(t: np.ndarray, quat: np.ndarray) -> tuple[float, float]:
    """95% settling time (backward scan for the last sample outside +-5% of the final
    displacement) and overshoot in % of one trace of quaternions (T, 4)."""
    v = rotvec_deg(quat)
    a = np.linalg.norm(v - v[0], axis=-1)
    outside = np.flatnonzero(np.abs(a - a[-1]) > 0.05 * a[-1])
    t_s = t[outside[-1] + 1] if outside.size else t[0]
    return float(t_s), float(100.0 * max(a.max() / a[-1] - 1.0, 0.0))


def matched_action(task, D_H=15.0 / GAIN_H) -> np.ndarray:
    """The hand-tuned matched pulse-step of the brief: B = 120, k near 1/T, D_H only."""
    B = np.full((1, 3), 120.0)
    D = np.array([[D_H, 0.0, 0.0]])
    k = np.array([[K_H, 5.0, 5.0]])
    return task.params_to_action(B, D, k)[0]


def make_env(**overrides) -> SaccadeEnv:
    return gym.make(ENV_ID, **overrides).unwrapped


# ------------------------------------------------------------------------ matched pulse-step
def test_matched_pulse_step_beats_the_step_alone():
    env = make_env()
    env.reset(seed=0, options={"start": "primary", "goal": (0.0, 15.0)})
    _, r, terminated, truncated, info = env.step(matched_action(env.task))
    # params_to_action inverts the linear map: the env applied exactly these parameters
    np.testing.assert_allclose(info["B"], [120.0] * 3, atol=1e-9)
    np.testing.assert_allclose(info["D_deg"], [15.0 / GAIN_H, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(info["k"], [K_H, 5.0, 5.0], atol=1e-9)

    traj = env.last_result.trajectory
    t_pulse, os_pulse = settle_and_overshoot(traj.t, traj.quat[0])
    final = rotvec_deg(traj.quat[0, -1])
    assert abs(final[2] - 15.0) < 0.5 and abs(final[1]) < 0.1  # a 15 deg horizontal saccade
    # the step-only command: motors at D from t = 0, simulated directly
    u = np.repeat(np.radians(info["D_deg"])[None, None], len(traj.t), axis=1)
    step = env.task.rollout.simulate(u, np.array([[1.0, 0.0, 0.0, 0.0]]), np.zeros((1, 3)))
    t_step, _ = settle_and_overshoot(step.t, step.quat[0])
    assert 0.13 < t_step < 0.21  # docs/reference/plant.md: a motor step alone settles in ~0.17 s
    assert t_pulse < 0.5 * t_step
    assert os_pulse < 1.0
    # the env's own metrics agree with the inline rule
    assert info["settling_time_s"] == pytest.approx(t_pulse, abs=1.5e-3)
    assert info["overshoot_pct"] == pytest.approx(os_pulse, abs=1e-6)
    assert terminated and not truncated and np.isfinite(r)


# ------------------------------------------------------------------------------- API checks
def test_check_env_passes():
    env = make_env()
    check_env(env, skip_render_check=True)
    env.close()


def test_seed_reproducibility_over_chained_steps():
    envs = [make_env(), make_env()]
    obs = [e.reset(seed=7)[0] for e in envs]
    # exact: two identical envs repeat the same computation in one process
    np.testing.assert_array_equal(obs[0], obs[1])
    rng = np.random.default_rng(3)
    for _ in range(4):
        a = rng.uniform(-1.0, 1.0, 9)
        out = [e.step(a) for e in envs]
        np.testing.assert_array_equal(out[0][0], out[1][0])
        assert out[0][1] == out[1][1]
        i0, i1 = out[0][4], out[1][4]
        assert set(i0) == set(i1)
        for key in i0:
            np.testing.assert_array_equal(i0[key], i1[key], err_msg=key)
        np.testing.assert_array_equal(envs[0].reset()[0], envs[1].reset()[0])
    # different seeds: different goals
    goals = {tuple(make_env().reset(seed=s)[0][6:8]) for s in range(4)}
    assert len(goals) == 4


def test_vector_env_equals_single_envs():
    n, seed = 8, 11
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    singles = [make_env() for _ in range(n)]
    obs_v, _ = venv.reset(seed=seed)
    obs_s = np.array([s.reset(seed=seed + i)[0] for i, s in enumerate(singles)])
    np.testing.assert_allclose(obs_v, obs_s, atol=1e-9)
    rng = np.random.default_rng(0)
    for _ in range(3):
        a = rng.uniform(-1.0, 1.0, (n, 9))
        obs_v, rew_v, term_v, trunc_v, info_v = venv.step(a)
        out = [s.step(a[i]) for i, s in enumerate(singles)]
        np.testing.assert_allclose(rew_v, [o[1] for o in out], rtol=0, atol=1e-9)
        np.testing.assert_allclose(info_v["final_obs"], [o[0] for o in out], atol=1e-9)
        for key in COST_KEYS + METRIC_KEYS:
            np.testing.assert_allclose(info_v[key], [o[4][key] for o in out], atol=1e-9,
                                       err_msg=key)
        assert term_v.all() and not trunc_v.any()
        # same-step autoreset: the returned observation is the next start with its new goal
        obs_s = np.array([s.reset()[0] for s in singles])
        np.testing.assert_allclose(obs_v, obs_s, atol=1e-9)
    venv.close()


# --------------------------------------------------------------------------------- chaining
def test_chaining_and_return_to_primary():
    env = make_env()
    env.reset(seed=1, options={"start": "primary", "goal": (0.0, 15.0)})
    obs, _, _, _, info = env.step(matched_action(env.task, D_H=10.0))
    prev = env.last_result.trajectory
    # next start = this end: orientation (scipy rotvec of the final quaternion) and motors
    np.testing.assert_allclose(obs[0:3] * ROT_SCALE, rotvec_deg(info["final_quat"]), atol=1e-4)
    np.testing.assert_allclose(obs[3:6] * MOTOR_SCALE, info["final_u_deg"][L_H_R_FROM_H_R_L],
                               atol=1e-4)
    np.testing.assert_allclose(info["final_u_deg"], [10.0, 0.0, 0.0], atol=1e-6)
    assert 13.0 < info["final_rotvec_deg"][2] < 16.0  # 10 deg of u_H ~ 14.7 deg (plant.md)
    obs, _ = env.reset()
    np.testing.assert_allclose(obs[0:6], _state_of(info), atol=1e-6)
    # the next saccade starts exactly where the last ended (orientation, velocity, motors)
    _, _, _, _, info = env.step(matched_action(env.task, D_H=30.0))
    now = env.last_result.trajectory
    np.testing.assert_allclose(now.quat[0, 0], prev.quat[0, -1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(now.omega[0, 0], prev.omega[0, -1], atol=1e-12)
    np.testing.assert_allclose(now.u[0, 0], prev.u[0, -1], atol=1e-12)
    # 30 deg of u_H drives the eye beyond 40 deg: the next saccade starts at primary
    assert info["final_rotvec_deg"][2] > 40.0 and not info["diverged"]
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs[0:6], 0.0)
    env.step(np.zeros(9))
    np.testing.assert_allclose(env.last_result.trajectory.quat[0, 0], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(env.last_result.trajectory.u[0, 0], 0.0)


def _state_of(info) -> np.ndarray:
    """First six state entries (eq. 1) computed from an info's final orientation and motors."""
    return np.concatenate(
        [rotvec_deg(info["final_quat"]) / ROT_SCALE,
         info["final_u_deg"][L_H_R_FROM_H_R_L] / MOTOR_SCALE]
    )


def test_goals_within_range_and_3_to_60_deg_from_start():
    n = 128
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)
    rng = np.random.default_rng(1)
    starts_off_primary = 0
    for _ in range(3):
        start = obs[:, 1:3].astype(float) * ROT_SCALE  # (r_y, r_z) deg
        goal = obs[:, 6:8].astype(float) * GOAL_SCALE
        dist = np.hypot(*(goal - start).T)
        assert np.all(np.abs(goal) <= 40.0 + 1e-4)
        assert np.all((dist >= 3.0 - 1e-4) & (dist <= 60.0 + 1e-4)), dist.min()
        starts_off_primary += int(np.sum(np.abs(start).max(axis=1) > 1.0))
        obs, *_ = venv.step(rng.uniform(-1.0, 1.0, (n, 9)))
    # chained starts are spread out: most later saccades do not begin at primary
    assert starts_off_primary > n
    # every start lies within the +-40 deg box (the rest went back to primary)
    assert np.all(np.abs(obs[:, 0:3] * ROT_SCALE) <= 40.0 + 1e-4)
    venv.close()


# ------------------------------------------------------------------------------------- info
def test_info_holds_costs_metrics_and_final_state():
    env = make_env()
    env.reset(seed=2)
    _, r, terminated, truncated, info = env.step(np.zeros(9))
    for key in COST_KEYS + METRIC_KEYS:
        assert key in info and np.isfinite(info[key]), key
    assert terminated is True and truncated is False
    assert info["final_quat"].shape == (4,) and info["final_u_deg"].shape == (3,)
    np.testing.assert_allclose(info["final_rotvec_deg"], rotvec_deg(info["final_quat"]),
                               atol=1e-9)
    traj = env.last_result.trajectory
    np.testing.assert_allclose(info["final_u_deg"], np.degrees(traj.u[0, -1]))
    # the reward is eq. 7 with the paper's weights over the reported costs
    expected = -(100 * info["cost_accuracy"] + 1e-6 * info["cost_energy"]
                 + info["cost_duration"] + 2 * info["cost_force"] + info["cost_overshoot"])
    # a sum of positive terms in another order: a few ulp; 1e-12 is thousands of them
    assert r == pytest.approx(expected, rel=1e-12)
    # accuracy cost (rad^2) from the final orientation and the goal, torsion ignored
    goal = info["goal_deg"]
    err = np.radians(rotvec_deg(info["final_quat"])[1:3] - goal)
    assert info["cost_accuracy"] == pytest.approx(float(err @ err), rel=1e-9)


# -------------------------------------------------------------------------------- bad input
def test_nan_or_inf_action_raises_naming_entries():
    env = make_env()
    env.reset(seed=0)
    a = np.zeros(9)
    a[4] = np.nan  # D_H (paper layout B_L D_L k_L B_H D_H k_H B_R D_R k_R)
    a[8] = np.inf  # k_R
    with pytest.raises(ValueError) as err:
        env.step(a)
    assert "D_H" in str(err.value) and "k_R" in str(err.value)
    assert "B_L" not in str(err.value)


def test_out_of_range_actions_are_clipped_and_counted():
    a = np.array([0.0, 1.5, 0.0, -3.0, 0.2, 0.0, 0.0, 0.0, 1.0001])
    envs = [make_env(k_scale="linear"), make_env(k_scale="linear")]  # eq. 6 (the default: log)
    for e in envs:
        e.reset(seed=5)
    _, r_raw, _, _, info = envs[0].step(a)
    _, r_clip, _, _, info_clip = envs[1].step(np.clip(a, -1.0, 1.0))
    assert info["n_clipped"] == 3 and info_clip["n_clipped"] == 0
    assert r_raw == r_clip
    # the linear map of eq. 6 (motors H, R, L): B = 1 + 149 (a+1)/2, D = 30 a, k = 1 + 24 (a+1)/2
    np.testing.assert_allclose(info["B"], [1.0, 75.5, 75.5])  # B_H = -3 -> -1 -> 1
    np.testing.assert_allclose(info["D_deg"], [6.0, 0.0, 30.0])  # D_H 0.2, D_R 0, D_L 1.5 -> 1
    np.testing.assert_allclose(info["k"], [13.0, 25.0, 13.0])  # k_R 1.0001 -> 1


def _diverging_model(tmp_path: Path) -> Path:
    """A copy of eye3.xml whose horizontal strings are absurdly stiff (1e300 N/m)."""
    xml = MODEL_PATH.read_text()
    assert xml.count('stiffness="25.0"') == 1
    path = tmp_path / "eye3_diverging.xml"
    path.write_text(xml.replace('stiffness="25.0"', 'stiffness="1e300"'))
    return path


def test_diverging_simulation_is_reported_and_penalised(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    path = _diverging_model(tmp_path)
    # plain MuJoCo agrees that this model blows up once the H rod turns
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    data.mocap_quat[model.body("rod_H").mocapid[0]] = [math.cos(0.05), 0.0, 0.0, math.sin(0.05)]
    mujoco.mj_step(model, data, nstep=5)
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0

    cfg = SaccadeConfig(model_path=str(path), divergence_penalty=123.0)
    env = SaccadeEnv(cfg)
    env.reset(seed=0, options={"start": {"u_deg": (5.0, 0.0, 0.0), "rotvec_deg": (0, 0, 7.0)},
                               "goal": (0.0, 15.0)})
    obs, r, terminated, _, info = env.step(matched_action(env.task, D_H=10.0))
    assert info["diverged"] is True
    assert r == -123.0 and np.isfinite(r)
    assert terminated
    # the next saccade starts from primary
    np.testing.assert_array_equal(obs[0:6], 0.0)
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs[0:6], 0.0)
    assert np.all(np.isfinite(obs))
    _, r2, *_ = env.step(np.zeros(9))  # motors stay at 0: balanced, nothing moves
    np.testing.assert_allclose(env.last_result.trajectory.quat[0, 0], [1.0, 0.0, 0.0, 0.0])
    assert np.isfinite(r2)


# ------------------------------------------------------------------- Gymnasium-speaking code
def test_record_episode_statistics_wrapper():
    env = RecordEpisodeStatistics(gym.make(ENV_ID))
    env.reset(seed=3)
    env.action_space.seed(3)
    returns = []
    for _ in range(4):
        _, r, terminated, truncated, info = env.step(env.action_space.sample())
        assert terminated or truncated
        assert info["episode"]["l"] == 1
        assert info["episode"]["r"] == pytest.approx(r)
        returns.append(r)
        env.reset()
    assert list(env.return_queue) == pytest.approx(returns)
    assert list(env.length_queue) == [1, 1, 1, 1]
    env.close()


# ------------------------------------------------------------------------ action scales
@pytest.mark.parametrize("scale", ["linear", "log"])
def test_action_scale_maps_box_to_the_same_ranges_and_inverts(scale):
    """B_scale / k_scale: -1 and +1 are the range ends, the centre is the arithmetic (linear)
    or geometric (log) mean, and params_to_action inverts action_to_params."""
    task = SaccadeTask(SaccadeConfig(B_scale=scale, k_scale=scale, nthread=1))
    a = np.zeros((3, 9))
    a[0], a[1] = -1.0, 1.0
    p, _ = task.action_to_params(a)
    for name, (lo, hi) in (("B", task.config.B_range), ("k", task.config.k_range)):
        np.testing.assert_allclose(p[name][0], lo)
        np.testing.assert_allclose(p[name][1], hi)
        mid = np.sqrt(lo * hi) if scale == "log" else 0.5 * (lo + hi)
        np.testing.assert_allclose(p[name][2], mid)
    np.testing.assert_allclose(p["D"][2], 0.0, atol=1e-12)  # D stays linear
    rand = np.random.default_rng(0).uniform(-1, 1, (50, 9))
    p, _ = task.action_to_params(rand)
    np.testing.assert_allclose(task.params_to_action(p["B"], p["D"], p["k"]), rand, atol=1e-12)
    task.rollout.close()


def test_log_k_scale_gives_slow_vertical_gains_more_of_the_box():
    """k in 2-6 1/s (the vertical plant's matched gains) spans 0.68 of the log box, 0.33 linear."""
    spans = {}
    for scale in ("linear", "log"):
        task = SaccadeTask(SaccadeConfig(k_scale=scale, nthread=1))
        B = np.full((2, 3), 50.0)
        a = task.params_to_action(B, np.zeros((2, 3)), np.array([[2.0] * 3, [6.0] * 3]))
        spans[scale] = a[1, 2] - a[0, 2]
        task.rollout.close()
    assert spans["log"] > 2.0 * spans["linear"]


def test_unknown_action_scale_is_refused():
    with pytest.raises(ValueError, match="k_scale"):
        SaccadeConfig(k_scale="sqrt")


def test_row_chunked_numpy_work_equals_one_chunk():
    """nthread=2 splits commands, tensions, metrics and costs into row chunks on threads
    (BatchRollout.map_rows); every saccade's numbers equal the one-chunk run's.

    Not compared bit for bit: a chunk is a smaller batch, and a BLAS may pick another kernel
    (another summation order) for another row count. A row that picked up a neighbour's data
    would be off by far more than the round-off allowed here (1e-12 relative, 1e-12 absolute
    for numbers near zero: a few hundred ulp of double precision)."""
    out = {}
    for nt in (1, 2):
        task = SaccadeTask(SaccadeConfig(nthread=nt, horizon_s=0.3))
        rng = np.random.default_rng(4)
        n = 40
        act = rng.uniform(-1, 1, (n, 9))
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        res = task.step(act, quat, np.zeros((n, 3)), rng.uniform(-10, 10, (n, 3)),
                        rng.uniform(-20, 20, (n, 2)))
        out[nt] = res
        task.rollout.close()
    a, b = out[1], out[2]
    pairs = [("reward", a.reward, b.reward)]
    pairs += [(f"costs[{k}]", a.costs[k], b.costs[k]) for k in a.costs]
    pairs += [(f"metrics[{k}]", a.metrics[k], b.metrics[k]) for k in a.metrics]
    pairs += [(k, getattr(a.trajectory, k), getattr(b.trajectory, k))
              for k in ("rotvec", "tension", "u")]
    for key, x, y in pairs:
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=key)


def test_random_restarts_start_chains_settled_at_random_motor_angles():
    """``Restarts``: with fraction 1 every next start has its motors within primary +- range
    (not where the last saccade ended) and the eye at rest there: held motors move it by less
    than 0.05 deg in 0.5 s. With fraction 0 the chains are those of an env without restarts,
    and with 0.5 about half the chains restart."""
    from eyesim.env import Restarts, SaccadeVectorEnv

    n = 48
    envs = {f: SaccadeVectorEnv(n, nthread=1, restarts=Restarts(f, 10.0) if f is not None
                                else None) for f in (None, 0.0, 0.5, 1.0)}
    obs = {f: e.reset(seed=3)[0] for f, e in envs.items()}
    act = np.random.default_rng(0).uniform(-1, 1, (n, 9))
    for f, e in envs.items():
        obs[f] = e.step(act)[0]
    np.testing.assert_array_equal(obs[0.0], obs[None])
    env = envs[1.0]
    u_end = np.degrees(env.last_result.trajectory.u[:, -1])
    u_start = env.batch.u_deg
    assert np.all(np.abs(u_start - env.task.primary_deg) <= 10.0)
    assert np.all(np.abs(u_start - u_end).max(axis=1) > 1e-6)
    np.testing.assert_array_equal(env.batch.omega, 0.0)
    rollout = env.task.rollout
    steps = int(round(0.5 / rollout.dt))
    held = rollout.simulate(np.repeat(np.radians(u_start)[:, None], steps + 1, axis=1),
                            env.batch.quat)
    drift = np.degrees(np.linalg.norm(held.rotvec[:, -1] - held.rotvec[:, 0], axis=1))
    assert drift.max() < 0.05
    half = envs[0.5]
    moved = np.abs(half.batch.u_deg - envs[0.0].batch.u_deg).max(axis=1)  # same first saccade
    assert 12 <= np.count_nonzero(moved > 1e-9) <= 36
    with pytest.raises(ValueError, match="restart fraction"):
        Restarts(1.5)
    for e in envs.values():
        e.close()
