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
import pytest
import rerun as rr
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from eyesim.plant import load_model, motor_quat
from eyesim.recording import (
    GOAL,
    PULLEYS,
    RODS,
    STRINGS_PATH,
    Recorder,
    RecordingPathError,
    SceneGeometry,
    check_writable,
    record_saccades,
)
from eyesim.rollout import BatchRollout
from eyesim.trajectory import MOTORS, STRINGS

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
            if name != "rerun.controls.RowId":
                cols[name].extend(rb.column(name).to_pylist())
    return cols


def seconds(durations):
    return np.array([d.total_seconds() for d in durations])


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
        "/" + STRINGS_PATH, "/" + PULLEYS,
        *(f"/plots/rotation/batch_0/{c}" for c in ("r_x", "r_y", "r_z", "goal_y", "goal_z")),
        "/plots/speed/batch_0/speed",
        *(f"/plots/motors/batch_0/{p}_{m}" for p in "up" for m in MOTORS),
        *(f"/plots/tension/batch_0/{s}" for s in STRINGS),
    }
    assert expected <= set(chunks)
    # the blueprint: a 3-D view of the world and one time-series view per plot group
    views = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            kind = rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
            origin = rb.column("ViewBlueprint:space_origin").to_pylist()[0][0]
            views[origin] = kind
    assert views == {
        "world": "3D", "plots/rotation": "TimeSeries", "plots/speed": "TimeSeries",
        "plots/motors": "TimeSeries", "plots/tension": "TimeSeries",
    }


def test_one_time_point_per_step_and_orientation_matches(recorded, traj):
    _, chunks = recorded
    eye = temporal(chunks, "/world/eye")
    sac = np.array(eye["saccade"])
    t = seconds(eye["time"])
    quat = np.array([q[0] for q in eye["Transform3D:quaternion"]])  # xyzw
    assert len(sac) == N * (T + 1)
    for i in range(N):
        mine = sac == i
        order = np.argsort(t[mine])
        np.testing.assert_allclose(t[mine][order], traj.t, atol=1e-9)
        wxyz = quat[mine][order][:, [3, 0, 1, 2]]
        np.testing.assert_allclose(wxyz, traj.quat[i], atol=2e-7)
    steps = np.array(eye["step"])
    assert sorted(steps) == list(range(N * (T + 1)))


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
    sac, t = np.array(strings["saccade"]), seconds(strings["time"])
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


def test_series_values(recorded, traj):
    _, chunks = recorded
    r_y = temporal(chunks, "/plots/rotation/batch_0/r_y")
    values = np.array(r_y["Scalars:scalars"])  # (T+1, N): one value per saccade
    assert values.shape == (T + 1, N)
    scipy_rv = Rotation.from_quat(traj.quat.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_rotvec()
    np.testing.assert_allclose(values.T, np.degrees(scipy_rv[:, 1]).reshape(N, T + 1),
                               atol=1e-9)
    tension = np.array(temporal(chunks, "/plots/tension/batch_0/SO")["Scalars:scalars"])
    np.testing.assert_allclose(tension.T, traj.tension[:, :, STRINGS.index("SO")])
    pulse = np.array(temporal(chunks, "/plots/motors/batch_0/p_R")["Scalars:scalars"])
    np.testing.assert_allclose(pulse.T, np.degrees(0.1 * traj.u[:, :, 1]))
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
    sac, t = np.array(strings["saccade"]), seconds(strings["time"])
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
    sac, t = np.array(eye["saccade"]), seconds(eye["time"])
    for i in range(N):
        np.testing.assert_allclose(np.sort(t[sac == i]), traj.t[::7], atol=1e-9)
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
    assert sorted(eye["step"]) == list(range(4 * rows))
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
