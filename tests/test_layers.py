"""The layering rule: ``eyesim`` imports none of ``agents``, ``torch``, ``hydra``, ``omegaconf``."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN = ("agents", "torch", "hydra", "omegaconf")


def _root(name: str) -> str:
    return name.split(".", 1)[0]


def imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in ``path``: top level, nested, and importlib calls."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
        elif isinstance(node, ast.Call) and node.args:
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            arg = node.args[0]
            if name in ("import_module", "__import__") and isinstance(arg, ast.Constant) \
                    and isinstance(arg.value, str):
                found.append((node.lineno, arg.value))
    return found


def test_eyesim_imports_nothing_above_it():
    files = sorted((ROOT / "eyesim").rglob("*.py"))
    assert len(files) > 10
    bad = [f"{p.relative_to(ROOT)}:{line} imports {mod}" for p in files
           for line, mod in imports_of(p) if _root(mod) in FORBIDDEN]
    assert not bad, "\n".join(bad)


def test_the_checker_sees_nested_imports(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("import numpy\n\ndef f():\n    from agents.sac import SAC\n"
                   "    import torch.nn\n    importlib.import_module('hydra')\n")
    assert [m for _, m in imports_of(src)] == ["numpy", "agents.sac", "torch.nn", "hydra"]


def test_importing_every_eyesim_module_loads_no_forbidden_package():
    mods = sorted(f"eyesim.{p.stem}" for p in (ROOT / "eyesim").glob("*.py")
                  if p.stem != "__init__")
    code = ("import importlib, sys\n"
            f"for m in {mods!r}: importlib.import_module(m)\n"
            f"print(sorted(r for r in {FORBIDDEN!r} if r in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
