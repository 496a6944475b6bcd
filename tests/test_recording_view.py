"""What a viewer opening a recording sees, checked in the file (issue 28) and the recordings
surviving a kill (issue 27, item 2).

Read back with ``rerun.chunk.RrdReader``: the blueprint's time ranges and time panel (the
timeline each file opens on, loop mode "all" so the viewer plays from the first time rather
than following the end), the order of the chunks (static data and every entity's first values
before the bulk of the scene), the learning curve against ``metrics.csv``, and a training run
killed with SIGKILL at an evaluation, resumed, against the same run uninterrupted.
"""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute  # noqa: F401 (pa.compute)
import pytest
from hydra import compose, initialize_config_dir
from rerun.chunk import RrdReader

from agents import train as train_mod
from eyesim import recording
from eyesim.plant import load_model
from eyesim.rollout import BatchRollout

# the checks train and resume small runs to record them: the slow suite (make test-all, CI)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
PY = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() \
    else sys.executable
TINY = [
    "train.episodes=384", "train.batch_envs=64", "train.eval_every=128", "train.eval_chains=2",
    "train.eval_saccades=4", "train.learning_starts=64", "train.random_episodes=64",
    "train.progress=false", "env.nthread=1", "record.enabled=true", "record.every=8",
    "eval.enabled=false", "train.torch_threads=1",
]
EVALS = [0, 128, 256, 384]  # the evaluations of TINY


def make_cfg(overrides=()):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def chunks_in_order(path):
    """(entity, is_static, record batch) of the recording store, in file order."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete file: no "truncated" warning
        return [(c.entity_path, c.is_static, c.to_record_batch())
                for c in RrdReader(path).stream().to_chunks()]


def blueprint(path):
    """Blueprint rows: entity path -> {component: first value}."""
    reader = RrdReader(path)
    out = {}
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = chunk.to_record_batch()
        row = out.setdefault(chunk.entity_path, {})
        for n in rb.schema.names:
            if n not in ("rerun.controls.RowId", "log_time", "blueprint"):
                row[n] = rb.column(n).to_pylist()[0]
    return out


def views(bp):
    """View entity -> (class, origin, name, its property rows by archetype)."""
    out = {}
    for entity, row in bp.items():
        if "ViewBlueprint:class_identifier" in row:
            props = {e.rsplit("/", 1)[1]: r for e, r in bp.items() if e.startswith(entity + "/")}
            out[entity] = (row["ViewBlueprint:class_identifier"][0],
                           row["ViewBlueprint:space_origin"][0],
                           row["ViewBlueprint:display_name"][0], props)
    return out


def column(rb, name):
    col = rb.column(name)
    if pa.types.is_duration(col.type):
        col = pa.compute.divide(col.cast(pa.int64()).cast(pa.float64()), 1e9)
    return col.to_pylist()


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def saccades(model, tmp_path_factory):
    """Twenty simulated saccades (constant commands) written by record_saccades."""
    n, t = 20, 120
    rng = np.random.default_rng(3)
    u = np.zeros((n, t + 1, 3))
    u[:] = np.radians(rng.uniform(-10.0, 10.0, (n, 1, 3)))
    rollout = BatchRollout(model, nthread=1)
    try:
        traj = rollout.simulate(u, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
    finally:
        rollout.close()
    goals = rng.uniform(-15.0, 15.0, (n, 2))
    path = tmp_path_factory.mktemp("view") / "saccades.rrd"
    recording.record_saccades(path, traj, goals, 0.1 * traj.u, model=model, every=4)
    return path, traj


def test_saccades_rrd_opens_on_the_chain_playing_from_its_start(saccades):
    path, _ = saccades
    bp = blueprint(path)
    panel = bp["/time_panel"]
    assert panel["TimePanelBlueprint:timeline"] == ["chain"]
    assert panel["TimePanelBlueprint:loop_mode"] == [3]  # LoopMode.All: plays from the start
    # the chain tab is the active one, and its plots scroll with the cursor on `chain`
    for cls, origin, _, props in views(bp).values():
        if cls == "TimeSeries" and origin.startswith("chain/"):
            (rng,) = props["VisibleTimeRanges"]["VisibleTimeRanges:ranges"]
            assert rng["timeline"] == "chain"
            assert rng["range"]["start"] < 0 < rng["range"]["end"]
        if cls == "TimeSeries" and origin.startswith("plots/"):
            assert props["PlotLegend"]["PlotLegend:visible"] == [False]  # not one per saccade


def test_static_data_and_first_values_come_first(saccades):
    """A file still streaming in shows the scene: static chunks, the goals, the main
    sequence and every chain plot's first saccade precede the scene of the second saccade."""
    path, traj = saccades
    chunks = chunks_in_order(path)
    eye = [i for i, (e, s, _) in enumerate(chunks) if e == "/" + recording.EYE and not s]
    assert len(eye) == traj.n  # one chunk per saccade
    second = eye[1]
    static = [i for i, (_, s, _) in enumerate(chunks) if s]
    assert max(static) < eye[0]
    first_temporal = {}
    for i, (e, s, _) in enumerate(chunks):
        if not s:
            first_temporal.setdefault(e, i)
    for entity in ("/" + recording.GOAL, "/" + recording.GOAL_MARKER, "/chain/goal",
                   "/main_sequence/current", "/chain/rotation", "/chain/speed",
                   "/chain/motors", "/chain/tension", "/world/strings", "/world/rods"):
        assert first_temporal[entity] < second, entity
    # the goal markers sit where the goal arrows end
    arrows = next(rb for e, s, rb in chunks if e == "/" + recording.GOAL and not s)
    marks = next(rb for e, s, rb in chunks if e == "/" + recording.GOAL_MARKER and not s)
    tips = (np.array([o[0] for o in column(arrows, "Arrows3D:origins")])
            + np.array([v[0] for v in column(arrows, "Arrows3D:vectors")]))
    np.testing.assert_allclose(np.array([p[0] for p in column(marks, "Points3D:positions")]),
                               tips, atol=1e-6)  # float32 storage


