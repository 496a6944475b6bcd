"""The MJCF eye plant (models/eye3/eye3.xml via eyesim.plant, eyesim.rollout) against plant.md.

Every expected figure here is typed in from ``docs/reference/plant.md`` (the reference
simulator of John et al. 2021, PLOS Comput Biol 17(5)) or computed independently in this file
(plain geometry with scipy rotations, finite differences, a settling-time rule written inline);
none is read back from the code under test.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from eyesim.plant import MODEL_PATH, ModelLoadError, Plant, load_model
from eyesim.rollout import BatchRollout
from eyesim.trajectory import Trajectory

# ----------------------------------------------------------------------------------------------
# Figures typed in from docs/reference/plant.md ("Geometry"); strings MR LR SO IR SR IO.
PIVOT = {"H": (-0.323, 0.0, 0.0), "R": (-0.436, -0.0835, 0.0), "L": (-0.436, 0.0835, 0.0)}
AXIS = {"H": (0.0, 0.0, 1.0), "R": (0.0, 1.0, 0.0), "L": (0.0, 1.0, 0.0)}
PULLEY_UPPER = (-0.2055, 0.0, 0.0525)
PULLEY_LOWER = (-0.2055, 0.0, -0.0525)
# string: (motor, tip offset in the rod frame at u = 0, via point or None, insertion, L0, k)
STRING_TABLE = {
    "MR": ("H", (0, 0.14, 0), None, (0.0070, 0.07498, 0.0), 0.24, 25.0),
    "LR": ("H", (0, -0.14, 0), None, (0.0070, -0.07498, 0.0), 0.24, 25.0),
    "SO": ("R", (0, 0, 0.10), PULLEY_UPPER, (0.0070, 0.05302, 0.05302), 0.36, 16.6667),
    "IR": ("R", (0, 0, -0.10), PULLEY_LOWER, (0.0070, 0.05302, -0.05302), 0.36, 16.6667),
    "SR": ("L", (0, 0, 0.10), PULLEY_UPPER, (0.0070, -0.05302, 0.05302), 0.36, 16.6667),
    "IO": ("L", (0, 0, -0.10), PULLEY_LOWER, (0.0070, -0.05302, -0.05302), 0.36, 16.6667),
}
NAMES = tuple(STRING_TABLE)
L0 = np.array([STRING_TABLE[s][4] for s in NAMES])
K = np.array([STRING_TABLE[s][5] for s in NAMES])

# docs/reference/plant.md, "Reference equilibria": u_R, u_H, u_L (deg) ->
# r_x, r_y, r_z (axis * angle, deg, Listing frame).
REFERENCE_EQUILIBRIA = [
    ((0, 10, 0), (0.00, 0.00, 14.67)),
    ((0, -15, 0), (0.00, 0.00, -22.08)),
    ((8, 0, 8), (0.00, 25.42, 0.00)),
    ((-8, 0, -8), (0.00, -25.42, 0.00)),
    ((6, 0, -6), (-1.89, 0.00, 0.00)),
    ((6, 12, 6), (-0.49, 18.75, 17.72)),
]
# docs/reference/plant.md small-angle static gains: r_z ~ 1.46 u_H, r_y ~ 1.57 (u_R + u_L).
GAIN_H, GAIN_V = 1.46, 1.57
# docs/reference/plant.md dynamics: 95% settling of a motor step, s.
T95_HORIZONTAL, T95_VERTICAL = 0.17, 0.6

PRIMARY = np.array([1.0, 0.0, 0.0, 0.0])


def u_hrl(u_r: float, u_h: float, u_l: float) -> np.ndarray:
    """plant.md's table lists (u_R, u_H, u_L) in degrees; the plant takes (H, R, L) in rad."""
    return np.radians([u_h, u_r, u_l])


def scipy_rot(quat_wxyz: np.ndarray) -> Rotation:
    q = np.asarray(quat_wxyz, dtype=float)
    return Rotation.from_quat(np.concatenate([q[..., 1:], q[..., :1]], axis=-1))


