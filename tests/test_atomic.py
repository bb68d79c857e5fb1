"""sumo_net.atomic: a kill at every single file-system call of a write leaves the old or the new state.

The kill is real: a forked child counts its calls to ``os.replace``, ``os.fsync``, ``os.unlink``,
``os.rmdir``, ``os.mkdir`` and ``os.open`` and ends itself with ``os._exit`` (no ``finally``, no
clean-up, as with kill -9) at call k, for every k until the write completes.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from sumo_net.atomic import atomic_dir, atomic_path, atomic_write, complete_dir

_CALLS = ("replace", "fsync", "unlink", "rmdir", "mkdir", "open")


def _killed_at(k: int, write) -> bool:
    """Run ``write()`` in a forked child that dies at its k-th file-system call; True if it died."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        count = [0]

        def counting(fn):
            def wrapped(*args, **kwargs):
                count[0] += 1
                if count[0] == k:
                    os._exit(9)
                return fn(*args, **kwargs)

            return wrapped

        for name in _CALLS:
            setattr(os, name, counting(getattr(os, name)))
        try:
            write()
        finally:
            os._exit(0)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status) == 9


def _write_version(target: Path, version: str) -> None:
    with atomic_dir(target) as tmp:
        for name in ("a.bin", "b.bin", "state.json"):
            (tmp / name).write_text(f"{version}:{name}" * 100)


def _version_of(directory: Path) -> str:
    names = sorted(p.name for p in directory.iterdir())
    assert names == ["a.bin", "b.bin", "state.json"], names
    versions = {p.read_text()[: p.read_text().index(":")] for p in directory.iterdir()}
    assert len(versions) == 1, versions  # never a mix of two versions
    return versions.pop()


@pytest.mark.slow
def test_atomic_dir_survives_a_kill_at_every_call(tmp_path):
    kills = 0
    for k in range(1, 200):
        root = tmp_path / f"k{k}"
        root.mkdir()
        target = root / "checkpoint"
        _write_version(target, "old")
        died = _killed_at(k, lambda target=target: _write_version(target, "new"))
        found = complete_dir(target)
        assert found is not None, f"kill at call {k}: no complete directory"
        assert _version_of(found) in (("old", "new") if died else ("new",))
        _write_version(target, "next")  # the next write works and cleans up what the kill left
        assert _version_of(target) == "next"
        assert sorted(p.name for p in root.iterdir()) == ["checkpoint"]
        kills += died
        if not died:
            break
    else:
        pytest.fail("the write never completed")
    assert kills >= 10  # the write was really interrupted at many points


@pytest.mark.slow
def test_atomic_write_survives_a_kill_at_every_call(tmp_path):
    path = tmp_path / "report.json"
    for k in range(1, 100):
        atomic_write(path, "old" * 1000)
        died = _killed_at(k, lambda: atomic_write(path, "new" * 1000))
        assert path.read_text() in (("old" * 1000, "new" * 1000) if died else ("new" * 1000,))
        if not died:
            break
    atomic_write(path, b"bytes")
    assert path.read_bytes() == b"bytes"


def test_atomic_path_leaves_the_old_file_on_error(tmp_path):
    path = tmp_path / "x.txt"
    path.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("writer failed")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.txt"]
    assert oct(path.stat().st_mode & 0o777) != "0o600"


def test_atomic_dir_leaves_the_old_directory_on_error(tmp_path):
    target = tmp_path / "d"
    _write_version(target, "old")
    with pytest.raises(RuntimeError), atomic_dir(target) as tmp:
        (tmp / "a.bin").write_text("new:")
        raise RuntimeError("writer failed")
    assert _version_of(target) == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_complete_dir_falls_back_to_the_previous_directory(tmp_path):
    target = tmp_path / "checkpoint"
    assert complete_dir(target) is None
    _write_version(target, "old")
    os.replace(target, tmp_path / ".checkpoint.old")  # as a kill between the two renames leaves it
    assert _version_of(complete_dir(target)) == "old"
    _write_version(target, "new")
    assert complete_dir(target) == target and not (tmp_path / ".checkpoint.old").exists()
    shutil.rmtree(target)


def test_atomic_write_without_overwrite_refuses_an_existing_file(tmp_path):
    path = tmp_path / "ep-000.npz"
    atomic_write(path, b"first", overwrite=False)
    with pytest.raises(FileExistsError, match=r"ep-000\.npz exists"):
        atomic_write(path, b"second", overwrite=False)
    assert path.read_bytes() == b"first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep-000.npz"]
