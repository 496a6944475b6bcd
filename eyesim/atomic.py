"""Atomic file writes: a reader, or a kill at any moment, sees the old or the new whole file."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: str | Path, content: str | bytes | Callable[[Path], object], *,
                 sync: bool = False, previous: str | Path | None = None,
                 mkdir: bool = False) -> Path:
    """Write ``content`` to ``<path>.tmp``, then rename it over ``path``; return ``path``.

    ``content``: text, bytes, or a function that writes the file it is given (``torch.save``,
    a CSV writer). ``sync``: flush the file and its directory to disk. ``previous``: first
    link (or copy) the file being replaced to this path. ``mkdir``: create the parent folder.
    If writing fails, ``path`` is left as it was and the temporary file is removed.
    """
    path = Path(path)
    if mkdir:
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        if callable(content):
            content(tmp)
        elif isinstance(content, bytes):
            tmp.write_bytes(content)
        else:
            tmp.write_text(content)
        if sync:
            _fsync(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if previous is not None and path.is_file():
        previous = Path(previous)
        prev_tmp = previous.with_name(previous.name + ".tmp")
        prev_tmp.unlink(missing_ok=True)
        try:
            os.link(path, prev_tmp)  # no copy; the old file stays at path until the last rename
        except OSError:
            shutil.copyfile(path, prev_tmp)
        os.replace(prev_tmp, previous)
    os.replace(tmp, path)
    if sync:
        try:
            _fsync(path.parent)
        except OSError:  # some file systems cannot sync a directory
            pass
    return path


def move_atomic(src: str | Path, dst: str | Path) -> Path:
    """Give a finished file (``src``, e.g. a recording written as ``*.partial``) its name: one
    rename, so a reader of ``dst`` sees the old or the new whole file. Returns ``dst``."""
    os.replace(src, dst)
    return Path(dst)
