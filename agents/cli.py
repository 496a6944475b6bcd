"""``key=value`` command lines: one parser for every command of ``agents`` that is not Hydra.

``python -m agents.evaluate run_dir=PATH n_chained=100``, ``python -m agents.optimal
run_dir=PATH cma.budget=500 fig11_vertical_deg=[-10,0,10]``, ``python -m agents.ablation
sweep_dir=PATH``, ``python -m agents.tune table=PATH``. Each command names its keys and their
types (:func:`parse`), or takes them from a dataclass of options (:func:`parse_dataclass`,
dotted keys for nested dataclasses). A leading ``+`` on a key is dropped (Hydra's habit).
A bad argument raises :class:`UsageError` (a ``ValueError``) whose message names it: an
argument without ``=``, an unknown key (with the nearest known one), an empty value, a value
of the wrong type, a missing required key. The last of repeated keys wins.

Types: ``str``, ``int``, ``float``, ``bool`` (``true/false``, ``yes/no``, ``on/off``, ``1/0``)
and lists of those (``[a,b,c]`` or ``a,b,c``; ``[]`` is an empty list).

:func:`split_override` splits a Hydra override line (``+reward.lambda_f=2``) without checking.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Callable, Mapping, Sequence
from typing import Any

TRUE = ("1", "true", "yes", "on", "y")
FALSE = ("0", "false", "no", "off", "n")


class UsageError(ValueError):
    """A bad command line; the message names the argument and what is wrong with it."""


def split_override(line: str) -> tuple[str, str]:
    """``"+reward.lambda_f=2"`` -> ``("reward.lambda_f", "2")`` (add/force-add prefix dropped)."""
    key, _, value = line.partition("=")
    return key.lstrip("+~"), value


def parse_bool(text: str) -> bool:
    """``true/false``, ``yes/no``, ``on/off``, ``y/n``, ``1/0`` (any case) -> bool."""
    low = text.strip().lower()
    if low in TRUE:
        return True
    if low in FALSE:
        return False
    raise ValueError("not a boolean: use true or false")


_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "a boolean"}


def _scalar(kind: type) -> Callable[[str], Any]:
    if kind is bool:
        return parse_bool
    if kind in (int, float, str):
        def convert(text: str):
            try:
                return kind(text.strip() if kind is not str else text)
            except ValueError:
                raise ValueError(f"not {_NAMES[kind]}") from None
        return convert
    raise TypeError(f"no command-line parser for {kind!r}")


def converter(kind) -> Callable[[str], Any]:
    """The function that turns a value's text into ``kind`` (a type, ``list[T]`` or a
    callable that raises ValueError on bad text)."""
    if typing.get_origin(kind) in (list, tuple, Sequence):
        (item,) = typing.get_args(kind)[:1] or (str,)
        one = _scalar(item)

        def convert_list(text: str) -> list:
            body = text.strip()
            if body.startswith("[") and body.endswith("]"):
                body = body[1:-1]
            if not body.strip():
                return []
            out = []
            for part in body.split(","):
                try:
                    out.append(one(part.strip()))
                except ValueError as exc:
                    raise ValueError(f"item {part.strip()!r}: {exc}") from None
            return out
        return convert_list
    if isinstance(kind, type):
        return _scalar(kind)
    if callable(kind):
        return kind
    raise TypeError(f"no command-line parser for {kind!r}")


def parse(argv: Sequence[str], keys: Mapping[str, Any], required: Sequence[str] = ()) -> dict:
    """``key=value`` arguments -> {key: typed value}; ``keys`` maps each allowed key to its
    type (see :func:`converter`). Raises :class:`UsageError` naming a bad argument."""
    convert = {k: converter(t) for k, t in keys.items()}
    out: dict = {}
    for item in argv:
        key, sep, value = item.partition("=")
        key = key.lstrip("+").strip()
        if not sep:
            raise UsageError(f"bad argument {item!r}: not key=value")
        if key not in convert:
            near = difflib.get_close_matches(key, list(convert), n=1, cutoff=0.75)
            hint = f" (did you mean {near[0]}?)" if near else ""
            raise UsageError(f"bad argument {item!r}: unknown key {key!r}{hint}; keys: "
                             f"{', '.join(sorted(convert))}")
        if not value.strip():
            raise UsageError(f"bad argument {item!r}: {key} needs a value")
        try:
            out[key] = convert[key](value)
        except ValueError as exc:
            raise UsageError(f"bad value for {key}: {value!r} ({exc})") from None
    missing = [k for k in required if k not in out]
    if missing:
        raise UsageError(f"missing {', '.join(f'{k}=...' for k in missing)}")
    return out


def dataclass_keys(cls, prefix: str = "") -> dict[str, Any]:
    """The command-line keys of a dataclass of options: field -> type, a nested dataclass's
    fields as ``field.subfield``."""
    hints = typing.get_type_hints(cls)
    keys: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            keys.update(dataclass_keys(kind, f"{prefix}{f.name}."))
        else:
            keys[f"{prefix}{f.name}"] = kind
    return keys


def build_dataclass(cls, values: Mapping[str, Any], base=None):
    """``base`` (default ``cls()``) with ``values`` (dotted keys as from
    :func:`dataclass_keys`) put in; nested dataclasses are rebuilt, so their checks run."""
    base = cls() if base is None else base
    top, nested = {}, {}
    for key, value in values.items():
        head, dot, rest = key.partition(".")
        if dot:
            nested.setdefault(head, {})[rest] = value
        else:
            top[head] = value
    for head, sub in nested.items():
        inner = getattr(base, head)
        top[head] = build_dataclass(type(inner), sub, inner)
    return dataclasses.replace(base, **top)


def parse_dataclass(argv: Sequence[str], cls, required: Sequence[str] = ()):
    """``key=value`` arguments (the fields of the dataclass ``cls``, dotted for nested
    ones) -> an instance of ``cls`` with those values over its defaults. Raises
    :class:`UsageError` for a bad argument, and the dataclass's own ValueError for a value
    it rejects."""
    return build_dataclass(cls, parse(argv, dataclass_keys(cls), required))
