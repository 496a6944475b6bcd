"""A run directory belongs to one run: the results guard and the run lock.

* :func:`check_fresh`: a fresh training run (no ``resume``) refuses a directory that already
  holds a run's results (:data:`RESULT_FILES`, ``snapshots/actor_*.pt``), with one line naming
  it and saying to use ``resume=true`` or another directory; ``overwrite=true`` allows it, and
  :func:`clear_results` then removes the old run's results first, so nothing of two runs mixes.
* :class:`RunLock`: ``<run_dir>/run.lock`` holds the PID, host and start time of the process
  that trains, evaluates or optimises in the directory. It is made with ``O_CREAT | O_EXCL``
  (one winner), removed on exit (also from an ``atexit`` hook), and a lock whose process is gone
  (``kill -9``) is stale and taken over. The same process may take it again (the final
  evaluation inside a training run). A second process gets :class:`RunLocked` naming the holder.
"""

from __future__ import annotations

import atexit
import json
import os
import socket
import sys
import time
from pathlib import Path

LOCK_NAME = "run.lock"
#: Files that mean "a run's results are here" (a directory with only ``.hydra/`` or an empty
#: ``train.log``, as Hydra leaves before training, is not a run yet).
RESULT_FILES = ("checkpoint.pt", "checkpoint.prev.pt", "metrics.csv", "train_summary.json",
                "table1.json", "report.md", "optimal.json", "learning_curve.png",
                "training.rrd", "saccades.rrd")


class RunDirError(ValueError):
    """A run directory that this run may not use; one line naming it."""


class RunLocked(RunDirError):
    """Another live process holds the run directory's lock."""


def results_in(run_dir: str | Path) -> list[str]:
    """Names of the results of a run found in ``run_dir`` (empty when none)."""
    run_dir = Path(run_dir)
    found = [n for n in RESULT_FILES if (run_dir / n).is_file()]
    if any((run_dir / "snapshots").glob("actor_*.pt")):
        found.append("snapshots/")
    return found


def check_fresh(run_dir: str | Path, overwrite: bool = False) -> None:
    """RunDirError when a fresh run would replace the results of another one in ``run_dir``."""
    found = results_in(run_dir)
    if found and not overwrite:
        shown = ", ".join(found[:4]) + (", ..." if len(found) > 4 else "")
        raise RunDirError(f"run directory {run_dir} already holds a run's results ({shown}): "
                          f"continue it with resume=true, choose another directory "
                          f"(hydra.run.dir=...), or replace it with overwrite=true")


def clear_results(run_dir: str | Path) -> None:
    """Remove the results of the run before (``overwrite=true``): files and snapshots."""
    run_dir = Path(run_dir)
    for name in RESULT_FILES:
        (run_dir / name).unlink(missing_ok=True)
    for snap in (run_dir / "snapshots").glob("actor_*.pt"):
        snap.unlink()


def _start_time(pid: int) -> str | None:
    """The kernel's start time of process ``pid`` (Linux ``/proc``), else None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[-1].split()[19]  # field 22: starttime, in clock ticks


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it exists
        return True
    return True


def read_lock(run_dir: str | Path) -> dict | None:
    """The holder recorded in ``run_dir/run.lock`` (``{}`` if unreadable), None if no lock."""
    path = Path(run_dir) / LOCK_NAME
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {}


def is_stale(holder: dict) -> bool:
    """A lock of a process on this host that is gone (or a PID now reused by another one)."""
    if not holder or holder.get("host") != socket.gethostname():
        return not holder  # another machine's lock cannot be checked from here: held
    pid = int(holder.get("pid", -1))
    if pid <= 0 or not _alive(pid):
        return True
    started = holder.get("proc_start")
    return started is not None and _start_time(pid) not in (None, started)


def describe(holder: dict) -> str:
    if not holder:
        return "an unreadable lock file"
    return (f"PID {holder.get('pid')} on {holder.get('host')} ({holder.get('what', '?')}, "
            f"since {holder.get('since', '?')})")


class RunLock:
    """``run_dir/run.lock`` for this process; use as a context manager (reentrant)."""

    _held: dict[Path, int] = {}  # lock path -> nesting depth, in this process

    def __init__(self, run_dir: str | Path, what: str = "training"):
        self.path = Path(run_dir) / LOCK_NAME
        self.what = what

    @classmethod
    def check(cls, run_dir: str | Path) -> None:
        """RunLocked when another live process holds ``run_dir``; takes nothing."""
        path = Path(run_dir) / LOCK_NAME
        holder = read_lock(run_dir)
        if holder is None or cls._held.get(path.resolve()) or is_stale(holder):
            return
        if holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname():
            return
        raise RunLocked(f"run directory {Path(run_dir)} is in use by {describe(holder)}: "
                        f"wait for it to finish, or remove {path} if that process is gone")

    def acquire(self) -> RunLock:
        key = self.path.resolve()
        if self._held.get(key):
            self._held[key] += 1
            return self
        record = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                             "proc_start": _start_time(os.getpid()), "what": self.what,
                             "since": time.strftime("%Y-%m-%d %H:%M:%S"),
                             "argv": sys.argv[:8]})
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self.check(self.path.parent)  # RunLocked if held by a live process
                self.path.unlink(missing_ok=True)  # stale: take it over
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(record)
            self._held[key] = 1
            return self
        raise RunLocked(f"run directory {self.path.parent}: could not take {self.path}")

    def release(self) -> None:
        key = self.path.resolve()
        depth = self._held.get(key, 0)
        if depth > 1:
            self._held[key] = depth - 1
        elif depth == 1:
            self._release_all(key)

    @classmethod
    def _release_all(cls, key: Path) -> None:
        if cls._held.pop(key, None):
            holder = read_lock(key.parent)
            if holder and holder.get("pid") == os.getpid():
                key.unlink(missing_ok=True)

    @classmethod
    def release_everything(cls) -> None:
        """Every lock this process holds (at exit)."""
        for key in list(cls._held):
            cls._release_all(key)

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


atexit.register(RunLock.release_everything)
