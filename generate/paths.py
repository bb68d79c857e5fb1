"""Output paths checked before the work starts, so a long run never fails at its last write.

Every command that writes a file or a directory the user names (``generate --out``,
``eval --out/--record``, ``plot --out``, ``replay --screenshot/--video/--fcd``, ``train --out``)
calls :func:`check_output_file` or :func:`check_output_dir` first. Nothing is created here:
the check only proves that the write can happen (the nearest existing ancestor is a
writable directory, nothing in the way is a file, the name has an accepted suffix).

This module lives in ``generate`` (the lowest package that writes user files) so that
``generate``, ``env`` and ``train`` can all use it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from sumo_net.atomic import pid_alive as pid_alive  # re-exported: the writers of sets and episodes
from sumo_net.errors import JunctionError


class OutputPathError(JunctionError, ValueError):
    """An output path cannot be written; the message names the path and the reason."""


def _writable_ancestor(path: Path, what: str) -> None:
    """The nearest existing ancestor of ``path`` must be a directory we may create entries in."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputPathError(f"{what} {path}: {parent} is a file, not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise OutputPathError(f"{what} {path}: directory {parent} is not writable")
            return
        if parent.is_symlink():  # a dangling link cannot be made a directory
            raise OutputPathError(f"{what} {path}: {parent} is a broken symbolic link")


def check_output_file(path: str | Path, suffixes: Iterable[str] | None = None, what: str = "output file") -> Path:
    """Refuse, before any work, a file path that cannot be written.

    Args:
        path: the file to be written (it may exist: it will be replaced).
        suffixes: accepted suffixes, lower case with the dot (e.g. ``(".png", ".pdf")``); None: any.
        what: how the message names the path (e.g. ``"--out"``).

    Returns:
        ``path`` as a :class:`Path`.

    Raises:
        OutputPathError: ``path`` is a directory, a parent is a file or not writable, the
            existing file is not writable, or the suffix is not accepted.
    """
    path = Path(path)
    if suffixes is not None:
        suffixes = tuple(suffixes)
        if path.suffix.lower() not in suffixes:
            raise OutputPathError(f"{what} {path}: must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise OutputPathError(f"{what} {path}: is a directory, expected a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{what} {path}: the existing file is not writable")
    _writable_ancestor(path, what)
    return path


def check_output_dir(path: str | Path, what: str = "output directory") -> Path:
    """Refuse, before any work, a directory path that cannot be created or written into.

    Raises:
        OutputPathError: ``path`` is a file, a parent is a file, or nothing can be created there.
    """
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise OutputPathError(f"{what} {path}: is a file, not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputPathError(f"{what} {path}: directory is not writable")
        return path
    _writable_ancestor(path, what)
    return path