def test_recording_is_written_to_a_partial_name_and_renamed(model, tmp_path, saccades):
    _, traj = saccades
    path = tmp_path / "s.rrd"
    rec = recording.Recorder(path, model=model)
    rec.log(traj[np.arange(2)], every=10)
    assert recording.partial_path(path).is_file() and not path.exists()
    rec.close()
    assert path.is_file() and not recording.partial_path(path).exists()
    assert chunks_in_order(path)  # complete: reads without a truncation warning


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run = tmp_path_factory.mktemp("whole") / "run"
    train_mod.train(make_cfg(TINY), run)
    return run


KILLER = """
import os, signal, sys
from hydra import compose, initialize_config_dir
from agents import train
with initialize_config_dir(config_dir=sys.argv[1], version_base="1.3"):
    cfg = compose("config", overrides=sys.argv[3:])
def on_eval(agent, task, row):  # the evaluation after the second checkpoint, before its row
    if row["episodes"] == 256:
        os.kill(os.getpid(), signal.SIGKILL)
train.train(cfg, sys.argv[2], on_eval=on_eval)
"""


@pytest.fixture(scope="module")
def resumed(tmp_path_factory):
    """TINY killed (SIGKILL) inside the evaluation at 256 saccades, then resumed."""
    run = tmp_path_factory.mktemp("killed") / "run"
    proc = subprocess.run([PY, "-c", KILLER, str(ROOT / "conf"), str(run), *TINY], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    left = sorted(p.name for p in run.iterdir())
    assert "training.rrd" not in left and "training.rrd.partial" in left
    train_mod.train(make_cfg([*TINY, "resume=true"]), run)
    return run


def curve_rows(path):
    """Column -> (episodes, values) of the learning curve in the file."""
    out = {}
    for entity, static, rb in chunks_in_order(path):
        if entity.startswith("/curve/") and not static:
            name = entity.rsplit("/", 1)[1]
            ep, val = out.setdefault(name, ([], []))
            ep.extend(column(rb, "episode"))
            val.extend(v[0] for v in column(rb, "Scalars:scalars"))
    return out


@pytest.mark.parametrize("which", ["uninterrupted", "resumed"])
def test_learning_curve_equals_metrics_csv(which, request):
    run = request.getfixturevalue(which)
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert [int(r["episodes"]) for r in rows] == EVALS
    curve = curve_rows(run / "training.rrd")
    for name in rows[0]:
        if name == "episodes":
            continue
        ep, values = curve[name]
        assert ep == EVALS, name
        expected = [float(r[name]) for r in rows]
        # the file holds the float64 metrics.csv was written from; csv prints repr (exact)
        np.testing.assert_array_equal(values, expected, err_msg=name)
    bp = blueprint(run / "training.rrd")
    assert bp["/time_panel"]["TimePanelBlueprint:timeline"] == ["episode"]
    curve_views = [v for v in views(bp).values() if v[1].startswith("curve/")]
    assert {v[1] for v in curve_views} >= {"curve/cost_energy", "curve/cost_accuracy",
                                           "curve/updates", "curve/wall"}
    for _, origin, _, props in curve_views:  # the whole run on open, not +-1000 episodes
        assert props["TimeAxis"]["TimeAxis:view_range"] == [{"start": 0, "end": EVALS[-1]}], origin
    (fig7,) = [v for v in views(bp).values() if v[1] == recording.FIG7]
    (rng,) = fig7[3]["VisibleTimeRanges"]["VisibleTimeRanges:ranges"]
    assert rng == {"timeline": "episode", "range": {"start": None, "end": 0}}  # up to cursor


def fig7_stages(path):
    """Episode -> the Fig. 7 strips of that evaluation."""
    out = {}
    for entity, static, rb in chunks_in_order(path):
        if entity == f"/{recording.FIG7}/stages" and not static:
            for e, strips in zip(column(rb, "episode"), column(rb, "LineStrips2D:strips"),
                                 strict=True):
                assert e not in out, f"episode {e} twice"
                out[e] = np.array(strips)
    return out


def test_resumed_recording_holds_every_evaluation_once(uninterrupted, resumed):
    """After the kill and resume, training.rrd has what the uninterrupted run's has: the Fig. 7
    stages of every evaluation (equal up to float noise between two processes), and each
    evaluation's saccades once on the scene and chain timelines."""
    assert not recording.partial_path(resumed / "training.rrd").exists()
    whole, again = fig7_stages(uninterrupted / "training.rrd"), fig7_stages(
        resumed / "training.rrd")
    assert sorted(whole) == sorted(again) == EVALS
    for e in EVALS:
        # two processes, same seed and one torch thread: the policies agree to float32 noise;
        # 1e-3 plot units is 1e-4 deg on the smallest goal's scale
        np.testing.assert_allclose(again[e], whole[e], atol=1e-3, err_msg=f"episode {e}")

    def scene(run):
        eps, chain = [], []
        for entity, static, rb in chunks_in_order(run / "training.rrd"):
            if entity == "/" + recording.EYE and not static:
                eps.extend(column(rb, "episode"))
                chain.extend(column(rb, "chain"))
        return np.array(eps), np.array(chain)

    (ep_w, ch_w), (ep_r, ch_r) = scene(uninterrupted), scene(resumed)
    assert sorted(set(ep_r)) == EVALS
    np.testing.assert_array_equal(np.sort(ep_r), np.sort(ep_w))  # no batch twice or missing
    # the chain clock continues across the resume: same times (ns storage; sums of floats)
    np.testing.assert_allclose(np.sort(ch_r), np.sort(ch_w), atol=2e-9)


def test_resume_from_a_partial_file_keeps_the_batches_before_the_checkpoint(uninterrupted,
                                                                          tmp_path):
    """The unfinished ``.partial`` is moved aside (``.resume``) while the new recording copies
    from it, and removed once the new ``.partial`` holds the kept batches."""
    run = tmp_path / "run"
    shutil.copytree(uninterrupted, run)
    path = run / "training.rrd"
    os.replace(path, recording.partial_path(path))  # as a kill before close leaves it
    rec = recording.Recorder(path, model=load_model(), blueprint="training", episodes=384,
                             keep_before=256)
    assert not (run / "training.rrd.resume").exists()  # copied: the aside file is gone
    rec.close()
    kept = fig7_stages(path)
    assert sorted(kept) == [0, 128]  # the batches before the checkpoint; the rest is re-logged
