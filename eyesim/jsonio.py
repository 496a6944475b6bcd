"""Plain, strict JSON for result files (table1.json, optimal.json): no NaN, no numpy types."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from eyesim.atomic import write_atomic


def jsonable(x):
    """JSON-ready copy: arrays to lists, numpy scalars to Python, NaN and inf to None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def write_json(path: str | Path, obj, indent: int = 2) -> Path:
    """Write ``jsonable(obj)`` as strict JSON, atomically (temporary file, then rename)."""
    text = json.dumps(jsonable(obj), indent=indent, allow_nan=False) + "\n"
    return write_atomic(path, text)
