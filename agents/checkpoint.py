"""Checkpoints of a training run: crash-safe writes, checked loads, and what a resume may change.

* :func:`save_atomic` writes ``<name>.tmp``, flushes it to disk and renames it over the target
  (:func:`eyesim.atomic.write_atomic`).
  With ``keep_previous`` the file being replaced is first linked (or copied) to
  ``checkpoint.prev.pt``: a kill at any moment leaves ``checkpoint.pt`` the old or the new
  complete file, and the one before it beside it.
* :func:`load_checkpoint` turns a file that is not a readable checkpoint (truncated, random
  bytes, parts missing) into one :class:`CheckpointError` line naming the file, what is wrong and
  whether the previous checkpoint is intact.
* :func:`resume_changes`: a resumed run must stay the run it was. Only these may differ from the
  checkpoint's config (:data:`ALLOWED_ON_RESUME`): ``resume``, ``overwrite``, ``train.episodes``
  (the budget), ``train.progress``, ``train.torch_threads``, ``env.nthread``, and everything
  under ``eval.`` and ``record.``. Any other difference is refused before training.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from eyesim.atomic import write_atomic

#: Config keys (or sections, as prefixes) that may differ between a run and its resume.
ALLOWED_ON_RESUME = ("resume", "overwrite", "train.episodes", "train.progress",
                     "train.torch_threads", "env.nthread", "eval", "record")
#: What a training checkpoint holds (agents.train).
TRAIN_PARTS = ("agent", "buffer", "chains", "explore", "obs", "state", "config")
_ABSENT = object()
#: Config keys added after runs were made, with the value that means what their absence meant:
#: a checkpoint written before a key existed resumes under this value.
ADDED_KEYS = {"train.explore_fraction": 0.0, "train.explore_std": 0.3,
              "train.explore_std_final": 0.3, "train.restart_fraction": 0.0,
              "train.restart_range_deg": 15.0, "agent.target_entropy_end": 1.0,
              "agent.critic_activation": "relu", "agent.device": "cpu", "agent.actor_delay": 1,
              "train.small_goal_fraction": 0.0, "train.small_goal_min_deg": 2.0,
              "train.restart_settle": "simulate", "train.updates_per_saccade_final": None,
              "train.explore_pulse_only": False}


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message is one line naming the file."""


def previous_path(path: str | Path) -> Path:
    """Where the checkpoint before ``path`` is kept: ``checkpoint.pt`` -> ``checkpoint.prev.pt``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.prev{path.suffix}")


def save_atomic(obj, path: str | Path, keep_previous: bool = False) -> None:
    """``torch.save`` to a temporary file beside ``path``, flushed, then renamed over it."""
    path = Path(path)
    write_atomic(path, lambda tmp: torch.save(obj, tmp), sync=True,
                 previous=previous_path(path) if keep_previous else None)


def _reason(exc: BaseException) -> str:
    first = (str(exc).strip().splitlines() or [""])[0].split(". ")[0]  # its first sentence
    return f"{type(exc).__name__}: {first[:160]}" if first else type(exc).__name__


def _read(path: Path, required) -> dict:
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch/pickle/zip errors of a damaged file
        raise CheckpointError(f"{path} is not a readable checkpoint (truncated or damaged: "
                              f"{_reason(exc)})") from None
    if not isinstance(ck, dict):
        raise CheckpointError(f"{path} is not a training checkpoint (it holds a "
                              f"{type(ck).__name__}, not a dict)")
    missing = [k for k in required if k not in ck]
    if missing:
        raise CheckpointError(f"{path} is not a training checkpoint (missing {missing})")
    return ck


def _previous_note(path: Path, required) -> str:
    prev = previous_path(path)
    if not prev.is_file():
        return ""
    try:
        ck = _read(prev, required)
    except CheckpointError:
        return f"; the previous checkpoint {prev} is damaged too"
    episodes = ck.get("state", {}).get("episodes", "?")
    return (f"; the previous checkpoint {prev} (after {episodes} episodes) is intact: copy it "
            f"to {path.name} to go on from there")


def load_checkpoint(path: str | Path, required=TRAIN_PARTS) -> dict:
    """The checkpoint at ``path``; :class:`CheckpointError` when it is missing or damaged."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        return _read(path, required)
    except CheckpointError as exc:
        raise CheckpointError(f"{exc}{_previous_note(path, required)}") from None


# -------------------------------------------------------------------------- resume rules
def _flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def allowed_on_resume(key: str) -> bool:
    return any(key == a or key.startswith(a + ".") for a in ALLOWED_ON_RESUME)


def resume_changes(stored: dict, new: dict) -> list[tuple[str, Any, Any]]:
    """``(key, checkpoint value, new value)`` of every difference a resume may not make."""
    a, b = _flatten(stored), _flatten(new)
    changes = []
    for key in sorted(set(a) | set(b)):
        old, now = (d.get(key, ADDED_KEYS.get(key, _ABSENT)) for d in (a, b))
        if allowed_on_resume(key) or key == "hydra" or key.startswith("hydra."):
            continue
        same = old == now and type(old) is type(now) or (
            isinstance(old, (int, float)) and isinstance(now, (int, float))
            and not isinstance(old, bool) and not isinstance(now, bool) and old == now)
        if not same:
            changes.append((key, old, now))
    return changes


def _show(v: Any) -> str:
    return "(not set)" if v is _ABSENT else repr(v) if isinstance(v, str) else str(v)


def format_changes(changes: list[tuple[str, Any, Any]]) -> str:
    """``key: old in the checkpoint, new now; ...``."""
    return "; ".join(f"{k}: {_show(old)} in the checkpoint, {_show(new)} now"
                     for k, old, new in changes)


def allowed_summary() -> str:
    return ", ".join(a if "." in a or a in ("resume", "overwrite") else f"{a}.*"
                     for a in ALLOWED_ON_RESUME)
