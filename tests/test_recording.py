"""Recordings of simulated saccades, read back with ``rerun.chunk.RrdReader``.

Logged values are compared with independent computations: MuJoCo's own site positions and
tendon lengths, scipy's rotation vectors, the simulated quaternions.
"""

from __future__ import annotations

import uuid
from collections import defaultdict

import matplotlib
import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.compute  # noqa: F401 (pa.compute)
import pytest
import rerun as rr
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from eyesim import metrics
from eyesim.plant import load_model
from eyesim.recording import (
    GOAL,
    PULLEYS,
    RODS,
    STRINGS_PATH,
    Recorder,
    RecordingPathError,
    SceneGeometry,
    chain_lines,
    check_writable,
    record_saccades,
    scene_framing,
)
from eyesim.rollout import BatchRollout

# eye3's motors and strings and each motor's axis, typed in from models/eye3/README.md
MOTORS, STRINGS = ("H", "R", "L"), ("MR", "LR", "SO", "IR", "SR", "IO")
MOTOR_AXES = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
CHAIN_LINES = chain_lines(MOTORS, STRINGS)


def motor_quat(u: np.ndarray) -> np.ndarray:
    """Rod orientations (3, 4) (w, x, y, z) for motor angles ``u`` (3,) rad, with scipy."""
    xyzw = Rotation.from_rotvec(np.asarray(u)[:, None] * MOTOR_AXES).as_quat()
    return xyzw[:, [3, 0, 1, 2]]

N, T = 3, 200


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def traj(model):
    """Three real saccades: constant commands on one motor each, from primary position."""
    u = np.zeros((N, T + 1, 3))
    u[0, :, 0] = np.radians(12.0)
    u[1, :, 1] = np.radians(-9.0)
    u[2, :, 2] = np.radians(7.0)
    rollout = BatchRollout(model, nthread=1)
    try:
        return rollout.simulate(u, np.tile([1.0, 0.0, 0.0, 0.0], (N, 1)))
    finally:
        rollout.close()


GOALS = np.array([[0.0, 10.0], [-6.0, 0.0], [5.0, 2.0]])


def read(path):
    """Entity path -> list of (static, record batch) of the file's recording store."""
    out = defaultdict(list)
    for chunk in RrdReader(path).stream():
        out[chunk.entity_path].append((chunk.is_static, chunk.to_record_batch()))
    return out


def temporal(chunks, entity):
    """All temporal rows of ``entity`` as one dict of columns (python lists / arrays)."""
    cols = defaultdict(list)
    for static, rb in chunks[entity]:
        if static:
            continue
        for name in rb.schema.names:
            if name == "rerun.controls.RowId":
                continue
            col = rb.column(name)
            if pa.types.is_duration(col.type):  # durations as float seconds (ns exact)
                col = pa.compute.divide(col.cast(pa.int64()).cast(pa.float64()), 1e9)
            cols[name].extend(col.to_pylist())
    return cols


def seconds(durations):
    return np.asarray(durations, dtype=float)


def onset_time(cols, dt=None):
    """Time since onset of each row: its chain time less its saccade's start ``k * H``."""
    t = seconds(cols["chain"])
    horizon = T * 1e-3 + 1e-3 if dt is None else dt
    return t - np.array(cols["saccade"]) * horizon


def blueprint_rows(path):
    """Every blueprint row as {component: first value}, with its entity path."""
    reader = RrdReader(path)
    out = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        rb = chunk.to_record_batch()
        names = [n for n in rb.schema.names if n not in ("rerun.controls.RowId", "log_time")]
        out.append((chunk.entity_path, {n: rb.column(n).to_pylist()[0] for n in names}))
    return out


