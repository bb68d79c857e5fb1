"""A run's checkpoint in process (untrained tiny models, no training): what ``state.json`` records, what
:func:`train.checkpoint.read_state` refuses, and the copies of a run (``copy_run``, snapshots)."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
from pathlib import Path

import pytest
from run_helpers import untrained_run

from train.checkpoint import (
    STATE,
    CheckpointError,
    checkpoint_dir,
    copy_run,
    load_model,
    read_state,
    save_snapshot,
    snapshot_dir,
)


@pytest.fixture(scope="module")
def made_run(tmp_path_factory):
    return untrained_run(tmp_path_factory.mktemp("made") / "run", seed=0)


@pytest.fixture
def run(made_run, tmp_path):
    """A fresh copy of one untrained run (made once per module)."""
    return Path(shutil.copytree(made_run, tmp_path / "run"))


def _state(run) -> dict:
    return json.loads((checkpoint_dir(run) / STATE).read_text())


def _signed(state: dict) -> dict:
    """``state`` with its own SHA-256 (over the rest of it, keys sorted) recomputed, as the writer does."""
    body = {k: v for k, v in state.items() if k != "sha256"}
    return {**body, "sha256": hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()}


def _write_state(run, sign: bool = True, **changes) -> None:
    state = {**_state(run), **changes}
    (checkpoint_dir(run) / STATE).write_text(json.dumps(_signed(state) if sign else state))


def test_state_records_the_counters_and_every_file_hash(run):
    ck = checkpoint_dir(run)
    assert ck == run / "checkpoint"
    state = read_state(run)
    assert (state["iteration"], state["timesteps"], state["phase"]) == (1, 0, 0) and "sampler" not in state
    files = sorted(p.name for p in ck.iterdir() if p.name != STATE)
    assert sorted(state["files"]) == files and len(files) >= 2
    for name in files:
        assert state["files"][name] == hashlib.sha256((ck / name).read_bytes()).hexdigest()


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"iteration": True}, "'iteration' must be a whole number, got True"),
        ({"iteration": -1}, "'iteration' must be a whole number, got -1"),
        ({"timesteps": "5"}, "'timesteps' must be a whole number, got '5'"),
        ({"timesteps": -1}, "'timesteps' must be a whole number, got -1"),
        ({"phase": -2}, "'phase' must be a whole number, got -2"),
        ({"phase": 1.0}, "'phase' must be a whole number, got 1.0"),
        ({"files": []}, "'files' must list exactly policy.safetensors, optimizer.safetensors"),
        ({"files": {"extra.bin": "0"}}, "'files' must list exactly policy.safetensors, optimizer.safetensors"),
        ({"format": "other"}, "not a sumo-junction-rl/checkpoint v2 state (format 'other')"),
        ({"version": 3}, "not a sumo-junction-rl/checkpoint v2 state"),
        ({"extra": 1}, "unknown key 'extra'"),
        ({"model": {"n_updates": 0}}, "'model' must give the update count and the spaces"),
    ],
)
def test_read_state_refuses_bad_counters_and_file_lists_naming_the_file(run, changes, message):
    _write_state(run, **changes)
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(checkpoint_dir(run) / STATE))}: {re.escape(message)}"):
        read_state(run)


def test_read_state_accepts_phase_minus_one_and_refuses_a_state_changed_after_its_hash(run):
    _write_state(run, phase=-1, iteration=0, timesteps=0)
    assert (read_state(run)["phase"], read_state(run)["iteration"]) == (-1, 0)
    _write_state(run, sign=False, iteration=7)  # a valid state, but not the one its own SHA-256 was taken of
    path = re.escape(str(checkpoint_dir(run) / STATE))
    with pytest.raises(CheckpointError, match=f"^{path}: corrupt \\(its content does not match its own SHA-256\\)$"):
        read_state(run)
    state = _state(run)
    del state["files"]
    (checkpoint_dir(run) / STATE).write_text(json.dumps(_signed(state)))
    with pytest.raises(CheckpointError, match=f"^{path}: 'files' must list exactly"):
        read_state(run)


def test_read_state_refuses_a_file_whose_hash_differs_naming_it(run):
    ck = checkpoint_dir(run)
    name = sorted(_state(run)["files"])[0]
    _write_state(run, files={**_state(run)["files"], name: "0" * 64})
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(ck / name))}: corrupt \\(its SHA-256 differs from"):
        read_state(run)


def test_read_state_names_what_is_missing_or_unreadable(run, tmp_path):
    ck = checkpoint_dir(run)
    name = sorted(_state(run)["files"])[0]
    (ck / name).unlink()
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(ck / name))} is missing from the checkpoint$"):
        read_state(run)
    (ck / STATE).write_text("[1, 2]")
    with pytest.raises(CheckpointError, match=r"state\.json: expected a JSON object, got list$"):
        read_state(run)
    (ck / STATE).write_text('{"iteration": ')
    with pytest.raises(CheckpointError, match=r"state\.json: truncated or corrupt checkpoint state \("):
        read_state(run)
    (ck / STATE).unlink()
    with pytest.raises(
        CheckpointError, match=f"^no checkpoint to resume in {re.escape(str(ck))} \\(state.json missing"
    ):
        read_state(run)
    none = re.escape(str(tmp_path / "none" / "checkpoint"))
    with pytest.raises(CheckpointError, match=f"^no checkpoint to resume in {none} \\(state.json missing\\)$"):
        load_model(tmp_path / "none", None)


def test_copies_of_a_run_hold_its_config_and_checkpoint_byte_for_byte(run, tmp_path):
    (run / "run.json").write_text('{"layout": "four-way"}')
    (run / "progress.csv").write_text("not copied\n")

    def files(d):
        return {p.relative_to(d).as_posix(): p.read_bytes() for p in d.rglob("*") if p.is_file()}

    want = {k: v for k, v in files(run).items() if k != "progress.csv"}
    dest = copy_run(run, tmp_path / "copy")
    assert dest == tmp_path / "copy" and files(dest) == want
    snap = save_snapshot(run, 3)
    assert snap == snapshot_dir(run, 3) == run / "snapshots" / "it0003" and files(snap) == want
    assert snapshot_dir(run, 12345).name == "it12345"
    with pytest.raises(FileNotFoundError, match=f"^no checkpoint in {re.escape(str(tmp_path))}$"):
        copy_run(tmp_path, tmp_path / "x")
    (run / "run.json").unlink()
    assert "run.json" not in files(copy_run(run, tmp_path / "copy2"))


@pytest.fixture(scope="module")
def other_run(tmp_path_factory):
    return untrained_run(tmp_path_factory.mktemp("other") / "run", seed=1)


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def _swapping_copytree(monkeypatch, run: Path, new_ck: Path, at: set[int]):
    """``shutil.copytree`` as ``copy_run`` calls it, with the live run swapping in ``new_ck`` (as
    ``save_checkpoint`` does: :func:`sumo_net.atomic.atomic_dir`) just before the k-th file copied, for k
    in ``at`` (counted over all attempts)."""
    from sumo_net.atomic import atomic_dir

    real = shutil.copytree
    count = [0]

    def swap_then_copy(src, dst, **kw):
        count[0] += 1
        if count[0] in at:
            with atomic_dir(run / "checkpoint") as tmp:
                for p in new_ck.iterdir():
                    shutil.copyfile(p, tmp / p.name)
        return shutil.copy2(src, dst, **kw)

    monkeypatch.setattr(shutil, "copytree", lambda src, dst, **kw: real(src, dst, copy_function=swap_then_copy))


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_a_copy_taken_while_the_run_swaps_its_checkpoint_is_one_whole_checkpoint(
    run, other_run, tmp_path, monkeypatch, k
):
    """snapshot_run (eval) and snapshots copy a live run's checkpoint: a swap before the k-th file gives a
    mix of two checkpoints, found by the copy's own hashes and copied again."""
    new_ck = checkpoint_dir(other_run)
    _swapping_copytree(monkeypatch, run, new_ck, at={k})
    dest = copy_run(run, tmp_path / "copy")
    assert _files(dest / "checkpoint") == _files(new_ck) == _files(checkpoint_dir(run))
    assert read_state(dest)["files"] == read_state(other_run)["files"]


