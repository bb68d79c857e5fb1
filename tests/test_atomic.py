"""sumo_net.atomic: a kill at every single file-system call of a write leaves the old or the new state.

The kill is real: a forked child counts its calls to ``os.replace``, ``os.fsync``, ``os.unlink``,
``os.rmdir``, ``os.mkdir`` and ``os.open`` and ends itself with ``os._exit`` (no ``finally``, no
clean-up, as with kill -9) at call k, for every k until the write completes.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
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


def test_atomic_dir_removes_only_its_own_and_dead_writers_temporaries(tmp_path):
    """A write of ``ck`` cleans up what killed writers left, never the temporary of a live one (another
    process writing ``ck`` at the same time, or an outer write of this process)."""
    target = tmp_path / "ck"
    live = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    try:
        temps = {
            "live": tmp_path / f".ck.tmp-{live.pid}-aaaa",
            "dead": tmp_path / f".ck.tmp-{dead.pid}-bbbb",
            "own_left": tmp_path / f".ck.tmp-{os.getpid()}-cccc",
            "foreign": tmp_path / ".ck.tmp-notapid",
        }
        for t in temps.values():
            t.mkdir()
            (t / "a.bin").write_text("half")
        with atomic_dir(target) as outer:
            _write_version(tmp_path / "other", "x")  # another target's write: not ours to clean
            _write_version(target, "inner")  # a nested write of the same target: the outer one is held
            assert outer.is_dir()
            for name in ("a.bin", "b.bin", "state.json"):
                (outer / name).write_text(f"outer:{name}")
        assert _version_of(target) == "outer"
        assert temps["live"].is_dir() and (temps["live"] / "a.bin").read_text() == "half"
        assert temps["foreign"].is_dir()
        assert not temps["dead"].exists() and not temps["own_left"].exists()
    finally:
        live.stdin.close()
        live.wait()
    _write_version(target, "after")  # once the live writer has ended, its temporary is stale
    assert sorted(p.name for p in tmp_path.iterdir()) == [".ck.tmp-notapid", "ck", "other"]


def test_two_writes_of_one_file_never_share_a_temporary(tmp_path):
    """Before, the temporary was ``.NAME.tmp-PID``: a second write of one target in the same process (or on
    another host whose PID coincides) took the same name, removed the first's file and broke its rename."""
    path = tmp_path / "eval.json"
    with atomic_path(path) as a, atomic_path(path) as b:
        assert a != b and a.exists() and b.exists()
        a.write_text("first")
        b.write_text("second")
    assert path.read_text() == "first"  # the outer write ends last and wins; neither failed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eval.json"]