@pytest.fixture(scope="module")
def recorded(traj, model, tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "saccades.rrd"
    pulses = 0.1 * traj.u
    out = record_saccades(path, traj, GOALS, pulses, model=model)
    return out, read(out)


def test_file_holds_scene_series_and_blueprint(recorded):
    path, chunks = recorded
    reader = RrdReader(path)
    assert [r.application_id for r in reader.recordings()] == ["eyesim"]
    expected = {
        "/world/eye", "/world/eye/globe", "/world/eye/line_of_sight", "/" + GOAL, "/" + RODS,
        "/" + STRINGS_PATH, "/" + PULLEYS, "/chain/goal", "/world/goal/marker",
        *(f"/chain/{g}" for g in ("rotation", "speed", "motors", "tension")),
        *(f"/plots/rotation/batch_0/{c}" for c in ("r_x", "r_y", "r_z", "goal_y", "goal_z")),
        "/plots/speed/batch_0/speed",
        "/main_sequence/batch_0", "/main_sequence/current", "/main_sequence/human_band",
    }
    assert expected <= set(chunks)
    # the blueprint: chain tab (3-D, main sequence, four chain plots) and overlay tab
    views = []
    panel = {}
    for entity, row in blueprint_rows(path):
        if "ViewBlueprint:class_identifier" in row:
            views.append((row["ViewBlueprint:class_identifier"][0],
                          row["ViewBlueprint:space_origin"][0]))
        if entity == "/time_panel":
            panel = row
    assert sorted(views) == sorted([
        ("3D", "world"), ("2D", "main_sequence"), ("2D", "main_sequence"),
        *[("TimeSeries", f"chain/{g}") for g in ("rotation", "speed", "motors", "tension")],
        ("TimeSeries", "plots/rotation"),
        ("TimeSeries", "plots/speed"),
    ])
    assert panel["TimePanelBlueprint:timeline"] == ["chain"]


def test_chain_timeline_is_continuous(recorded, traj):
    """Saccade k sits in [k H, (k + 1) H) on ``chain``: times increase strictly across them."""
    _, chunks = recorded
    horizon = traj.t[-1] + traj.dt
    for entity in ("/world/eye", "/" + STRINGS_PATH, "/chain/rotation", "/chain/tension"):
        chain = seconds(temporal(chunks, entity)["chain"])
        assert len(chain) == N * (T + 1)
        order = np.sort(chain)
        assert np.all(np.diff(order) > 0)
        for i in range(N):
            mine = order[i * (T + 1):(i + 1) * (T + 1)]
            assert i * horizon - 1e-9 <= mine[0] and mine[-1] < (i + 1) * horizon
            np.testing.assert_allclose(mine - i * horizon, traj.t, atol=2e-9)
    eye = temporal(chunks, "/world/eye")
    sac = np.array(eye["saccade"])
    chain = seconds(eye["chain"])
    for i in range(N):
        inside = (chain >= i * horizon) & (chain < (i + 1) * horizon)
        assert np.all(sac[inside] == i)
    goal = temporal(chunks, "/" + GOAL)
    np.testing.assert_allclose(seconds(goal["chain"]), np.arange(N) * horizon, atol=2e-9)


def test_chain_plots_hold_the_plant(recorded, traj):
    """Each chain view's entity holds its lines (``chain_views``), in the order of the chain."""
    _, chunks = recorded
    groups = {"rotation": ("r_x", "r_y", "r_z"), "speed": ("speed",),
              "motors": tuple(f"{x}_{m}" for x in "up" for m in MOTORS), "tension": STRINGS}
    values = np.full((N, T + 1, len(CHAIN_LINES)), np.nan)
    for group, names in groups.items():
        cols = temporal(chunks, f"/chain/{group}")
        order = np.argsort(seconds(cols["chain"]))
        v = np.array(cols["Scalars:scalars"])[order].reshape(N, T + 1, len(names))
        for j, name in enumerate(names):
            values[..., CHAIN_LINES.index(name)] = v[..., j]
    scipy_rv = Rotation.from_quat(traj.quat.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_rotvec()
    np.testing.assert_allclose(values[..., :3], np.degrees(scipy_rv).reshape(N, T + 1, 3),
                               atol=1e-9)
    np.testing.assert_allclose(values[..., 3], np.degrees(np.linalg.norm(traj.omega, axis=-1)))
    p_r = CHAIN_LINES.index("p_R")
    np.testing.assert_allclose(values[..., p_r], np.degrees(0.1 * traj.u[:, :, 1]))
    so = CHAIN_LINES.index("SO")
    np.testing.assert_allclose(values[..., so], traj.tension[:, :, STRINGS.index("SO")])
    goal = temporal(chunks, "/chain/goal")
    np.testing.assert_allclose(np.array(goal["Scalars:scalars"]), np.vstack([GOALS, GOALS[-1:]]))


def test_main_sequence_points(recorded, traj):
    """x = amplitude (deg), y = -peak speed * SPEED_SCALE; a marker per saccade on the chain."""
    from eyesim.recording import SPEED_SCALE

    _, chunks = recorded
    static = [rb for is_static, rb in chunks["/main_sequence/batch_0"] if is_static]
    xy = np.array(static[-1].column("Points2D:positions").to_pylist()[0])
    np.testing.assert_allclose(xy[:, 0], metrics.amplitude(traj.rotvec_deg), rtol=1e-6)
    np.testing.assert_allclose(-xy[:, 1] / SPEED_SCALE, metrics.peak_velocity(np.degrees(
        traj.omega)), rtol=1e-6)
    current = temporal(chunks, "/main_sequence/current")
    assert current["saccade"] == list(range(N))
    np.testing.assert_allclose(np.array([p[0] for p in current["Points2D:positions"]]), xy,
                               rtol=1e-6)


def test_3d_view_frames_the_whole_plant(model):
    """Every point of the plant, rods turned +-30 deg, lies inside the camera's 60 deg cone."""
    geometry = SceneGeometry.from_model(model)
    eye = scene_framing(geometry)
    pos = np.array(eye.position.as_arrow_array().to_pylist()[0])
    target = np.array(eye.look_target.as_arrow_array().to_pylist()[0])
    axis = (target - pos) / np.linalg.norm(target - pos)
    pts = [geometry.world_points(np.array([1.0, 0.0, 0.0, 0.0]), u)
           for u in np.radians([[0, 0, 0], [30, 30, 30], [-30, -30, -30], [30, -30, 30]])]
    pts = np.vstack([*pts, geometry.globe_radius * np.vstack([np.eye(3), -np.eye(3)])])
    rays = (pts - pos) / np.linalg.norm(pts - pos, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip(rays @ axis, -1, 1))).max() < 30.0
    # and not from so far that the plant is a speck: the nearest point within 4 sizes
    size = np.ptp(pts, axis=0).max()
    assert np.linalg.norm(pts - pos, axis=1).min() < 4 * size


def test_learning_curve_rows(model, tmp_path):
    path = tmp_path / "curve.rrd"
    rows = [{"episodes": 0, "reward": -3.0, "alpha": 0.2, "critic_loss": float("nan")},
            {"episodes": 256, "reward": -1.5, "alpha": 0.1, "critic_loss": 0.5}]
    with Recorder(path, model=model, blueprint="training") as rec:
        assert rec.log_curve(rows[:1]) == 1
        assert rec.log_curve(rows) == 1  # only the new one
        assert rec.log_curve(rows) == 0
    chunks = read(path)
    reward = temporal(chunks, "/curve/reward/reward")
    assert reward["episode"] == [0, 256]
    assert [v[0] for v in reward["Scalars:scalars"]] == [-3.0, -1.5]
    loss = [v[0] for v in temporal(chunks, "/curve/losses/critic_loss")["Scalars:scalars"]]
    assert np.isnan(loss[0]) and loss[1] == 0.5
    panel = dict(blueprint_rows(path))["/time_panel"]
    assert panel["TimePanelBlueprint:timeline"] == ["episode"]


def test_one_time_point_per_step_and_orientation_matches(recorded, traj):
    _, chunks = recorded
    eye = temporal(chunks, "/world/eye")
    sac = np.array(eye["saccade"])
    t = onset_time(eye, traj.t[-1] + traj.dt)
    quat = np.array([q[0] for q in eye["Transform3D:quaternion"]])  # xyzw
    assert len(sac) == N * (T + 1)
    for i in range(N):
        mine = sac == i
        order = np.argsort(t[mine])
        np.testing.assert_allclose(t[mine][order], traj.t, atol=2e-9)
        wxyz = quat[mine][order][:, [3, 0, 1, 2]]
        np.testing.assert_allclose(wxyz, traj.quat[i], atol=2e-7)


def test_strings_and_rods_match_mujoco(recorded, traj, model):
    """Logged string paths go through MuJoCo's site positions and have its tendon lengths."""
    _, chunks = recorded
    strings = temporal(chunks, "/" + STRINGS_PATH)
    rods = temporal(chunks, "/" + RODS)
    data = mujoco.MjData(model)
    eye_adr = model.joint("eye").qposadr[0]
    mocap = [model.body_mocapid[model.body(f"rod_{m}").id] for m in MOTORS]
    sites = {}
    for s in STRINGS:
        ten = model.tendon(s).id
        wraps = range(model.tendon_adr[ten], model.tendon_adr[ten] + model.tendon_num[ten])
        sites[s] = [int(model.wrap_objid[w]) for w in wraps]
    sac, t = np.array(strings["saccade"]), onset_time(strings)
    for i in range(N):
        for k in (0, 37, T):
            row = int(np.flatnonzero((sac == i) & np.isclose(t, traj.t[k]))[0])
            data.qpos[eye_adr:eye_adr + 4] = traj.quat[i, k]
            data.mocap_quat[mocap] = motor_quat(traj.u[i, k])
            mujoco.mj_kinematics(model, data)
            for s, strip in zip(STRINGS, strings["LineStrips3D:strips"][row], strict=True):
                np.testing.assert_allclose(strip, data.site_xpos[sites[s]], atol=1e-6)
                length = np.sum(np.linalg.norm(np.diff(strip, axis=0), axis=1))
                assert length == pytest.approx(traj.length[i, k, STRINGS.index(s)], abs=2e-6)
            for m, strip in zip(MOTORS, rods["LineStrips3D:strips"][row], strict=True):
                g = [g for g in range(model.ngeom)
                     if model.geom_bodyid[g] == model.body(f"rod_{m}").id][0]
                half = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
                ends = np.array([data.geom_xpos[g] - half, data.geom_xpos[g] + half])
                np.testing.assert_allclose(np.sort(strip, axis=0), np.sort(ends, axis=0),
                                           atol=1e-6)


def test_geometry_matches_mujoco_at_random_poses(model):
    rng = np.random.default_rng(3)
    geometry = SceneGeometry.from_model(model)
    quat = rng.normal(size=(5, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    u = rng.uniform(-0.5, 0.5, size=(5, 3))
    pts = geometry.world_points(quat, u)
    data = mujoco.MjData(model)
    mocap = [model.body_mocapid[model.body(f"rod_{m}").id] for m in MOTORS]
    for q, uu, p in zip(quat, u, pts, strict=True):
        data.qpos[model.joint("eye").qposadr[0]:][:4] = q
        data.mocap_quat[mocap] = motor_quat(uu)
        mujoco.mj_kinematics(model, data)
        for name, x in zip(geometry.names, p, strict=True):
            if not name.startswith("rod_"):
                np.testing.assert_allclose(x, data.site(name).xpos, atol=1e-12)


def test_plant_scalars_kept_to_float32_precision(recorded, traj):
    """The chain and overlay values are float32 numbers in Rerun's float64 column (the zeroed
    low bits compress: issue 28, item 4), within float32 rounding of the float64 values."""
    _, chunks = recorded
    for entity in ("/chain/rotation", "/chain/speed", "/chain/motors", "/chain/tension",
                   "/plots/speed/batch_0/speed"):
        v = np.array(temporal(chunks, entity)["Scalars:scalars"], dtype=float).ravel()
        v = v[np.isfinite(v)]
        assert v.size and np.array_equal(v.astype(np.float32).astype(float), v), entity
    cols = temporal(chunks, "/chain/tension")
    order = np.argsort(seconds(cols["chain"]))
    v = np.array(cols["Scalars:scalars"])[order].reshape(N, T + 1, len(STRINGS))
    np.testing.assert_allclose(v, traj.tension, rtol=2.0**-24, atol=0)


def test_series_values(recorded, traj):
    _, chunks = recorded
    r_y = temporal(chunks, "/plots/rotation/batch_0/r_y")
    values = np.array(r_y["Scalars:scalars"])  # (T+1, N): one value per saccade
    assert values.shape == (T + 1, N)
    scipy_rv = Rotation.from_quat(traj.quat.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_rotvec()
    np.testing.assert_allclose(values.T, np.degrees(scipy_rv[:, 1]).reshape(N, T + 1),
                               atol=1e-9)
    speed = np.array(temporal(chunks, "/plots/speed/batch_0/speed")["Scalars:scalars"])
    np.testing.assert_allclose(speed.T, np.degrees(np.linalg.norm(traj.omega, axis=-1)))
    goal = np.array(temporal(chunks, "/plots/rotation/batch_0/goal_z")["Scalars:scalars"])
    np.testing.assert_allclose(goal, np.tile(GOALS[:, 1], (2, 1)))


def test_goal_arrow_points_at_goal(recorded):
    _, chunks = recorded
    goal = temporal(chunks, "/" + GOAL)
    vec = np.array([v[0] for v in goal["Arrows3D:vectors"]])
    d = vec / np.linalg.norm(vec, axis=1, keepdims=True)
    expected = Rotation.from_rotvec(
        np.radians(np.column_stack([np.zeros(N), GOALS]))
    ).apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(d, expected, atol=1e-6)
    assert goal["saccade"] == [0, 1, 2]


def _packed(rgba) -> int:
    r, g, b, a = (int(c) for c in rgba)
    return (r << 24) | (g << 16) | (b << 8) | a


def _color_at(strings, traj, flat_index):
    i, k, s = np.unravel_index(flat_index, traj.tension.shape)
    sac, t = np.array(strings["saccade"]), onset_time(strings)
    row = int(np.flatnonzero((sac == i) & np.isclose(t, traj.t[k]))[0])
    return strings["LineStrips3D:colors"][row][s]


def test_tension_colors_span_the_colormap(recorded, traj, model, tmp_path):
    """The range's ends get the colormap's ends: default (0, batch max), or one given."""
    cmap = matplotlib.colormaps["viridis"]
    _, chunks = recorded
    strings = temporal(chunks, "/" + STRINGS_PATH)
    assert _color_at(strings, traj, np.argmax(traj.tension)) == _packed(cmap(1.0, bytes=True))

    lo, hi = float(traj.tension.min()), float(traj.tension.max())
    path = record_saccades(tmp_path / "c.rrd", traj, model=model, tension_range=(lo, hi))
    strings = temporal(read(path), "/" + STRINGS_PATH)
    assert _color_at(strings, traj, np.argmin(traj.tension)) == _packed(cmap(0.0, bytes=True))
    assert _color_at(strings, traj, np.argmax(traj.tension)) == _packed(cmap(1.0, bytes=True))


def test_every_decimates(traj, model, tmp_path):
    path = record_saccades(tmp_path / "d.rrd", traj, model=model, every=7)
    chunks = read(path)
    eye = temporal(chunks, "/world/eye")
    sac, t = np.array(eye["saccade"]), onset_time(eye)
    for i in range(N):
        np.testing.assert_allclose(np.sort(t[sac == i]), traj.t[::7], atol=2e-9)
    r_x = temporal(chunks, "/plots/rotation/batch_0/r_x")
    np.testing.assert_allclose(seconds(r_x["time"]), traj.t[::7], atol=1e-9)
    with pytest.raises(ValueError, match="every"):
        record_saccades(tmp_path / "e.rrd", traj, model=model, every=0)
    assert not (tmp_path / "e.rrd").exists()


def test_recorder_appends_episodes(traj, model, tmp_path):
    path = tmp_path / "training.rrd"
    with Recorder(path, model=model) as rec:
        assert rec.log(traj[:2], GOALS[:2], episode=10, every=50) == "episode_10"
        assert rec.log(traj[:2], GOALS[:2], episode=20, every=50) == "episode_20"
    chunks = read(path)
    eye = temporal(chunks, "/world/eye")
    rows = len(range(0, T + 1, 50))
    assert sorted(set(eye["saccade"])) == [0, 1, 2, 3]
    ep = np.array(eye["episode"])
    assert np.all(ep[np.array(eye["saccade"]) < 2] == 10)
    assert np.all(ep[np.array(eye["saccade"]) >= 2] == 20)
    chain = np.sort(seconds(eye["chain"]))  # the second batch continues the chain
    assert len(chain) == 4 * rows and np.all(np.diff(chain) > 0)
    assert chain[-1] == pytest.approx(3 * (T * 1e-3 + 1e-3) + traj.t[::50][-1])
    for e in (10, 20):
        r_y = temporal(chunks, f"/plots/rotation/episode_{e}/r_y")
        assert r_y["episode"] == [e] * rows
        goal = temporal(chunks, f"/plots/rotation/episode_{e}/goal_y")
        assert goal["episode"] == [e, e]
    assert temporal(chunks, "/" + GOAL)["episode"] == [10, 10, 20, 20]


def test_unwritable_path_gives_clear_error(traj, model, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    bad = blocker / "run" / "saccades.rrd"
    with pytest.raises(RecordingPathError, match="a_file") as info:
        check_writable(bad)
    assert isinstance(info.value, OSError)
    assert str(bad) in str(info.value)
    with pytest.raises(RecordingPathError, match="saccades.rrd"):
        record_saccades(bad, traj, model=model)
    with pytest.raises(RecordingPathError, match="directory"):
        check_writable(tmp_path)


def test_check_writable_creates_missing_folders(tmp_path):
    path = tmp_path / "new" / "deeper" / "x.rrd"
    assert check_writable(path) == path
    assert path.parent.is_dir() and not path.exists()


def test_logs_into_a_given_stream(traj, model, tmp_path):
    """With ``recording=`` the caller's stream (here an in-memory sink) gets the data."""
    stream = rr.RecordingStream("caller-app", recording_id=uuid.uuid4())
    memory = stream.memory_recording()
    assert record_saccades(None, traj, model=model, recording=stream, every=20) is None
    stream.flush()
    path = tmp_path / "memory.rrd"
    path.write_bytes(memory.drain_as_bytes())
    chunks = read(path)
    assert len(temporal(chunks, "/world/eye")["saccade"]) == N * len(range(0, T + 1, 20))
    assert [r.application_id for r in RrdReader(path).recordings()] == ["caller-app"]
