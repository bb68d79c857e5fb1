"""Atomic writes: a reader sees the previous complete file (or directory) or the new one, never a part.

One helper for every writer of the project (``sumo_net`` is at the bottom of the import chain
``sumo_net <- generate <- env <- train``, so all of them can import it):

- :func:`atomic_write` writes bytes or text to a file;
- :func:`atomic_path` yields a temporary path for a library that writes by file name
  (``np.savez``, ``lxml``, ``model.save``), then moves it into place;
- :func:`atomic_dir` yields a temporary directory and swaps it in for the old one;
  :func:`complete_dir` finds the complete directory after a kill at any point of the swap.

Files are fsynced before the rename and the parent directory after it, so that a power loss
does not undo the order either. Temporaries are ``.NAME.tmp-PID-TOKEN`` in the target's directory
(``os.replace`` is atomic within one file system only): unique per write, so two writers of one
target (two processes, two threads, two hosts whose PIDs coincide) never share one. A later write
removes only the temporaries of writers that are dead (and its own process's).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_dir(path: str | Path) -> None:
    """Flush a directory's entries (renames, new files) to disk; a no-op where unsupported."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_file(path: str | Path) -> None:
    """Flush one file's data to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (temporaries named by a dead writer's pid are stale)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _tmp_name(path: Path, tag: str = "tmp") -> Path:
    return path.with_name(f".{path.name}.{tag}-{os.getpid()}-{secrets.token_hex(6)}")


def _reserve(path: Path) -> Path:
    """A new, empty temporary file beside ``path`` (created exclusively: no other writer has its name)."""
    while True:
        tmp = _tmp_name(path)
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
            return tmp
        except FileExistsError:
            continue


#: The temporary directories this process is writing now (a nested or threaded write of one target
#: must not remove another's).
_HELD: set[Path] = set()


def _stale(tmp: Path, prefix: str) -> bool:
    """Whether ``tmp`` (named ``prefix + PID[-TOKEN]``) is left by a dead writer, or by this process and
    no longer written."""
    pid = tmp.name[len(prefix) :].split("-", 1)[0]
    if not pid.isdigit():
        return False  # not a name this module makes
    return tmp not in _HELD if int(pid) == os.getpid() else not pid_alive(int(pid))


@contextlib.contextmanager
def atomic_path(path: str | Path, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success fsync it and rename it to ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was. The file gets
    the ordinary permissions of a new file (``0o666 & ~umask``). With ``overwrite=False`` an
    existing ``path`` (even one made by another process meanwhile) raises ``FileExistsError``
    (a hard link, which never replaces; a plain rename after a check where links are unsupported).
    """
    path = Path(path)
    tmp = _reserve(path)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        fsync_file(tmp)
        if overwrite:
            os.replace(tmp, path)
        else:
            _place_new(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    fsync_dir(path.parent)


def _place_new(tmp: Path, path: Path) -> None:
    try:
        os.link(tmp, path)  # atomic, and never replaces an existing file
    except FileExistsError:
        raise FileExistsError(f"{path} exists") from None
    except OSError:  # no hard links on this file system
        if path.exists():
            raise FileExistsError(f"{path} exists") from None
        os.replace(tmp, path)


def atomic_write(path: str | Path, data: bytes | str, encoding: str = "utf-8", overwrite: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (text is encoded with ``encoding``); see :func:`atomic_path`."""
    path = Path(path)
    raw = data.encode(encoding) if isinstance(data, str) else data
    with atomic_path(path, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as f:
            f.write(raw)
    return path


def _old_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.old")


def complete_dir(path: str | Path) -> Path | None:
    """The complete directory written by :func:`atomic_dir` at ``path``, or ``None`` if there is none.

    A kill between the two renames of a swap leaves only the previous directory, under
    ``.NAME.old``: it is returned then. ``path`` itself, when it exists, is always complete (it
    only ever appears by renaming a finished temporary directory).
    """
    path = Path(path)
    if path.is_dir():
        return path
    old = _old_name(path)
    return old if old.is_dir() else None


def _recover(path: Path) -> None:
    """Bring a directory interrupted mid-swap back to the plain state: ``path`` complete, no ``.old``."""
    old = _old_name(path)
    if old.is_dir():
        if path.is_dir():  # the swap finished; only the clean-up was interrupted
            shutil.rmtree(old)
        else:
            os.replace(old, path)
            fsync_dir(path.parent)
    prefix = f".{path.name}.tmp-"
    for stale in path.parent.glob(prefix + "*"):
        if stale.is_dir() and _stale(stale, prefix):  # a live writer's temporary is its own
            shutil.rmtree(stale, ignore_errors=True)


def _fsync_tree(root: Path) -> None:
    for dirpath, _, filenames in os.walk(root):
        for name in filenames:
            fsync_file(Path(dirpath) / name)
        fsync_dir(dirpath)


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield an empty temporary directory; on success swap it in for ``path`` as one unit.

    Steps: fsync every file, rename the old ``path`` to ``.NAME.old``, rename the new directory to
    ``path``, remove ``.NAME.old``. A kill at any point leaves either the old or the new complete
    directory, found by :func:`complete_dir`; the next :func:`atomic_dir` on ``path`` first
    restores that state. On an exception the temporary directory is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _recover(path)
    tmp = _tmp_name(path)
    tmp.mkdir()  # exclusive: a name another writer holds raises (never shared)
    _HELD.add(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())
        _fsync_tree(tmp)
        old = _old_name(path)
        if path.exists():
            os.replace(path, old)
            fsync_dir(path.parent)
        os.replace(tmp, path)
        fsync_dir(path.parent)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        _HELD.discard(tmp)
        shutil.rmtree(tmp, ignore_errors=True)
