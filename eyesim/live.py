"""Live streaming of a training run to a Rerun viewer (``record.live``).

``record.live`` is one of

* ``false`` (default): nothing is streamed; the run writes its ``.rrd`` files only.
* ``"spawn"``: start a native Rerun viewer on this machine (as ``rr.spawn`` does) and stream
  to it (a viewer already listening on ``record.live_port`` is reused).
* ``"serve"``: host a gRPC server and a web viewer for a browser (``rr.GrpcServerSink`` and
  ``rr.serve_web_viewer``), e.g. on a headless machine; the address to open is printed.
* a viewer's address, ``rerun+http://HOST:PORT/proxy`` (``HOST:PORT`` or ``PORT`` are short
  for it): stream to a viewer or ``rerun --serve-grpc`` already running (``rr.GrpcSink``).

:func:`open_sinks` checks the target first and raises :class:`LiveTargetError` naming the
address, so a run stops before training rather than stream into nothing: a viewer to connect to
(or one ``spawn`` finds already listening) must open a TCP connection and then pass
:func:`handshake`, a first flush of the Rerun SDK's gRPC sink that must succeed (a port that
answers but is no Rerun gRPC server, e.g. the web viewer's 9090 or a plain HTTP server, fails
it); for ``serve``, the ports must be free. A viewer that goes away *during* a run is the
caller's to survive (``agents.train`` warns in one line and finishes its files).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, urlsplit

DEFAULT_PORT = 9876  # Rerun's gRPC port
DEFAULT_WEB_PORT = 9090  # Rerun's web-viewer port
OFF = {"", "false", "off", "none", "no", "0"}


class LiveTargetError(ConnectionError):
    """The live target cannot be used; the message names its address and what to do."""


@dataclass
class LiveTarget:
    """Where a run streams: ``mode`` ``"connect"``, ``"spawn"`` or ``"serve"``; ``url``."""

    mode: str
    url: str
    web_port: int = DEFAULT_WEB_PORT
    sinks: list = field(default_factory=list)
    message: str = ""


def grpc_url(host: str, port: int) -> str:
    """The address a Rerun SDK or viewer uses for a gRPC server at ``host:port``."""
    return f"rerun+http://{host}:{int(port)}/proxy"


def parse(value, port: int = DEFAULT_PORT) -> tuple[str, str] | None:
    """``record.live`` -> ``(mode, url)``, or ``None`` when off. Raises ``ValueError``."""
    if value is None or value is False:
        return None
    text = str(value).strip()
    if text.lower() in OFF:
        return None
    if text in ("spawn", "serve"):
        return text, grpc_url("127.0.0.1", port)
    if text.isdigit():
        return "connect", grpc_url("127.0.0.1", int(text))
    if "://" not in text:
        host, sep, p = text.rpartition(":")
        if not sep or not p.isdigit() or not host:
            raise ValueError(f"record.live must be false, 'spawn', 'serve' or a viewer address "
                             f"(rerun+http://HOST:PORT/proxy, HOST:PORT), got {value!r}")
        return "connect", grpc_url(host, int(p))
    parts = urlsplit(text)
    if parts.scheme not in ("rerun", "rerun+http", "rerun+https") or parts.port is None:
        raise ValueError(f"record.live: a viewer address looks like "
                         f"rerun+http://HOST:PORT/proxy, got {value!r}")
    return "connect", text


def _host_port(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    return parts.hostname or "127.0.0.1", int(parts.port or DEFAULT_PORT)


def reachable(url: str, timeout_s: float = 2.0) -> str | None:
    """``None`` if a TCP connection to the server of ``url`` opens, else the reason."""
    host, port = _host_port(url)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except OSError as exc:
        return exc.strerror or str(exc)


#: Application id of the handshake's recording: an empty recording of this name appears in the
#: viewer beside the run's (a reader of a file saved by ``rerun --save`` should skip it).
PROBE_APP_ID = "eyesim-live-check"
#: The handshake, run in a fresh interpreter so that the SDK's own log lines (``RUST_LOG=off``)
#: and a throwaway recording stream stay out of the run's process.
_PROBE = """
import sys
import time
import rerun as rr
rec = rr.RecordingStream(sys.argv[3], make_default=False, make_thread_default=False)
rec.set_sinks(rr.GrpcSink(sys.argv[1]))
timeout = float(sys.argv[2])
try:
    t0 = time.monotonic()
    rec.flush(timeout_sec=timeout)
    if time.monotonic() - t0 >= timeout:  # flush gives up silently at its timeout
        print(f"no answer to the Rerun SDK within {timeout:g} s", file=sys.stderr)
        raise SystemExit(1)
    rec.disconnect()
except Exception as exc:
    print(str(exc).splitlines()[0] if str(exc) else type(exc).__name__, file=sys.stderr)
    raise SystemExit(1)
