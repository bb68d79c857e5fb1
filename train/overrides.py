"""``--set KEY=VALUE``: dotted overrides of a :class:`train.config.TrainConfig`.

``env.time_out=30``, ``ppo.batch_size=2048``, ``env.waypoint_offsets=2,5,10,15,25``,
``env.reward.goal=1000``, ``ppo.mask_unobserved=false``. Each value is parsed by the type of the
field it replaces (bool: true/false, tuples: comma-separated); an unknown key or a value of the
wrong type raises :class:`OverrideError` (a ``ValueError`` and a ``JunctionError``) naming the key.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from sumo_net.config_io import check_keys
from sumo_net.errors import UsageError


class OverrideError(UsageError):
    """A ``--set KEY=VALUE`` that names no field or holds a value of the wrong type."""


def _parse(key: str, text: str, current: Any) -> Any:
    try:
        if isinstance(current, bool):
            low = text.strip().lower()
            if low not in ("true", "false", "1", "0"):
                raise ValueError("expected true or false")
            return low in ("true", "1")
        if isinstance(current, int):
            return int(text)
        if isinstance(current, float):
            value = float(text)
            if value != value:
                raise ValueError("NaN")
            return value
        if isinstance(current, tuple):
            items = [t for t in text.replace("(", "").replace(")", "").split(",") if t.strip()]
            kind = type(current[0]) if current else float
            return tuple(kind(t) for t in items)
        if isinstance(current, str):
            return text
    except ValueError as exc:
        raise OverrideError(f"--set {key}={text}: not a valid {type(current).__name__} ({exc})") from None
    raise OverrideError(f"--set {key}: cannot override a {type(current).__name__}")


def _replace(obj, path: list[str], text: str, full: str):
    name = path[0]
    prefix = full[: len(full) - len(".".join(path))]
    check_keys(type(obj), [name], where=f"--set {full}", prefix=prefix, kind="key", error=OverrideError)
    current = getattr(obj, name)
    if len(path) > 1:
        if not dataclasses.is_dataclass(current):
            raise OverrideError(f"--set {full}: {name!r} has no fields")
        return dataclasses.replace(obj, **{name: _replace(current, path[1:], text, full)})
    if dataclasses.is_dataclass(current):
        raise OverrideError(f"--set {full}: {name!r} is a group; set one of its fields ({name}.FIELD=VALUE)")
    return dataclasses.replace(obj, **{name: _parse(full, text, current)})


def parse_overrides(items: list[str] | None) -> dict[str, str]:
    """``["a.b=1", ...]`` -> ``{"a.b": "1"}`` in order; a malformed item raises OverrideError."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise OverrideError(f"--set {item!r}: expected KEY=VALUE, e.g. env.time_out=30")
        out[key.strip()] = value.strip()
    return out


def apply_overrides(cfg, overrides: dict[str, str]):
    """A copy of ``cfg`` (a frozen dataclass) with the dotted ``overrides`` applied."""
    for key, text in overrides.items():
        try:
            cfg = _replace(cfg, key.split("."), text, key)
        except OverrideError:
            raise
        except (TypeError, ValueError) as exc:  # a dataclass' own __post_init__ check
            msg = str(exc)
            raise OverrideError(msg if msg.startswith("--set") else f"--set {key}={text}: {msg}") from None
    return cfg


def overrides_json(overrides: dict[str, str]) -> str:
    return json.dumps(overrides, sort_keys=True)