def geometric_lengths(u: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Path lengths tip -> (pulley) -> insertion from plant.md's coordinates, (..., 6) m.

    ``u`` (..., 3) motor angles H, R, L in rad; ``quat`` (..., 4) eye orientation (w, x, y, z).
    """
    u = np.asarray(u, dtype=float)
    eye = scipy_rot(np.asarray(quat).reshape(-1, 4))
    u_flat = u.reshape(-1, 3)
    out = []
    for name in NAMES:
        motor, tip0, via, ins0, _, _ = STRING_TABLE[name]
        angle = u_flat[:, "HRL".index(motor)]
        rod = Rotation.from_rotvec(angle[:, None] * np.array(AXIS[motor]))
        tip = np.array(PIVOT[motor]) + rod.apply(np.array(tip0, dtype=float))
        ins = eye.apply(np.array(ins0))
        if via is None:
            length = np.linalg.norm(ins - tip, axis=-1)
        else:
            via = np.array(via)
            length = np.linalg.norm(via - tip, axis=-1) + np.linalg.norm(ins - via, axis=-1)
        out.append(length)
    return np.stack(out, axis=-1).reshape(u.shape[:-1] + (6,))


def settling_time_95(t: np.ndarray, rotvec: np.ndarray) -> float:
    """Time after which |v(t) - v(0)| stays within 5% of its final value (last exit + dt)."""
    d = np.linalg.norm(rotvec - rotvec[0], axis=-1)
    outside = np.abs(d - d[-1]) > 0.05 * d[-1]
    last = np.nonzero(outside)[0][-1]
    return float(t[min(last + 1, len(t) - 1)])


@pytest.fixture(scope="module")
def rollout():
    br = BatchRollout(nthread=2)
    yield br
    br.close()


def hold(u_hrl_rad: np.ndarray, steps: int) -> np.ndarray:
    """Constant commands (N, steps+1, 3) from motor angles (N, 3)."""
    u = np.atleast_2d(u_hrl_rad)
    return np.repeat(u[:, None, :], steps + 1, axis=1)


# ------------------------------------------------------------------------------- equilibria
@pytest.mark.parametrize(
    "motors_deg, expected_deg", REFERENCE_EQUILIBRIA, ids=[str(r[0]) for r in REFERENCE_EQUILIBRIA]
)
def test_reference_equilibria(motors_deg, expected_deg):
    plant = Plant()
    plant.reset()
    plant.settle(u_hrl(*motors_deg), duration=5.0)
    # settled: the eye no longer moves (< 0.01 deg/s)
    assert np.degrees(np.linalg.norm(plant.omega)) < 1e-2
    np.testing.assert_allclose(np.degrees(plant.rotvec), expected_deg, rtol=0, atol=0.3)


def test_rest_is_balanced_and_pretensioned():
    plant = Plant()
    plant.reset()
    np.testing.assert_allclose(plant.spring_torque(), 0.0, atol=1e-9)
    # independent geometry from docs/reference/plant.md's coordinates
    length = geometric_lengths(np.zeros(3), PRIMARY)
    np.testing.assert_allclose(plant.lengths, length, rtol=0, atol=1e-12)
    tension = K * np.maximum(length - L0, 0.0)
    np.testing.assert_allclose(plant.tensions, tension, rtol=1e-9, atol=0)
    assert np.all(tension > 0)
    np.testing.assert_allclose(tension[:2], 2.4, atol=0.05)  # MR, LR
    np.testing.assert_allclose(tension[2:], 1.8, atol=0.05)  # SO, IR, SR, IO


def test_spring_torque_matches_string_forces_off_primary():
    """Away from rest the torque is sum_i T_i (moment arm), the arm from plant.md's geometry."""
    plant = Plant()
    u = u_hrl(6, 12, 6)
    quat = Rotation.from_rotvec(np.radians([1.0, 10.0, 8.0])).as_quat()
    quat = np.concatenate([quat[3:], quat[:3]])
    plant.reset(quat=quat, u=u)
    tension = K * np.maximum(geometric_lengths(u, quat) - L0, 0.0)
    # torque = sum over strings of p x (T * unit vector from insertion p toward the string's
    # previous point (tip or pulley)), all in the head frame
    eye = scipy_rot(quat)
    expected = np.zeros(3)
    for i, name in enumerate(NAMES):
        motor, tip0, via, ins0, _, _ = STRING_TABLE[name]
        p = eye.apply(np.array(ins0))
        if via is None:
            rod = Rotation.from_rotvec(u["HRL".index(motor)] * np.array(AXIS[motor]))
            toward = np.array(PIVOT[motor]) + rod.apply(np.array(tip0, dtype=float))
        else:
            toward = np.array(via)
        e = (toward - p) / np.linalg.norm(toward - p)
        expected += np.cross(p, tension[i] * e)
    np.testing.assert_allclose(plant.spring_torque(), expected, rtol=1e-9, atol=1e-12)


def test_no_string_slack_in_working_range(rollout):
    """A grid of held motor angles covering +-35 deg of eye orientation: all strings taut."""
    amplitude = 35.0
    u_h = np.linspace(-1, 1, 7) * amplitude / GAIN_H  # r_z ~ 1.46 u_H
    u_v = np.linspace(-1, 1, 7) * amplitude / (2 * GAIN_V)  # r_y ~ 1.57 (u_R + u_L)
    u_t = np.array([-2.0, 0.0, 2.0])  # u_R - u_L: some torsion as well (~ -0.16 per deg)
    h, v, t = np.meshgrid(u_h, u_v, u_t, indexing="ij")
    u = np.radians(np.stack([h.ravel(), v.ravel() + t.ravel() / 2, v.ravel() - t.ravel() / 2], -1))
    steps = int(round(3.0 / rollout.dt))
    traj = rollout.simulate(hold(u, steps), np.tile(PRIMARY, (len(u), 1)))
    assert not traj.diverged.any()
    quat = traj.quat[:, -1]
    assert np.degrees(np.linalg.norm(traj.omega[:, -1], axis=-1)).max() < 0.05  # settled
    rotvec = np.degrees(Rotation.from_quat(quat[:, [1, 2, 3, 0]]).as_rotvec())
    # the grid really covers +-35 deg horizontally and vertically (its corners too)
    assert rotvec[:, 2].max() >= 34.0 and rotvec[:, 2].min() <= -34.0
    assert rotvec[:, 1].max() >= 34.0 and rotvec[:, 1].min() <= -34.0
    corner = (np.abs(rotvec[:, 1]) > 33.0) & (np.abs(rotvec[:, 2]) > 33.0)
    assert corner.sum() >= 4
    length = geometric_lengths(u, quat)
    np.testing.assert_allclose(traj.length[:, -1], length, rtol=0, atol=1e-9)
    tension = K * (length - L0)
    assert tension.min() > 0.1, f"string nearly slack: min tension {tension.min():.3f} N"


# ------------------------------------------------------------------------------ string law
def _single_string_model(index: int) -> mujoco.MjModel:
    """A copy of the model in which only string ``index`` has stiffness (others and damping 0)."""
    model = copy.copy(load_model())
    keep = model.tendon_stiffness[index]
    model.tendon_stiffness[:] = 0.0
    model.tendon_stiffness[index] = keep
    model.tendon_damping[:] = 0.0
    model.dof_damping[:] = 0.0
    return model


@pytest.mark.parametrize("index", range(6), ids=NAMES)
def test_string_is_tension_only(index):
    model = _single_string_model(index)
    data = mujoco.MjData(model)
    # an eccentric orientation, so every string has a non-trivial moment arm
    q = Rotation.from_rotvec(np.radians([2.0, -15.0, 20.0])).as_quat()
    data.qpos[:4] = np.concatenate([q[3:], q[:3]])
    data.qvel[:] = np.array([0.3, -0.2, 0.5])  # no velocity-dependent force may appear
    mujoco.mj_forward(model, data)
    length = data.ten_length[index]
    jac = data.ten_J.reshape(model.ntendon, model.nv)[index]
    k = K[index]
    assert model.tendon_stiffness[index] == pytest.approx(k, rel=1e-6)

    # stretched (L > L0 = docs/reference/plant.md's rest length): force -J^T k (L - L0)
    assert length > L0[index]
    np.testing.assert_allclose(
        data.qfrc_passive, -jac * k * (length - L0[index]), rtol=1e-9, atol=1e-15
    )
    assert np.abs(data.qfrc_passive).max() > 1e-3

    # pulled shorter than its rest length (L0 raised above L): no force at all
    model.tendon_lengthspring[index] = [0.0, length + 0.01]
    mujoco.mj_forward(model, data)
    np.testing.assert_array_equal(data.qfrc_passive, 0.0)


# -------------------------------------------------------------------------------- dynamics
STEPS = [
    ("horizontal +5", (0, 5, 0), T95_HORIZONTAL),
    ("horizontal +10", (0, 10, 0), T95_HORIZONTAL),
    ("horizontal -15", (0, -15, 0), T95_HORIZONTAL),
    ("vertical +5", (5, 0, 5), T95_VERTICAL),
    ("vertical -3", (-3, 0, -3), T95_VERTICAL),
]


def test_step_responses_settle_overdamped(rollout):
    """Motor steps at t = 0, held 3 s: 95% settling ~0.17 s (H), ~0.6 s (V); overshoot < 1%."""
    u = np.array([u_hrl(*s[1]) for s in STEPS])
    steps = int(round(3.0 / rollout.dt))
    traj = rollout.simulate(hold(u, steps), np.tile(PRIMARY, (len(u), 1)))
    rotvec = Rotation.from_quat(traj.quat.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_rotvec()
    rotvec = rotvec.reshape(traj.quat.shape[:2] + (3,))
    for i, (name, _, t95_expected) in enumerate(STEPS):
        t95 = settling_time_95(traj.t, rotvec[i])
        assert t95 == pytest.approx(t95_expected, rel=0.25), name
        d = np.linalg.norm(rotvec[i] - rotvec[i, 0], axis=-1)
        assert d.max() / d[-1] - 1.0 < 0.01, name
        # "final" is settled: the last 0.5 s moves less than 0.01% of the amplitude
        tail = d[-int(0.5 / rollout.dt) :]
        assert tail.max() - tail.min() < 1e-4 * d[-1], name


@pytest.mark.parametrize("u_h", [-20.0, -8.0, 8.0, 20.0])
def test_pure_horizontal_equilibrium_has_no_torsion(u_h):
    plant = Plant()
    plant.reset()
    plant.settle(u_hrl(0.0, u_h, 0.0), duration=3.0)
    rotvec = np.degrees(plant.rotvec)
    assert abs(rotvec[2]) > 5.0  # it did turn
    assert abs(rotvec[0]) < 0.05


@pytest.mark.parametrize("u_v", [-10.0, -4.0, 4.0, 10.0])
def test_pure_vertical_equilibrium_has_no_torsion(u_v):
    plant = Plant()
    plant.reset()
    plant.settle(u_hrl(u_v, 0.0, u_v), duration=3.0)
    rotvec = np.degrees(plant.rotvec)
    assert abs(rotvec[1]) > 5.0
    assert abs(rotvec[0]) < 0.05


# ------------------------------------------------------------------------------ load_model
def test_load_model_default_is_the_repository_model():
    model = load_model()
    assert model.nu == 0 and model.nmocap == 3 and model.ntendon == 6
    assert model.opt.timestep == pytest.approx(1e-3)
    np.testing.assert_array_equal(model.opt.gravity, 0.0)
    assert MODEL_PATH.name == "eye3.xml" and MODEL_PATH.is_file()


def test_load_model_missing_file(tmp_path):
    path = tmp_path / "no_such_eye.xml"
    with pytest.raises(ModelLoadError) as info:
        load_model(path)
    assert str(path) in str(info.value)


def test_load_model_malformed_xml(tmp_path):
    path = tmp_path / "broken_eye.xml"
    path.write_text("<mujoco model='broken'>\n  <worldbody>\n    <body name='a'>\n</mujoco>\n")
    with pytest.raises(ValueError) as direct:  # MuJoCo's own reason, for comparison
        mujoco.MjModel.from_xml_path(str(path))
    with pytest.raises(ModelLoadError) as info:
        load_model(path)
    message = str(info.value)
    assert str(path) in message
    reason = str(direct.value).strip().splitlines()[0]
    assert reason and reason in message


# --------------------------------------------------------------------------------- rollout
def _commands(steps: int, dt: float) -> np.ndarray:
    """Two smooth, different command sequences (2, steps+1, 3) rad: a ramp-and-hold and a wave."""
    t = np.arange(steps + 1) * dt
    ramp = np.clip(t / 0.05, 0.0, 1.0)[:, None] * np.radians([12.0, 5.0, 3.0])
    wave = np.radians([-8.0, 4.0, -4.0]) * np.sin(2 * np.pi * 3.0 * t)[:, None]
    return np.stack([ramp, wave])


def test_batch_rollout_matches_python_stepping(rollout):
    steps = 300
    u = _commands(steps, rollout.dt)
    quat0 = np.array([PRIMARY, [0.98, 0.0, 0.1, -0.17]])
    quat0 /= np.linalg.norm(quat0, axis=1, keepdims=True)
    traj = rollout.simulate(u, quat0)
    plant = Plant()
    for n in range(2):
        plant.reset(quat=quat0[n], u=u[n, 0])
        quat, omega, length = [plant.quat], [plant.omega], [plant.lengths]
        for k in range(1, steps + 1):
            plant.step()  # with the rods at u[n, k - 1]
            plant.set_motors(u[n, k])
            quat.append(plant.quat)
            omega.append(plant.omega)
            length.append(plant.lengths)
        np.testing.assert_allclose(traj.quat[n], quat, rtol=0, atol=1e-12)
        np.testing.assert_allclose(traj.omega[n], omega, rtol=0, atol=1e-12)
        np.testing.assert_allclose(traj.length[n], length, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.t, np.arange(steps + 1) * rollout.dt, atol=1e-15)
    np.testing.assert_array_equal(traj.u, u)


def test_omega_is_head_frame_derivative_of_quat(rollout):
    """omega ~ rotvec(R(t+dt) R(t-dt)^-1) / (2 dt), the head-frame velocity, after the onset.

    MuJoCo's Euler-type integrators move the position with the new velocity, so the central
    difference is off by about |d omega/dt| dt / 2: the tolerance is |d omega/dt| dt.
    """
    steps = 600
    # start eccentric (20 deg left) and step vertically + horizontally: the rotation axis
    # turns, so head-frame and eye-frame velocities differ
    q0 = Rotation.from_rotvec(np.radians([0.0, 0.0, 20.0])).as_quat()[[3, 0, 1, 2]]
    u = hold(u_hrl(6.0, 5.0, 6.0), steps)
    traj = rollout.simulate(u, q0[None])
    rot = Rotation.from_quat(traj.quat[0][:, [1, 2, 3, 0]])
    dt = rollout.dt
    fd = (rot[2:] * rot[:-2].inv()).as_rotvec() / (2 * dt)
    omega = traj.omega[0, 1:-1]
    alpha = np.linalg.norm(traj.omega[0, 2:] - traj.omega[0, :-2], axis=-1) / (2 * dt)
    after = traj.t[1:-1] > 0.02
    peak = np.linalg.norm(omega, axis=-1).max()
    assert peak > 1.0  # rad/s: a real movement
    err = np.linalg.norm(fd - omega, axis=-1)
    tol = alpha * dt + 1e-6 * peak
    assert np.all(err[after] < tol[after])
    # sharper: the backward difference is exactly omega_k (position moved by the new velocity),
    # which also pins the sample alignment: omega[k] carried the eye from sample k-1 to k
    bd = (rot[1:] * rot[:-1].inv()).as_rotvec() / dt
    np.testing.assert_allclose(bd, traj.omega[0, 1:], rtol=0, atol=1e-9)
    # the same comparison in the eye frame fails: the check can tell the frames apart
    body = rot[1:-1].inv().apply(omega)
    assert np.linalg.norm(fd - body, axis=-1)[after].max() > 0.05 * peak


def test_rollout_tensions_on_first_use_are_the_string_law_of_the_lengths(rollout):
    """The batched rollout leaves the tensions to first use: the whole array, the last
    sample and the slack mask agree with K max(L - L0, 0) of the recorded lengths, also for
    a slack string (one stretched too little, a string law with its L0 raised)."""
    u = np.radians([[10.0, -5.0, 3.0], [-20.0, 8.0, 8.0]])
    traj = rollout.simulate(hold(u, 50), np.tile(PRIMARY, (2, 1)))
    assert "tension" not in traj.__dict__
    final = traj.tension_final
    slack = traj.slack
    assert "tension" not in traj.__dict__  # neither computed the whole array
    expected = K * np.maximum(traj.length - L0, 0.0)
    np.testing.assert_allclose(traj.tension, expected, rtol=1e-12, atol=1e-12)
    # exact: the same law on a slice of the same lengths; -, * and max are correctly rounded,
    # so no vectorised loop can round them differently
    np.testing.assert_array_equal(final, traj.tension[:, -1])
    np.testing.assert_array_equal(slack, traj.tension <= 0.0)
    # a law under which string 0 is slack at some samples and taut at others
    law = copy.copy(traj.string_law)
    law.rest_length = law.rest_length.copy()
    law.rest_length[0] = np.median(traj.length[..., 0])
    lazy = Trajectory(t=traj.t, quat=traj.quat, omega=traj.omega, u=traj.u,
                      length=traj.length, string_law=law)
    assert 0 < lazy.slack[..., 0].sum() < lazy.slack[..., 0].size
    np.testing.assert_array_equal(lazy.slack, lazy.tension <= 0.0)
    np.testing.assert_array_equal(lazy.rows(slice(1, 2)).tension_final, lazy.tension[1:, -1])
    with pytest.raises(ValueError, match="string law"):
        Trajectory(t=traj.t, quat=traj.quat, omega=traj.omega, u=traj.u, length=traj.length)
