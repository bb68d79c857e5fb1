"""``--set KEY=VALUE``: dotted, type-checked overrides of :class:`train.config.TrainConfig`.

``env.time_out=30``, ``ppo.batch_size=16384``, ``env.reward.goal=1000``, ``c2.kappa=0.8,0.3,-0.3,-0.8``.
The value is parsed by the type of the dataclass field it names (int, float, bool, str, or a tuple
of those written comma-separated); an unknown key or a value of the wrong type is an error naming
the key.
"""

from __future__ import annotations

import dataclasses
import typing

from train.config import TrainConfig

#: Keys that ``junction reproduce`` sets from its own flags (``--methods``, ``--seeds``, ``--iterations``).
RESERVED = {"curriculum": "--methods", "seed": "--seeds", "iterations": "--iterations"}
_BOOL = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}


def parse_assignment(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"--set expects KEY=VALUE (e.g. env.time_out=30), got {text!r}")
    return key.strip(), value.strip()


def _parse_scalar(key: str, kind: type, text: str):
    try:
        if kind is bool:
            return _BOOL[text.lower()]
        if kind is int:
            return int(text)
        if kind is float:
            return float(text)
    except (KeyError, ValueError):
        raise ValueError(f"--set {key}: expected {kind.__name__}, got {text!r}") from None
    if kind is str:
        return text
    raise ValueError(f"--set {key}: fields of type {kind} cannot be set from the command line")


def _parse_value(key: str, hint, text: str):
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        parts = [p.strip() for p in text.split(",")] if text else []
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_parse_scalar(key, args[0], p) for p in parts)
        if len(parts) != len(args):
            raise ValueError(f"--set {key}: expected {len(args)} comma-separated values, got {text!r}")
        return tuple(_parse_scalar(key, a, p) for a, p in zip(args, parts, strict=True))
    return _parse_scalar(key, hint, text)


def _set(obj, path: list[str], text: str, full: str):
    hints = typing.get_type_hints(type(obj))
    names = {f.name for f in dataclasses.fields(obj)}
    head = path[0]
    if head not in names:
        raise ValueError(f"--set {full}: {type(obj).__name__} has no field {head!r} "
                         f"(fields: {', '.join(sorted(names))})")
    hint = hints[head]
    current = getattr(obj, head)
    if len(path) > 1:
        if not dataclasses.is_dataclass(current):
            raise ValueError(f"--set {full}: {head!r} is a value, not a section")
        return dataclasses.replace(obj, **{head: _set(current, path[1:], text, full)})
    if dataclasses.is_dataclass(current):
        raise ValueError(f"--set {full}: {head!r} is a section; name one of its fields ({full}.FIELD)")
    return dataclasses.replace(obj, **{head: _parse_value(full, hint, text)})


def apply_overrides(cfg: TrainConfig, assignments: list[str]) -> TrainConfig:
    """``cfg`` with every ``KEY=VALUE`` of ``assignments`` applied, in order."""
    for text in assignments:
        key, value = parse_assignment(text)
        if key in RESERVED:
            raise ValueError(f"--set {key}: set by {RESERVED[key]}, not --set")
        try:
            cfg = _set(cfg, key.split("."), value, key)
        except (TypeError, ValueError) as exc:  # __post_init__ checks of the dataclasses
            msg = str(exc)
            raise ValueError(msg if msg.startswith("--set") else f"--set {key}={value}: {msg}") from None
    return cfg


def overrides_dict(assignments: list[str]) -> dict[str, str]:
    """The assignments as ``{key: value}`` (later ones win), as recorded in ``table.json``."""
    return dict(parse_assignment(a) for a in assignments)