"""


#: The client's HTTP/2 connection preface (RFC 9113, section 3.4) and an empty SETTINGS frame.
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])


def speaks_http2(url: str, timeout_s: float = 5.0) -> str | None:
    """``None`` if the server of ``url`` answers the HTTP/2 connection preface with a SETTINGS
    frame (as every gRPC server, Rerun's included, must), else why not. A plain HTTP/1.1
    server answers with a page or an error status instead."""
    host, port = _host_port(url)
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as conn:
            conn.sendall(_H2_PREFACE)
            head = b""
            deadline = time.monotonic() + timeout_s
            while len(head) < 9 and time.monotonic() < deadline:
                conn.settimeout(max(deadline - time.monotonic(), 0.01))
                chunk = conn.recv(9 - len(head))
                if not chunk:
                    break
                head += chunk
    except TimeoutError:
        return f"no answer to the HTTP/2 preface within {timeout_s:g} s"
    except OSError as exc:
        return exc.strerror or str(exc)
    if len(head) == 9 and head[3] == 4:  # frame header: length (3), type (1): SETTINGS = 4
        return None
    first = head.split(b"\n", 1)[0].decode("latin-1", "replace").strip()
    return f"answers, but not as a gRPC server (no HTTP/2 SETTINGS frame; got {first[:40]!r})"


def handshake(url: str, timeout_s: float = 5.0) -> str | None:
    """``None`` if a Rerun gRPC server at ``url`` accepts the SDK's first flush within
    ``timeout_s``, else why not. First :func:`speaks_http2`: the SDK's flush alone can return
    before a server that is no gRPC server has refused it (its error comes later), and returns
    silently at its timeout, which counts as no answer here."""
    why = speaks_http2(url, timeout_s)
    if why is not None:
        return why
    env = {**os.environ, "RUST_LOG": "off"}
    try:
        argv = [sys.executable, "-c", _PROBE, url, str(float(timeout_s)), PROBE_APP_ID]
        proc = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=timeout_s + 30)
    except subprocess.TimeoutExpired:
        return f"no answer to the Rerun SDK within {timeout_s:g} s"
    if proc.returncode == 0:
        return None
    lines = proc.stderr.strip().splitlines()
    return lines[-1] if lines else f"the check exited with status {proc.returncode}"


def _port_free(port: int) -> str | None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("0.0.0.0", int(port)))  # noqa: S104 (the server binds all interfaces)
        except OSError as exc:
            return exc.strerror or str(exc)
    return None


def _rerun_executable() -> str | None:
    """The ``rerun`` next to this Python (a virtual environment's), else the one on PATH."""
    here = Path(sys.executable).parent / "rerun"
    return str(here) if here.is_file() else shutil.which("rerun")


def open_sinks(value, *, port: int = DEFAULT_PORT, web_port: int = DEFAULT_WEB_PORT,
               timeout_s: float = 5.0) -> LiveTarget | None:
    """Check the live target ``value`` (``record.live``) and make its Rerun sinks.

    ``port``: gRPC port to spawn or serve on; ``web_port``: the web viewer's (``"serve"``).
    Returns ``None`` when off. Raises :class:`LiveTargetError` naming the address.
    """
    import rerun as rr  # here: the ports above are read by configs that stream nothing

    try:
        parsed = parse(value, port)
    except ValueError as exc:
        raise LiveTargetError(str(exc)) from None
    if parsed is None:
        return None
    mode, url = parsed
    if mode == "connect":
        why = reachable(url)
        if why is not None:
            raise LiveTargetError(
                f"record.live: no Rerun viewer reachable at {url} ({why}); start one there "
                f"(`rerun`, or `rerun --serve-web` for a browser) or set record.live=false")
        why = handshake(url, timeout_s)
        if why is not None:
            raise LiveTargetError(
                f"record.live: {url} answers but is not a Rerun viewer's gRPC server ({why}); "
                f"the viewer's gRPC port is {DEFAULT_PORT} by default (9090 is the web "
                f"viewer's page), or set record.live=false")
        return LiveTarget(mode, url, sinks=[rr.GrpcSink(url)],
                          message=f"streaming live to the Rerun viewer at {url}")
    if mode == "spawn":
        exe = _rerun_executable()
        if exe is None:
            raise LiveTargetError(f"record.live=spawn: no `rerun` executable to start a viewer "
                                  f"at {url}")
        if reachable(url, timeout_s=0.5) is not None:  # else: a viewer is already there
            # what rr.spawn does (it needs a global recording): a detached viewer process
            subprocess.Popen([exe, "--port", str(int(port)), "--expect-data-soon"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
            deadline = time.monotonic() + timeout_s
            while reachable(url, timeout_s=0.5) is not None:
                if time.monotonic() > deadline:
                    raise LiveTargetError(
                        f"record.live=spawn: the viewer did not come up at {url} within "
                        f"{timeout_s:g} s (no display? use record.live=serve and a browser)")
                time.sleep(0.2)
        why = handshake(url, timeout_s)
        if why is not None:
            raise LiveTargetError(
                f"record.live=spawn: port {port} answers but is not a Rerun viewer's gRPC "
                f"server ({why}); choose another record.live_port")
        return LiveTarget(mode, url, sinks=[rr.GrpcSink(url)],
                          message=f"streaming live to the Rerun viewer at {url}")
    # serve: a gRPC server in this process and a web viewer that connects to it
    for p, what in ((port, "gRPC"), (web_port, "web viewer")):
        why = _port_free(p)
        if why is not None:
            raise LiveTargetError(f"record.live=serve: cannot serve the {what} on port {p} "
                                  f"(0.0.0.0:{p}: {why}); free it or choose "
                                  f"record.live_port / record.live_web_port")
    server = rr.GrpcServerSink(port=int(port))
    url = grpc_url("localhost", port)  # the server listens on every interface
    rr.serve_web_viewer(web_port=int(web_port), open_browser=False, connect_to=url)
    page = f"http://localhost:{int(web_port)}/?url={quote(url, safe='')}"
    return LiveTarget(mode, url, web_port=int(web_port), sinks=[server],
                      message=f"serving the live recording: open {page} in a browser "
                              f"(gRPC {url})")


__all__ = ["LiveTarget", "LiveTargetError", "grpc_url", "handshake", "open_sinks", "parse",
           "reachable"]
