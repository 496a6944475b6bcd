"""eyesim.atomic: the one atomic writer; nothing else in eyesim or agents renames files."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from eyesim.atomic import write_atomic

ROOT = Path(__file__).resolve().parent.parent


def test_text_bytes_and_writer(tmp_path):
    assert write_atomic(tmp_path / "a.txt", "hello") == tmp_path / "a.txt"
    assert (tmp_path / "a.txt").read_text() == "hello"
    write_atomic(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    write_atomic(tmp_path / "sub" / "c.txt", lambda p: p.write_text("via writer"), mkdir=True,
                 sync=True)
    assert (tmp_path / "sub" / "c.txt").read_text() == "via writer"
    assert not list(tmp_path.rglob("*.tmp"))


def test_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "f.txt"
    write_atomic(path, "old")

    def broken(p: Path) -> None:
        p.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(path, broken)
    assert path.read_text() == "old"
    assert not (tmp_path / "f.txt.tmp").exists()


def test_previous_keeps_the_replaced_file(tmp_path):
    path, prev = tmp_path / "ck.pt", tmp_path / "ck.prev.pt"
    write_atomic(path, "1", previous=prev)
    assert not prev.exists()
    write_atomic(path, "2", previous=prev)
    write_atomic(path, "3", previous=prev)
    assert path.read_text() == "3" and prev.read_text() == "2"


def test_no_other_module_renames_files():
    bad = []
    for path in sorted([*(ROOT / "eyesim").rglob("*.py"), *(ROOT / "agents").rglob("*.py")]):
        if path.name == "atomic.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            f = node.func if isinstance(node, ast.Call) else None
            if isinstance(f, ast.Attribute) and f.attr in ("replace", "rename") \
                    and isinstance(f.value, ast.Name) and f.value.id == "os":
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not bad, f"atomic writes outside eyesim/atomic.py: {bad}"