def test_a_copy_of_the_previous_checkpoint_that_vanishes_mid_copy_is_taken_again(run, other_run, tmp_path, monkeypatch):
    """A kill between a swap's two renames leaves only ``.checkpoint.old``, which the copy reads; the run's
    next save removes it mid-copy. Before, copytree's shutil.Error (files vanished) escaped copy_run."""
    from train.policies import snapshot_run

    os.replace(run / "checkpoint", run / ".checkpoint.old")
    assert checkpoint_dir(run) == run / ".checkpoint.old"
    new_ck = checkpoint_dir(other_run)
    _swapping_copytree(monkeypatch, run, new_ck, at={2})
    dest = snapshot_run(run, tmp_path / "snap")
    assert _files(dest / "checkpoint") == _files(new_ck)


def test_a_checkpoint_swapped_during_every_copy_is_refused_naming_it(run, other_run, tmp_path, monkeypatch):
    from train.checkpoint import COPY_ATTEMPTS

    cks = [checkpoint_dir(other_run), tmp_path / "mine"]
    shutil.copytree(checkpoint_dir(run), cks[1])
    n = len(list(cks[1].iterdir()))
    from sumo_net.atomic import atomic_dir

    real = shutil.copytree
    count = [0]

    def swap_then_copy(src, dst, **kw):  # a swap after every file: never two files of one checkpoint
        count[0] += 1
        with atomic_dir(run / "checkpoint") as tmp:
            for p in cks[count[0] % 2].iterdir():
                shutil.copyfile(p, tmp / p.name)
        return shutil.copy2(src, dst, **kw)

    monkeypatch.setattr(shutil, "copytree", lambda src, dst, **kw: real(src, dst, copy_function=swap_then_copy))
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(run / 'checkpoint'))}: no whole copy in"):
        copy_run(run, tmp_path / "copy")
    assert count[0] == COPY_ATTEMPTS * n
