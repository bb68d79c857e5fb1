"""One reader of frozen dataclasses from plain dicts (JSON objects), with the unknown-key check.

``from_dict(TrainConfig, data, where="runs/x/config.json")`` builds nested dataclass fields from
nested dicts and JSON lists into tuple fields, and refuses a key that no field has, with a one-line
error that names the dotted key, where it was read, and the known keys. Each value is checked against
its field's type hint (``float`` takes any real number but a bool, ``int`` a whole number, ``str`` a
string, ``tuple[...]`` a list, ``X | None`` either): a wrongly typed value is refused by its dotted
key, not passed on to break later. Ranges are checked by the dataclasses' own ``__post_init__``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from typing import Any, TypeVar

T = TypeVar("T")


def _hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls)
    except (NameError, TypeError):  # a hint that cannot be resolved: use the fields' raw types
        return {f.name: f.type for f in dataclasses.fields(cls)}


def is_finite_number(v) -> bool:
    """A finite real number (not a bool, not a string): the check of numeric config and header values.

    ``numbers.Real`` admits NumPy's scalars (``np.float32``, ``np.int64``), which a value computed
    with NumPy often is; NumPy's ``bool_`` is not a ``numbers.Real``, Python's ``bool`` is refused
    by name."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


_KINDS = {float: "a number", int: "a whole number", str: "a string", bool: "true or false", type(None): "null"}


def _describe(hint) -> str:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in typing.get_args(hint))
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return "a list of " + _describe(args[0]).removeprefix("a ") + "s"
        return f"a list of {len(args)} values" if args else "a list"
    if typing.get_origin(hint) is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    return _KINDS.get(hint, getattr(hint, "__name__", str(hint)))


def fits(hint, value) -> bool:
    """Whether ``value`` (read from JSON) is of the type ``hint``; hints this reader does not know pass."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(fits(a, value) for a in args)
    if origin is typing.Literal:
        return any(value == a and type(value) is type(a) for a in args)
    if origin is tuple:
        if not isinstance(value, tuple | list):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(fits(args[0], v) for v in value)
        return not args or (len(value) == len(args) and all(fits(a, v) for a, v in zip(args, value, strict=True)))
    if hint is float:
        return isinstance(value, numbers.Real) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if hint in (str, bool, type(None)):
        return isinstance(value, hint)
    return True


def check_keys(
    cls: type, keys, *, where: str = "", prefix: str = "", kind: str = "config key", error: type[Exception] = ValueError
) -> None:
    """Refuse ``keys`` that are not init fields of the dataclass ``cls``: one line naming the dotted
    key(s), ``where`` they were read and the known keys."""
    known = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = [k for k in keys if k not in known]
    if unknown:
        head = f"{where}: " if where else ""
        names = ", ".join(repr(prefix + str(k)) for k in unknown)
        raise error(
            f"{head}unknown {kind}{'s' if len(unknown) > 1 else ''} {names}; known {kind}s"
            f"{' of ' + prefix[:-1] if prefix else ''}: {', '.join(known)}"
        )


def from_dict(
    cls: type[T],
    data: object,
    *,
    where: str = "",
    prefix: str = "",
    kind: str = "config key",
    error: type[Exception] = ValueError,
) -> T:
    """Build the dataclass ``cls`` from ``data``.

    Args:
        where: the file (or section) read, first in every message.
        prefix: dotted path of ``data`` inside the whole document (``"ppo."``), for nested fields.
        kind: what a key is called in the unknown-key message (``"config key"``, ``"layout field"``).
        error: the exception raised for a non-dict or an unknown key (e.g. the caller's ConfigError).

    Raises:
        error: ``data`` (or a nested group) is not a dict, holds a key no field has, or a value not of its
            field's type.
    """
    head = f"{where}: " if where else ""
    if not isinstance(data, dict):
        name = prefix[:-1] if prefix else cls.__name__
        raise error(f"{head}{name} must be a JSON object, got {type(data).__name__}")
    check_keys(cls, data, where=where, prefix=prefix, kind=kind, error=error)
    hints = _hints(cls)
    kwargs = {}
    for name, value in data.items():
        hint = hints.get(name)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            value = from_dict(hint, value, where=where, prefix=f"{prefix}{name}.", kind=kind, error=error)
        else:
            if not fits(hint, value):
                raise error(f"{head}{prefix}{name} must be {_describe(hint)}, got {value!r}")
            if typing.get_origin(hint) is tuple and isinstance(value, list):
                value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)
