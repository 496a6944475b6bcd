"""Live streaming (``record.live``) and the learning curve in ``training.rrd``.

A local gRPC sink (the ``rerun`` binary: ``--port P --save FILE``, in a subprocess) receives a
tiny training run; what it saved is read back with ``RrdReader`` beside ``training.rrd``.
"""

from __future__ import annotations

import csv
import math
import socket
import subprocess
import time
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from rerun.chunk import RrdReader

from agents import train as train_mod
from eyesim import live

CONF = str(Path(__file__).resolve().parent.parent / "conf")
TINY = [
    "train.episodes=256", "train.batch_envs=64", "train.eval_every=128", "train.eval_chains=2",
    "train.eval_saccades=4", "train.learning_starts=64", "train.random_episodes=64",
    "train.progress=false", "env.nthread=1", "record.enabled=true", "record.every=8",
    "eval.enabled=false",
]


def make_cfg(overrides=()):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose("config", overrides=list(overrides))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rerun_binary() -> str:
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")


@pytest.fixture
def sink(tmp_path):
    """A gRPC server on localhost that saves what it receives: (url, file)."""
    port, out = free_port(), tmp_path / "live.rrd"
    proc = subprocess.Popen([rerun_binary(), "--port", str(port), "--save", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = live.grpc_url("127.0.0.1", port)
    deadline = time.monotonic() + 30
    while live.reachable(url, timeout_s=0.5) is not None:
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            pytest.skip("the rerun binary did not start a gRPC server")
        time.sleep(0.2)
    try:
        yield url, out, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)


def read(path):
    """Entity path -> list of temporal record batches."""
    out = defaultdict(list)
    with warnings.catch_warnings():  # a streamed file has no footer
        warnings.simplefilter("ignore")
        reader = RrdReader(path)  # the run's recording, not the live check's empty one
        stores = [s for s in reader.recordings() if s.application_id != live.PROBE_APP_ID]
        for chunk in reader.stream(store=stores[0] if stores else None):
            if not chunk.is_static:
                out[chunk.entity_path].append(chunk.to_record_batch())
    return out


def curve(chunks, column):
    """(episodes, values) of a learning-curve column, sorted by episode."""
    path = [p for p in chunks if p.startswith("/curve/") and p.endswith("/" + column)]
    assert len(path) == 1, (column, path)
    ep, val = [], []
    for rb in chunks[path[0]]:
        ep += rb.column("episode").to_pylist()
        val += [v[0] for v in rb.column("Scalars:scalars").to_pylist()]
    order = np.argsort(ep)
    return np.array(ep)[order], np.array(val, dtype=float)[order]


def same(a, b) -> bool:
    return all((math.isnan(x) and math.isnan(y)) or x == y for x, y in zip(a, b, strict=True))


def test_parse_live_values():
    assert live.parse(False) is None and live.parse("off") is None and live.parse(None) is None
    assert live.parse("9000") == ("connect", "rerun+http://127.0.0.1:9000/proxy")
    assert live.parse("viewer.lab:9000") == ("connect", "rerun+http://viewer.lab:9000/proxy")
    assert live.parse("serve", port=9100) == ("serve", "rerun+http://127.0.0.1:9100/proxy")
    with pytest.raises(ValueError, match="record.live"):
        live.parse("http-nothing")


@pytest.mark.parametrize("value", ["unreachable", "bogus"])
def test_live_target_problem_stops_before_training(tmp_path, value):
    port = free_port()  # nothing listens there
    target = f"rerun+http://127.0.0.1:{port}/proxy" if value == "unreachable" else "nowhere"
    cfg = make_cfg([*TINY, f"record.live='{target}'"])
    with pytest.raises(train_mod.ConfigError,
                       match=f"127.0.0.1:{port}" if value == "unreachable" else "record.live"):
        train_mod.train(cfg, tmp_path)
    assert not (tmp_path / "checkpoint.pt").exists()
    assert not (tmp_path / "metrics.csv").exists()


@pytest.mark.slow
def test_live_stream_matches_training_rrd_and_metrics(tmp_path, sink):
    url, live_file, proc = sink
    run_dir = tmp_path / "run"
    cfg = make_cfg([*TINY, f"record.live='{url}'", "eval.enabled=true", "eval.n_chained=8",
                    "eval.n_mild=0", "record.max_saccades=4"])
    train_mod.run(cfg, run_dir)
    # the sink writes as data arrive: wait until the file stops growing, then stop it
    size, deadline = -1, time.monotonic() + 20
    while time.monotonic() < deadline:
        now = live_file.stat().st_size if live_file.exists() else 0
        if now == size and now > 0:
            break
        size = now
        time.sleep(1.0)
    proc.terminate()
    proc.wait(timeout=10)

    local, streamed = read(run_dir / "training.rrd"), read(live_file)
    assert set(streamed) == set(local)
    assert {"/world/eye", "/chain/rotation", "/main_sequence/current",
            "/plots/rotation/final_chain/r_y", "/curve/reward/reward"} <= set(local)
    # the learning curve: one row per evaluation, equal to metrics.csv, in both
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    episodes = [int(r["episodes"]) for r in rows]
    assert episodes == [0, 128, 256]
    for column in rows[0]:
        if column == "episodes":
            continue
        expected = [float(r[column]) for r in rows]
        for chunks in (local, streamed):
            ep, values = curve(chunks, column)
            assert list(ep) == episodes, column
            assert same(values, expected), (column, values, expected)
    # the final evaluation's chain follows the Fig. 7 goals, at the last episode
    eye_ep = {e for rb in local["/world/eye"] for e in rb.column("episode").to_pylist()}
    assert eye_ep == {0, 128, 256}
    final = [rb for rb in local["/plots/rotation/final_chain/r_y"]]
    assert {e for rb in final for e in rb.column("episode").to_pylist()} == {256}
    assert (run_dir / "saccades.rrd").is_file()


# ------------------------------------------------------- issue 27 item 3: a real handshake
@pytest.fixture
def http_port():
    """A port that answers TCP but is a plain HTTP server, not a Rerun gRPC server."""
    import http.server
    import threading

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        yield srv.server_address[1]
    finally:
        srv.shutdown()


def test_a_port_that_answers_but_is_no_rerun_viewer_stops_before_training(tmp_path, http_port):
    # the defect: only a TCP connection was opened, so this trained to the end and failed in
    # recorder.close() with a traceback (exit 1)
    url = live.grpc_url("127.0.0.1", http_port)
    assert live.reachable(url) is None  # the TCP check alone passes
    assert live.handshake(url, timeout_s=5.0) is not None
    cfg = make_cfg([*TINY, f"record.live='{url}'"])
    with pytest.raises(train_mod.ConfigError, match=f"127.0.0.1:{http_port}.*not a Rerun"):
        train_mod.train(cfg, tmp_path)
    assert not (tmp_path / "checkpoint.pt").exists()
    assert not (tmp_path / "metrics.csv").exists()


def test_handshake_passes_with_a_rerun_viewer(sink):
    url, _, _ = sink
    assert live.handshake(url, timeout_s=10.0) is None


@pytest.mark.slow
def test_a_viewer_that_goes_away_during_training_does_not_fail_the_run(tmp_path, sink, capsys):
    url, _, proc = sink
    run_dir = tmp_path / "run"
    cfg = make_cfg([*TINY, f"record.live='{url}'"])

    def kill_viewer(agent, task, row):  # after the first evaluation (episode 0)
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)

    summary = train_mod.train(cfg, run_dir, on_eval=kill_viewer)
    assert summary["episodes"] == 256
    err = capsys.readouterr().err
    assert "warning: the live viewer went away" in err
    # training.rrd is complete: every learning-curve row of metrics.csv is in it
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    ep, _ = curve(read(run_dir / "training.rrd"), "reward")
    assert list(ep) == [int(r["episodes"]) for r in rows] == [0, 128, 256]
    verify = subprocess.run([rerun_binary(), "rrd", "verify", str(run_dir / "training.rrd")],
                            capture_output=True, text=True, timeout=60)
    assert verify.returncode == 0, verify.stderr[-500:]


def test_the_http2_check_tells_a_grpc_server_from_a_web_server(sink, http_port):
    """The part of the handshake that does not race the SDK: a gRPC server answers the HTTP/2
    preface with a SETTINGS frame, a plain HTTP server with a page."""
    url, _, _ = sink
    assert live.speaks_http2(url) is None
    why = live.speaks_http2(live.grpc_url("127.0.0.1", http_port))
    assert why is not None and "SETTINGS" in why
