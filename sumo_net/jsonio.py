"""Reading a JSON file the project was given: one helper, one set of messages naming the file.

In ``sumo_net``, the bottom layer, so that ``generate``, ``env`` and ``train`` share it.
"""

from __future__ import annotations

import json
from pathlib import Path


def read_json(path: str | Path, error: type[Exception], missing: str | None = None, object_only: bool = True):
    """The JSON value in the file ``path``.

    Args:
        path: the file.
        error: the exception class raised, with a one-line message naming the file, when the file
            is missing (``missing`` replaces that message), unreadable, not UTF-8, not JSON, or
            (``object_only``) holds something other than a JSON object.
        missing: the message for a missing file (default ``"PATH: no such file"``).
        object_only: the value must be a JSON object (a dict).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(missing or f"{path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, expected a JSON file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read it ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: malformed JSON (not UTF-8: {exc})") from None
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise error(f"{path}: malformed JSON ({exc})") from None
    if object_only and not isinstance(data, dict):
        raise error(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data
