"""The repository stands alone: no tracked file refers to a path outside it.

A clone has only what git tracks, so every tracked file (``git ls-files``, README.md included)
is checked for three kinds of reference that a clone cannot follow:

* a relative path that climbs with ``../`` and lands on nothing tracked (``../shared/paper/``
  from the repository root, or ``../shared/design/`` from a module), tried against the file's
  own folder and against the repository root;
* an absolute path into someone's machine (``/work/...``, a home folder, ``C:\\Users\\...``);
* a document cited by an upper-case name (``PLANT.md``) that no tracked file has: the design
  notes the code once cited live in docs/reference/ now.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SELF = Path(__file__).resolve().relative_to(ROOT).as_posix()

# "../" not preceded by a dot or a word character ("...", "a../" are not paths), followed by
# the rest of the path
CLIMB = re.compile(r"(?<![.\w])((?:\.\./)+[\w.\-/]*)")
# a machine's own folders: /work/..., /home/<user>, /Users/<user>, /root/, C:\Users\
ABSOLUTE = re.compile(r"(?<![\w.])(/(?:work|home|Users|root)/[\w.\-]+|[A-Za-z]:\\Users\\)")
UPPER_DOC = re.compile(r"(?<![\w/.\-])([A-Z][A-Z0-9_]*\.md)\b")


def tracked() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    return [p for p in out.decode().split("\0") if p]


def offences(text: str, relpath: str, files: set[str]) -> list[str]:
    """'line: reference' for each reference of ``text`` (the file ``relpath``) that leaves the
    repository; ``files`` are the tracked paths (posix, relative to the root)."""
    folders = {str(Path(f).parent.as_posix()) for f in files}
    folders |= {p.as_posix() for f in files for p in Path(f).parents}
    names = {Path(f).name for f in files}
    here = Path(relpath).parent
    found = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for m in CLIMB.finditer(line):
            target = m.group(1).rstrip("/.") or ".."
            ok = False
            for base in (here, Path(".")):
                parts = []
                for part in (base / target).as_posix().split("/"):
                    if part == "..":
                        if not parts:
                            break  # climbs above the root
                        parts.pop()
                    elif part not in ("", "."):
                        parts.append(part)
                else:
                    p = "/".join(parts)
                    ok = ok or p == "" or p in files or p in folders
            if not ok:
                found.append(f"{lineno}: {m.group(1)}")
        found += [f"{lineno}: {m.group(1)}" for m in ABSOLUTE.finditer(line)]
        found += [f"{lineno}: {m.group(1)}" for m in UPPER_DOC.finditer(line)
                  if m.group(1) not in names]
    return found


def test_no_tracked_file_refers_outside_the_repository():
    files = tracked()
    known = set(files)
    bad = []
    for rel in files:
        if rel == SELF:
            continue  # its examples are the patterns; the next test checks the check on them
        path = ROOT / rel
        if not path.is_file():
            continue  # deleted in the work tree, not yet in git
        data = path.read_bytes()
        if b"\0" in data:
            continue  # binary
        bad += [f"{rel}:{o}" for o in offences(data.decode("utf-8", "replace"), rel, known)]
    assert not bad, "references outside the repository:\n" + "\n".join(bad)


def test_the_check_sees_each_kind_of_outside_reference():
    files = {"README.md", "LICENSE", "models/eye3/README.md", "models/eye3/eye3.xml",
             "docs/reference/plant.md", "eyesim/plant.py"}
    ok = ["see [LICENSE](../../LICENSE) and ../eye3/eye3.xml", "docs/reference/plant.md, README.md",
          "rerun .../saccades.rrd", "a.. b", "/proc/x and /nonexistent/x.xml"]
    for text in ok:
        assert offences(text, "models/eye3/README.md", files) == [], text
    assert offences("up ../eyesim/plant.py", "docs/README.md", files) == []
    bad = {"the paper in `../shared/paper/`": ("README.md", "../shared/paper/"),
           "``../shared/design/PLANT.md``": ("eyesim/plant.py", "../shared/design/PLANT.md"),
           "beyond ../../../x": ("models/eye3/README.md", "../../../x"),
           "log in /work/main/x.log": ("README.md", "/work/main"),
           "/home/alice/eyesim": ("README.md", "/home/alice"),
           "C:\\Users\\bob": ("README.md", "C:\\Users\\"),
           "as REFERENCE.md says": ("eyesim/plant.py", "REFERENCE.md")}
    for text, (rel, ref) in bad.items():
        assert offences(text, rel, files) == [f"1: {ref}"], text
