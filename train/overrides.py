"""``--set KEY=VALUE``: dotted overrides of a :class:`train.config.TrainConfig`.

``env.time_out=30``, ``ppo.batch_size=2048``, ``env.waypoint_offsets=2,5,10,15,25``,
``env.reward.goal=1000``, ``ppo.mask_unobserved=false``, ``ppo.batch_size=none`` (a field that may be
null takes ``none``). Each value is parsed by the type of the
field it replaces (bool: true/false, tuples: comma-separated); an unknown key or a value of the
wrong type raises :class:`OverrideError` (a ``ValueError`` and a ``JunctionError``) naming the key.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

from sumo_net.config_io import check_keys
from sumo_net.errors import UsageError


class OverrideError(UsageError):
    """A ``--set KEY=VALUE`` that names no field or holds a value of the wrong type."""


def _optional_of(cls: type, name: str) -> type | None:
    """``X`` for a field of ``cls`` typed ``X | None`` (parsed as ``X``, or ``none`` / ``null``), else None."""
    hint = typing.get_type_hints(cls).get(name)
    args = typing.get_args(hint)
    if type(None) in args and len(args) == 2:
        return next(a for a in args if a is not type(None))
    return None


def _parse(key: str, text: str, current: Any, optional: type | None = None) -> Any:
    if optional is not None:
        if text.strip().lower() in ("none", "null"):
            return None
        if current is None:
            current = optional()  # a value of the type, to parse by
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


def _parsed(obj, path: list[str], text: str, full: str, tree: dict) -> None:
    """Check the dotted ``path`` against ``obj``'s fields and put its parsed value into ``tree``
    (nested dicts by field name)."""
    name = path[0]
    prefix = full[: len(full) - len(".".join(path))]
    check_keys(type(obj), [name], where=f"--set {full}", prefix=prefix, kind="key", error=OverrideError)
    current = getattr(obj, name)
    if len(path) > 1:
        if not dataclasses.is_dataclass(current):
            raise OverrideError(f"--set {full}: {name!r} has no fields")
        _parsed(current, path[1:], text, full, tree.setdefault(name, {}))
        return
    if dataclasses.is_dataclass(current):
        raise OverrideError(f"--set {full}: {name!r} is a group; set one of its fields ({name}.FIELD=VALUE)")
    tree[name] = _parse(full, text, current, _optional_of(type(obj), name))


def _rebuilt(obj, tree: dict):
    """``obj`` with the values of ``tree`` set, one ``dataclasses.replace`` per group."""
    return dataclasses.replace(
        obj, **{k: _rebuilt(getattr(obj, k), v) if isinstance(v, dict) else v for k, v in tree.items()}
    )


def parse_overrides(items: list[str] | None) -> dict[str, str]:
    """``["a.b=1", ...]`` -> ``{"a.b": "1"}`` in order; a malformed item raises OverrideError."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise OverrideError(f"--set {item!r}: expected KEY=VALUE, e.g. env.time_out=30")
        out[key.strip()] = value.strip()
    return out


def apply_overrides(cfg, overrides: dict[str, str], values: dict[str, Any] | None = None):
    """A copy of ``cfg`` (a frozen dataclass) with the dotted ``overrides`` applied, all at once: their
    order does not matter, and the config's checks see the final combination (``ppo.n_envs=40
    ppo.batch_size=640`` works in either order). ``values``: dotted fields already typed (a
    command's own flags, e.g. ``{"ppo.n_envs": 64}``), applied in the same step; ``overrides`` win."""
    tree: dict = {}
    for key, value in (values or {}).items():
        *groups, name = key.split(".")
        node = tree
        for group in groups:
            node = node.setdefault(group, {})
        node[name] = value
    for key, text in overrides.items():
        _parsed(cfg, key.split("."), text, key, tree)
    try:
        return _rebuilt(cfg, tree)
    except (TypeError, ValueError) as exc:  # a dataclass' own __post_init__ check
        msg = str(exc)
        if msg.startswith("--set") or not overrides:
            raise OverrideError(msg) from None
        given = " ".join(f"--set {k}={v}" for k, v in overrides.items())
        raise OverrideError(f"{given}: {msg}") from None
