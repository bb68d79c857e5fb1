"""What ``step`` accepts as an action, checked the same way by every adapter.

Accepted: what the action space holds, a real array of shape ``(A,)`` (one env) or ``(E, A)``
(E batched envs); any real dtype (float, int; a Python list or tuple of numbers is the same),
values finite. Values outside ``[-1, 1]`` are clipped by the dynamics. Refused with a
``ValueError`` that shows the action: another shape (``(1, A)``, ``(A, 1)``, a scalar),
complex, boolean, string or object values, NaN and infinities.
"""

from __future__ import annotations

import numpy as np


def check_actions(action, shape: tuple[int, ...], what: str = "action") -> np.ndarray:
    """``action`` as a float64 array of exactly ``shape``; otherwise a ``ValueError``.

    Args:
        action: the action(s) given to ``step``.
        shape: ``(A,)`` for one env, ``(E, A)`` for a batch.
        what: the name used in the message.
    """
    try:
        arr = np.asarray(action)
    except (ValueError, TypeError) as exc:  # ragged nested lists
        raise ValueError(f"{what} must be a real array of shape {shape}, got {action!r} ({exc})") from None
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{what} must hold real numbers (float or int), got dtype {arr.dtype}: {action!r}")
    if arr.shape != tuple(shape):
        n = shape[-1]
        raise ValueError(
            f"{what} must have {n} values"
            + (f" for each of {shape[0]} envs" if len(shape) > 1 else "")
            + f" (shape {tuple(shape)}), got shape {arr.shape}: {action!r}"
        )
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.reshape(-1, shape[-1])).all(axis=1))
        rows = f" of envs {bad.tolist()}" if len(shape) > 1 else ""
        raise ValueError(f"{what}{rows} contain(s) NaN or infinite values: {action!r}")
    return arr
